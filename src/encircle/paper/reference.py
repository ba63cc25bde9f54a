"""A direct, deliberately plain numpy transcription of the closed loop, for checking the
compiled engine and as the baseline of the benchmarks. Not used by the engine.

It shares no code with :mod:`encircle.engine`: the control law is written from the paper's
equations (``eqn:adj``, ``eqn:controllerCJ``, ``eqn:model``; reading decisions 3 and 8),
agent by agent, the way a first implementation would be.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:  # annotations only
    from encircle.model.scenario import Scenario

__all__ = ["ReferenceModel"]


def _sig(x, a):
    return np.sign(x) * np.abs(x) ** a


class ReferenceModel:
    """The closed loop of one scenario as ``f(t, s)`` on a flat state ``s = (n * 4,)``.

    Only the paper's setting: continuous control, ``neighbour_accel = "exact"``, no observer.
    ``term(dp, dv) -> (2,)`` is the law's pair term written in numpy; default the paper's
    ``k1 sig(dp)^alpha1 + k2 sig(dv)^alpha2`` (``eqn:controllerCJ``) from the scenario's
    fractional-power controller.
    """

    def __init__(self, scenario: Scenario,
                 term: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None):
        self.s = scenario
        self.n = scenario.n
        if term is None:
            c = scenario.controller
            a1, a2, k1, k2 = c.alpha1, c.alpha2, c.k1, c.k2

            def term(dp, dv):
                return k1 * _sig(dp, a1) + k2 * _sig(dv, a2)
        self.term = term
        self.R, self.sigma = scenario.graph.R, scenario.graph.sigma
        self.P = scenario.formation.offsets
        n = scenario.n  # each UAV's own bounds ((n,): a mixed fleet's differ)
        self.vmin, self.vmax = scenario.uav.per_uav("v_min", n), scenario.uav.per_uav("v_max", n)
        self.evaluations = 0

    def inputs(self, t: float, s: ArrayLike) -> np.ndarray:
        """Applied ``u (n, 2)`` at time ``t`` and flat state ``s``."""
        n = self.n
        st = np.asarray(s, float).reshape(n, 4)
        pt, vt, at = (q[0] for q in self.s.target.sample(np.array([t])))
        pos = [st[i, :2] for i in range(n)] + [pt]
        vel = [st[i, 2] * np.array([np.cos(st[i, 3]), np.sin(st[i, 3])]) for i in range(n)] + [vt]
        ph = [pos[i] - self.P[i] for i in range(n)] + [pt]
        a = np.zeros((n + 1, n + 1))
        for i in range(n + 1):
            for j in range(n + 1):
                r = np.linalg.norm(pos[i] - pos[j])
                if i != j and r <= self.R:
                    a[i, j] = np.exp(-self.sigma * r / self.R)
        # reachability of the target
        reach = np.zeros(n + 1, bool)
        reach[n] = True
        for _ in range(n):
            reach = reach | (a[:, reach] > 0).any(axis=1)
        # W_i p''_i - sum_j a_ij p''_j = a_it p''_t - sum_j a_ij [k1 sig()^a1 + k2 sig()^a2]
        G = np.eye(n)
        rhs = np.zeros((n, 2))
        for i in range(n):
            if not reach[i]:
                continue
            G[i, i] = a[i].sum()
            for j in range(n + 1):
                if a[i, j] == 0:
                    continue
                rhs[i] -= a[i, j] * self.term(ph[i] - ph[j], vel[i] - vel[j])
                if j < n:
                    G[i, j] = -a[i, j]
            rhs[i] += a[i, n] * at
        acc = np.linalg.solve(G, rhs)
        u = np.zeros((n, 2))
        for i in range(n):
            if not reach[i]:
                continue
            v, phi = st[i, 2], st[i, 3]
            M = np.array([[np.cos(phi), -v * np.sin(phi)], [np.sin(phi), v * np.cos(phi)]])
            u[i] = np.linalg.solve(M, acc[i])
            if (v >= self.vmax[i] and u[i, 0] > 0) or (v <= self.vmin[i] and u[i, 0] < 0):
                u[i, 0] = 0.0
        return u

    def __call__(self, t, s):
        self.evaluations += 1
        n = self.n
        st = np.asarray(s, float).reshape(n, 4)
        u = self.inputs(t, s)
        ds = np.empty((n, 4))
        ds[:, 0] = st[:, 2] * np.cos(st[:, 3])
        ds[:, 1] = st[:, 2] * np.sin(st[:, 3])
        ds[:, 2:] = u
        return ds.ravel()

    def rk4(self, t_end: float, dt: float = 0.01, t_sample: ArrayLike | None = None) -> np.ndarray:
        """Fixed-step RK4 with the same speed projection as the engine; returns states at
        ``t_sample`` (which must be multiples of ``dt``) as ``(T, n, 4)``."""
        steps = int(round(t_end / dt))
        s = self.s.initial.ravel().copy()
        ts = np.arange(0, t_end + 1e-9, 0.1) if t_sample is None else np.asarray(t_sample)
        idx = set(np.round(ts / dt).astype(int).tolist())
        out = []
        for k in range(steps + 1):
            if k in idx:
                out.append(s.reshape(self.n, 4).copy())
            if k == steps:
                break
            t = k * dt
            k1 = self(t, s)
            k2 = self(t + dt / 2, s + dt / 2 * k1)
            k3 = self(t + dt / 2, s + dt / 2 * k2)
            k4 = self(t + dt, s + dt * k3)
            s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            v = s.reshape(self.n, 4)[:, 2]
            np.clip(v, self.vmin, self.vmax, out=v)
        return np.stack(out)

    def solve_ivp(self, t_end: float, rtol: float = 1e-6, atol: float = 1e-6,
                  t_sample: ArrayLike | None = None) -> np.ndarray:
        """scipy ``solve_ivp(RK45)``; returns states ``(T, n, 4)`` at ``t_sample``."""
        from scipy.integrate import solve_ivp

        ts = np.arange(0, t_end + 1e-9, 0.1) if t_sample is None else np.asarray(t_sample)
        sol = solve_ivp(self, (0.0, t_end), self.s.initial.ravel(), method="RK45", rtol=rtol,
                        atol=atol, t_eval=ts)
        return sol.y.T.reshape(len(ts), self.n, 4)
