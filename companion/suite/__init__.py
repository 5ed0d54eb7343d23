"""The benchmark suite of issue 6: seeded map families with exact optimal lengths, a runner
with a shapely safety oracle, and the tables of `beeline bench suite`."""
