"""Planner parameters in one validated, frozen dataclass (SPEC §4)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

from companion import defaults
from companion.errors import ConfigError

if TYPE_CHECKING:
    from companion.planning.profiles.profile import Profile as ProfileSpec

#: the built-in profiles' keys (more may be registered: planning/profiles/registry.py)
Profile = Literal["paper", "safe", "memory", "guided"]
DistanceMode = Literal["ray", "exact"]
Sensing = Literal["region", "known"]
Engine = Literal["compiled", "numpy"]
ENGINES: tuple[str, ...] = ("compiled", "numpy")
PROFILES: tuple[str, ...] = ("paper", "safe", "memory", "guided")
SENSING: tuple[str, ...] = ("region", "known")

#: Upper limits of the sizes (docs/usage.md "Limits"): they bound the memory of one step
#: (N candidates × I iterations × visible obstacles) and of a whole path (M steps), so a typo
#: such as ``--bees 99999999999`` is refused with its limit instead of allocating terabytes.
MAX_BEES = 10_000
MAX_ITERS = 10_000
MAX_STEPS = 100_000
#: Most zones (exclusion + inclusion) the planner takes: each step scans every obstacle, so more
#: than this is refused (it is also the fence files' limit, geo/formats/_common.py MAX_ZONES). Issue 14:
#: the `guided` known-fence plan over 10 000 rectangles takes ~1 s (a sparse graph); the
#: `paper`/`safe` step still scans every zone (~2.5 ms per step at 10 000, ~25 ms at 100 000).
MAX_OBSTACLES = 100_000


@dataclass(frozen=True, slots=True)
class PlannerConfig:
    """Everything the region-limited cABC agent needs besides the map.

    bees        N, candidate positions per step (eq. 7); the paper does not state it.
    iters       I, cABC iterations inside each region (0 = best of the random candidates).
    max_steps   M, outer steps before the agent gives up (the paper uses 200).
    region_m    side of the square sensing region R_k centred on the agent, metres.
    limit       scout limit (failed trials before a candidate is re-seeded); None = 2·N.
    weights     (w1, w2, w3) of Φ = w1·f1 + w2·f2 + w3·f3 (eq. 4).
    distance    "ray": d_j of eq. 2 by four axis-parallel rays (the paper); "exact": Euclidean.
    margin_m    safety margin inflating every zone (0 for the paper's experiments).
    profile     the key of a registered profile (planning/profiles/, one file each; its
                pieces: :attr:`profile_spec`). "paper": only candidate points are checked
                (eq. 6); "safe": the straight segment from the current position must be clear
                too, and is never emitted otherwise; "memory": safe + a learned goal term over
                the visited positions (LRTA*-style, planning/memory.py); "guided": safe + f1
                replaced by the cost-to-go over the obstacles known so far
                (planning/costtogo.py). See docs/algorithm.md.
    sensing     "region" (the paper): an obstacle is known once it intersects the sensing square,
                and stays known; "known": every fence is known in advance. Only the goal terms
                of `memory`/`guided` use knowledge beyond the region, so `paper`/`safe` plan the
                same either way.
    adaptive    weights set per step by rules (planning/adaptive.py; the paper's conclusion 4).
    tracking_budget_m  room left for the vehicle's tracking error: candidate END points must be
                outside the zones inflated by margin + budget wherever the free space allows it
                (a passage narrower than 2·(margin + budget) needs the margin only), segments are
                still checked against the margin (with the escape rule). The goal is exempt.
                0 = off (the paper, offline); the flight sets it.
    engine      "compiled": cABC runs as one compiled loop (planning/step_kernel.py) wherever
                the step's world allows it, with the numpy step's results bit for bit;
                "numpy": always the numpy step (planning/cabc.py), the reference.
    """

    bees: int = defaults.BEES
    iters: int = defaults.ITERS
    max_steps: int = defaults.MAX_STEPS
    region_m: float = defaults.REGION_M
    limit: int | None = None
    weights: tuple[float, float, float] = defaults.WEIGHTS
    distance: DistanceMode = defaults.DISTANCE
    margin_m: float = 0.0
    profile: str = "paper"
    sensing: Sensing = defaults.PLAN_SENSING
    adaptive: bool = False
    tracking_budget_m: float = 0.0
    engine: Engine = "compiled"

    def __post_init__(self) -> None:
        if isinstance(self.bees, bool) or not isinstance(self.bees, int) or not 2 <= self.bees <= MAX_BEES:
            raise ConfigError(f"bees (N, --bees) must be an integer from 2 to {MAX_BEES}, got {self.bees!r}")
        if isinstance(self.iters, bool) or not isinstance(self.iters, int) or not 0 <= self.iters <= MAX_ITERS:
            raise ConfigError(f"iters (I, --iters) must be an integer from 0 to {MAX_ITERS}, got {self.iters!r}")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int) or not 1 <= self.max_steps <= MAX_STEPS:
            raise ConfigError(f"max_steps (M, --max-steps) must be an integer from 1 to {MAX_STEPS}, got {self.max_steps!r}")
        if not (isinstance(self.region_m, (int, float)) and math.isfinite(self.region_m) and self.region_m > 0):
            raise ConfigError(f"region side must be a finite number > 0 m, got {self.region_m!r}")
        if self.limit is not None and (not isinstance(self.limit, int) or self.limit < 1):
            raise ConfigError(f"scout limit must be an integer >= 1, got {self.limit!r}")
        w = tuple(self.weights)
        if len(w) != 3 or not all(isinstance(x, (int, float)) and math.isfinite(x) and x >= 0 for x in w):
            raise ConfigError(f"weights must be three finite numbers >= 0, got {self.weights!r}")
        if sum(w) == 0:
            raise ConfigError("weights must not all be 0")
        object.__setattr__(self, "weights", tuple(float(x) for x in w))
        if self.distance not in ("ray", "exact"):
            raise ConfigError(f"distance must be 'ray' or 'exact', got {self.distance!r}")
        if not (math.isfinite(self.margin_m) and self.margin_m >= 0):
            raise ConfigError(f"margin must be a finite number >= 0 m, got {self.margin_m!r}")
        from companion.planning.profiles import registry

        if not isinstance(self.profile, str):
            raise ConfigError(f"profile must be one of {', '.join(registry.names())}, got {self.profile!r}")
        registry.get(self.profile)  # refuses an unknown key, naming the choices
        if self.sensing not in SENSING:
            raise ConfigError(f"sensing must be one of {', '.join(SENSING)}, got {self.sensing!r}")
        if not isinstance(self.adaptive, bool):
            raise ConfigError(f"adaptive must be true or false, got {self.adaptive!r}")
        b = self.tracking_budget_m
        if isinstance(b, bool) or not (isinstance(b, (int, float)) and math.isfinite(b) and b >= 0):
            raise ConfigError(f"tracking budget must be a finite number >= 0 m, got {b!r}")
        object.__setattr__(self, "tracking_budget_m", float(b))
        if self.engine not in ENGINES:
            raise ConfigError(f"engine must be one of {', '.join(ENGINES)}, got {self.engine!r}")

    @property
    def scout_limit(self) -> int:
        return self.limit if self.limit is not None else 2 * self.bees

    @property
    def profile_spec(self) -> "ProfileSpec":
        """The registered :class:`~companion.planning.profiles.profile.Profile` named by ``profile``."""
        from companion.planning.profiles import registry

        return registry.get(self.profile)

    @property
    def checks_segments(self) -> bool:
        return self.profile_spec.checks_segments
