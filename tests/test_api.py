"""The top-level API (issue #11): what ``import ripjax`` offers, and the lazy layers behind it."""

import ast
from pathlib import Path

import pytest

import ripjax
import ripjax.errors
import ripjax.interop
import ripjax.metrics
import ripjax.sharding

INIT = Path(ripjax.__file__)


@pytest.mark.parametrize("name, module", [
    ("use_all_cpu_cores", ripjax.sharding), ("verdicts", ripjax.metrics), ("SettleTolerance", ripjax.metrics),
    ("InputError", ripjax.errors), ("PlacementError", ripjax.errors), ("lqr", ripjax.interop),
    ("max_pendulum_angle", ripjax.metrics), ("closed_loop_statespace", ripjax.interop),
])
def test_top_level_names_are_the_modules_objects(name, module):
    assert getattr(ripjax, name) is getattr(module, name)


def test_init_only_re_exports():
    """``ripjax/__init__.py``: ``from .x import y as y`` lines, the version and the lazy ``__getattr__``."""
    tree = ast.parse(INIT.read_text(encoding="utf-8"))
    kinds = set()
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            assert all(a.asname == a.name for a in node.names), ast.unparse(node)
            kinds.add("re-export")
        elif isinstance(node, ast.ImportFrom | ast.Import):
            assert all((a.asname or "").startswith("_") for a in node.names), ast.unparse(node)
        elif isinstance(node, ast.FunctionDef):
            assert node.name in ("__getattr__", "__dir__", "_package_version"), node.name
        elif isinstance(node, ast.Try):
            assert "__version__" in ast.unparse(node)
        elif isinstance(node, ast.If):  # the lazily imported core names, spelled out for type checkers
            assert ast.unparse(node.test) == "_TYPE_CHECKING", ast.unparse(node.test)
            assert all(isinstance(n, ast.ImportFrom) and n.level == 1 and all(a.asname == a.name for a in n.names)
                       for n in node.body), ast.unparse(node)
        elif isinstance(node, ast.ClassDef):
            assert node.name == "_Package", node.name
        elif isinstance(node, ast.Assign):
            assert ast.unparse(node.targets[0]) in ("_LAZY", "_CORE", "_sys.modules[__name__].__class__"), \
                ast.unparse(node)
        else:
            assert isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant), ast.unparse(node)  # docstring
    assert "re-export" in kinds


def test_unknown_attribute_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'nonsense'"):
        ripjax.nonsense  # noqa: B018
    assert "plots" in dir(ripjax) and "place" in dir(ripjax)


def test_use_all_cpu_cores_documents_when_to_call_it():
    doc = ripjax.use_all_cpu_cores.__doc__
    assert "before" in doc and "RuntimeError" in doc


