"""The constrained ABC on known problems: Deb's rules, determinism, I = 0."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.planning.cabc import CABC, cabc_minimise, deb_better, fitness, onlooker_probabilities


def sphere_outside_disc(x: np.ndarray):
    """min |x - (3, 3)|² subject to |x| >= 2 and x_0 <= 2.5: optimum (2.5, 3), Φ = 0.25."""
    phi = np.sum((x - 3.0) ** 2, axis=1)
    viol = (np.hypot(x[:, 0], x[:, 1]) < 2.0).astype(int) + (x[:, 0] > 2.5).astype(int)
    return phi, viol


def test_finds_constrained_minimum():
    res = cabc_minimise(sphere_outside_disc, np.array([-5.0, -5.0]), np.array([5.0, 5.0]), 40, 60, np.random.default_rng(1))
    assert res.feasible_found and res.viol == 0
    np.testing.assert_allclose(res.x, [2.5, 3.0], atol=0.05)
    assert res.phi < 0.25 + 0.02


def test_same_seed_same_result_and_i0_works():
    lo, hi = np.array([-5.0, -5.0]), np.array([5.0, 5.0])
    a = cabc_minimise(sphere_outside_disc, lo, hi, 20, 5, np.random.default_rng(7))
    b = cabc_minimise(sphere_outside_disc, lo, hi, 20, 5, np.random.default_rng(7))
    np.testing.assert_array_equal(a.x, b.x)
    z = cabc_minimise(sphere_outside_disc, lo, hi, 20, 0, np.random.default_rng(7))
    assert z.evaluations == 20  # I = 0: only the initial random candidates (eq. 7)
    phi, viol = sphere_outside_disc(z.x[None])
    assert z.phi == phi[0] and z.viol == viol[0]


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), iters=st.integers(0, 6))
def test_infeasible_never_beats_feasible(seed, iters):
    """Whenever the population holds a feasible candidate, the reported best is feasible, and
    no feasible candidate has a smaller Φ than the best."""
    rng = np.random.default_rng(seed)
    solver = CABC(sphere_outside_disc, np.array([-5.0, -5.0]), np.array([5.0, 5.0]), 12, 24, rng)
    for _ in range(iters):
        solver.iterate()
    best = solver.best()
    feas = solver.viol == 0
    if feas.any():
        assert best.viol == 0
        assert best.phi <= solver.phi[feas].min() + 1e-12


def test_deb_rules():
    phi_a = np.array([5.0, 1.0, 9.0, 1.0, 1.0])
    viol_a = np.array([0, 0, 1, 2, 1])
    phi_b = np.array([1.0, 2.0, 0.0, 0.0, 0.5])
    viol_b = np.array([1, 0, 2, 1, 1])
    # feasible beats infeasible; smaller Φ among feasible; fewer violations among infeasible; ties keep
    np.testing.assert_array_equal(deb_better(phi_a, viol_a, phi_b, viol_b), [True, True, True, False, False])


def test_fitness_standard_form_and_probabilities():
    phi = np.array([0.0, 1.0, 3.0, -2.0])
    np.testing.assert_allclose(fitness(phi), [1.0, 0.5, 0.25, 3.0])  # eq. 9 erratum: decreasing in Φ
    p = onlooker_probabilities(np.array([0.0, 1.0, 5.0, 5.0]), np.array([0, 0, 1, 3]))
    assert np.all(p[:2] >= 0.5) and np.all(p[2:] <= 0.5)
    assert p[0] > p[1] and p[2] > p[3]
