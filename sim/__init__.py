"""Mock vehicle: a SITL-style MAVLink 2 multicopter (ArduCopter or PX4 dialect) for tests and demos.

Public API: VehicleConfig, MockVehicle, VehicleState, SimProcess, free_udp_port, SimulationError
(strict mode, sim/strict.py), MockFleet and FleetProcess (several vehicles, sim/fleet/), TrafficSet
(crewed traffic, sim/world/traffic.py). Imports nothing from `companion`.
"""

from .fleet.fleet import MockFleet
from .fleet.fleet_process import FleetProcess
from .process import SimProcess, free_udp_port
from .strict import SimulationError
from .vehicle import MockVehicle, VehicleConfig, VehicleState
from .world.traffic import TrafficSet

__all__ = ["FleetProcess", "MockFleet", "MockVehicle", "SimProcess", "SimulationError", "TrafficSet", "VehicleConfig",
           "VehicleState", "free_udp_port"]
