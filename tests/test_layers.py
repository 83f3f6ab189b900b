"""The packages stack one way, hydro_env <- monitors <- evaluate <- train (docs/architecture.md):
each imports only the ones to its left, and no module of a package imports itself back in a circle.
Every import counts, at the top of a file or inside a function."""
from __future__ import annotations

import ast
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAYERS = ("hydro_env", "monitors", "evaluate", "train")


def module_name(path: str, root: str) -> str:
    rel = os.path.relpath(path, root)[:-3].replace(os.sep, ".")
    return rel[: -len(".__init__")] if rel.endswith(".__init__") else rel


def imports(path: str, root: str) -> set[str]:
    """The first-party modules ``path`` imports (relative imports resolved), anywhere in the file."""
    me = module_name(path, root)
    package = me if path.endswith("__init__.py") else me.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(open(path).read(), path)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            # "from pkg import mod" imports pkg.mod when that is a module
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        out.update(n for n in names if n.split(".")[0] in LAYERS)
    return out


def graph(root: str) -> dict[str, set[str]]:
    files = {}
    for pkg in LAYERS:
        for dirpath, _dirs, names in os.walk(os.path.join(root, pkg)):
            for n in names:
                if n.endswith(".py"):
                    files[module_name(os.path.join(dirpath, n), root)] = os.path.join(dirpath, n)
    return {m: {i for i in imports(p, root) if i in files and i != m} for m, p in files.items()}


def wrong_way(g: dict[str, set[str]]) -> list[str]:
    rank = {p: k for k, p in enumerate(LAYERS)}
    return sorted(f"{a} -> {b}" for a, deps in g.items() for b in deps
                  if rank[b.split(".")[0]] > rank[a.split(".")[0]])


def circles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected groups of more than one module (Tarjan), a package's __init__ aside: a
    package face importing its own modules, which import their siblings through it, is no circle."""
    g = {a: {b for b in deps if not (a.startswith(b + ".") and g.get(b) is not None)} for a, deps in g.items()}
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def test_layers_point_one_way():
    assert wrong_way(graph(ROOT)) == []


def test_no_import_circles():
    assert circles(graph(ROOT)) == []


def test_the_checks_catch_a_wrong_edge_and_a_circle(tmp_path):
    """The checks themselves fail on a tree with a wrong-way import and a circle."""
    for pkg, files in {"hydro_env": {"__init__.py": "", "a.py": "from monitors import b\n"},
                       "monitors": {"__init__.py": "", "b.py": "def f():\n    from . import c\n",
                                    "c.py": "from .b import f\n"},
                       "evaluate": {"__init__.py": ""}, "train": {"__init__.py": "import evaluate\n"}}.items():
        os.makedirs(tmp_path / pkg)
        for name, text in files.items():
            (tmp_path / pkg / name).write_text(text)
    g = graph(str(tmp_path))
    assert wrong_way(g) == ["hydro_env.a -> monitors", "hydro_env.a -> monitors.b"]
    assert circles(g) == [["monitors.b", "monitors.c"]]
