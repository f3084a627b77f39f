"""MkDocs hooks of the documentation site (``hooks:`` in mkdocs.yml).

* **Figures from ``results/``.**  The pages show the committed figures of ``results/`` (``paper/``,
  ``search/``, ...), which live outside ``docs/``.  The pages link them as ``../results/...`` (so
  they also display when a page is read on GitHub); this hook adds those files to the site under
  ``results/`` and rewrites the links, so ``mkdocs build --strict`` checks that every linked figure
  exists.
* **The top-level names.**  ``docs/api/index.md`` gets a table of the names ``import ripjax``
  exports (read from ``ripjax/__init__.py``: its ``from .module import name`` re-exports), each linked
  to where it is documented, with the first line of its docstring.  A name added to the package
  appears on the page without editing it.
* **Known docstring problems.**  ``KNOWN_DOCSTRING_PROBLEMS`` lists warnings that come from the
  package's docstrings (not from the site) and have been reported to be fixed in the code.  Each is
  shown as an INFO line ("known docstring problem: ...") instead of failing the strict build; every
  other warning still fails it.  Remove an entry once its docstring is fixed (the build says when an
  entry no longer matches anything).
"""

from __future__ import annotations

import ast
import logging
import re
from pathlib import Path

from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parent.parent
RESULTS = "results"  # every figure (and data file) below it can be linked from a page
FIGURE_SUFFIXES = (".png", ".gif", ".svg", ".csv", ".json")

# (substring of the warning, why it is tolerated for now)
KNOWN_DOCSTRING_PROBLEMS: list[tuple[str, str]] = []

_seen: set[str] = set()
_log = logging.getLogger("mkdocs.hooks.ripjax")


class _KnownProblems(logging.Filter):
    """Downgrades the known docstring warnings to INFO for one handler (drops them if it wants WARNING+)."""

    def __init__(self, handler: logging.Handler):
        super().__init__()
        self.handler = handler

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno == logging.WARNING:
            msg = record.getMessage()
            for needle, why in KNOWN_DOCSTRING_PROBLEMS:
                if needle in msg:
                    _seen.add(needle)
                    record.msg, record.args = f"known docstring problem ({why}): {msg}", ()
                    record.levelno, record.levelname = logging.INFO, "INFO"
                    break
        return record.levelno >= self.handler.level


def on_config(config, **kwargs):
    # the strict build's warning counter is already attached to the "mkdocs" logger at this point
    for handler in logging.getLogger("mkdocs").handlers:
        if not any(isinstance(f, _KnownProblems) for f in handler.filters):
            handler.addFilter(_KnownProblems(handler))
    return config


def on_files(files, config, **kwargs):
    for path in sorted((ROOT / RESULTS).rglob("*")):
        if path.is_file() and path.suffix in FIGURE_SUFFIXES:
            uri = path.relative_to(ROOT).as_posix()
            if files.get_file_from_path(uri) is None:
                files.append(File.generated(config, uri, abs_src_path=str(path)))
    return files


_RESULTS_LINK = re.compile(r"(\]\(|src=\")((?:\.\./)+)(results/)")


def on_page_markdown(markdown, page, config, files, **kwargs):
    depth = page.file.src_uri.count("/")  # docs/x.md -> 0, docs/api/x.md -> 1

    def repl(m: re.Match) -> str:
        ups = m.group(2).count("../") - 1  # one ../ leaves docs/, the rest climb within it
        if ups != depth:
            return m.group(0)  # leave it: mkdocs reports it as a broken link
        return m.group(1) + "../" * depth + m.group(3)

    markdown = _RESULTS_LINK.sub(repl, markdown)
    if _TOP_MARKER.search(markdown):
        markdown = _expand_top_level(markdown)
    return markdown


_TOP_MARKER = re.compile(r"<!-- TOP-LEVEL-NAMES:[^>]*-->")


def _first_line(doc: str | None) -> str:
    if not doc:
        return ""
    para = doc.strip().split("\n\n", 1)[0].replace("\n", " ").strip()
    para = re.sub(r":(?:py:)?\w+:`~?([\w.]+)`", lambda m: f"`{m.group(1).rsplit('.', 1)[-1]}`", para)
    # a | outside code would end the table cell (inside backticks the table extension keeps it)
    parts = para.split("`")
    return "`".join(p if k % 2 else p.replace("|", "\\|") for k, p in enumerate(parts))


def top_level_names(package: Path = ROOT / "ripjax") -> list[tuple[str, str]]:
    """``(name, full path of what it is)`` for every ``from .module import name [as name]`` in
    ``__init__.py`` (at the top or under ``if _TYPE_CHECKING:``; plus ``__all__`` entries defined the same
    way), in source order."""
    tree = ast.parse((package / "__init__.py").read_text())
    names, listed = [], None
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "__all__" for t in node.targets):
            listed = {ast.literal_eval(e) for e in node.value.elts}
    body = []
    for node in tree.body:  # the core names are imported on first use, spelled out under `if _TYPE_CHECKING:`
        is_typing_block = isinstance(node, ast.If) and ast.unparse(node.test).endswith("TYPE_CHECKING")
        body += node.body if is_typing_block else [node]
    for node in body:
        if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module:
            for alias in node.names:
                public = alias.asname or alias.name
                if public.startswith("_") or (listed is not None and public not in listed):
                    continue
                if listed is None and alias.asname != alias.name:
                    continue  # without __all__, only redundant aliases (``import x as x``) re-export
                names.append((public, f"ripjax.{node.module}.{alias.name}"))
    return names


def _top_level_table() -> str:
    import griffe

    pkg = griffe.load("ripjax", search_paths=[str(ROOT)], resolve_aliases=False)
    rows = ["| name | what | documented in |", "|---|---|---|"]
    for public, path in top_level_names():
        try:
            obj = pkg[path.removeprefix("ripjax.")]
            doc = obj.docstring.value if obj.docstring else None
        except (KeyError, AttributeError, griffe.AliasResolutionError):
            doc = None
        module = path.rsplit(".", 1)[0]
        rows.append(f"| [`ripjax.{public}`][{path}] | {_first_line(doc)} | [`{module}`][{module}] |")
    return "\n".join(rows)


def _expand_top_level(markdown: str) -> str:
    return _TOP_MARKER.sub(lambda m: _top_level_table(), markdown)


def on_post_build(config, **kwargs):
    for needle, why in KNOWN_DOCSTRING_PROBLEMS:
        if needle not in _seen:
            _log.info("known docstring problem no longer reported, remove it from docs/hooks.py: %s", why)
