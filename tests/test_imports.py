"""One-way imports: no import cycle among the project's modules, and the leaf packages stay light.

The cycle check is static: every module of ``tracked_env``, ``terrains`` and ``agents`` is parsed with
``ast`` and its imports that run at import time (module level, including ``if``/``try`` blocks and class
bodies; not function bodies) are resolved to project modules.  ``import a.b.c`` depends on ``a``, ``a.b``
and ``a.b.c``; ``from a.b import c`` on ``a``, ``a.b`` and, if ``c`` is a module, ``a.b.c``.  A package an
importing module lives in is initialised before it anyway, so an import of it counts only when it takes a
name from its ``__init__`` (``from tracked_env.sim.simulator import Simulator`` inside ``tracked_env/sim/``).
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("tracked_env", "terrains", "agents")
# the modules of tracked_env.sim that the leaf packages may load: the state (tile format) and the layout
LIGHT_SIM = {"tracked_env.sim", "tracked_env.sim.state", "tracked_env.sim.layout"}


def project_modules() -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            rel = p.relative_to(ROOT).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            mods[".".join(parts)] = p
    return mods


def _import_time_nodes(tree: ast.Module):
    """The import statements executed when the module is imported."""
    todo = list(tree.body)
    while todo:
        node = todo.pop(0)
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            continue
        else:
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.stmt):
                    todo.append(child)
                elif isinstance(child, ast.excepthandler):
                    todo.extend(child.body)


def _with_parents(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts) + 1)]


def module_imports(name: str, path: Path, mods: dict[str, Path]) -> set[str]:
    """The project modules ``name`` imports at import time."""
    is_pkg = path.name == "__init__.py"
    here = name if is_pkg else name.rpartition(".")[0]        # the package of relative imports
    ancestors = set(_with_parents(here)) if here else set()
    deps: set[str] = set()
    for node in _import_time_nodes(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for a in node.names:
                deps.update(m for m in _with_parents(a.name) if m not in ancestors)
            continue
        if node.level:
            base = here.split(".")[:len(here.split(".")) - node.level + 1]
            target = ".".join(base + ([node.module] if node.module else []))
        else:
            target = node.module
        takes_attr = False
        for a in node.names:
            sub = f"{target}.{a.name}"
            if sub in mods:
                deps.add(sub)
            else:
                takes_attr = True
        for m in _with_parents(target):
            if m not in ancestors or (m == target and takes_attr):
                deps.add(m)
    deps.discard(name)
    return {d for d in deps if d in mods}


def import_graph() -> dict[str, set[str]]:
    mods = project_modules()
    return {name: module_imports(name, path, mods) for name, path in mods.items()}


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected component of more than one module (or a module importing itself), as one
    cycle through it."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    comps: list[list[str]] = []

    def visit(v: str) -> None:                        # Tarjan
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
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
            if len(comp) > 1 or v in graph[v]:
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return [_cycle_in(graph, c) for c in comps]


def _cycle_in(graph: dict[str, set[str]], comp: list[str]) -> list[str]:
    """A concrete cycle start -> ... -> start inside a strongly connected component (breadth first)."""
    inside, start = set(comp), comp[0]
    prev: dict[str, str] = {}
    queue, seen = [start], {start}
    while queue:
        v = queue.pop(0)
        for w in sorted(graph[v] & inside):
            if w == start:
                path = [v]
                while path[-1] != start:
                    path.append(prev[path[-1]])
                return path[::-1] + [start]
            if w not in seen:
                seen.add(w)
                prev[w] = v
                queue.append(w)
    return comp


def test_the_cycle_finder_finds_a_planted_cycle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": {"e"}}
    cycles = find_cycles(g)
    assert sorted(map(tuple, cycles)) == [("a", "b", "c", "a"), ("e", "e")]


def test_the_graph_sees_imports_that_run_at_import_time_only():
    mods = project_modules()
    g = import_graph()
    assert len(g) == len(mods) and "tracked_env.env" in g
    assert "tracked_env.batch" in g["tracked_env.env"]
    assert "tracked_env.params" in g["terrains"] or any("tracked_env.params" in g[m] for m in g if
                                                        m.startswith("terrains."))


def test_no_import_cycle_among_the_project_modules():
    cycles = find_cycles(import_graph())
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def _loaded_after(statement: str) -> list[str]:
    code = (f"import sys; {statement}; "
            "print('\\n'.join(m for m in sys.modules if m.split('.')[0] in ('gymnasium', 'tracked_env')))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-3000:]
    loaded = r.stdout.split()
    return [m for m in loaded if m.split(".")[0] == "gymnasium"
            or (m.startswith("tracked_env.sim") and m not in LIGHT_SIM)]


def test_import_terrains_loads_neither_gymnasium_nor_the_kernels():
    heavy = _loaded_after("import terrains")
    assert not heavy, f"import terrains loaded {heavy}"


def test_import_comfort_loads_neither_gymnasium_nor_the_simulator():
    heavy = _loaded_after("import tracked_env.comfort")
    assert not heavy, f"import tracked_env.comfort loaded {heavy}"


def test_import_tracked_env_does_not_load_gymnasium():
    heavy = _loaded_after("import tracked_env")
    assert not heavy, f"import tracked_env loaded {heavy}"
