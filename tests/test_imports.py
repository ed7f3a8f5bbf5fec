"""The import graph of binsim and evaluate has no cycles, and every module imports alone in any order."""

import ast
import random
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("binsim", "evaluate")


def module_files(root, packages):
    """``{dotted module name: path}`` of every ``.py`` file under the packages (``__init__`` names its package)."""
    out = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def import_graph(modules):
    """Which of ``modules`` each one imports, anywhere in its body (function-level imports too).

    ``import a.b`` counts as ``a.b`` (the longest prefix that is a module), ``from a import b``
    as ``a.b`` when that is a module, else ``a``; relative imports are resolved against the
    importing module's package. Imports of other packages are left out.

    Parameters
    ----------
    modules : dict
        ``{dotted name: path}`` (:func:`module_files`).

    Returns
    -------
    dict
        ``{module: {imported module: line of the first such import}}``.
    """

    def known(name):
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        edges = graph[name] = {}
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [known(alias.name) for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                    base = ".".join(anchor + ([node.module] if node.module else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else known(base) for a in node.names]
            else:
                continue
            for target in targets:
                if target is not None and target != name:
                    edges.setdefault(target, node.lineno)
    return graph


def _strongly_connected(graph):
    """Groups of two or more modules that all reach each other (Tarjan's algorithm)."""
    index, low, stack, groups = {}, {}, [], []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            groups.append(stack[stack.index(v):])
            del stack[stack.index(v):]

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return [set(g) for g in groups if len(g) > 1]


def import_cycles(graph):
    """Import cycles of a graph from :func:`import_graph`.

    Returns
    -------
    list of list of str
        One cycle per group of modules that import each other, ``[a, b, ..., a]``: the
        shortest one through the group's first name, sorted.
    """
    cycles = []
    for group in _strongly_connected(graph):
        start = min(group)
        paths, queue = {start: [start]}, [start]
        for v in queue:  # breadth first: grows while it is walked
            if start in graph[v]:
                cycles.append(paths[v] + [start])
                break
            for w in sorted(graph[v]):
                if w in group and w not in paths:
                    paths[w] = paths[v] + [w]
                    queue.append(w)
    return sorted(cycles)


def _describe(cycle, graph, modules):
    return " -> ".join(cycle) + "  (" + ", ".join(
        f"{modules[a].relative_to(ROOT)}:{graph[a][b]}" for a, b in zip(cycle, cycle[1:])) + ")"


def test_the_import_graph_has_no_cycles():
    modules = module_files(ROOT, PACKAGES)
    graph = import_graph(modules)
    assert {"binsim.dataset", "binsim.reader", "evaluate.estimators"} <= set(graph)
    cycles = import_cycles(graph)
    assert not cycles, "import cycles:\n" + "\n".join(_describe(c, graph, modules) for c in cycles)


def test_the_cycle_check_sees_function_level_and_relative_imports(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from . import b\n")
    (pkg / "b.py").write_text("def f():\n    from .sub import c\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "c.py").write_text("import pkg.a\nimport numpy\n")
    (pkg / "d.py").write_text("from .sub.c import x\nfrom pkg import a\n")
    modules = module_files(tmp_path, ["pkg"])
    graph = import_graph(modules)
    assert graph["pkg.a"] == {"pkg.b": 1} and graph["pkg.b"] == {"pkg.sub.c": 2}
    assert graph["pkg.d"] == {"pkg.sub.c": 1, "pkg.a": 2}
    assert import_cycles(graph) == [["pkg.a", "pkg.b", "pkg.sub.c", "pkg.a"]]
    assert import_cycles({**graph, "pkg.sub.c": {}}) == []


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_module_imports_in_a_fresh_interpreter_in_any_order(seed):
    names = sorted(module_files(ROOT, PACKAGES))
    random.Random(seed).shuffle(names)
    code = "import importlib, sys\nfor name in sys.argv[1:]:\n    importlib.import_module(name)\n"
    done = subprocess.run([sys.executable, "-c", code, *names], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, (f"seed {seed}, import order: {' '.join(names)}\n"
                                  + "\n".join(done.stderr.strip().splitlines()[-8:]))


def test_reading_a_dataset_file_loads_neither_open3d_nor_trimesh(tiny_data):
    # They cost seconds of import; a reader of a .h5 file needs h5py and numpy only.
    code = ("import sys, binsim.dataset as d\n"
            f"with d.open({str(tiny_data)!r}) as data:\n"
            "    s = data[0]; s.points; data.objects; data.ground_truth(0)\n"
            "print(sorted(m for m in ('open3d', 'trimesh', 'pybullet') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
