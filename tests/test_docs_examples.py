"""The command examples of docs/cli.md and the README run, and print what the page shows (issue 23, item 8).

Every ``ripjax ...`` line in a fenced code block of those pages is extracted with the lines the page
shows under it: ``#   text`` lines in ``bash`` blocks (stdout; ``(stderr)`` and more deeply indented
lines are progress, not compared) and, in the error blocks, the line after ``$ ripjax ...`` (stderr).
Each command then either runs in this process (:func:`conftest.run_here`) or is listed in ``SKIP`` with
the reason; a new example that is neither fails this test, so the page cannot drift silently.

**Sizes.** A command runs as shown when it is cheap; its lines must then match exactly.  Otherwise
``SHRINK`` names options that replace (or are added to) the shown ones, so that the whole file stays
under ~40 s on 2 cores; the shown lines must then match in their words, with every number matched by a
number pattern (the structure, labels and units are checked; the values belong to the full size).
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from conftest import run_here

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "docs" / "cli.md", ROOT / "README.md"]

SKIP = {
    "ripjax reproduce --out paper_reproduction": "the whole reproduction (tests/test_cli_reproduce.py); its error "
                                                 "example runs with a folder that already holds results",
    "ripjax design": "starts a server (tests/test_design_server.py)",
    "ripjax report": "measures every shipped pole set (tests/test_report.py)",
    "ripjax animate": "renders a GIF (tests/test_animate.py, tests/test_cli_rig.py)",
    "ripjax measure --poles C2 --out measures/c2": "no output shown (tests/test_cli_measure.py runs measure)",
    "ripjax measure --poles C2 --poles optimized:caught": "the same kernels as the example above it",
    "ripjax sweep --poles C1 --poles C2 --axis x1 x2": "a 61 x 41 grid; its words are the 1-D sweep's",
    "ripjax identify examples/identify/srv02_log.csv.gz":
        "a 30 s fit, no output shown (tests/test_identify.py runs the round trip)",
}
"""Command prefixes not run here, with the reason."""

FREE = "free lines"
SHRINK = {
    "ripjax sweep --poles C1 --poles C2 --axis x2 --range -1 1 --points 201 --rig default":
        {"--points": ["11"], "--t-final": ["0.5"]},
    "ripjax measure --poles C2 --poles optimized:rig_robust --rig default":  # in float32, as the optimize --rig
        # example below it: its held-out measures are these (16 states x 2 plants), so the two share compiled
        # programs (float64 measure --rig: tests/test_cli_rig.py, against rig_measures)
        {"--n-validation": ["16"], "--plants": ["2"], "--t-final": ["0.5"], "--float32": []},
    "ripjax optimize --rig default":
        {"--evaluations": ["9"], "--plants": ["2"], "--n-train": ["16"], "--n-validation": ["16"],
         "--validation-plants": ["2"], "--t-final": ["0.5"], FREE: ["poles: ", "K: "]},
}
"""Command prefix -> options (with their values) that replace or extend the shown ones; under ``FREE``,
the starts of shown lines of which only that start is compared (the poles found at a small size have
another structure)."""

FILES = {
    "plant.toml": "m = 0.125\nr = 0.215\nL = 0.1675\ng = 9.81\nJe = 0.0023\nBe = 0.004\nKm = 0.1513\n",
    "bad.toml": "Ts = 0.001\nsample_rate = 5\n",
    "odd.toml": "Ts = 0.0015\n",
    "ts2.toml": "Ts = 0.002\n",
}
"""The input files the error examples name (their comments say what they hold)."""

NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?"


def examples():
    """``[(page, line number, command, [shown lines], stream)]`` of every example on the pages."""
    found = []
    for page in PAGES:
        lines = page.read_text(encoding="utf-8").splitlines()
        fence = None
        for i, raw in enumerate(lines):
            s = raw.strip()
            if s.startswith("```"):
                fence = None if fence is not None else (s[3:] or "text")
                continue
            if fence is None:
                continue
            dollar = s.startswith("$ ")
            for part in (s[2:] if dollar else s).split("&&"):
                part = part.strip()
                if not part.startswith("ripjax ") or re.match(r"ripjax [a-z]+: ", part):  # not an error line
                    continue
                shown = []
                if dollar:
                    nxt = lines[i + 1].strip() if i + 1 < len(lines) else ""
                    if nxt and not nxt.startswith("$"):
                        shown.append(nxt)
                    stream = "err"
                else:
                    for follow in lines[i + 1:]:
                        if not follow.startswith("#   "):
                            break
                        text = follow[4:]
                        if text.startswith((" ", "(stderr)", "...")):
                            continue
                        shown.append(text)
                    stream = "out"
                found.append((page.name, i + 1, part, shown, stream))
    return found


EXAMPLES = examples()


def _prefix(table, command):
    hits = [k for k in table if command == k or command.startswith(k + " ")]
    return max(hits, key=len) if hits else None


def _argv(command: str, overrides: dict) -> list:
    argv = shlex.split(command, comments=True)[1:]
    for opt, values in overrides.items():
        if opt == FREE:
            continue
        if opt in argv:
            k = argv.index(opt)
            argv[k + 1:k + 1 + len(values)] = values
        else:
            argv += [opt, *values]
    return argv


def _pattern(line: str) -> re.Pattern:
    parts = re.split(f"({NUMBER})", line)
    return re.compile("".join(NUMBER if k % 2 else re.escape(p) for k, p in enumerate(parts)))


def _skipped(example) -> bool:
    return example[4] == "out" and _prefix(SKIP, example[2]) is not None  # error examples always run


def test_every_example_is_run_or_skipped_with_a_reason():
    assert len(EXAMPLES) >= 15
    for page, line, command, _, _ in EXAMPLES:
        assert not command.rstrip().endswith("..."), f"{page}:{line}: {command}"
    unused = [k for k in SKIP if not any(e[2] == k or e[2].startswith(k + " ") for e in EXAMPLES)]
    assert not unused, f"SKIP entries that match no example: {unused}"


RUN = [e for e in EXAMPLES if not _skipped(e)]


@pytest.mark.parametrize("page, line, command, shown, stream", RUN, ids=[f"{e[0]}:{e[1]}" for e in RUN])
def test_the_example_prints_what_the_page_shows(here, capsys, page, line, command, shown, stream):
    for name, text in FILES.items():
        (here / name).write_text(text)
    if "--out paper_reproduction" in command:  # the example of an --out that already holds results
        (here / "paper_reproduction").mkdir()
        (here / "paper_reproduction" / "summary.json").write_text("{}")
    key = _prefix(SHRINK, command)
    argv = _argv(command, SHRINK[key] if key else {})
    code = run_here(argv)
    got = capsys.readouterr()
    printed = (got.out if stream == "out" else got.err).splitlines()
    assert code == (2 if stream == "err" else 0), (argv, got.err[-2000:])
    for want in shown:
        if key is None:
            assert want in printed, f"{page}:{line}: {want!r} not in {printed}"
        elif any(want.startswith(f) for f in SHRINK[key].get(FREE, ())):
            start = next(f for f in SHRINK[key][FREE] if want.startswith(f))
            assert any(p.startswith(start) for p in printed), f"{page}:{line}: {start!r}... not in {printed}"
        else:
            pat = _pattern(want)
            assert any(pat.fullmatch(p) for p in printed), f"{page}:{line}: {want!r} (numbers free) not in {printed}"


def _cells(row: str) -> int:
    """Cells of a Markdown table row: ``|`` outside code spans and not escaped (``\\|``) separates them."""
    row = re.sub(r"`[^`]*`", "code", row.strip())
    return len(re.findall(r"(?<!\\)\|", row)) - 1


def test_tables_have_as_many_cells_in_every_row_as_in_their_header():
    pages = [*sorted((ROOT / "docs").glob("*.md")), ROOT / "README.md", ROOT / "results" / "search" / "table.md"]
    bad = []
    for page in pages:
        header = None
        for n, line in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            if not line.startswith("|"):
                header = None
                continue
            if header is None:
                header = _cells(line)
            elif _cells(line) != header:
                bad.append(f"{page.relative_to(ROOT)}:{n}: {_cells(line)} cells, the header has {header}")
    assert not bad, "\n".join(bad)


def test_the_search_table_escapes_the_pipes_of_its_cells(tmp_path):
    from ripjax.viz.search_figures import _ORDER, write_table

    m = {"held": 0.5, "caught": 0.4, "reach_x2_held": 0.8, "reach_x2_caught": 0.7, "reach_limit_x2": 1.5,
         "reach_x1_held": 3.2, "reach_x1_caught": 1.0, "reach_limit_x1": 3.2, "peak_u_V": {"p90": 9.0},
         "arm_travel_rad": {"p90": 4.0}, "settling_time_s": {"p50": 2.0, "p90": 3.0}}
    run = {"measures": m, "poles": [[-1, 3], [-1, -3], [-5, 0], [-1, 0]], "u_max": 10.0, "wall_s": 1.0}
    text = write_table({"caught_u_max_10": {_ORDER[0]: run}}, tmp_path / "t.md")
    head, _, row = text.splitlines()
    assert "\\|u\\| ≤ 10 V" in row and _cells(row) == _cells(head) == 11
