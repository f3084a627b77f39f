"""How the suite hands its work to the xdist workers (``tests/conftest.py``, ``tests/file_seconds.py``)."""

import importlib.util
import json
from pathlib import Path

import conftest

HERE = Path(__file__).parent


def _file_seconds_module():
    spec = importlib.util.spec_from_file_location("file_seconds", HERE / "file_seconds.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_every_file_is_one_unit_and_the_expensive_units_come_first(request):
    items = request.session.items
    groups = [item.get_closest_marker("xdist_group").args[0] for item in items]
    # each unit's tests are contiguous (xdist hands a unit out whole, in this order)
    seen, runs = set(), [g for k, g in enumerate(groups) if k == 0 or groups[k - 1] != g]
    for g in runs:
        assert g not in seen, f"unit {g} is split in the collection order"
        seen.add(g)
    # a file's tests are all in one unit (its own, or a group its pytestmark names: the reproduction's)
    files, unit_of = {}, {}
    for item, g in zip(items, groups, strict=True):
        files.setdefault(g, set()).add(item.path.name)
        assert unit_of.setdefault(item.path.name, g) == g, f"{item.path.name} is in two units"
    for g, names in files.items():  # a unit named after a file holds that file only
        if g + ".py" in names:
            assert names == {g + ".py"}, (g, names)
    # in non-increasing order of their measured seconds (a file not in the table: one second per test),
    # counted over the unit's whole files, as collected before -m or -k deselected any of their tests
    for g, names in files.items():
        table = sum(conftest.FILE_SECONDS.get(n, 0.0) for n in names)
        assert conftest.UNIT_SECONDS[g] >= table - 1e-9, (g, conftest.UNIT_SECONDS[g], table)
    costs = [conftest.UNIT_SECONDS[g] for g in runs]
    assert costs == sorted(costs, reverse=True)


def test_the_table_is_each_files_seconds_from_a_times_file():
    mod = _file_seconds_module()
    lines = ["tests/test_a.py::test_x\tall\t1.25\t1.0\tgw0\t0.0",
             "tests/test_b.py::test_y[1]\tall\t3.0\t2.9\tgw1\t0.0",
             "tests/test_a.py::test_z\tall\t2.5\t2.4\tgw1\t1.0",
             "garbage"]
    assert mod.file_seconds(lines) == {"test_a.py": 3.75, "test_b.py": 3.0}
    # the committed table names real test files and their seconds
    table = json.loads((HERE / "file_seconds.json").read_text())
    assert table and all((HERE / name).exists() and s >= 0 for name, s in table.items())
