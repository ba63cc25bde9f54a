"""What the speed observer measures: positions and headings, optionally with seeded noise.

Noise is white Gaussian, drawn once per measurement period and held in between (a sensor
sampled at ``period``), from a seeded generator before the compiled loop runs, so a run is
reproducible whatever integrator or step it uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import check_int, check_real

__all__ = ["MeasurementNoise"]


@dataclass(frozen=True)
class MeasurementNoise:
    """Measurement noise on each UAV's position and heading.

    Parameters
    ----------
    position_std : float
        Standard deviation of the noise on x and y, metres, ``>= 0``.
    heading_std : float
        Standard deviation of the noise on phi, radians, ``>= 0``.
    period : float
        Sensor period in seconds, ``> 0``.
    seed : int
        Seed of the generator, ``>= 0``.
    """

    position_std: float = 0.0
    heading_std: float = 0.0
    period: float = 0.01
    seed: int = 0

    def __post_init__(self):
        object.__setattr__(self, "position_std", check_real("noise.position_std", self.position_std, ge=0))
        object.__setattr__(self, "heading_std", check_real("noise.heading_std", self.heading_std, ge=0))
        object.__setattr__(self, "period", check_real("noise.period", self.period, gt=0))
        object.__setattr__(self, "seed", check_int("noise.seed", self.seed, ge=0))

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
