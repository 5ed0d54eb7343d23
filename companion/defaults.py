"""Every user-facing default of Beeline, in one place (the CLI's options, the configs they build,
the Python API). A leaf module: it imports nothing of the project, so every layer can use it.

Units are in the names (``_M`` metres, ``_S`` seconds, ``_HZ`` hertz); positions and margins are
in the local NED frame. The planner's paper-reproduction defaults (``PlannerConfig()``: profile
``paper``, as in the paper's experiments) are the planner's own, not a user-facing default.
"""

from __future__ import annotations

from typing import Final

# ---------------------------------------------------------------- the planner (plan, fly, demo, API)
SEED: Final = 0                                  # seed of numpy's default_rng / the root SeedSequence
PROFILE: Final = "guided"                        # safe + cost-to-go over the known obstacles (issue 6)
BEES: Final = 40                                 # N, candidate positions per step
ITERS: Final = 8                                 # I, cABC iterations per step
MAX_STEPS: Final = 200                           # M, steps before giving up (per leg in flight)
REGION_M: Final = 10.0                           # side of the square sensing region R_k
WEIGHTS: Final = (1.0, 0.2, 0.03)                # w1, w2, w3 of Φ (eq. 4)
WEIGHTS_TEXT: Final = "1.0,0.2,0.03"             # the same, as --weights takes it
DISTANCE: Final = "ray"                          # f2 distances by the paper's four rays

# ---------------------------------------------------------------- offline planning (beeline plan, companion.plan)
PLAN_SENSING: Final = "region"                   # obstacles known once they enter the sensing square (the paper)
PLAN_MARGIN_M: Final = 0.0                       # no margin offline (the paper's setting)
PLAN_FORMAT: Final = "text"                      # text or json on stdout
MISSION_ALT_M: Final = 10.0                      # --out altitude above home when the input mission gives none

# ---------------------------------------------------------------- flight (beeline fly / demo, companion.fly)
FLIGHT_SENSING: Final = "known"                  # every fence known before the flight
FLIGHT_MARGIN_M: Final = 2.0                     # safety margin around every zone in flight
FLIGHT_TRACKING_BUDGET_M: Final = 0.5            # room for the vehicle's tracking error beyond the margin (real PX4 SITL strayed 0.2–1 m)
ALT_M: Final = 10.0                              # flight altitude above home
THEN: Final = "land"                             # at the end: land, rtl or hold
RATE_HZ: Final = 10.0                            # setpoint stream rate
ACCEPTANCE_M: Final = 1.0                        # acceptance radius of a setpoint
ON_LINK_LOSS: Final = "resume"                   # when the heartbeat returns after a loss
LINK_LOSS_TIMEOUT_S: Final = 3.0                 # no heartbeat this long (vehicle s) = link lost
SETPOINT_FRAME: Final = "auto"                   # local or global setpoints, chosen per autopilot
STUCK_RETRIES: Final = 0                         # tries again after a hold for no progress
READY_TIMEOUT_S: Final = 20.0                    # wait for heartbeat, position and home
TIME_SCALE: Final = 1.0                          # vehicle seconds per wall second (1: a real vehicle)

# ---------------------------------------------------------------- beeline demo (the mock vehicle on loopback)
DEMO_MAP: Final = "geofences/map1.json"
DEMO_DIALECT: Final = "ardupilot"
SPEEDUP: Final = 10.0                            # the mock vehicle's simulated-time speedup

# ---------------------------------------------------------------- beeline experiment
EXPERIMENT_EXECUTOR: Final = "process"           # inline, process (all cores) or dask
EXPERIMENT_OUT: Final = "results"                # folder for Markdown, CSV and figures

# ---------------------------------------------------------------- beeline bench (soak / fuzz)
BENCH_WHAT: Final = "all"
SOAK_FLIGHTS: Final = 10
SOAK_JOBS: Final = 1
SOAK_TIMEOUT_S: Final = 180.0                    # hard wall-clock limit per flight
FUZZ_PACKETS: Final = 10_000                     # hostile datagrams per side
FUZZ_TARGET: Final = "both"                      # sim, fly or both
FUZZ_RATE_PPS: Final = 2000.0
FUZZ_PORTS: Final = 32
FUZZ_MAX_TIME_S: Final = 900.0
SENSED_MAPS: Final = 21                          # bench sensed: a sample of the 210-map suite (every family)
SENSED_SPEEDUP: Final = 5.0                      # bench sensed: "in the loop at speedup >= 5"

# ---------------------------------------------------------------- a fleet (beeline fly --fleet, demo of a fleet map)
SEPARATION_M: Final = 5.0                        # least horizontal distance between two vehicles of the fleet
FLEET_SHAPE_SLACK_M: Final = 1.0                  # another vehicle's shapes are grown by this and rebuilt when it moved farther
FLEET_ACCEL_MPS2: Final = 2.5                    # braking used for another vehicle's stopping distance (WPNAV_ACCEL)
ROUTE_AHEAD_M: Final = 30.0                      # the most of a vehicle's route ahead the ones giving way keep clear
WAY_MIN_M: Final = 10.0                          # ... the least (a vehicle standing still)
WAY_TIME_S: Final = 8.0                          # ... and in between, this long at its measured speed
TRAFFIC_RADIUS_M: Final = 20.0                   # the exclusion around a crewed aircraft that ADS-B reports
TRAFFIC_LOOKAHEAD_S: Final = 8.0                 # ... stretched along its velocity this far ahead
TRAFFIC_VERTICAL_M: Final = 150.0                # traffic farther above/below than this is ignored
TRAFFIC_TIMEOUT_S: Final = 3.0                   # an aircraft not heard for this long is dropped
FLEET_STUCK_RETRIES: Final = 2                   # a fleet member stuck among the others tries again (after a hold)
GIVE_WAY_TIMEOUT_S: Final = 600.0                # the longest a vehicle waits for others before the stuck rule applies
