"""What the speed observer measures: positions and headings, optionally with seeded noise.

Noise is white Gaussian, drawn once per measurement period and held in between (a sensor
sampled at ``period``), from a seeded generator before the compiled loop runs, so a run is
reproducible whatever integrator or step it uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from encircle.model.limits import MAX_T_END, NOISE_HEADING_MAX, NOISE_POSITION_MAX, SEED_MAX
from encircle.model.parameters import Component, param

__all__ = ["MeasurementNoise"]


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

    @property
    def active(self) -> bool:
        return self.position_std > 0 or self.heading_std > 0

    def table(self, n: int, t_end: float) -> np.ndarray:
        """Noise samples ``(K, n, 3)`` (x, y, phi) for ``t = k * period``, ``k = 0..K-1``."""
        K = int(np.ceil(t_end / self.period)) + 2
        if not self.active:
            return np.zeros((1, n, 3))
        rng = np.random.default_rng(self.seed)
        z = rng.standard_normal((K, n, 3))
        z[..., :2] *= self.position_std
        z[..., 2] *= self.heading_std
        return z
