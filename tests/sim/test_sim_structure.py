"""The mock vehicle's own layout (issue 24): no runtime import cycle inside sim/, relative imports
resolved, TYPE_CHECKING-only imports allowed; no sim module imports another's private name."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SIM = ROOT / "sim"


def _name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or \
        (isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(path: Path, known: set[str]) -> list[tuple[str, list[str]]]:
    """(absolute module, imported names) of every runtime import of `path`."""
    mod = _name(path)
    package = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
    out: list[tuple[str, list[str]]] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            out.extend((a.name, []) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.append((target, [a.name for a in node.names]))
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text(), filename=str(path)))
    return out


def _graph() -> tuple[dict[str, set[str]], list[str]]:
    paths = sorted(SIM.rglob("*.py"))
    known = {_name(p) for p in paths}
    graph: dict[str, set[str]] = {}
    private: list[str] = []
    for path in paths:
        mod = _name(path)
        deps: set[str] = set()
        for target, names in _imports(path, known):
            subs = [f"{target}.{n}" for n in names]
            found = [s for s in subs if s in known]
            deps.update(found)
            if target in known and len(found) < len(subs):
                deps.add(target)
            if target.split(".")[0] == "sim":
                private += [f"{mod} imports {target}.{n}" for n in names if n.startswith("_") and n != "__future__"]
        graph[mod] = {d for d in deps if d != mod}
    return graph, private


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _is_package_reexport(cycle: list[str]) -> bool:
    """A package's __init__ re-exporting its own submodule is not a design cycle."""
    return len(cycle) == 2 and (cycle[1].startswith(cycle[0] + ".") or cycle[0].startswith(cycle[1] + "."))


def test_no_runtime_import_cycle_in_sim():
    graph, _ = _graph()
    assert "sim.vehicle" in graph and "sim.autopilot.base" in graph["sim.vehicle"] | graph["sim.autopilot.px4"]
    assert [c for c in _cycles(graph) if not _is_package_reexport(c)] == []


def test_relative_imports_are_resolved():
    graph, _ = _graph()
    assert "sim.autopilot.base" in graph["sim.autopilot.ardupilot"]
    assert "sim.physics.point_mass" in graph["sim.autopilot.base"]


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_sim_module_imports_a_private_name():
    _, private = _graph()
    assert private == []
