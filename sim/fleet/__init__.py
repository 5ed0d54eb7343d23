"""Several mock vehicles: `MockFleet` on one loop (fleet), in a process (fleet_process), its CLI (fleet_cli)."""
