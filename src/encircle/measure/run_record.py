"""What a measurement reads from a run: :class:`RunRecord`, the part of
:class:`encircle.Result` the metrics use.

The measures sit below the layer that runs simulations and builds results, so they name the
run they read by this protocol (a structural type: any object with these attributes is
one), not by the Result class above them. A :class:`~encircle.run.result.Result`, simulated
or loaded from a file, is a RunRecord.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

__all__ = ["RunRecord"]


class RunRecord(Protocol):
    """A run as the measures read it (the attributes of :class:`encircle.Result` of the
    same names and meanings)."""

    #: (T,) the output times, seconds
    t: np.ndarray
    #: (T, n+1, 2) metres; the target is the last agent
    positions: np.ndarray
    #: (T, n+1) m/s
    speeds: np.ndarray
    #: (T, n+1) rad
    headings: np.ndarray
    #: (T, n, 2) the applied inputs ``[v', phi']``
    inputs: np.ndarray
    #: (T,) algebraic connectivity of the UAVs still flying and the target
    lambda2: np.ndarray
    #: (T, n) metres, ``|p_i - p_t - P_i|``
    formation_error: np.ndarray
    #: (n, 2) the desired offsets ``P_i``
    offsets: np.ndarray
    #: (T, n) m/s, or None without an observer
    speed_estimates: np.ndarray | None
    #: the run's events, in time order
    events: list
    #: how the run was computed, with its honesty flags (``limited``, ``diverged``)
    integrator: dict
    #: the scenario's scalar parameters
    params: dict

    @property
    def n(self) -> int:
        """The number of UAVs."""

    @property
    def accelerations(self) -> np.ndarray:
        """(T, n, 2) the applied accelerations ``p''_i``."""

    def speed_estimation_error(self) -> np.ndarray | None:
        """(T, n) the observer's speed error, or None without an observer."""

    def observer_stats(self, t_from: float | None = None) -> dict | None:
        """The observer's error statistics, or None without an observer."""
