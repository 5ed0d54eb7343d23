"""Constrained artificial bee colony (Karaboga & Akay 2011) with Deb's feasibility rules.

A box-bounded minimiser of a vectorised objective ``evaluate(x (N, D)) -> (phi (N,), viol (N,))``
where ``viol`` counts the constraints each candidate breaks (0 = feasible). Numpy only: it knows
nothing of maps or MAVLink. The solver can be stepped one cycle at a time (:meth:`CABC.iterate`);
the caller owns termination.

Vectorisation: each phase proposes one neighbour per selected bee in one batch, using the
population as it stood at the start of the phase as partners (a synchronous ABC; the paper's
sequential sweep differs only in which partner positions a later bee sees).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

Evaluate = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def fitness(phi: np.ndarray) -> np.ndarray:
    """Eq. 9 in its standard form: 1/(1+Φ) for Φ >= 0, 1+|Φ| for Φ < 0 (larger is better).

    The paper prints the two cases swapped, which would reward larger Φ; see docs/algorithm.md."""
    a = np.abs(phi)
    return np.where(phi >= 0, 1.0 / (1.0 + a), 1.0 + a)


def deb_better(phi_a, viol_a, phi_b, viol_b) -> np.ndarray:
    """Deb's rules, elementwise: is a strictly better than b? Feasible beats infeasible; two
    feasible compare by Φ (i.e. fitness); two infeasible by fewer violations."""
    # lexicographic on (violations, Φ), with Φ compared only between feasible candidates
    return (viol_a < viol_b) | ((viol_a == viol_b) & (viol_a == 0) & (phi_a < phi_b))


def onlooker_probabilities(phi: np.ndarray, viol: np.ndarray) -> np.ndarray:
    """Eq. 10: 0.5 + 0.5·fit_i/Σfit over feasible bees, 0.5·(1 − viol_i/Σviol) for infeasible."""
    feas = viol == 0
    fit = fitness(phi)
    sf = fit[feas].sum()
    sv = viol[~feas].sum()
    p_feas = 0.5 + 0.5 * fit / (sf if sf > 0 else 1.0)
    p_inf = 0.5 * (1.0 - viol / (sv if sv > 0 else 1.0))
    return np.where(feas, p_feas, p_inf)


@dataclass(frozen=True, slots=True)
class CabcResult:
    """Best candidate found: ``x`` (D,), its Φ and violation count, and evaluations used."""

    x: np.ndarray
    phi: float
    viol: int
    evaluations: int
    feasible_found: bool


class CABC:
    """One cABC run on the box ``[lower, upper]`` (each (D,)) with ``n`` bees.

    ``limit`` is the scout limit (failed trials before a bee is re-seeded by eq. 7)."""

    def __init__(
        self,
        evaluate: Evaluate,
        lower: np.ndarray,
        upper: np.ndarray,
        n: int,
        limit: int,
        rng: np.random.Generator,
    ) -> None:
        self._evaluate = evaluate
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.n = int(n)
        self.limit = int(limit)
        self.rng = rng
        self.evaluations = 0
        self.x = self._random(self.n)  # eq. 7
        self.phi, self.viol = self._eval(self.x)
        self.trial = np.zeros(self.n, dtype=np.intp)
        self._best_x = self.x[0].copy()
        self._best_phi = np.inf
        self._best_viol = np.iinfo(np.intp).max
        self._remember_best()

    # ---- building blocks --------------------------------------------------------------------
    def _random(self, k: int) -> np.ndarray:
        """Eq. 7: x_ij = lb_j + rand(0, 1)·(ub_j − lb_j)."""
        return self.lower + self.rng.random((k, self.lower.size)) * (self.upper - self.lower)

    def _eval(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        phi, viol = self._evaluate(x)
        self.evaluations += len(x)
        return np.asarray(phi, dtype=float), np.asarray(viol, dtype=np.intp)

    def _neighbours(self, idx: np.ndarray) -> np.ndarray:
        """Eq. 8 for bees ``idx``: v_ij = x_ij + φ(x_ij − x_kj), one random dimension j,
        partner k ≠ i, φ ~ U[−1, 1]; clipped to the box."""
        m = len(idx)
        dim = self.lower.size
        u = self.rng.random((3, m))
        k = (u[0] * (self.n - 1)).astype(np.intp)
        k += k >= idx  # uniform over partners other than i
        j = (u[1] * dim).astype(np.intp)
        phi = 2.0 * u[2] - 1.0
        flat = self.x.ravel()
        xij = flat[idx * dim + j]
        new = np.minimum(np.maximum(xij + phi * (xij - flat[k * dim + j]), self.lower[j]), self.upper[j])
        v = self.x[idx]  # fancy indexing copies
        v.ravel()[np.arange(m) * dim + j] = new
        return v

    def _greedy(self, idx: np.ndarray, v: np.ndarray, phi_v: np.ndarray, viol_v: np.ndarray) -> None:
        """Deb's greedy selection between x_idx and v (``idx`` without repeats)."""
        win = deb_better(phi_v, viol_v, self.phi[idx], self.viol[idx])
        w = idx[win]
        self.x[w] = v[win]
        self.phi[w] = phi_v[win]
        self.viol[w] = viol_v[win]
        self.trial[idx] += 1
        self.trial[w] = 0

    def _remember_best(self) -> None:
        vmin = int(self.viol.min())
        i = int(np.argmin(np.where(self.viol == vmin, self.phi, np.inf))) if vmin == 0 else int(np.argmin(self.viol))
        phi_i = float(self.phi[i])
        if vmin < self._best_viol or (vmin == 0 and self._best_viol == 0 and phi_i < self._best_phi):
            self._best_x = self.x[i].copy()
            self._best_phi = phi_i
            self._best_viol = vmin

    # ---- phases -----------------------------------------------------------------------------
    def employed_phase(self) -> None:
        idx = np.arange(self.n)
        v = self._neighbours(idx)
        phi_v, viol_v = self._eval(v)
        self._greedy(idx, v, phi_v, viol_v)

    def onlooker_phase(self) -> None:
        """Sweep the bees in order, each chosen when rand < p_i (eq. 10), until N are chosen;
        all N neighbours are evaluated in one batch. A bee chosen several times keeps the best
        of its neighbours (Deb's order) if it beats the bee; each failed neighbour is a trial."""
        p = onlooker_probabilities(self.phi, self.viol)
        picks = self._onlooker_picks(p)
        v = self._neighbours(picks)
        phi_v, viol_v = self._eval(v)
        order = np.lexsort((phi_v, viol_v, picks))  # per bee: fewest violations, then smallest Φ
        sp = picks[order]
        first = np.empty(len(sp), dtype=bool)
        first[0] = True
        np.not_equal(sp[1:], sp[:-1], out=first[1:])
        best = order[first]
        idx = sp[first]
        win = deb_better(phi_v[best], viol_v[best], self.phi[idx], self.viol[idx])
        w, wb = idx[win], best[win]
        self.x[w] = v[wb]
        self.phi[w] = phi_v[wb]
        self.viol[w] = viol_v[wb]
        self.trial += np.bincount(picks, minlength=self.n)
        self.trial[w] = 0

    def _onlooker_picks(self, p: np.ndarray) -> np.ndarray:
        """Indices of the N bees chosen by the cyclic sweep (each p_i > 0 for N >= 2)."""
        total = float(p.sum())
        picks: list[np.ndarray] = []
        need = self.n
        while need > 0:
            sweeps = max(2, int(2.0 * need / total) + 1)
            hit = np.flatnonzero((self.rng.random((sweeps, self.n)) < p).ravel()) % self.n
            picks.append(hit[:need])
            need -= len(picks[-1])
        return picks[0] if len(picks) == 1 else np.concatenate(picks)

    def scout_phase(self) -> bool:
        """Re-seed (eq. 7) every bee whose trial counter reached the limit; True if any was."""
        tired = np.flatnonzero(self.trial >= self.limit)
        if len(tired):
            x = self._random(len(tired))
            phi, viol = self._eval(x)
            self.x[tired], self.phi[tired], self.viol[tired] = x, phi, viol
            self.trial[tired] = 0
        return bool(len(tired))

    def iterate(self) -> None:
        """One cycle: employed, onlooker and scout phases; the best-so-far is remembered."""
        self.employed_phase()
        self.onlooker_phase()
        self._remember_best()
        if self.scout_phase():
            self._remember_best()

    def best(self) -> CabcResult:
        return CabcResult(self._best_x.copy(), self._best_phi, self._best_viol, self.evaluations, self._best_viol == 0)


def cabc_minimise(
    evaluate: Evaluate,
    lower: np.ndarray,
    upper: np.ndarray,
    n: int,
    iters: int,
    rng: np.random.Generator,
    limit: int | None = None,
) -> CabcResult:
    """Run cABC for ``iters`` cycles (0 = best of the initial random population)."""
    solver = CABC(evaluate, lower, upper, n, 2 * n if limit is None else limit, rng)
    for _ in range(iters):
        solver.iterate()
    return solver.best()
