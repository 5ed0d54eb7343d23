"""The soak's random draws: one :class:`FlightDraw` per flight, from its own spawned SeedSequence.

A draw chooses the dialect, the map (the paper's maps #1/#2, or a map from the benchmark
generator placed on a random origin anywhere between 60° S and 60° N, every longitude), the mock
vehicle's faults (loss, latency, an outage, a GPS glitch) and signing. It is plain data (JSON),
so a failing flight is re-run from the record alone (``python -m companion.stress.soak --child``).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
PAPER_MAPS = ("geofences/map1.json", "geofences/map2.json")
#: Generator families flown by the soak (mazes are left out: their 1.5 m slits are narrower
#: than a flying vehicle's position-control tolerance plus the flight margin).
RANDOM_FAMILIES = ("sparse", "dense", "corridors", "traps")


@dataclass(frozen=True, slots=True)
class DrawConfig:
    """Probabilities and ranges of the soak's draws (times in simulated seconds)."""

    p_paper_map: float = 0.4
    p_outage: float = 0.5
    p_gps_glitch: float = 0.3
    p_signing: float = 0.5
    max_loss: float = 0.30
    max_latency_ms: float = 200.0
    outage_s: tuple[float, float] = (1.0, 5.0)
    #: Events (outage, glitch) start in this window after the vehicle boots: takeoff to mid-flight.
    event_window_s: tuple[float, float] = (3.0, 40.0)
    families: tuple[str, ...] = RANDOM_FAMILIES
    #: Only "sparse" random maps (short, quick flights): the CI smoke test.
    small_maps: bool = False


@dataclass(frozen=True, slots=True)
class FlightDraw:
    """One soak flight, as data. ``map`` is a shipped file, or ``random:FAMILY:SEED`` placed on
    ``origin``; ``margin_m`` is the planner's margin (the generator's maps are built for 1 m)."""

    index: int
    dialect: str
    map: str
    origin: tuple[float, float, float] | None
    margin_m: float
    loss: float
    latency_ms: float
    outage: tuple[float, float] | None
    gps_glitch_at_s: float | None
    signing: bool
    vehicle_seed: int
    planner_seed: int

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, obj: dict) -> "FlightDraw":
        o = dict(obj)
        for k in ("origin", "outage"):
            if o.get(k) is not None:
                o[k] = tuple(o[k])
        return cls(**o)

    def describe(self) -> str:
        m = Path(self.map).name if not self.map.startswith("random:") else self.map
        if self.origin is not None:
            m += f"@{self.origin[0]:.2f},{self.origin[1]:.2f}"
        parts = [self.dialect, m, f"loss {self.loss:.0%}", f"lat {self.latency_ms:.0f} ms"]
        if self.outage:
            parts.append(f"outage {self.outage[1]:.1f}s@{self.outage[0]:.1f}")
        if self.gps_glitch_at_s is not None:
            parts.append(f"glitch@{self.gps_glitch_at_s:.1f}")
        if self.signing:
            parts.append("signed")
        return ", ".join(parts)


def random_origin(rng: np.random.Generator) -> tuple[float, float, float]:
    """Anywhere between 60° S and 60° N, any longitude; one draw in five sits on a special line
    (the equator, the prime meridian, the antimeridian), where sign and wrap-around bugs live."""
    lat = float(rng.uniform(-60.0, 60.0))
    lon = float(rng.uniform(-180.0, 180.0))
    if rng.random() < 0.2:
        k = int(rng.integers(3))
        eps = float(rng.uniform(-4e-4, 4e-4))  # within ~45 m: the 100 m map straddles the line
        if k == 0:
            lat = eps
        elif k == 1:
            lon = eps
        else:
            lon = float(np.clip(180.0 - abs(eps), -180.0, 180.0)) * (1 if eps >= 0 else -1)
    return lat, lon, float(rng.uniform(-20.0, 3000.0))


def draw_flight(index: int, ss: np.random.SeedSequence, cfg: DrawConfig = DrawConfig()) -> FlightDraw:
    """The ``index``-th flight of a soak from its own SeedSequence (independent of the others)."""
    rng = np.random.default_rng(ss)
    dialect = "px4" if rng.random() < 0.5 else "ardupilot"
    origin = None
    margin = 2.0
    if not cfg.small_maps and rng.random() < cfg.p_paper_map:
        m = PAPER_MAPS[int(rng.integers(len(PAPER_MAPS)))]
    else:
        fams = ("sparse",) if cfg.small_maps else cfg.families
        fam = fams[int(rng.integers(len(fams)))]
        m = f"random:{fam}:{int(rng.integers(2**31))}"
        origin = random_origin(rng)
        margin = 1.0
    loss = float(rng.uniform(0.0, cfg.max_loss))
    latency = float(rng.uniform(0.0, cfg.max_latency_ms))
    outage = None
    if rng.random() < cfg.p_outage:
        outage = (float(rng.uniform(*cfg.event_window_s)), float(rng.uniform(*cfg.outage_s)))
    glitch = float(rng.uniform(*cfg.event_window_s)) if rng.random() < cfg.p_gps_glitch else None
    signing = bool(rng.random() < cfg.p_signing)
    return FlightDraw(index, dialect, m, origin, margin, round(loss, 4), round(latency, 1),
                      None if outage is None else (round(outage[0], 2), round(outage[1], 2)),
                      None if glitch is None else round(glitch, 2), signing,
                      int(rng.integers(2**31)), int(rng.integers(2**31)))


def draws(n: int, seed: int, cfg: DrawConfig = DrawConfig()) -> list[FlightDraw]:
    """``n`` flights; flight ``k`` depends only on (seed, k) (``SeedSequence(seed).spawn``)."""
    return [draw_flight(k, ss, cfg) for k, ss in enumerate(np.random.SeedSequence(seed).spawn(n))]


def write_map(draw: FlightDraw, directory: Path) -> Path:
    """The draw's map as a file: the shipped map itself, or a generated scenario JSON with its origin."""
    if not draw.map.startswith("random:"):
        return ROOT / draw.map
    from companion.suite.generator import generate_suite

    _, family, seed = draw.map.split(":")
    (sm,) = generate_suite(int(seed), {family: 1})
    obj = {
        "name": sm.name, "frame": "local_ned", "origin": list(draw.origin or (0.0, 0.0, 0.0)),
        "bounds": list(sm.bounds), "start": sm.start.tolist(), "goal": sm.goal.tolist(),
        "obstacles": sm.rects.tolist(),
    }
    p = directory / f"soak-{draw.index}-{family}-{seed}.json"
    p.write_text(json.dumps(obj), encoding="utf-8")
    return p
