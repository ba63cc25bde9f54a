"""The consensus formation controller family (``eqn:controlIP``, ``eqn:controllerCJ``).

For UAV ``i`` with neighbours ``N_i`` (UAVs and, within range, the target)::

    u_i = M_i^-1 / sum_j a_ij * sum_j a_ij [p''_j - k1 sig(ph_i - ph_j)^alpha1
                                                 - k2 sig(p'_i - p'_j)^alpha2]

with ``ph_i = p_i - P_i``, ``ph_t = p_t``, ``sig(x)^a = sign(x)|x|^a`` element-wise,
``alpha1 = 2 tau + 1``, ``alpha2 = (2 tau + 1)/(tau + 1)``, ``tau > -1/2``. ``tau = 0`` is the
linear law ``eqn:controlIP``.

The neighbours' accelerations ``p''_j`` make an algebraic loop (NOTES.md, decision 3); the
``neighbour_accel`` option picks how it is closed:

``"exact"`` (default)
    Solve ``[(L_n + B_n) kron I2] p''_f = (b_n kron I2) p''_t + r`` simultaneously: the closed
    loop the proof analyses. UAVs in a group with no path to the target (the system is then
    singular for them) hold speed and heading.
``"previous"``
    Neighbours' accelerations from the previous control sample (decentralised, realisable:
    one Jacobi sweep per step).
``"target"``
    Only the target's acceleration is fed forward; UAV neighbours' count as zero.

A UAV with no neighbour at all holds speed and heading (``u = 0``) in every mode.

``sample_period=None`` is continuous control; a positive value samples the law with a
zero-order hold at that period (the speed bound still acts continuously).
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import check_choice, check_real

__all__ = ["Controller", "NEIGHBOUR_MODES"]

NEIGHBOUR_MODES = ("exact", "previous", "target")


@dataclass(frozen=True)
class Controller:
    """Parameters of the fractional-power consensus law.

    Parameters
    ----------
    tau : float
        Power parameter, ``> -0.5`` (0: linear). ``tau < 0`` is finite-time.
    k1, k2 : float
        Position and velocity gains, ``> 0``.
    neighbour_accel : {"exact", "previous", "target"}
        How neighbours' accelerations enter (see module docstring).
    sample_period : float or None
        Zero-order-hold period in seconds, ``> 0``; ``None`` for continuous control.
    """

    tau: float = 0.0
    k1: float = 1.0
    k2: float = 1.6
    neighbour_accel: str = "exact"
    sample_period: float | None = None

    def __post_init__(self):
        tau = check_real("controller.tau", self.tau, gt=-0.5)
        object.__setattr__(self, "tau", tau)
        object.__setattr__(self, "k1", check_real("controller.k1", self.k1, gt=0))
        object.__setattr__(self, "k2", check_real("controller.k2", self.k2, gt=0))
        check_choice("controller.neighbour_accel", self.neighbour_accel, NEIGHBOUR_MODES)
        if self.sample_period is not None:
            object.__setattr__(self, "sample_period",
                               check_real("controller.sample_period", self.sample_period, gt=0))

    @property
    def alpha1(self) -> float:
        """Power on the position differences, ``2 tau + 1``."""
        return 2.0 * self.tau + 1.0

    @property
    def alpha2(self) -> float:
        """Power on the velocity differences, ``(2 tau + 1)/(tau + 1)``."""
        return (2.0 * self.tau + 1.0) / (self.tau + 1.0)

    @property
    def mode_code(self) -> int:
        """Integer code of ``neighbour_accel`` used by the compiled engine."""
        return NEIGHBOUR_MODES.index(self.neighbour_accel)


