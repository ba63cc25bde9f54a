"""What the UAVs measure: positions and headings, optionally with seeded noise.

Noise is white Gaussian, drawn once per measurement period and held in between (a sensor
sampled at ``period``), from a seeded generator before the compiled loop runs, so a run is
reproducible whatever integrator or step it uses.

By default (``feedback = "ideal"``) the noise reaches only the speed observer. With
``feedback = "measured"`` the control law and the messages use the measurements too: each
UAV's perceived own position and heading are the true ones plus the same table's noise at the
same sample (:func:`encircle.engine.conditions.perceive`), and the target's state as the UAVs
use it is measured: its position and velocity with their own noise, sampled every
``target_period`` and held, ``target_latency`` old
(:func:`encircle.engine.conditions.measure_target`). ``speed_std`` is the noise of the GPS
ground speed that ``controller.speed_source = "gps"`` reads, held at ``period``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from encircle.errors import ValidationError
from encircle.model.limits import (
    MAX_T_END,
    NOISE_HEADING_MAX,
    NOISE_POSITION_MAX,
    SEED_MAX,
    SPEED_MAX,
)
from encircle.model.parameters import Component, param

__all__ = ["MeasurementNoise", "FEEDBACK_MODES", "TABLE_COLUMNS"]

#: what the control law and the messages use: the true states ("ideal", the paper's), or the
#: measurements (positions and headings with the noise, the target measured)
FEEDBACK_MODES = ("ideal", "measured")
#: columns of the extended noise table (:meth:`MeasurementNoise.table` with ``measured``):
#: UAV rows ``[x, y, phi, speed]``, the target's row ``n`` ``[x, y, vx, vy]``
TABLE_COLUMNS = 4


@dataclass(frozen=True)
class MeasurementNoise(Component):
    """Measurement noise on each UAV's position and heading.

    Parameters
    ----------
    position_std : float
        Standard deviation of the noise on x and y, metres, ``>= 0`` and ``<= 1e4``.
    heading_std : float
        Standard deviation of the noise on phi, radians, ``>= 0`` and ``<= 100``.
    period : float
        Sensor period in seconds, ``> 0`` and ``<= 1e5`` (the table's ``t_end / period``
        rows per UAV are bounded by :func:`~encircle.model.limits.check_run`).
    seed : int
        Seed of the generator, ``>= 0`` and ``<= 2**31 - 1``.
    feedback : str
        ``"ideal"`` (the noise reaches only the observer) or ``"measured"`` (the control law
        and the messages use the measured positions and headings and the measured target;
        turns on the real-conditions law).
    speed_std : float
        Noise of the GPS ground speed (``controller.speed_source = "gps"``), m/s, ``>= 0``.
    target_position_std, target_velocity_std : float
        Noise on the target's measured position (m) and velocity (m/s), ``>= 0`` (with
        ``feedback = "measured"``).
    target_period : float or None
        The target's measurement period, s: its state is sampled every ``target_period`` and
        held (``None``: measured continuously, its noise drawn at ``period``).
    target_latency : float
        Age of the target's measurement, s, ``>= 0``.
    """

    section = "noise"
    position_std: float = param(0.0, unit="m", ge=0, le=NOISE_POSITION_MAX,
                                doc="noise on measured x and y")
    heading_std: float = param(0.0, unit="rad", ge=0, le=NOISE_HEADING_MAX,
                               doc="noise on measured phi")
    # a period beyond the longest horizon (MAX_T_END) means nothing for a run; the table's
    # rows, t_end / period x UAVs, are bounded by check_run
    period: float = param(0.01, unit="s", gt=0, le=MAX_T_END, engine="NOISE_PERIOD",
                          doc="sensor period")
    seed: int = param(0, "int", ge=0, le=SEED_MAX, doc="seed of the noise generator")
    feedback: str = param("ideal", "choice", choices=FEEDBACK_MODES, engine="FEEDBACK",
                          doc="what the law and the messages use: the true states, or the "
                              "measured ones (and a measured target)")
    speed_std: float = param(0.0, unit="m/s", ge=0, le=SPEED_MAX,
                             doc="noise on the GPS ground speed (speed_source = 'gps')")
    target_position_std: float = param(0.0, unit="m", ge=0, le=NOISE_POSITION_MAX,
                                       doc="noise on the target's measured position")
    target_velocity_std: float = param(0.0, unit="m/s", ge=0, le=SPEED_MAX,
                                       doc="noise on the target's measured velocity")
    target_period: float | None = param(None, unit="s", gt=0, le=MAX_T_END, optional=True,
                                        engine="TGT_PERIOD",
                                        doc="the target's measurement period (sample and "
                                            "hold); omitted: continuous")
    target_latency: float = param(0.0, unit="s", ge=0, le=MAX_T_END, engine="TGT_LATENCY",
                                  doc="age of the target's measurement")

    def _check(self) -> None:
        if self.feedback == "ideal":
            for name in ("target_position_std", "target_velocity_std", "target_latency"):
                if getattr(self, name) != 0:
                    raise ValidationError(f"noise.{name}", getattr(self, name),
                                          "0 unless noise.feedback = 'measured' (the target "
                                          "is otherwise known exactly)")
            if self.target_period is not None:
                raise ValidationError("noise.target_period", self.target_period,
                                      "omitted unless noise.feedback = 'measured'")

    @property
    def measured(self) -> bool:
        """True when the control law and the messages use the measurements."""
        return self.feedback == "measured"

    @property
    def active(self) -> bool:
        return self.position_std > 0 or self.heading_std > 0

    def table(self, n: int, t_end: float, measured: bool = False) -> np.ndarray:
        """Noise samples ``(K, n, 3)`` (x, y, phi) for ``t = k * period``, ``k = 0..K-1``.

        ``measured`` (the law uses measurements, or the GPS speed): the extended table ``(K',
        n + 1, 4)``, UAV rows ``[x, y, phi, speed]`` at ``t = k * period`` and the target's
        row ``n`` ``[x, y, vx, vy]`` at its ``k``-th sample (``target_period``, or ``period``
        when measured continuously). The ``(x, y, phi)`` draws come first from the generator,
        as without ``measured``, so the observer's noise is the same either way; the speed
        and the target's draws follow."""
        K = int(np.ceil(t_end / self.period)) + 2
        if not measured:
            if not self.active:
                return np.zeros((1, n, 3))
            rng = np.random.default_rng(self.seed)
            z = rng.standard_normal((K, n, 3))
            z[..., :2] *= self.position_std
            z[..., 2] *= self.heading_std
            return z
        pt = self.target_period if self.target_period is not None else self.period
        Kt = int(np.ceil(t_end / pt)) + 2
        stds = (self.position_std, self.heading_std, self.speed_std, self.target_position_std,
                self.target_velocity_std)
        if not any(s > 0 for s in stds):
            return np.zeros((1, n + 1, TABLE_COLUMNS))
        out = np.zeros((max(K, Kt), n + 1, TABLE_COLUMNS))
        rng = np.random.default_rng(self.seed)
        z = rng.standard_normal((K, n, 3))
        out[:K, :n, :2] = z[..., :2] * self.position_std
        out[:K, :n, 2] = z[..., 2] * self.heading_std
        out[:K, :n, 3] = rng.standard_normal((K, n)) * self.speed_std
        zt = rng.standard_normal((Kt, 4))
        out[:Kt, n, :2] = zt[:, :2] * self.target_position_std
        out[:Kt, n, 2:] = zt[:, 2:] * self.target_velocity_std
        return out
