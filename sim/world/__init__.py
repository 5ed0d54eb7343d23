"""The world around the vehicle: fences, unmapped obstacles, the proximity sensor, collision truth, traffic."""
