"""State observers with signed-power output injection (section "Nonlinear State Observer").

Every observer here estimates a double integrator with a measured first state ``y`` and
known inputs (reading decision 5)::

    xh1' = xh2 + known1 + l1 sig(y - xh1)^(1 + tau_o)
    xh2' =       known2 + l2 sig(y - xh1)^(1 + 2 tau_o)

``tau_o = 0`` is the linear (Luenberger) observer of ``eqn:linObsv``; ``tau_o = -2/5`` gives
the powers 3/5 and 1/5 of ``eqn:nonlinObsv`` and ``eqn:nonlnrObs``, a homogeneous observer of
negative degree whose error reaches zero in finite time. The injection is driven by the
measurable output error ``y - xh1``; the paper's ``e = v - vh`` cannot be measured.

For a UAV (``eqn:model``) the double integrator is ``(z, v)`` in the coordinates of
:func:`observer_coordinates`, with known inputs ``known1 = w`` and ``known2 = v'``.

Contents: :class:`Observer` and :func:`make_observer` (the family), the compiled kernel
:func:`observer_correction` for the engine, :func:`observer_coordinates`, the paper's
two-state example :func:`observer_example` / :class:`ObserverExample`, and
:func:`estimation_stats`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from numba import njit

from encircle.numerics.cache import stable_identity
from encircle.numerics.kernels import sig as sig_scalar
from encircle.errors import ValidationError, check_array, check_choice, check_real
from encircle.numerics.fixed_step import rk4
from encircle.model.limits import GAIN_MAX, GAIN_MIN, MAX_STEPS, check_count
from encircle.model.parameters import Component, param

__all__ = [
    "Observer",
    "make_observer",
    "observer_correction",
    "observer_coordinates",
    "ObserverExample",
    "observer_example",
    "estimation_stats",
    "FRACTIONAL_TAU_O",
    "OBSERVER_KINDS",
    "OBSERVER_FRAMES",
]

#: ``tau_o`` of the paper's observer: powers ``1 + tau_o = 3/5``, ``1 + 2 tau_o = 1/5``.
FRACTIONAL_TAU_O = -0.4

#: Names accepted by :func:`make_observer` and :func:`observer_example`.
OBSERVER_KINDS = ("linear", "fractional")

#: Frames of a UAV observer's measured output ``z`` (:class:`Observer`, ``frame``):
#: ``"paper"``, relative to the map's origin (reading decision 5), or ``"local"``, relative to
#: an origin each UAV re-centres on its own measured position at every step.
OBSERVER_FRAMES = ("paper", "local")


@dataclass(frozen=True)
class Observer(Component):
    """A signed-power observer for a double integrator with measured first state.

    ``xh1' = xh2 + known1 + l1 sig(e)^(1+tau_o)``, ``xh2' = known2 + l2 sig(e)^(1+2 tau_o)``,
    ``e = y - xh1`` (reading decision 5; ``eqn:linObsv`` at ``tau_o = 0``, ``eqn:nonlinObsv``
    and ``eqn:nonlnrObs`` at ``tau_o = -2/5``).

    Parameters
    ----------
    tau_o : float
        Homogeneity degree, ``-0.5 < tau_o <= 0`` (keeps ``1 + 2 tau_o > 0``).
    l1, l2 : float
        Injection gains, in ``[1e-6, 1e6]``.
    name : str, optional
        Label; default ``"linear"`` for ``tau_o = 0``, ``"fractional"`` for
        ``tau_o = -0.4``, else ``"tau_o=<value>"``.
    frame : {"paper", "local"}, optional
        Where a UAV's measured output ``z = (p - o) . (cos phi, sin phi)`` takes its origin
        ``o``. ``"paper"`` (default): the map's origin, ``o = 0`` (reading decision 5); the
        heading noise then enters ``z`` multiplied by the UAV's distance from the map's
        origin, so the estimate worsens as the scenario moves away from it (errata page,
        "The observer's output depends on the origin"). ``"local"``: each UAV re-centres
        ``o`` on its own measured position at every integrator step and shifts ``zh`` by the
        same amount, so the output error ``z - zh`` is unchanged by a re-centring and the
        estimate is the same at any coordinates; without noise it is the paper's observer.
    """

    section = "observer"
    tau_o: float = param(gt=-0.5, le=0.0, engine="OTAU",
                         doc="homogeneity degree (0: linear, -0.4: the paper's)")
    l1: float = param(1.0, ge=GAIN_MIN, le=GAIN_MAX, engine="L1",
                      doc="injection gain on the output error")
    l2: float = param(1.0, ge=GAIN_MIN, le=GAIN_MAX, engine="L2",
                      doc="injection gain of the speed estimate")
    name: str = param("", "str", sweep=False, doc="label")
    frame: str = param("paper", "choice", choices=OBSERVER_FRAMES, engine="OFRAME",
                       doc="origin of the measured output z: the map's (the paper's) or one "
                           "each UAV re-centres on its measured position at every step")

    def _check(self):
        if not self.name:
            if self.tau_o == 0.0:
                name = "linear"
            elif self.tau_o == FRACTIONAL_TAU_O:
                name = "fractional"
            else:
                name = f"tau_o={self.tau_o:g}"
            object.__setattr__(self, "name", name)

    @classmethod
    def linear(cls, l1: float = 1.0, l2: float = 1.0, name: str = "linear",
               frame: str = "paper") -> Observer:
        """Linear observer, powers (1, 1) (``eqn:linObsv``)."""
        return cls(0.0, l1, l2, name, frame)

    @classmethod
    def fractional(cls, l1: float = 1.0, l2: float = 1.0, name: str = "fractional",
                   frame: str = "paper") -> Observer:
        """Finite-time observer, ``tau_o = -2/5``, powers (3/5, 1/5) (``eqn:nonlinObsv``)."""
        return cls(FRACTIONAL_TAU_O, l1, l2, name, frame)

    @property
    def powers(self) -> tuple[float, float]:
        """tuple of float: the injection powers ``(1 + tau_o, 1 + 2 tau_o)``."""
        return 1.0 + self.tau_o, 1.0 + 2.0 * self.tau_o

    @property
    def is_finite_time(self) -> bool:
        """bool: True for ``tau_o < 0`` (homogeneous of negative degree)."""
        return self.tau_o < 0.0

    def correction(self, e: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Injection terms for output errors ``e`` (numpy, element-wise).

        Parameters
        ----------
        e : array_like, any shape
            Output error ``y - xh1``.

        Returns
        -------
        c1, c2 : numpy.ndarray, shape of ``e``
            ``l1 sig(e)^(1+tau_o)`` and ``l2 sig(e)^(1+2 tau_o)``.
        """
        e = np.asarray(e, dtype=float)
        p1, p2 = self.powers
        s = np.sign(e)
        a = np.abs(e)
        return self.l1 * s * a ** p1, self.l2 * s * a ** p2


def make_observer(spec: str | Observer | None) -> Observer | None:
    """Build an observer from a name, an :class:`Observer`, or ``None``.

    Parameters
    ----------
    spec : {"linear", "fractional"} or Observer or None
        ``"linear"`` -> :meth:`Observer.linear`, ``"fractional"`` ->
        :meth:`Observer.fractional` (unit gains); an :class:`Observer` is returned as is;
        ``None`` means no observer.

    Returns
    -------
    Observer or None

    Raises
    ------
    ValidationError
        Field ``"observer"``, for anything else.
    """
    if spec is None or isinstance(spec, Observer):
        return spec
    if isinstance(spec, str) and spec in OBSERVER_KINDS:
        return Observer.linear() if spec == "linear" else Observer.fractional()
    raise ValidationError("observer", spec, "one of 'linear', 'fractional', an Observer "
                                            "instance or None")


@njit(cache=True)
def observer_correction(e: float, tau_o: float, l1: float, l2: float) -> tuple[float, float]:
    """Compiled injection terms of the observer (reading decision 5).

    Parameters
    ----------
    e : float
        Output error ``y - xh1`` (for a UAV, ``z - zh``).
    tau_o, l1, l2 : float
        Observer parameters (not validated here; :class:`Observer` validates them).

    Returns
    -------
    c1, c2 : float
        ``l1 sig(e)^(1+tau_o)`` and ``l2 sig(e)^(1+2 tau_o)``, to add to ``xh1'`` and
        ``xh2'``.
    """
    return (l1 * sig_scalar(e, 1.0 + tau_o),
            l2 * sig_scalar(e, 1.0 + 2.0 * tau_o))


def observer_coordinates(x: ArrayLike, y: ArrayLike, phi: ArrayLike,
                         phidot: ArrayLike, ox: ArrayLike = 0.0,
                         oy: ArrayLike = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates in which a UAV's speed is a double-integrator state.

    ``z = x cos phi + y sin phi``, ``w = (y cos phi - x sin phi) phi'``, with ``x, y``
    taken relative to a fixed origin ``(ox, oy)`` (default the map's; the observer's
    ``frame = "local"`` re-centres it, :class:`Observer`); along
    ``x' = v cos phi``, ``y' = v sin phi`` (``eqn:model``) this gives exactly
    ``z' = v + w`` and ``v' = u[1]``. This is the corrected form of
    ``eqn:stateTrnsfmEstm``, which prints ``y cos phi`` for ``y sin phi`` in ``z`` and
    multiplies only the second term of ``w`` by ``phi'`` (reading decision 5).

    Parameters
    ----------
    x, y, phi, phidot : array_like, broadcastable
        Position, heading and turn rate (``u[2]``).
    ox, oy : array_like, broadcastable, optional
        The origin of ``x, y`` (default 0: the map's).

    Returns
    -------
    z, w : numpy.ndarray, broadcast shape
        The measured output and the known input of the speed observer.
    """
    x, y, phi, phidot = (np.asarray(a, dtype=float) for a in (x, y, phi, phidot))
    x = x - np.asarray(ox, dtype=float)
    y = y - np.asarray(oy, dtype=float)
    c = np.cos(phi)
    s = np.sin(phi)
    return x * c + y * s, (y * c - x * s) * phidot


# --------------------------------------------------------------------------------------
# The paper's two-state example (eqn:exmpDynm, eqn:linObsv, eqn:nonlinObsv)
# --------------------------------------------------------------------------------------

@stable_identity  # an argument of the compiled RK4: cached under a stable name
@njit(cache=True)
def _example_rhs(s, p, out):
    # plant eqn:exmpDynm (Eq. 60): y1' = y2, y2' = -y1 - y2, output y1
    out[0] = s[1]
    out[1] = -s[0] - s[1]
    # observer with the model's own terms as known inputs, as the paper writes them:
    # known1 = 0, known2 = -yh1 - yh2 (eqn:linObsv / eqn:nonlinObsv, Eqs. (61), (62));
    # p = (tau_o, l1, l2)
    c1, c2 = observer_correction(s[0] - s[2], p[0], p[1], p[2])
    out[2] = s[3] + c1
    out[3] = -s[2] - s[3] + c2


@dataclass(frozen=True)
class ObserverExample:
    """Result of :func:`observer_example`.

    Attributes
    ----------
    t : numpy.ndarray, shape (T,)
        Times.
    states : numpy.ndarray, shape (T, 2)
        Plant states ``(y1, y2)``.
    estimates : numpy.ndarray, shape (T, 2)
        Observer estimates ``(yh1, yh2)``.
    kind : str
        Observer name.
    observer : Observer
        The observer that ran.
    integrator : str
        ``"rk4"`` (fixed step).
    dt : float
        The step.
    """

    t: np.ndarray
    states: np.ndarray
    estimates: np.ndarray
    kind: str
    observer: Observer
    integrator: str = "rk4"
    dt: float = float("nan")

    @property
    def error(self) -> np.ndarray:
        """numpy.ndarray, shape (T, 2): ``states - estimates``."""
        return self.states - self.estimates

    @property
    def max_abs_error(self) -> np.ndarray:
        """numpy.ndarray, shape (T,): ``max(|y1 - yh1|, |y2 - yh2|)``."""
        return np.max(np.abs(self.error), axis=1)

    def time_to(self, threshold: float) -> float:
        """First time after which the max-abs error stays below ``threshold``.

        Parameters
        ----------
        threshold : float
            ``> 0``.

        Returns
        -------
        float
            The earliest ``t[k]`` such that the max-abs error is ``< threshold`` at every
            sample from ``k`` to the end; NaN if it is not below at the last sample.
        """
        threshold = check_real("threshold", threshold, gt=0.0)
        below = self.max_abs_error < threshold
        if not below[-1]:
            return math.nan
        above = np.flatnonzero(~below)
        return float(self.t[0] if above.size == 0 else self.t[above[-1] + 1])


def observer_example(kind: str, t_end: float = 20.0, dt: float = 1e-3) -> ObserverExample:
    """Run the paper's observer example (``eqn:exmpDynm`` with ``eqn:linObsv`` or
    ``eqn:nonlinObsv``) by fixed-step RK4 (compiled).

    Plant ``y1' = y2``, ``y2' = -y1 - y2`` from ``[1, -1]``, output ``y1``; estimates from
    ``[-1, 1]``; gains ``l1 = l2 = 1``. The fractional observer's right-hand side is not
    Lipschitz at zero error (adaptive solvers stall), hence the fixed step; once converged
    its error chatters at a level that shrinks like a power of ``dt``.

    Parameters
    ----------
    kind : {"linear", "fractional"} or Observer
        The observer.
    t_end : float, optional
        Final time, ``> 0``.
    dt : float, optional
        RK4 step, ``0 < dt <= t_end`` (the last step is shortened to land on ``t_end``).

    Returns
    -------
    ObserverExample
    """
    if isinstance(kind, Observer):
        obs = kind
    else:
        check_choice("kind", kind, OBSERVER_KINDS)
        obs = make_observer(kind)
    t_end = check_real("t_end", t_end, gt=0.0)
    dt = check_real("dt", dt, gt=0.0, le=t_end)
    check_count("dt", dt, t_end / dt, MAX_STEPS, "steps (t_end / dt)", "raise dt or shorten t_end")
    n = max(1, int(math.ceil(t_end / dt - 1e-9)))
    h = t_end / n
    s0 = np.array([1.0, -1.0, -1.0, 1.0])
    t = np.linspace(0.0, t_end, n + 1)
    traj = rk4(_example_rhs, s0, t, h, np.array([obs.tau_o, obs.l1, obs.l2]))
    return ObserverExample(t=t, states=traj[:, :2].copy(), estimates=traj[:, 2:].copy(),
                           kind=obs.name, observer=obs, dt=h)


def estimation_stats(true: ArrayLike, est: ArrayLike, t: ArrayLike, t_from: float = 0.0) -> dict:
    """Statistics of the estimation error ``true - est`` for ``t >= t_from``.

    Parameters
    ----------
    true, est : array_like, shape (T,) or (T, k)
        True values and estimates (e.g. speeds of k UAVs).
    t : array_like, shape (T,)
        Times.
    t_from : float, optional
        Start of the window (e.g. after the observer's transient).

    Returns
    -------
    dict
        ``mean``, ``rms``, ``max_abs`` : numpy.ndarray, shape (k,) (per column);
        ``mean_all``, ``rms_all``, ``max_abs_all`` : float (all columns pooled);
        ``n_samples`` : int; ``t_from`` : float.
    """
    t = check_array("t", t, (None,))
    T = t.shape[0]
    true = np.asarray(true, dtype=float)
    shape = (T,) if true.ndim == 1 else (T, None)
    true = check_array("true", true, shape)
    est = check_array("est", est, true.shape)
    t_from = check_real("t_from", t_from)
    if true.ndim == 1:
        true = true[:, None]
        est = est[:, None]
    sel = t >= t_from
    if not np.any(sel):
        raise ValidationError("t_from", t_from, f"<= the last time {t[-1]:g}")
    err = (true - est)[sel]
    return {
        "mean": err.mean(axis=0),
        "rms": np.sqrt(np.mean(err ** 2, axis=0)),
        "max_abs": np.max(np.abs(err), axis=0),
        "mean_all": float(err.mean()),
        "rms_all": float(np.sqrt(np.mean(err ** 2))),
        "max_abs_all": float(np.max(np.abs(err))),
        "n_samples": int(err.shape[0]),
        "t_from": t_from,
    }
