"""The app layer's rules (issue 11 item 3), checked on the source: exit codes declared once
(companion/exits.py), every option default taken from companion/defaults.py, both leaf modules,
flight/ free of the mock vehicle, and the CLI module light to import."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
COMPANION = ROOT / "companion"
APP = COMPANION / "app"
#: The soak's child-process code (a crashed child, not a user-facing exit code).
INTERNAL_CODES = {("companion/stress/soak.py", "EXIT_CHILD_CRASH")}


def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def _assigned_names(tree: ast.Module) -> list[str]:
    """Names bound at module level by an assignment (``X = ...``, ``X: T = ...``)."""
    out = []
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) else []
        out += [t.id for t in targets if isinstance(t, ast.Name)]
    return out


def _imports(tree: ast.Module) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_every_exit_code_is_declared_once_in_exits():
    from companion import exits

    declared = [n for n in _assigned_names(_tree(COMPANION / "exits.py")) if n.startswith("EXIT_")]
    assert sorted(declared) == sorted(exits.__all__) and len(declared) == len(set(declared)) == 14
    assert {n: getattr(exits, n) for n in declared} == {
        "EXIT_OK": 0, "EXIT_FAILED": 1, "EXIT_BAD_INPUT": 2, "EXIT_LINK": 3, "EXIT_REJECTED": 4, "EXIT_PILOT": 5,
        "EXIT_STUCK": 6, "EXIT_SIGNING": 7, "EXIT_BREACH": 8, "EXIT_POSITION": 9, "EXIT_FENCES": 10,
        "EXIT_SENSORS": 11, "EXIT_WIND": 12, "EXIT_INTERRUPTED": 130}
    elsewhere = []
    for path in sorted(COMPANION.rglob("*.py")):
        rel = str(path.relative_to(ROOT))
        if rel == "companion/exits.py":
            continue
        for name in _assigned_names(_tree(path)):
            if name.startswith("EXIT_") and (rel, name) not in INTERNAL_CODES:
                elsewhere.append(f"{rel}: {name}")
    assert elsewhere == []


def test_the_flight_errors_re_export_the_same_codes():
    from companion import exits
    from companion.flight import errors

    for name in exits.__all__:
        assert getattr(errors, name) is getattr(exits, name)


def test_exits_and_defaults_are_leaf_modules():
    for name in ("exits.py", "defaults.py"):
        project = {m for m in _imports(_tree(COMPANION / name)) if m.split(".")[0] in ("companion", "sim")}
        assert project == set(), (name, project)


def _typer_parameters(path: Path):
    """(function, parameter, default expression) of every parameter of a command function:
    module-level functions whose parameters are annotated with an ``o.Alias`` of options.py."""
    for node in _tree(path).body:
        if not isinstance(node, ast.FunctionDef):
            continue
        args = node.args.args + node.args.kwonlyargs
        defaults = [None] * (len(node.args.args) - len(node.args.defaults)) + list(node.args.defaults)
        defaults += list(node.args.kw_defaults)
        for arg, default in zip(args, defaults):
            ann = arg.annotation
            if isinstance(ann, ast.Attribute) and isinstance(ann.value, ast.Name) and ann.value.id == "o":
                yield node.name, arg.arg, default


def _uses_defaults(expr: ast.AST) -> bool:
    return any(isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id == "defaults"
               for n in ast.walk(expr))


def test_every_option_default_comes_from_defaults():
    """A command parameter's default is None / False (not given, a flag off), or an expression
    of ``defaults.X``: no number or word is written as a default anywhere else."""
    bad, seen = [], 0
    for path in sorted(APP.glob("*.py")):
        for func, name, default in _typer_parameters(path):
            seen += 1
            if default is None:  # required
                continue
            if isinstance(default, ast.Constant) and default.value in (None, False):
                continue
            if not _uses_defaults(default):
                bad.append(f"{path.name}: {func}({name}={ast.unparse(default)})")
    assert seen > 90 and bad == []


def test_options_declare_no_default_of_their_own():
    """options.py's typer.Option/Argument calls carry help and names only; a default there
    would be a second place for it."""
    bad = []
    for node in ast.walk(_tree(APP / "options.py")):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in ("Option", "Argument"):
            if any(kw.arg == "default" for kw in node.keywords) or any(
                    not (isinstance(a, ast.Constant) and isinstance(a.value, str) and a.value.startswith("--"))
                    for a in node.args):
                bad.append(ast.unparse(node)[:80])
    assert bad == []


def test_the_flight_layer_never_imports_the_mock_vehicle_nor_the_app():
    bad = []
    for path in sorted((COMPANION / "flight").rglob("*.py")):
        for name in _imports(_tree(path)):
            if name == "sim" or name.startswith(("sim.", "companion.app", "companion.cli")):
                bad.append(f"{path.relative_to(ROOT)} imports {name}")
    assert bad == []


def test_planning_never_imports_the_app_or_plotting():
    bad = []
    for path in sorted((COMPANION / "planning").rglob("*.py")):
        for name in _imports(_tree(path)):
            if name.startswith(("companion.app", "companion.cli", "companion.plotting", "matplotlib")):
                bad.append(f"{path.relative_to(ROOT)} imports {name}")
    assert bad == []


def test_the_cli_imports_no_heavy_module():
    code = ("import sys, companion.app.cli; heavy = ('numpy', 'shapely', 'matplotlib', 'pymavlink', 'sim', 'rich'); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in heavy "
            "or m.startswith(('companion.flight', 'companion.planning', 'companion.geo'))))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_the_old_cli_path_is_the_same_app():
    import companion.app.cli as new
    import companion.cli as old

    assert old.app is new.app and old.main is new.main
