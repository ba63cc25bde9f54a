"""A law enters the engine as the addresses of its compiled callbacks
(``encircle.numerics.callbacks``): one engine for every law, a new law compiles alone, and a law
outside the package recompiles when its file changes."""

import subprocess
import sys
import textwrap
import uuid

import numpy as np
import pytest
from numba import njit

import encircle
from encircle.engine import batch
from encircle.numerics.callbacks import LawCode, call_one
from encircle.model.registry import LAWS


@njit(cache=False)
def _one_by_one(law, D, lp):
    out = np.empty((D.shape[0], 2))
    for k in range(D.shape[0]):
        out[k, 0], out[k, 1] = call_one(law, D[k, 0], D[k, 1], D[k, 2], D[k, 3], lp)
    return out


@pytest.mark.parametrize("name", sorted(LAWS))
def test_the_one_pair_callback_is_the_pair_term(name):
    # (the block callback: tests/test_vecmath.py)
    law = LAWS[name]()
    D = np.random.default_rng(7).normal(0, 30, (11, 4))
    assert np.array_equal(_one_by_one(law.code(), D, law.pack()),
                          law.pair_term(D[:, :2], D[:, 2:]))


def test_the_engine_is_compiled_once_for_every_law():
    s = encircle.paper_scenario("A", -0.1)
    encircle.simulate(s, t_end=1.0)
    before = list(batch._dopri_runs.signatures)
    for name in LAWS:
        encircle.simulate(s.replace(law=name), t_end=1.0)
    assert batch._dopri_runs.signatures == before  # no law added a specialisation
    assert {sig[3] for sig in before} == {LawCode}


_LAW = """
# {token}
from dataclasses import dataclass
from typing import ClassVar
import numpy as np
from numba import njit
from encircle.model.laws.base import ControlLaw
from encircle.model.parameters import param

@njit(inline="always")
def _pair(dpx, dpy, dvx, dvy, lp):
    return {gain} * lp[0] * dpx + dvx, {gain} * lp[0] * dpy + dvy

@dataclass(frozen=True)
class Mine(ControlLaw):
    law: ClassVar[str] = "mine"
    pair: ClassVar[object] = _pair
    k: float = param(1.0, gt=0, doc="gain")

    def pack(self):
        return np.array([self.k])
"""

_RUN = """
import numpy as np, encircle
from numba import njit
from encircle.numerics.callbacks import call_one
from encircle.model.laws.base import _CODE
from mine import Mine

@njit
def f(law, lp):
    return call_one(law, 2.0, 0.0, 0.5, 0.0, lp)

law = Mine(k=1.5)
fx = f(law.code(), law.pack())[0]
hits = sum(cb.cache_hits for cb in _CODE[Mine][0])
r = encircle.simulate(encircle.paper_scenario("A", 0.0).replace(controller=law), t_end=2.0)
print(fx, hits, np.isfinite(r.positions).all())
"""


def test_a_law_outside_the_package_is_cached_and_recompiles_when_edited(tmp_path):
    def run():
        out = subprocess.run([sys.executable, "-c", _RUN], cwd=tmp_path, check=True,
                             capture_output=True, text=True).stdout.split()
        return float(out[0]), int(out[1]), out[2]

    token = uuid.uuid4().hex  # a file no earlier session cached
    (tmp_path / "mine.py").write_text(textwrap.dedent(_LAW.format(gain="1.0", token=token)))
    fx, _, ok = run()
    assert fx == 1.5 * 2.0 + 0.5 and ok == "True"
    assert run()[1] == 2  # the next process loads both callbacks from the cache
    (tmp_path / "mine.py").write_text(textwrap.dedent(_LAW.format(gain="2.0", token=token)))
    fx, hits, _ = run()
    assert fx == 2.0 * 1.5 * 2.0 + 0.5  # the edit is seen: not the cached old code
    assert hits == 0


def test_warmup_all_paths_take_the_paths_they_name():
    from encircle.engine import swarm
    from encircle.warmup import PATHS

    cond, big = PATHS["conditions"](), PATHS["swarm"]()
    assert cond.conditioned and not swarm.use_sparse(cond.n)
    assert not big.conditioned and swarm.use_sparse(big.n)
