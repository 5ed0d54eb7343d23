"""Dependency direction (docs/architecture.md): walk every module's imports and hold the rules."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def modules(pkg: str) -> list[Path]:
    return sorted((ROOT / pkg).rglob("*.py"))


def _violations(pkg: str, forbidden: tuple[str, ...]) -> list[str]:
    bad = []
    for path in modules(pkg):
        for name in imports_of(path):
            if any(name == f or name.startswith(f + ".") for f in forbidden):
                bad.append(f"{path.relative_to(ROOT)} imports {name}")
    return bad


def test_sim_never_imports_companion():
    assert _violations("sim", ("companion",)) == []


def test_geometry_and_planning_know_nothing_of_mavlink_or_sockets():
    forbidden = ("pymavlink", "mavsdk", "companion.mavlink", "companion.flight", "socket", "asyncio", "sim")
    assert _violations("companion/geo", forbidden) == []
    assert _violations("companion/planning", forbidden) == []


def test_cabc_is_numpy_only():
    names = imports_of(ROOT / "companion" / "planning" / "cabc.py")
    assert {n.split(".")[0] for n in names} <= {"__future__", "dataclasses", "typing", "numpy"}


def test_experiments_do_not_fly():
    assert _violations("companion/experiments", ("pymavlink", "companion.mavlink", "companion.flight", "sim")) == []


def test_cli_imports_heavy_modules_lazily():
    tree = ast.parse((ROOT / "companion" / "cli.py").read_text())
    top = set()
    for node in tree.body:
        if isinstance(node, ast.Import):
            top.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            top.add(node.module)
    assert not any(n.startswith(("matplotlib", "pymavlink", "numpy", "shapely", "companion.flight", "sim")) for n in top), top
