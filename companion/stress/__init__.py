"""Soak and fuzz tools (``beeline bench soak``, ``beeline bench fuzz``): randomized faulty loopback
flights and hostile traffic against the mock vehicle and a flying companion (issue 9, item 7).

Everything runs on 127.0.0.1, is bounded in count and wall time, and is seeded through one
``numpy.random.SeedSequence``; the tools report, they never assert.
"""
