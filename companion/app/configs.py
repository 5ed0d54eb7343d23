"""The config builders: the one way the CLI and the Python API (companion/api.py) turn options
into a :class:`PlannerConfig` / :class:`MissionConfig`, with the defaults of companion/defaults.py.

Offline (``beeline plan``, ``companion.plan``) the planner senses obstacles region by region with
no margin; in flight (``beeline fly`` / ``demo``, ``companion.fly``) it knows every fence in
advance, keeps the flight margin and leaves room for the vehicle's tracking error.
``--sensing sensors`` (:func:`flight_sensing`) adds the proximity sensors: the planner knows
its whole world (``known``), which then also holds what the sensors found.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from companion import defaults

if TYPE_CHECKING:
    from companion.flight.mission import MissionConfig
    from companion.planning.config import PlannerConfig

Weights = str | tuple[float, float, float]

#: ``beeline fly / demo --sensing``: the planner's two modes, and ``sensors`` (fences + what the sensors find).
FLIGHT_SENSING_CHOICES = ("region", "known", "sensors")


def _weights(weights: Weights) -> tuple[float, float, float]:
    if isinstance(weights, str):
        from companion.planning.offline import parse_weights

        return parse_weights(weights)
    return weights


def offline_planner_config(*, weights: Weights = defaults.WEIGHTS, **fields: Any) -> PlannerConfig:
    """The offline planner: ``guided`` with region sensing, N = 40, I = 8, M = 200, a 10 m
    sensing square, no margin; ``fields`` replace any :class:`PlannerConfig` field
    (``weights`` may be ``"w1,w2,w3"`` text, as ``--weights`` takes it)."""
    from companion.planning.config import PlannerConfig

    base: dict[str, Any] = dict(bees=defaults.BEES, iters=defaults.ITERS, max_steps=defaults.MAX_STEPS,
                                region_m=defaults.REGION_M, distance=defaults.DISTANCE, margin_m=defaults.PLAN_MARGIN_M,
                                profile=defaults.PROFILE, sensing=defaults.PLAN_SENSING)
    return PlannerConfig(**{**base, **fields, "weights": _weights(weights)})


def flight_planner_config(*, weights: Weights = defaults.WEIGHTS, **fields: Any) -> PlannerConfig:
    """The flight planner: ``guided`` over every fence known in advance (issue 6; the ``safe``
    profile is trapped by concave fences such as map #2's cup), the 2 m flight margin and the
    tracking budget of :data:`~companion.flight.mission.FLIGHT_TRACKING_BUDGET_M`; ``fields``
    replace any :class:`PlannerConfig` field."""
    from companion.flight.mission import FLIGHT_TRACKING_BUDGET_M
    from companion.planning.config import PlannerConfig

    base: dict[str, Any] = dict(bees=defaults.BEES, iters=defaults.ITERS, max_steps=defaults.MAX_STEPS,
                                region_m=defaults.REGION_M, distance=defaults.DISTANCE,
                                margin_m=defaults.FLIGHT_MARGIN_M, profile=defaults.PROFILE,
                                sensing=defaults.FLIGHT_SENSING, tracking_budget_m=FLIGHT_TRACKING_BUDGET_M)
    return PlannerConfig(**{**base, **fields, "weights": _weights(weights)})


def mission_config(*, planner: PlannerConfig | None = None, link_loss_s: float = defaults.LINK_LOSS_TIMEOUT_S,
                   on_link_loss: str = defaults.ON_LINK_LOSS, stuck_retries: int = defaults.STUCK_RETRIES,
                   speed_mps: float | None = None, step_by_step: bool = False, **fields: Any) -> MissionConfig:
    """How to fly: 10 m above home, 10 Hz setpoints, 1 m acceptance, land at the end, seed 0, real
    time, :func:`flight_planner_config`; the failsafe's user-facing settings (link-loss time in
    vehicle seconds, the rule when the link returns, stuck retries); the pace (``--speed``, None:
    the vehicle's own; ``--step-by-step``); ``fields`` replace any other :class:`MissionConfig` field."""
    from companion.flight.cruise import CruiseConfig
    from companion.flight.failsafes import FailsafeConfig
    from companion.flight.mission import MissionConfig

    base: dict[str, Any] = dict(alt_m=defaults.ALT_M, rate_hz=defaults.RATE_HZ, acceptance_m=defaults.ACCEPTANCE_M,
                                then=defaults.THEN, seed=defaults.SEED, time_scale=defaults.TIME_SCALE)
    failsafe = FailsafeConfig(link_loss_s=link_loss_s, on_link_loss=on_link_loss,  # type: ignore[arg-type]
                              stuck_retries=stuck_retries)
    cruise = CruiseConfig(speed_mps=speed_mps, continuous=not step_by_step)
    return MissionConfig(**{**base, "failsafe": failsafe, "cruise": cruise, **fields,
                            "planner": planner if planner is not None else flight_planner_config()})


def flight_sensing(sensing: str) -> tuple[str, dict[str, Any]]:
    """``--sensing`` of fly / demo as (the planner's ``PlannerConfig.sensing``, the extra
    :class:`MissionConfig` fields): ``region`` / ``known`` as they were; ``sensors`` is ``known``
    (the planner knows all of the world, which now includes what was sensed) plus
    ``sensors=SensorConfig()`` (companion/sensing). ConfigError names ``--sensing``."""
    from companion.errors import ConfigError

    if sensing not in FLIGHT_SENSING_CHOICES:
        raise ConfigError(f"--sensing must be one of {', '.join(FLIGHT_SENSING_CHOICES)}, got {sensing!r}")
    if sensing != "sensors":
        return sensing, {}
    from companion.sensing.config import SensorConfig

    return "known", {"sensors": SensorConfig()}
