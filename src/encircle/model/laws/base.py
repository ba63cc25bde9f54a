"""The face every control law shows the engine.

The engine implements the structure shared by the paper's controllers (``eqn:controlIP``,
``eqn:controllerCJ``): for UAV ``i`` with neighbours ``N_i`` (UAVs and, within range, the
target),

    p''_i = [sum_j a_ij p''_j + c_i] / sum_j a_ij,   c_i = -sum_j a_ij f(ph_i - ph_j, p'_i - p'_j)

then ``u_i = M_i^-1 p''_i`` (``eqn:model``) under the actuator limits and the speed bound.
A law supplies only the *pair term* ``f``: a compiled function evaluated once per
neighbour pair (so the engine can walk all pairs or a neighbour list alike),

    pair(dpx, dpy, dvx, dvy, lp) -> (fx, fy)

with ``dp = ph_i - ph_j`` (formation-corrected positions, ``ph_t = p_t``), ``dv = p'_i -
p'_j`` and ``lp`` the law's kernel parameters (:meth:`ControlLaw.pack`). ``f`` must be odd,
``f(-dp, -dv) = -f(dp, dv)``: the engine evaluates each unordered pair once and gives ``j``
the opposite term. :meth:`ControlLaw.check_pair` verifies that on random arguments.

The neighbours' accelerations ``p''_j`` form an algebraic loop (reading decision 3);
``neighbour_accel`` picks how it is closed, for every law alike:

``"exact"`` (default)
    Solve ``[(L_n + B_n) kron I2] p''_f = (b_n kron I2) p''_t + c`` simultaneously: the
    closed loop the proof analyses. UAVs in a group with no path to the target hold speed
    and heading.
``"previous"``
    Neighbours' accelerations from the previous control sample (decentralised: one Jacobi
    sweep per step).
``"target"``
    Only the target's acceleration is fed forward; UAV neighbours' count as zero.
``"rounds"``
    ``rounds`` Jacobi sweeps of neighbour-to-neighbour messages per control update, from
    the previous sample's accelerations: decentralised, ``rounds = 1`` is ``"previous"`` and
    it converges to ``"exact"`` as ``rounds`` grows. ``"previous"`` is one sweep per
    integrator step, a lag of ``T = -h / ln rho(D^-1 A)``, stable only while
    ``h < -ln(rho) k2 / k1``: ``rho`` tends to 1 as the range covers more of a growing swarm,
    which is why ``"previous"`` fails from about 16 UAVs; ``m`` rounds multiply the bound by
    ``m``.
``"chebyshev"``
    ``rounds`` rounds of the same neighbour messages combined by Chebyshev semi-iteration
    on the same Jacobi splitting (Golub & Varga 1961; Saad, *Iterative Methods for Sparse
    Linear Systems*, 2nd ed., Alg. 12.1): ``x_1 = J x_0 + f``, ``x_(k+1) = w_(k+1) (J x_k +
    f - x_(k-1)) + x_(k-1)``, ``w_2 = 1 / (1 - rho^2 / 2)``, ``w_(k+1) = 1 / (1 - rho^2 w_k
    / 4)``, ``J = D^-1 A``, ``f = D^-1 b``, ``x_0`` the previous sample's accelerations. Each
    round is one message per UAV, as in ``"rounds"``; only the combination a UAV makes of
    its own past estimates differs. The error after ``m`` rounds is ``T_m(J / rho) /
    T_m(1 / rho)`` times the first (``T_m``: Chebyshev polynomial): where ``rho`` bounds the
    spectrum, ``m`` of order ``1 / sqrt(1 - rho)`` rounds (the graph's diameter) do what
    Jacobi needs ``1 / (1 - rho)`` for. ``rho`` is ``rho_bound``; omitted, it is the spectral
    radius of ``D^-1 A`` at the planned formation (UAVs on their slots, the target at the
    centre), a number each UAV computes before flight from the mission plan (the formation,
    ``R``, ``sigma``) with no message, capped at ``1 / cosh(2 / m)``, the widest interval
    ``m`` rounds can usefully cover (:mod:`encircle.model.rounds_bound`: no UAV can bound
    ``rho`` below 1 from its own degree and weights). Any ``0 < rho < 1`` converges as the
    rounds grow (``|T_m(x / rho) / T_m(1 / rho)| < 1`` for real ``|x| < 1``); a poor one only
    converges slower.

In both rounds modes each UAV checks its residual after the rounds (one more message:
``r_i = a_it p''_t + c_i + sum_j a_ij x_j - d_i x_i``); a law evaluation whose relative
residual ``||r|| / max(||b||, rounds_floor ||d||)`` over the UAVs with a path to the target
exceeds ``rounds_tol`` is counted as *short of rounds* in the result
(``Result.integrator["rounds_short"]``, beside ``rhs_evaluations``). ``rounds_floor``
(m/s^2) is the least acceleration demand the residual is measured against: in formation
``b`` tends to 0, and so does the residual the warm-started rounds leave, but not their
ratio, which counted nearly every update of runs that settle (``benchmarks/study_rounds.py
--calibrate``: at the default 0.5 m/s^2, runs that fall short had at least 57 % of their
updates counted, runs that settle at most 29 %).

For more than ``DENSE_MAX_N`` UAVs the engine walks neighbour lists and solves the exact
system by conjugate gradients to the relative residual ``solve_tol``
(:mod:`encircle.engine.swarm`).

A UAV with no neighbour at all holds speed and heading (``u = 0``) in every mode.
``sample_period=None`` is continuous control; a positive value samples the law with a
zero-order hold at that period (the speed bound still acts continuously).

``speed_source="true"`` (default) gives the law the true speeds; ``"observer"`` closes the
loop through the speed observer (output feedback): each UAV's own speed and its neighbours'
velocities come from the observers' estimates (:mod:`encircle.engine.conditions`).

Writing a law: subclass :class:`ControlLaw` as a frozen dataclass in a new module of
:mod:`encircle.model.laws`, declare its parameters with :func:`encircle.model.parameters.param`, give it a
``law`` name, a compiled ``pair`` and a ``pack``, and add one line to ``LAWS`` in
``encircle/laws/__init__.py``. Optionally give ``pairs``, the same term for a block of pairs
at once (vector maths; :mod:`encircle.numerics.pairs`): the dense and the large-swarm laws
then call it instead of ``pair`` pair by pair. The engine calls a law through two compiled
C callbacks (:meth:`ControlLaw.code`, :mod:`encircle.numerics.callbacks`), so the engine is
compiled once for every law and a new law compiles alone, in about a second.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from encircle.model.parameters import Component, param

__all__ = ["ControlLaw", "NEIGHBOUR_MODES", "SPEED_SOURCES"]

#: how neighbours' accelerations enter; the engine's mode codes are the indices
NEIGHBOUR_MODES = ("exact", "previous", "target", "rounds", "chebyshev")
#: where a law's speeds come from: the true ones, the speed observer's estimates (output
#: feedback, :mod:`encircle.engine.conditions`), or a GPS ground speed (the speed over the
#: ground, wind included, plus ``noise.speed_std``, held at ``noise.period``)
SPEED_SOURCES = ("true", "observer", "gps")
#: law class -> (its callbacks, their addresses), see :meth:`ControlLaw.code`
_CODE: dict = {}


@dataclass(frozen=True)
class ControlLaw(Component):
    """Base of the control laws: the settings every law shares (keywords only)."""

    section: ClassVar[str] = "controller"
    law: ClassVar[str] = ""
    #: the compiled pair term (a numba ``njit`` function), see the module docstring
    pair: ClassVar[object] = None
    #: optionally, the same term for a block of pairs at once (a speed-up only, see
    #: :mod:`encircle.numerics.pairs`); ``None``: the engine calls ``pair`` on each pair
    pairs: ClassVar[object] = None

    neighbour_accel: str = param("exact", "choice", kw_only=True, choices=NEIGHBOUR_MODES,
                                 engine="MODE",
                                 doc="how neighbours' accelerations enter (reading decision 3)")
    sample_period: float | None = param(None, kw_only=True, unit="s", gt=0, optional=True,
                                        engine="TS",
                                        doc="zero-order-hold period; omitted: continuous control")
    rounds: int = param(4, "int", kw_only=True, ge=1, le=100_000, engine="ROUNDS",
                        doc="message rounds per update in the 'rounds' and 'chebyshev' modes")
    rho_bound: float | None = param(None, kw_only=True, gt=0, lt=1, optional=True,
                                    engine="RHO_BOUND",
                                    doc="spectral-radius bound of D^-1 A in the 'chebyshev' mode; "
                                        "omitted: that of the planned formation")
    rounds_tol: float = param(1e-2, kw_only=True, gt=0, lt=1, engine="ROUNDS_TOL",
                              doc="relative residual above which a rounds-mode update counts "
                                  "as short of rounds")
    rounds_floor: float = param(0.5, kw_only=True, unit="m/s^2", ge=0, le=1e3,
                                engine="ROUNDS_FLOOR",
                                doc="least acceleration demand the rounds' residual is taken "
                                    "relative to (0: the demand itself, however small)")
    solve_tol: float = param(1e-10, kw_only=True, gt=0, lt=1, engine="SOLVE_TOL",
                             doc="relative residual of the sparse exact solve (large swarms)")
    speed_source: str = param("true", "choice", kw_only=True, choices=SPEED_SOURCES,
                              engine="SPEED_SRC",
                              doc="speeds the law uses: the true ones, each UAV's observer "
                                  "estimate (needs an observer), or GPS ground speed "
                                  "(noise.speed_std)")

    @classmethod
    def code(cls) -> tuple[int, int]:
        """The law's compiled code as the engine receives it: the addresses of its two C
        callbacks (:mod:`encircle.numerics.callbacks`), compiled or loaded from the cache on
        first use, about a second for a new law (the engine itself is the same for every
        law)."""
        got = _CODE.get(cls)
        if got is None:
            from encircle.numerics.callbacks import compile_law

            callbacks = compile_law(cls.pair, cls.pairs)  # kept alive here
            got = _CODE[cls] = (callbacks, (callbacks[0].address, callbacks[1].address))
        return got[1]

    def pack(self) -> np.ndarray:
        """The law's kernel parameters ``lp`` (1-D float array) that ``pair`` receives."""
        raise NotImplementedError

    def derived(self) -> dict:
        """Quantities derived from the parameters that results should carry (e.g. the
        fractional law's powers); none by default."""
        return {}

    def finite_time_degree(self) -> float | None:
        """The degree ``d < 0`` of homogeneity of the closed loop's error system, with
        weights ``(1, 1 + d)`` on the position and velocity errors, when the law makes it
        finite-time stable (Bhat & Bernstein); None (the default) when it does not or is not
        known. A law that declares it lets the adaptive method solve the formation's
        finite-time tail exactly (:mod:`encircle.engine.formation_tail`)."""
        return None

    @property
    def mode_code(self) -> int:
        """Integer code of ``neighbour_accel`` used by the compiled engine."""
        return NEIGHBOUR_MODES.index(self.neighbour_accel)

    def pair_term(self, dp, dv) -> np.ndarray:
        """The pair term for arrays ``dp, dv: (..., 2)`` (a Python loop over the compiled
        ``pair``; for tests and plots)."""
        dp, dv = np.broadcast_arrays(np.asarray(dp, float), np.asarray(dv, float))
        lp = self.pack()
        out = np.empty(dp.shape)
        for idx in np.ndindex(dp.shape[:-1]):
            out[idx] = type(self).pair(dp[idx][0], dp[idx][1], dv[idx][0], dv[idx][1], lp)
        return out

    def check_pair(self, samples: int = 64, seed: int = 0) -> None:
        """Raise ``AssertionError`` unless the pair term is odd and finite on random
        arguments (the engine relies on it)."""
        rng = np.random.default_rng(seed)
        dp = rng.normal(0, 100, (samples, 2))
        dv = rng.normal(0, 10, (samples, 2))
        f, g = self.pair_term(dp, dv), self.pair_term(-dp, -dv)
        assert np.all(np.isfinite(f)), f"{self.law}: pair term not finite"
        assert np.allclose(f, -g, rtol=1e-12, atol=1e-12), f"{self.law}: pair term not odd"
