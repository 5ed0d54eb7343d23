"""Replay every recorded trace into the mock's horizontal motion and print the comparison.

    python tools/fit_traces.py [TRACE_DIR]     (default tests/data/traces)

The figures are those the fidelity test (tests/sim/physics/test_fidelity.py) holds to its
tolerances; this prints them all, for fitting sim/physics/airframe.py's constants.
"""

from __future__ import annotations

import sys
from pathlib import Path

from sim.physics.trace_replay import errors, figures, load_trace, replay

REPLAYED_KINDS = ("step", "carrot", "posvel", "ff", "brake", "geofence_ff", "wind8", "loiter", "land")


def main(argv: list[str]) -> int:
    root = Path(argv[0]) if argv else Path(__file__).resolve().parent.parent / "tests/data/traces"
    print(f"{'trace':28} {'rms':>5} {'max':>5} | {'peak rec/sim':>11} | {'t90 rec/sim':>11} | "
          f"{'over rec/sim':>11} | {'stop rec/sim':>11} | {'wide rec/sim':>11} | {'cut rec/sim':>11} | arr rec/sim")
    for path in sorted(root.glob("*/*.jsonl")):
        if not path.stem.startswith(REPLAYED_KINDS):
            continue
        tr = load_trace(path)
        sim = replay(tr)
        rms, mx = errors(tr.positions, sim)
        a, b = figures(tr, tr.positions), figures(tr, sim)

        def pair(x: float | None, y: float | None) -> str:
            return f"{x:5.2f}/{y:5.2f}" if x is not None and y is not None else f"{'–':>11}"
        print(f"{tr.dialect[:2]}/{path.stem:25} {rms:5.2f} {mx:5.2f} | {pair(a.peak_speed_mps, b.peak_speed_mps)} | "
              f"{pair(a.t90_s, b.t90_s)} | {pair(a.overshoot_m, b.overshoot_m)} | {pair(a.stopping_m, b.stopping_m)} | "
              f"{pair(a.corner_wide_m, b.corner_wide_m)} | {pair(a.corner_cut_m, b.corner_cut_m)} | "
              f"{pair(a.arrival_s, b.arrival_s)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
