"""Helpers for tests of `beeline demo`'s options: run the CLI in this process, and see the
MissionConfig a demo would fly without flying it."""

from __future__ import annotations

import pytest

from companion.app.cli import main


def run_cli(args, capsys) -> tuple[int, list[str]]:
    """``beeline ARGS`` in this process: (exit code, non-empty stderr lines)."""
    with pytest.raises(SystemExit) as info:
        main(list(args))
    _, err = capsys.readouterr()
    return info.value.code, [ln for ln in err.splitlines() if ln.strip()]


def capture_demo_missions(monkeypatch) -> list:
    """Replace run_demo so a demo stops (Ctrl-C, exit 130) before anything flies; returns the
    list each demo's MissionConfig is appended to."""
    import companion.app.demo as demo_mod

    seen: list = []

    async def fake_run_demo(*args, mission_cfg=None, **kw):
        seen.append(mission_cfg)
        raise KeyboardInterrupt

    monkeypatch.setattr(demo_mod, "run_demo", fake_run_demo)
    return seen
