"""Control: the one writer of who commands the vehicle (and towards what); the streamer only reads it."""

from __future__ import annotations

import ast
import asyncio
from pathlib import Path

import numpy as np
import pytest

from companion.flight.control import Control, Owner
from companion.flight.vehicle import Vehicle

FLIGHT = Path(__file__).resolve().parents[2] / "companion" / "flight"
#: The state only companion/flight/control.py may assign (on any object).
CONTROL_STATE = {"commanding", "_owner", "_before_pause", "_target_ne", "_alt_m", "setpoint_ne", "setpoint_alt_m"}


# ------------------------------------------------------------------ the state machine
def test_starts_with_nobody_commanding_and_no_target():
    c = Control()
    assert c.owner is Owner.NOBODY and not c.commanding
    assert c.target_ne is None and c.alt_m == 0.0


def test_take_and_release():
    c = Control()
    assert c.take("takeoff") and c.commanding and c.owner is Owner.COMPANION and c.reason == "takeoff"
    assert c.release("to LAND") and not c.commanding and c.owner is Owner.RELEASED
    assert c.take("retry after stuck") and c.commanding  # a released vehicle may be taken again
    assert [(a, b) for a, b, _ in c.history] == [(Owner.NOBODY, Owner.COMPANION), (Owner.COMPANION, Owner.RELEASED),
                                                (Owner.RELEASED, Owner.COMPANION)]


def test_aim_sets_the_target_without_changing_who_commands():
    c = Control()
    ne = np.array([3.0, 4.0])
    c.aim(ne, 12.0)
    ne[0] = 99.0  # the control keeps its own copy
    assert np.array_equal(c.target_ne, [3.0, 4.0]) and c.alt_m == 12.0 and not c.commanding
    c.aim(np.array([5.0, 6.0]))  # no altitude: the altitude is kept
    assert np.array_equal(c.target_ne, [5.0, 6.0]) and c.alt_m == 12.0


def test_hold_at_aims_and_takes():
    c = Control()
    c.aim(np.array([0.0, 0.0]), 8.0)
    assert c.hold_at(np.array([1.0, 2.0]), "hold here")
    assert c.commanding and np.array_equal(c.target_ne, [1.0, 2.0]) and c.alt_m == 8.0


def test_pause_and_link_back_return_to_the_state_before_the_pause():
    c = Control()
    c.take("flying")
    assert c.pause("link lost") and c.owner is Owner.PAUSED and not c.commanding
    assert c.link_back("link back") and c.owner is Owner.COMPANION
    c.release("to BRAKE")
    c.pause("link lost")
    assert c.take("takeoff done")  # a phase ending during the outage takes: allowed, as before
    assert c.commanding
    c.link_back("link back")  # ... and the link's return restores the state before the pause
    assert c.owner is Owner.RELEASED and not c.commanding


def test_a_pilot_is_final():
    c = Control()
    c.hold_at(np.array([1.0, 1.0]), "flying")
    assert c.pilot_took_over("vehicle left OFFBOARD for POSCTL")
    assert c.owner is Owner.PILOT and not c.commanding
    assert not c.take("retry")
    assert not c.hold_at(np.array([2.0, 2.0]), "hold here")
    assert not c.pause("link lost")
    assert not c.link_back("link back")
    assert not c.autopilot_failsafe("RTL")
    assert not c.release("flight failed")  # a release never hides who has the vehicle
    assert c.owner is Owner.PILOT and not c.commanding


def test_the_autopilots_failsafe_is_kept_by_a_release_and_left_by_a_take():
    c = Control()
    c.take("flying")
    assert c.autopilot_failsafe("RTL after a gap") and c.owner is Owner.AUTOPILOT and not c.commanding
    assert not c.release("flight failed") and c.owner is Owner.AUTOPILOT
    assert c.take("re-engage") and c.commanding


# ------------------------------------------------------------------ the streamer reads it
class _Link:
    """Just enough of a Link for the streamer: records what is sent."""

    def __init__(self) -> None:
        self.sent: list = []

    def add_listener(self, fn):
        return lambda: None

    def add_text_listener(self, fn):
        return lambda: None

    def add_mode_listener(self, fn):
        return lambda: None

    def send(self, msg) -> None:
        self.sent.append(msg)


async def _until(pred) -> None:
    async with asyncio.timeout(10):
        while not pred():
            await asyncio.sleep(0.005)


@pytest.mark.timeout(30)
async def test_the_streamer_sends_only_while_the_companion_commands():
    link = _Link()
    v = Vehicle(link, setpoint_frame="local")  # type: ignore[arg-type]
    v.target = (1, 1)
    v.control.aim(np.array([3.0, 4.0]), 10.0)
    task = asyncio.create_task(v.stream_setpoints(rate_hz=200.0))
    try:
        for _ in range(10):
            await asyncio.sleep(0.005)
        assert link.sent == []  # nobody commands yet
        v.control.take("test")
        await _until(lambda: len(link.sent) >= 3)
        m = link.sent[0]
        assert m.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and (m.x, m.y, m.z) == (3.0, 4.0, -10.0)
        v.control.release("test")
        n = len(link.sent)
        for _ in range(10):
            await asyncio.sleep(0.005)
        assert len(link.sent) == n  # released: not one more
        v.control.pause("link lost")
        v.control.link_back("link back")  # back to released
        for _ in range(5):
            await asyncio.sleep(0.005)
        assert len(link.sent) == n
        v.control.take("again")
        await _until(lambda: len(link.sent) > n)
        assert all(s.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and s.type_mask == 0x0DF8 for s in link.sent)
        assert v.setpoints_sent == len(link.sent)
    finally:
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        v.close()


def test_the_vehicle_reads_commanding_and_the_target_from_its_control():
    v = Vehicle(_Link())  # type: ignore[arg-type]
    with pytest.raises(AttributeError):
        v.commanding = True  # type: ignore[misc]
    v.set_setpoint(np.array([1.0, 2.0]), 5.0)
    assert np.array_equal(v.setpoint_ne, [1.0, 2.0]) and v.setpoint_alt_m == 5.0 and not v.commanding
    v.control.take("test")
    assert v.commanding
    v.close()


# ------------------------------------------------------------------ one writer
def _assigned_attributes(tree: ast.AST) -> list[tuple[int, str]]:
    found = []
    for node in ast.walk(tree):
        targets: list[ast.expr] = []
        if isinstance(node, ast.Assign):
            targets = list(node.targets)
        elif isinstance(node, (ast.AugAssign, ast.AnnAssign)):
            targets = [node.target]
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("setattr", "delattr"):
            if len(node.args) >= 2 and isinstance(node.args[1], ast.Constant) and isinstance(node.args[1].value, str):
                found.append((node.lineno, node.args[1].value))
            continue
        while targets:
            t = targets.pop()
            if isinstance(t, (ast.Tuple, ast.List)):
                targets.extend(t.elts)
            elif isinstance(t, ast.Starred):
                targets.append(t.value)
            elif isinstance(t, ast.Attribute):
                found.append((t.lineno, t.attr))
    return found


def test_only_the_control_module_assigns_the_commanding_state():
    offenders = []
    for path in sorted(FLIGHT.rglob("*.py")):
        if path.name == "control.py":
            continue
        for line, attr in _assigned_attributes(ast.parse(path.read_text(), str(path))):
            if attr in CONTROL_STATE:
                offenders.append(f"{path.relative_to(FLIGHT.parent.parent)}:{line}: assigns .{attr}")
    assert offenders == [], "\n".join(offenders)


def test_only_the_takeover_watch_arms_itself_and_only_telemetry_writes_the_armed_state():
    offenders = []
    for path in sorted(FLIGHT.rglob("*.py")):
        for line, attr in _assigned_attributes(ast.parse(path.read_text(), str(path))):
            if (attr == "_armed" and path.name != "failsafes.py") or (attr == "armed" and path.name != "telemetry.py"):
                offenders.append(f"{path.name}:{line}: assigns .{attr}")
    assert offenders == [], "\n".join(offenders)


def test_the_scan_finds_an_assignment():
    tree = ast.parse("v.commanding = False\nx, self.setpoint_ne = 1, 2\nsetattr(v, 'commanding', True)\n")
    assert [a for _, a in _assigned_attributes(tree)].count("commanding") == 2
    assert "setpoint_ne" in [a for _, a in _assigned_attributes(tree)]
