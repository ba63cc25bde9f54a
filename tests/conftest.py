"""Fixtures shared by several test files."""

from __future__ import annotations

import math

import numpy as np
import pytest

import encircle
from encircle.model.formation import Formation


@pytest.fixture
def tight_lattice():
    """56 UAVs (the largest dense-path swarm) on a 40 m lattice, started at 0.3 times its
    offsets (12 m apart, closer than twice the default safety radius) 150 m north of the
    default target's start, 10 m/s, seeded random headings: ``(initial, formation)``."""
    n = 56
    form = Formation.lattice(n, 40.0)
    rng = np.random.default_rng(3)
    base = encircle.Scenario(initial=np.zeros((n, 4)) + [0, 0, 10, 0], formation=form)
    p0 = base.target.sample(np.zeros(1))[0][0]
    init = np.column_stack([p0 + 0.3 * form.offsets + [0.0, 150.0], np.full(n, 10.0),
                            rng.uniform(-math.pi, math.pi, n)])
    return init, form
