"""Every ``beeline fly`` input checked before anything connects (SPEC §8: exit 2, one line).

Numbers get a range with the option's name; files (``--fences``, ``--mission``) are read once
here so a missing or broken file is reported before a vehicle is even looked for; ``--log`` must
be creatable and must not exist (unless ``--overwrite-log``). The ranges are documented in
docs/usage.md ("Limits").
"""

from __future__ import annotations

import math

from companion.errors import BeelineError

#: (option, low, high, low inclusive): the documented ranges of the numeric options.
ALT_RANGE_M = (0.0, 1000.0)
RATE_RANGE_HZ = (2.0, 50.0)           # PX4 leaves OFFBOARD at <= 2 Hz
ACCEPTANCE_RANGE_M = (0.0, 100.0)
MARGIN_RANGE_M = (0.0, 1000.0)
TIMEOUT_RANGE_S = (0.0, 3600.0)       # --link-loss-timeout, --ready-timeout
TIME_SCALE_RANGE = (0.1, 100.0)       # the mock vehicle's --speedup range
MAX_GOAL_NE_M = 100_000.0             # a local-frame goal farther than 100 km is a typo
MAX_STUCK_RETRIES = 100


def _number(value: object, option: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise BeelineError(f"{option} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise BeelineError(f"{option} must be finite, got {value!r}")
    return v


def check_range(value: object, option: str, lo: float, hi: float, lo_inclusive: bool = False, unit: str = "") -> float:
    """``value`` as a float in ``(lo, hi]`` (``[lo, hi]`` with ``lo_inclusive``), or a one-line error."""
    v = _number(value, option)
    ok = (lo <= v if lo_inclusive else lo < v) and v <= hi
    if not ok:
        left = "[" if lo_inclusive else "("
        raise BeelineError(f"{option} must be in {left}{lo:g}, {hi:g}]{(' ' + unit) if unit else ''}, got {value!r}")
    return v


def check_fence_storage(storage_b: int | None) -> None:
    """``--fence-storage``: at least the 4 B header and the end marker, at most a 64 KiB store."""
    if storage_b is not None and not 5 <= storage_b <= 65535:
        raise BeelineError(f"--fence-storage must be 5..65535 bytes, got {storage_b}")


def check_goal_latlon(goal: tuple[float, float] | None) -> None:
    if goal is not None and not (-90.0 <= goal[0] <= 90.0 and -180.0 <= goal[1] <= 180.0):
        raise BeelineError(f"--goal {goal[0]:g},{goal[1]:g}: not a valid LAT,LON (latitude -90..90, longitude -180..180)")


def check_goal_ne(goal_ne: tuple[float, float] | None) -> None:
    if goal_ne is not None and max(abs(goal_ne[0]), abs(goal_ne[1])) > MAX_GOAL_NE_M:
        raise BeelineError(f"--goal-ne {goal_ne[0]:g},{goal_ne[1]:g}: farther than {MAX_GOAL_NE_M / 1000:g} km "
                           "from the origin (give a far goal as --goal LAT,LON)")


def check_numbers(*, alt: float, rate: float, acceptance: float, margin: float, link_loss_timeout: float,
                  ready_timeout: float, time_scale: float, stuck_retries: int, sysid: int | None, seed: int) -> None:
    """The numeric options of ``beeline fly``, each against its documented range."""
    from companion.planning.offline import check_seed

    check_range(alt, "--alt", *ALT_RANGE_M, unit="m")
    check_range(rate, "--rate", *RATE_RANGE_HZ, unit="Hz")
    check_range(acceptance, "--acceptance", *ACCEPTANCE_RANGE_M, unit="m")
    check_range(margin, "--margin", *MARGIN_RANGE_M, lo_inclusive=True, unit="m")
    check_range(link_loss_timeout, "--link-loss-timeout", *TIMEOUT_RANGE_S, unit="s")
    check_range(ready_timeout, "--ready-timeout", *TIMEOUT_RANGE_S, unit="s")
    check_range(time_scale, "--time-scale", *TIME_SCALE_RANGE, lo_inclusive=True)
    if isinstance(stuck_retries, bool) or not isinstance(stuck_retries, int) or not 0 <= stuck_retries <= MAX_STUCK_RETRIES:
        raise BeelineError(f"--stuck-retries must be an integer from 0 to {MAX_STUCK_RETRIES}, got {stuck_retries!r}")
    if sysid is not None and (isinstance(sysid, bool) or not isinstance(sysid, int) or not 1 <= sysid <= 255):
        raise BeelineError(f"--sysid must be an integer from 1 to 255, got {sysid!r}")
    check_seed(seed)


def check_speed(speed: float | None, sensing: str, step_by_step: bool) -> None:
    """``--speed`` of fly / demo: in range, and for a continuous flight (one vehicle, no sensors)."""
    from companion.flight.cruise import SPEED_RANGE_MPS

    if speed is None:
        return
    check_range(speed, "--speed", *SPEED_RANGE_MPS, lo_inclusive=True, unit="m/s")
    if step_by_step:
        raise BeelineError("--speed sets the pace of continuous flight: not with --step-by-step")
    if sensing == "sensors":
        raise BeelineError("--speed sets the pace of continuous flight; with --sensing sensors the vehicle flies step by "
                           "step (the carrot would run ahead of what the sensors have seen)")


def check_connect(url: str) -> None:
    """The connection string parses (nothing is opened)."""
    from companion.mavlink.link import parse_connection

    try:
        parse_connection(url)
    except BeelineError as exc:
        text = str(exc)
        raise BeelineError(text if "--connect" in text else f"--connect {url}: {text}") from None


def _named(option: str, path: str, exc: BaseException) -> BeelineError:
    text = " ".join(str(exc).split())
    return BeelineError(f"{option} {text}" if text.startswith(str(path)) else f"{option} {path}: {text}")


def check_files(fences: str | None, mission: str | None) -> None:
    """Read ``--fences`` and ``--mission`` once (in their own frame) so a missing, unreadable or
    invalid file — or one with more zones than the planner takes — is refused before connecting.
    The flight reads them again onto the vehicle's origin once it is known."""
    from companion.geo.formats import load_fences, load_mission
    from companion.planning.offline import check_zone_limit

    for option, path, load in (("--fences", fences, load_fences), ("--mission", mission, load_mission)):
        if path is None:
            continue
        try:
            fs = load(path)
            check_zone_limit(fs, path)
        except BeelineError as exc:
            raise _named(option, path, exc) from None
        except (OSError, ValueError) as exc:  # a reader's own guard failed: still one line
            raise _named(option, path, exc) from None
