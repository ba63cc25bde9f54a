"""Each UAV's own limits: the per-UAV table a mixed fleet's parameter vector carries.

A scenario may give the limits of :data:`encircle.model.dynamics.PER_UAV` per UAV
(:class:`~encircle.model.dynamics.UAVModel`, a mixed fleet). Then the run's parameter vector
holds, after its :data:`.layout.NPAR` slots, a table of ``n`` rows of ``NFLEET`` numbers
(``[v_min, v_max, max_accel, max_turn_rate, max_bank, max_roll_rate]`` of UAV ``i`` at
``NPAR + NFLEET i``), and its ``FLEET`` slot holds ``n``. A uniform fleet carries no table
(``FLEET = 0``): each reader below then returns the scalar slot, as before, so its runs are
the same, bit for bit; the mixed fleet costs one test of ``FLEET`` per read.

The adaptive integrator's per-UAV step bounds (:mod:`.speed_bound`) follow the table, at
:func:`bound_base`.
"""

from numba import njit

from encircle.engine.layout import FLEET, MAXACC, MAXBANK, MAXROLL, MAXTURN, NPAR, VMAX, VMIN

__all__ = ["NFLEET", "F_VMIN", "F_VMAX", "F_ACC", "F_TURN", "F_BANK", "F_ROLL", "bound_base",
           "limit", "v_min_of", "v_max_of", "accel_of", "turn_of", "bank_of", "roll_of"]

#: columns of the per-UAV table (encircle.model.dynamics.PER_UAV order)
F_VMIN, F_VMAX, F_ACC, F_TURN, F_BANK, F_ROLL = range(6)
NFLEET = 6


@njit(cache=True, error_model="numpy", inline="always")
def bound_base(par):
    """The index of the first per-UAV step-bound slot of a bounded copy
    (:func:`.speed_bound.bounded_copy`): past the slots and the table, if any."""
    return NPAR + NFLEET * int(par[FLEET])


@njit(cache=True, error_model="numpy", inline="always")
def limit(par, i, col, slot):
    """UAV ``i``'s limit of table column ``col``, else the scenario's (``par[slot]``)."""
    if par[FLEET] > 0.0:
        return par[NPAR + NFLEET * i + col]
    return par[slot]


@njit(cache=True, error_model="numpy", inline="always")
def v_min_of(par, i):
    """UAV ``i``'s ``v_min``."""
    return limit(par, i, F_VMIN, VMIN)


@njit(cache=True, error_model="numpy", inline="always")
def v_max_of(par, i):
    """UAV ``i``'s ``v_max``."""
    return limit(par, i, F_VMAX, VMAX)


@njit(cache=True, error_model="numpy", inline="always")
def accel_of(par, i):
    """UAV ``i``'s ``max_accel``."""
    return limit(par, i, F_ACC, MAXACC)


@njit(cache=True, error_model="numpy", inline="always")
def turn_of(par, i):
    """UAV ``i``'s ``max_turn_rate``."""
    return limit(par, i, F_TURN, MAXTURN)


@njit(cache=True, error_model="numpy", inline="always")
def bank_of(par, i):
    """UAV ``i``'s ``max_bank``."""
    return limit(par, i, F_BANK, MAXBANK)


@njit(cache=True, error_model="numpy", inline="always")
def roll_of(par, i):
    """UAV ``i``'s ``max_roll_rate``."""
    return limit(par, i, F_ROLL, MAXROLL)
