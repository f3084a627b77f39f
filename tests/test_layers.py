"""The package's layers (issue #8): a lower layer never imports a higher one.

core (``ripjax/*.py``) < {``ripjax/paper``, ``ripjax/search``} < ``ripjax/viz`` < {``ripjax/cli``, ``ripjax/design``}

Every ``import`` and ``from ... import`` of every module is read with :mod:`ast`, those inside functions
included (a lazy import is still a dependency), and so are ``importlib.import_module("ripjax....")``
calls with a literal name.  Inside the core: the model needs only the parameters and the checks, and
pole placement and the linearisation know nothing of the closed loop or its metrics.  Last, ``import
ripjax`` in a fresh interpreter must not import matplotlib or Bokeh, nor change JAX's configuration.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "ripjax"

LAYER = {"core": 0, "paper": 1, "search": 1, "identify": 1, "export": 1, "viz": 2, "cli": 3, "design": 3}
"""Rank of each layer; a module may import its own rank or lower."""

CORE_PACKAGES = {"rig"}
"""Folders of core itself (a module of core split by concept): ``ripjax/rig/`` is core, not a layer."""

CORE_RULES = {
    "ripjax.model": {"allowed": {"ripjax.params", "ripjax._checks", "ripjax.errors", "ripjax.furuta"}},
    "ripjax.place": {"forbidden": {"ripjax.closed_loop", "ripjax.metrics", "ripjax.poles", "ripjax.interop"}},
    "ripjax.interop": {"forbidden": {"ripjax.poles"}},  # pole text is read by the pole module only (issue 19)
    "ripjax.linearize": {"forbidden": {"ripjax.closed_loop", "ripjax.metrics"}},
}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer_of(module: str) -> str:
    parts = module.split(".")
    if (len(parts) > 2 or (len(parts) == 2 and (PACKAGE / parts[1]).is_dir())) and parts[1] not in CORE_PACKAGES:
        return parts[1]
    return "core"


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> list[str]:
    """The ``ripjax...`` modules a ``from X import names`` statement loads."""
    if node.level:
        base = module.split(".") if is_package else module.split(".")[:-1]
        base = base[: len(base) - (node.level - 1)]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    if target.split(".")[0] != "ripjax":
        return []
    out = [target]
    folder = PACKAGE.parent.joinpath(*target.split("."))
    for alias in node.names:  # `from .. import sharding` loads the submodule ripjax.sharding
        if (folder / f"{alias.name}.py").is_file() or (folder / alias.name / "__init__.py").is_file():
            out.append(f"{target}.{alias.name}")
    return out


def imports_of(path: Path) -> list[tuple[int, str]]:
    """``(line, module)`` for every ripjax module that ``path`` imports, anywhere in the file."""
    module = module_name(path)
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "ripjax"]
        elif isinstance(node, ast.ImportFrom):
            found += [(node.lineno, m) for m in _resolve(module, path.name == "__init__.py", node)]
        elif (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "import_module"
              and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)
              and node.args[0].value.startswith("ripjax")):
            found.append((node.lineno, node.args[0].value))
    return found


def _modules():
    return sorted(p for p in PACKAGE.rglob("*.py") if "templates" not in p.parts)


def test_the_parser_sees_relative_absolute_and_function_level_imports():
    # the parser itself, on modules whose imports are known
    poles = [m for _, m in imports_of(PACKAGE / "poles.py")]
    assert "ripjax.pole_check" in poles and "ripjax.errors" in poles
    assert "ripjax.place" not in poles  # pole text needs no JAX (issue 23)
    assert "ripjax.interop" in poles  # imported inside resolve_poles
    assert "ripjax.sharding" in [m for _, m in imports_of(PACKAGE / "metrics.py")]  # `from . import sharding`
    assert layer_of("ripjax.viz.plots") == "viz" and layer_of("ripjax.metrics") == "core"
    assert layer_of("ripjax") == "core" and layer_of("ripjax.cli") == "cli"
    assert layer_of("ripjax.rig.loop") == "core" and layer_of("ripjax.rig") == "core"  # a package of core


def violations() -> list[str]:
    bad = []
    for path in _modules():
        here = module_name(path)
        rank = LAYER[layer_of(here)]
        for line, target in imports_of(path):
            where = f"{path.relative_to(PACKAGE.parent)}:{line}"
            if LAYER[layer_of(target)] > rank:
                bad.append(f"{where}: {here} ({layer_of(here)}) imports {target} ({layer_of(target)})")
            rule = CORE_RULES.get(here, {})
            if "allowed" in rule and target not in rule["allowed"] | {"ripjax"}:
                bad.append(f"{where}: {here} may import only {sorted(rule['allowed'])}, imports {target}")
            if target in rule.get("forbidden", ()):
                bad.append(f"{where}: {here} must not import {target}")
    return bad


def test_no_lower_layer_imports_a_higher_one():
    bad = violations()
    assert not bad, "layering violations:\n" + "\n".join(bad)


def test_the_rules_catch_a_violation(monkeypatch):
    """A core module that imports the viz layer inside a function is reported with its line."""
    fake = PACKAGE / "place.py"
    extra = "\n\ndef _bad():\n    from .viz import plots\n    from .metrics import verdicts\n"
    text = fake.read_text(encoding="utf-8") + extra
    original = Path.read_text

    def read_text(self, *args, **kwargs):
        return text if self == fake else original(self, *args, **kwargs)

    monkeypatch.setattr(Path, "read_text", read_text)
    bad = violations()
    n = text.count("\n")
    assert any(f"ripjax/place.py:{n - 1}: ripjax.place (core) imports ripjax.viz (viz)" in b for b in bad), bad
    assert any(f"ripjax/place.py:{n}: ripjax.place must not import ripjax.metrics" in b for b in bad), bad




SHARED_PRIVATE = {"ripjax._checks", "ripjax._testhook", "ripjax._version", "ripjax._lazy"}
"""Core's shared private helpers (argument checks, the tests' pause hook, the version, lazy package faces):
private to the package, not to a layer, so any layer may import them (docs/architecture.md)."""

PENDING_PRIVATE: set[tuple[str, str]] = set()
"""Private cross-layer imports that other items of issue 19 remove; each entry must still be in use (so the
list only shrinks) and no other one is allowed.  Empty since the rig's loop (``rig_rollout``,
``rig_constants``) and the state sets (:mod:`ripjax.states`) became public."""


def _is_private(dotted: str) -> bool:
    return any(p.startswith("_") and not p.startswith("__") for p in dotted.split(".")[1:])


def private_imports() -> list[tuple[str, str, str]]:
    """``(where, importer, private target)`` for every import of another layer's ``_underscore`` module or
    name (a module of the target's path, or a name imported from it)."""
    found = []
    for path in _modules():
        here = module_name(path)
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):  # (the module, what is imported)
                targets = [(a.name, a.name) for a in node.names if a.name.split(".")[0] == "ripjax"]
            elif isinstance(node, ast.ImportFrom):
                mods = _resolve(here, path.name == "__init__.py", node)
                names = [(mods[0], f"{mods[0]}.{a.name}") for a in node.names] if mods else []
                targets = [(m, m) for m in mods] + names
            else:
                continue
            for mod, target in targets:
                shared = any(target == m or target.startswith(m + ".") for m in SHARED_PRIVATE)
                if layer_of(mod) != layer_of(here) and _is_private(target) and not shared:
                    found.append((f"{path.relative_to(PACKAGE.parent)}:{node.lineno}", here, target))
    return found


def test_no_layer_imports_another_layers_private_names():
    found = private_imports()
    bad = [f"{w}: {here} imports {t} (private to its layer)" for w, here, t in found
           if (here, t) not in PENDING_PRIVATE]
    assert not bad, "private cross-layer imports:\n" + "\n".join(bad)
    stale = PENDING_PRIVATE - {(here, t) for _, here, t in found}
    assert not stale, f"no longer imported, remove from PENDING_PRIVATE: {sorted(stale)}"


def test_the_private_rule_catches_a_violation(monkeypatch):
    """A search module that reaches into the closed loop's private RK4 step is reported; core's shared
    helpers (``from .. import _checks``) and a layer's own private modules are not."""
    fake = PACKAGE / "search" / "space.py"
    extra = "\n\ndef _bad():\n    from ..closed_loop import _rk4\n    from .. import _checks\n"
    text = fake.read_text(encoding="utf-8") + extra
    original = Path.read_text

    def read_text(self, *args, **kwargs):
        return text if self == fake else original(self, *args, **kwargs)

    monkeypatch.setattr(Path, "read_text", read_text)
    found = [(w, t) for w, here, t in private_imports() if here == "ripjax.search.space"]
    n = text.count("\n")
    assert found == [(f"ripjax/search/space.py:{n - 1}", "ripjax.closed_loop._rk4")], found
    assert not [t for _, here, t in private_imports() if here == "ripjax.design.app" and "_compute" in t]


SCRIPTS = sorted(p for d in ("experiments", "benchmarks", "examples") for p in (PACKAGE.parent / d).glob("**/*.py"))


def _script_imports(path: Path):
    """``(module, name)`` for every ``from ripjax... import name`` of a script (functions included)."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "ripjax" \
                and not node.level:
            yield from ((node.module, a.name) for a in node.names)


def test_every_name_the_scripts_import_from_ripjax_exists():
    """The experiments, benchmarks and examples are not run by the suite; a function moved between modules
    must still be found where they import it (issue 19 moved rig_measures and broke two experiments)."""
    import importlib

    assert len(SCRIPTS) > 10
    missing = []
    for path in SCRIPTS:
        for module, name in _script_imports(path):
            mod = importlib.import_module(module)
            if not hasattr(mod, name):
                try:
                    importlib.import_module(f"{module}.{name}")
                except ImportError:
                    missing.append(f"{path.relative_to(PACKAGE.parent)}: from {module} import {name}")
    assert not missing, "\n".join(missing)


VIZ_COMPUTES_NOTHING = ("ripjax.closed_loop", "ripjax.trajectory", "ripjax.metrics", "ripjax.place",
                        "ripjax.linearize", "ripjax.model", "ripjax.furuta", "ripjax.rig", "ripjax.search",
                        "ripjax.paper", "ripjax.identify")
"""The computing modules and packages (the closed loop and its verdicts, pole placement, the plant, the rig,
the searches, the paper's experiments, identification): ``ripjax/viz`` takes what they compute as arguments
and draws it (issue 19, item 3), so it imports from them only the data of :data:`VIZ_MAY_IMPORT`.  The
package face ``ripjax`` counts too (it re-exports ``simulate``, ``place``, ...)."""

VIZ_MAY_IMPORT = {
    "ripjax.closed_loop": {"FAIL_ANGLE": "the fall level |x2| = pi, drawn as a line",
                           "HELD": "a verdict code: a Trajectory's verdict read as held or not",
                           "BLEW_UP": "a verdict code: a blown-up run drawn as fallen"},
    "ripjax.metrics": {"FAIL_ANGLE": "the fall level (the same constant)",
                       "Category": "the region maps' category coding (an IntEnum)",
                       "categories": "masks -> Category codes (np.where of given held/caught masks, no run)",
                       "held_interval": "the run of True around 0 in a given 1-D mask (an index scan, no run)"},
    "ripjax.search.measures": {"LIMITS": "the report's voltage limits", "SWEEP_ANGLES": "the MP figures' starts",
                               "REGION_PLANE": "the report's region plane", "SEARCH_PLANES": "the search maps' planes",
                               "RESPONSE_LABELS": "the search response's labels",
                               "limit_key": "a limit's key in the measures (string formatting)",
                               "region_plane_axes": "the plane's evenly spaced axis values (np.linspace)",
                               "ReportMeasures": "the report's measures (a NamedTuple, type only)"},
    "ripjax.search.space": {"DEFAULT_BOX": "the design box drawn on the pole maps"},
    "ripjax.paper.reproduce": {"RESPONSE_STARTS": "Figs. 12 and 14's starts (labels)",
                               "Reproduction": "the reproduction's data type (its fields are drawn)"},
    "ripjax.rig": {"RigProfile": "the rig's description (a NamedTuple, type only)"},
}
"""What viz may import from :data:`VIZ_COMPUTES_NOTHING`: constants and data types (and two NumPy
reductions of masks it is given), each with its reason.  Anything else, a whole module included
(``from ..search import measures``, ``import ripjax.closed_loop``), is a computation viz must be given."""


def _computing(module: str) -> bool:
    return module == "ripjax" or any(module == m or module.startswith(m + ".") for m in VIZ_COMPUTES_NOTHING)


def viz_computing_imports() -> list[str]:
    """``"where: what"`` for every import in ``ripjax/viz`` of a computing module or of a name of one that
    :data:`VIZ_MAY_IMPORT` does not list (functions and ``TYPE_CHECKING`` blocks included)."""
    bad = []
    for path in sorted((PACKAGE / "viz").rglob("*.py")):
        here = module_name(path)
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        where = f"{path.relative_to(PACKAGE.parent)}"
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                mods = _resolve(here, path.name == "__init__.py", node)
                if not mods:
                    continue
                submodules = set(mods[1:])
                for a in node.names:
                    sub = f"{mods[0]}.{a.name}"
                    if sub in submodules:  # `from ..search import measures`: the whole module
                        if _computing(sub):
                            bad.append(f"{where}:{node.lineno}: {here} imports the module {sub}")
                    elif _computing(mods[0]) and a.name not in VIZ_MAY_IMPORT.get(mods[0], {}):
                        bad.append(f"{where}:{node.lineno}: {here} imports {mods[0]}.{a.name}")
            else:
                for line, target in imports_of_node(node):
                    if _computing(target):
                        bad.append(f"{where}:{line}: {here} imports the module {target}")
    return bad


def imports_of_node(node: ast.AST) -> list[tuple[int, str]]:
    """``(line, module)`` of an ``import ripjax...`` or ``importlib.import_module("ripjax...")`` node."""
    if isinstance(node, ast.Import):
        return [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "ripjax"]
    if (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "import_module"
            and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)
            and node.args[0].value.startswith("ripjax")):
        return [(node.lineno, node.args[0].value)]
    return []


def test_viz_imports_no_computation():
    bad = viz_computing_imports()
    assert not bad, "viz draws what it is given (issue 19); it imports a computation:\n" + "\n".join(bad)
    listed = {(m, n) for m, names in VIZ_MAY_IMPORT.items() for n in names}
    import importlib

    missing = [f"{m}.{n}" for m, n in sorted(listed) if not hasattr(importlib.import_module(m), n)]
    assert not missing, f"VIZ_MAY_IMPORT lists names that do not exist: {missing}"


def test_the_viz_rule_catches_a_computation(monkeypatch):
    """Simulating, a search-layer function, a whole computing module and the package face are each reported
    with their line; the listed constants beside them are not."""
    fake = PACKAGE / "viz" / "plots.py"
    extra = ("\n\ndef _bad():\n    from ..closed_loop import FAIL_ANGLE, rollout\n"
             "    from ..search.measures import LIMITS, controller_measures\n    from ..search import measures\n"
             "    import ripjax.metrics\n    from .. import simulate\n")
    text = fake.read_text(encoding="utf-8") + extra
    original = Path.read_text

    def read_text(self, *args, **kwargs):
        return text if self == fake else original(self, *args, **kwargs)

    monkeypatch.setattr(Path, "read_text", read_text)
    n = text.count("\n")
    bad = [b for b in viz_computing_imports() if b.startswith("ripjax/viz/plots.py")]
    assert bad == [f"ripjax/viz/plots.py:{n - 4}: ripjax.viz.plots imports ripjax.closed_loop.rollout",
                   f"ripjax/viz/plots.py:{n - 3}: ripjax.viz.plots imports ripjax.search.measures.controller_measures",
                   f"ripjax/viz/plots.py:{n - 2}: ripjax.viz.plots imports the module ripjax.search.measures",
                   f"ripjax/viz/plots.py:{n - 1}: ripjax.viz.plots imports the module ripjax.metrics",
                   f"ripjax/viz/plots.py:{n}: ripjax.viz.plots imports ripjax.simulate"], bad


MAX_FILE_LINES, MAX_FUNCTION_LINES = 450, 80
"""Issue 19's sizes: no module in ``ripjax/`` over 450 lines, no function over 80 (a longer one is two
concepts, or a table that belongs in data)."""


def oversized(root: Path = PACKAGE) -> list[str]:
    """``path: N lines`` for every module over :data:`MAX_FILE_LINES` and ``path:line name: N lines`` for
    every function over :data:`MAX_FUNCTION_LINES` (decorators and docstring included) below ``root``."""
    found = []
    for path in sorted(root.rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        where = path.relative_to(root.parent)
        if text.count("\n") > MAX_FILE_LINES:
            found.append(f"{where}: {text.count(chr(10))} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
                if node.end_lineno - first + 1 > MAX_FUNCTION_LINES:
                    found.append(f"{where}:{node.lineno} {node.name}: {node.end_lineno - first + 1} lines")
    return found


def test_no_module_or_function_is_oversized():
    bad = oversized()
    assert not bad, "split these (issue 19: modules <= 450 lines, functions <= 80):\n" + "\n".join(bad)


def test_the_size_rule_catches_a_long_module_and_a_long_function(tmp_path):
    pkg = tmp_path / "ripjax"
    pkg.mkdir()
    (pkg / "short.py").write_text("def f():\n    return 1\n", encoding="utf-8")
    (pkg / "long.py").write_text("x = 1\n" * 451, encoding="utf-8")
    (pkg / "fat.py").write_text("@decorator\ndef g():\n" + "    y = 1\n" * 79 + "\n\ndef h():\n    pass\n",
                                encoding="utf-8")
    assert oversized(pkg) == ["ripjax/fat.py:2 g: 81 lines", "ripjax/long.py: 451 lines"]
