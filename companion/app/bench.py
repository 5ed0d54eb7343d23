"""``beeline bench [WHAT]``: measure the planner (companion/bench.py), fly the soak, run the fuzzer.

Numbers are taken as text and checked here, so a bad value is one line naming the option
(exit 2), and an option of another benchmark is refused rather than ignored.
"""

from __future__ import annotations

from companion import defaults
from companion.app import options as o
from companion.exits import EXIT_BAD_INPUT

#: The options each stress benchmark takes (the others refuse them).
OWN_OPTIONS = {"soak": ("--flights", "--seed", "--jobs", "--json", "--speedup", "--timeout", "--small-maps"),
               "fuzz": ("--packets", "--seed", "--target", "--json", "--speedup", "--rate", "--ports", "--max-time"),
               "sensed": ("--maps", "--seed", "--jobs", "--json", "--speedup"),
               "fleet": ("--maps", "--seed", "--json", "--speedup"),
               "fleet-scale": ("--vehicles", "--seed", "--json", "--speedup"),
               "known": ("--maps", "--seed", "--json"),
               "scale": ("--seed", "--json"),
               "cruise": ("--json",)}
FUZZ_TARGETS = ("sim", "fly", "both")


def bench_int(text: str | None, default: int, what: str, lo: int, hi: int) -> int:
    """``text`` as an integer in ``lo..hi`` (``default`` when not given); ConfigError names ``what``."""
    from companion.errors import ConfigError

    if text is None:
        return default
    try:
        v = int(str(text).strip())
    except ValueError:
        raise ConfigError(f"{what} must be an integer, got {text!r}") from None
    if not lo <= v <= hi:
        raise ConfigError(f"{what} must be {lo}..{hi}, got {v}")
    return v


def bench_num(text: str | None, default: float, what: str, lo: float, hi: float) -> float:
    """``text`` as a finite number in ``lo..hi`` (``default`` when not given); ConfigError names ``what``."""
    import math

    from companion.errors import ConfigError

    if text is None:
        return default
    try:
        v = float(str(text).strip())
    except ValueError:
        raise ConfigError(f"{what} must be a number, got {text!r}") from None
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ConfigError(f"{what} must be {lo:g}..{hi:g}, got {text!r}")
    return v


def bench(
    what: o.BenchWhat = defaults.BENCH_WHAT,
    quick: o.BenchQuick = False,
    profile: o.BenchProfile = None,
    sensing: o.BenchSensing = None,
    flights: o.Flights = None,
    packets: o.Packets = None,
    seed: o.BenchSeed = None,
    jobs: o.Jobs = None,
    target: o.Target = None,
    json_out: o.JsonOut = None,
    speedup: o.BenchSpeedup = None,
    timeout: o.Timeout = None,
    small_maps: o.SmallMaps = False,
    rate: o.BenchRate = None,
    ports: o.Ports = None,
    max_time: o.MaxTime = None,
    maps: o.Maps = None,
    vehicles: o.BenchVehicles = None,
) -> int:
    """Measure the planner: one step by N and obstacle count, whole paths, evaluations/s, experiment rows,
    the benchmark suite (success, safety, path ratio to the optimum, plan time per family). `soak` flies N
    randomized faulty loopback flights; `fuzz` sends hostile traffic at the mock vehicle and a flying companion;
    `sensed` flies suite maps with every obstacle unmapped (found by the vehicle's sensors, nothing known in advance);
    `fleet` flies the shipped and random fleet scenarios, `fleet-scale` 2..20 vehicles (setpoint streams, planning, CPU);
    `known` plans suite maps with every fence known against the exact optimum (the route and the old cABC steps side by side),
    `scale` plans maps of 20 to 10 000 zones (plan time, peak memory, flight step, fitted exponents);
    `cruise` flies the paper maps and a suite sample continuously at 3, 5 and 10 m/s, both dialects, position + velocity
    and position-only targets: time against the time-optimal time of the planned route, path against the route, fallbacks, clearance.

    soak/fuzz/sensed exit 0 when nothing crashed, hung, hid a breach or changed target; 1 otherwise; 2 on bad input."""
    from companion.app.output import error
    from companion.errors import BeelineError

    stress = {"--flights": flights, "--packets": packets, "--seed": seed, "--jobs": jobs, "--target": target,
              "--json": json_out, "--speedup": speedup, "--timeout": timeout, "--rate": rate, "--ports": ports,
              "--max-time": max_time, "--small-maps": small_maps or None, "--maps": maps, "--vehicles": vehicles}
    if what != "suite" and (profile is not None or sensing is not None):
        return error("--profile and --sensing apply to `beeline bench suite` only", EXIT_BAD_INPUT)
    for opt, value in stress.items():
        if value is not None and opt not in OWN_OPTIONS.get(what, ()):
            return error(f"{opt} does not apply to `beeline bench {what}`", EXIT_BAD_INPUT)
    try:
        if what == "sensed":
            return _sensed(maps, seed, jobs, json_out, speedup)
        if what in ("fleet", "fleet-scale"):
            return _fleet(what, maps, vehicles, seed, json_out, speedup)
        if what in ("known", "scale"):
            return _known_or_scale(what, quick, maps, seed, json_out)
        if what == "cruise":
            from companion.bench_cruise import run_cruise_bench

            return run_cruise_bench(quick, json_out)
        if what == "soak":
            from companion.bench import run_soak_bench

            return run_soak_bench(
                bench_int(flights, defaults.SOAK_FLIGHTS, "--flights", 1, 100_000),
                bench_int(seed, defaults.SEED, "--seed", 0, 2**63 - 1),
                bench_int(jobs, defaults.SOAK_JOBS, "--jobs", 1, 64), json_out,
                bench_num(speedup, defaults.SPEEDUP, "--speedup", 1, 50),
                bench_num(timeout, defaults.SOAK_TIMEOUT_S, "--timeout", 1, 3600), small_maps=small_maps)
        if what == "fuzz":
            from companion.bench import run_fuzz_bench
            from companion.errors import ConfigError

            if target is not None and target not in FUZZ_TARGETS:
                raise ConfigError(f"--target must be sim, fly or both, got {target!r}")
            return run_fuzz_bench(
                bench_int(packets, defaults.FUZZ_PACKETS, "--packets", 1, 10_000_000),
                bench_int(seed, defaults.SEED, "--seed", 0, 2**63 - 1), target or defaults.FUZZ_TARGET, json_out,
                bench_num(rate, defaults.FUZZ_RATE_PPS, "--rate", 10, 100_000),
                bench_int(ports, defaults.FUZZ_PORTS, "--ports", 1, 1024),
                bench_num(speedup, defaults.SPEEDUP, "--speedup", 1, 50),
                bench_num(max_time, defaults.FUZZ_MAX_TIME_S, "--max-time", 1, 86_400))
        from companion.bench import run_bench

        return run_bench(what, quick=quick, profile=profile, sensing=sensing)
    except (BeelineError, ValueError) as exc:
        return error(str(exc), EXIT_BAD_INPUT)


def _sensed(maps: str | None, seed: str | None, jobs: str | None, json_out: str | None, speedup: str | None) -> int:
    """``beeline bench sensed``: options checked (one line naming the option), then the flights."""
    from companion.suite import sensed

    n = bench_int(maps, sensed.SAMPLE_MAPS, "--maps", 1, 210)
    sd = bench_int(seed, defaults.SEED, "--seed", 0, 2**31 - 1)
    j = bench_int(jobs, defaults.SOAK_JOBS, "--jobs", 1, 64)
    sp = bench_num(speedup, sensed.SENSED_SPEEDUP, "--speedup", *sensed.SPEEDUP_RANGE)
    if json_out is not None:
        from companion.fileio import check_output_path

        check_output_path(json_out, "--json")
    return sensed.run_sensed_bench(n, j, sp, sd, json_out)


def _known_or_scale(what: str, quick: bool, maps: str | None, seed: str | None, json_out: str | None) -> int:
    """``beeline bench known`` / ``scale``: options checked (one line naming the option), then the plans."""
    sd = bench_int(seed, defaults.SEED, "--seed", 0, 2**31 - 1)
    if json_out is not None:
        from companion.fileio import check_output_path

        check_output_path(json_out, "--json")
    if what == "known":
        from companion.suite import known_bench

        n = bench_int(maps, 22 if quick else known_bench.DEFAULT_MAPS, "--maps", 1, 210)
        return known_bench.run_known_bench(n, sd, json_out)
    from companion.suite import scale_bench

    return scale_bench.run_scale_bench(scale_bench.QUICK_ZONES if quick else scale_bench.ZONES, sd, json_out)


def _fleet(what: str, maps: str | None, vehicles: str | None, seed: str | None, json_out: str | None,
           speedup: str | None) -> int:
    """``beeline bench fleet`` / ``fleet-scale``: options checked, then the flights."""
    from companion.errors import ConfigError
    from companion.suite import fleet_bench

    sd = bench_int(seed, defaults.SEED, "--seed", 0, 2**31 - 1)
    if json_out is not None:
        from companion.fileio import check_output_path

        check_output_path(json_out, "--json")
    if what == "fleet":
        n = bench_int(maps, fleet_bench.RANDOM_MAPS, "--maps", 0, 210)
        sp = bench_num(speedup, fleet_bench.FLEET_SPEEDUP, "--speedup", 1, 50)
        return fleet_bench.run_fleet_bench(n, sp, sd, json_out)
    counts: tuple[int, ...] = fleet_bench.SCALE_VEHICLES
    if vehicles is not None:
        try:
            counts = tuple(int(x) for x in vehicles.split(","))
        except ValueError:
            raise ConfigError(f"--vehicles must be counts like 2,5,10,20, got {vehicles!r}") from None
        if not counts or any(not 1 <= c <= 64 for c in counts):
            raise ConfigError(f"--vehicles: each count must be 1..64, got {vehicles!r}")
    sp = bench_num(speedup, 1.0, "--speedup", 0.5, 50)
    return fleet_bench.run_scale_bench(counts, sp, sd, json_out)
