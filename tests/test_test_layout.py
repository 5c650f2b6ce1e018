"""The suite's own layout: a test module imports no other test module (shared helpers live in
helpers modules, tests/helpers.py, tests/atlas_files.py, ..., and fixtures in tests/conftest.py),
so each test file runs on its own and a change to one test file cannot break another."""

import ast
import pathlib

import pytest

TESTS = pathlib.Path(__file__).resolve().parent


def imported_modules(source: str) -> set[str]:
    """The top-level names of every module `source` imports (at module level or inside a
    function; `from . import x` and `from .x import y` count as `x`)."""
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level and node.module is None:
                names.update(alias.name for alias in node.names)
            elif node.module is not None:
                parts = node.module.split(".")
                names.add(parts[1] if parts[0] == "tests" and len(parts) > 1 else parts[0])
    return names


def cross_test_imports(directory: pathlib.Path) -> list[str]:
    """"importer → imported" for each test module of `directory` that imports another."""
    tests = {path.stem for path in directory.glob("test_*.py")}
    return sorted(f"{path.name} → {name}" for path in directory.glob("*.py")
                  for name in imported_modules(path.read_text(encoding="utf-8"))
                  if name in tests and name != path.stem)


def test_the_scan_finds_every_form_of_import(tmp_path):
    (tmp_path / "test_a.py").write_text("X = 1\n")
    for k, line in enumerate(("from test_a import X", "import test_a", "from .test_a import X",
                              "from tests.test_a import X", "from . import test_a",
                              "def f():\n    from test_a import X")):
        (tmp_path / f"test_b{k}.py").write_text(line + "\n")
    (tmp_path / "helpers.py").write_text("import test_a\n")
    assert cross_test_imports(tmp_path) == sorted(
        [f"test_b{k}.py → test_a" for k in range(6)] + ["helpers.py → test_a"])


def test_no_test_module_imports_another():
    assert cross_test_imports(TESTS) == []


def test_the_heavy_units_exist_and_go_out_first():
    """Each HEAVY_FIRST unit names a group, a test file or a test of the suite, and the scheduler
    hands them out heaviest first (then the other files in xdist's order), one notebook run a
    unit, a group's files one unit."""
    pytest.importorskip("xdist")
    import suite_order

    root = TESTS.parent
    assert all((root / path).is_file() for path in suite_order.GROUPS)
    for unit in set(suite_order.HEAVY_FIRST) - set(suite_order.GROUPS.values()):
        path, _, test = unit.partition("::")
        assert (root / path).is_file(), unit
        name, _, param = test.partition("[")
        assert not name or f"def {name}(" in (root / path).read_text(encoding="utf-8"), unit
        assert not param or (root / "notebooks" / f"{param.rstrip(']')}.py").is_file(), unit

    class Node:
        sent: list = []

        def send_runtest_some(self, indexes):
            self.sent.append(indexes)

    heavy, (grouped, group) = suite_order.HEAVY_FIRST, next(iter(suite_order.GROUPS.items()))
    collection = ["tests/test_a.py::x", heavy[3] + "::y", "tests/test_notebooks.py::z",
                  heavy[1], heavy[3] + "::w", heavy[2] + "::v", grouped + "::u"]
    class Config:  # two workers
        option = None

        def getvalue(self, name):
            return {"tx": ["2*popen"], "dist": "loadfile"}[name]

    sched = suite_order.heavy_first(Config(), None)
    sched.collection, node = collection, Node()
    sched.registered_collections[node] = collection
    for nodeid in collection:
        sched.workqueue.setdefault(sched._split_scope(nodeid), {})[nodeid] = False
    assert list(sched.workqueue) == ["tests/test_a.py", heavy[3], "tests/test_notebooks.py",
                                     heavy[1], heavy[2], group]
    assert heavy[0] == group
    while sched.workqueue:
        sched._assign_work_unit(node)
    assert Node.sent == [[6], [3], [5], [1, 4], [0], [2]]
