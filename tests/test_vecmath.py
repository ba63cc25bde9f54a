"""Pair terms a block at a time (engine.pairs) and the vector powers under them
(engine.vecmath): against numpy and against the law's own one-pair term."""

import os
import subprocess
import sys

import numpy as np
import pytest
from numba import njit

from encircle.numerics import vecmath
from encircle.numerics.callbacks import call_block
from encircle.numerics.pairs import BLOCKS, DP, DV, F, pad
from encircle.numerics.vecmath import spow, vdecay
from encircle.model.graph import weights
from encircle.model.registry import LAWS


@njit(cache=False)
def _spow(x, a):
    n = x.shape[0]
    cnt = ((n + 7) // 8) * 8
    buf = np.ones(2 * cnt)
    buf[:n] = x
    spow(buf, 0, cnt, cnt, a)
    return buf[cnt:cnt + n]


def _sig(x, a):
    return np.sign(x) * np.abs(x) ** a


def _bound(x, a, ref):
    """What :func:`spow` may be off from the correctly rounded power: ``exp(a log|x|)`` with
    libmvec's log and exp (each within 4 ulp), so the log's error grows with
    ``|a log|x||``; 2 ulp of slack for numpy's own power, and one subnormal's spacing."""
    with np.errstate(divide="ignore"):
        big = np.abs(a * np.log(np.abs(x)))
    return (9 * big + 10) * 2.0**-53 * np.abs(ref) + 5e-324


@pytest.mark.parametrize("a", [0.2, 0.6, 0.75, 1.4, 3.0])
def test_signed_powers_match_numpy(a):
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.normal(0, 100, 61), 10.0 ** rng.uniform(-200, 30, 40),
                        -(10.0 ** rng.uniform(-200, 30, 40)), [0.0, -0.0, 1e-310, -5e-320]])
    got, ref = _spow(x, a), _sig(x, a)
    nz = ref != 0
    assert np.all(np.abs(got[nz] - ref[nz]) <= _bound(x[nz], a, ref[nz]))
    # in the engine's range (|x| from 1e-12 to 1e4, a from 0 to 2) that is 1e-14 at worst
    small = nz & (np.abs(x) > 1e-12) & (np.abs(x) < 1e4)
    assert np.all(np.abs(got[small] - ref[small]) <= (1e-14 if a <= 2 else 3e-14) * np.abs(ref[small]))
    assert np.all(np.abs(got[~nz]) <= 1e-300) and np.all(np.isfinite(got))
    assert np.array_equal(np.signbit(got[x != 0]), np.signbit(x[x != 0]))


def test_signed_powers_of_nan_are_nan():
    x = np.array([np.nan, 2.0, -np.nan, -3.0, 0.0, np.inf, -np.inf, 1.0])
    got = _spow(x, 0.6)
    assert np.isnan(got[[0, 2]]).all()
    np.testing.assert_allclose(got[[1, 3, 4, 7]], _sig(x[[1, 3, 4, 7]], 0.6), rtol=2e-15)
    assert got[5] == np.inf and got[6] == -np.inf


@njit(cache=False)
def _decay(x, R, sigma):
    n = x.shape[0]
    cnt = ((n + 7) // 8) * 8
    buf = np.zeros(2 * cnt)
    buf[:n] = x
    vdecay(buf, 0, cnt, cnt, R, sigma)
    return buf[cnt:cnt + n]


@pytest.mark.parametrize("sigma", [0.0, 1.0, 10.0])
def test_edge_weight_exponentials_match_the_adjacency(sigma):
    # distances of random agents: graph.weights (numpy) is the reference; at R exactly, in
    # range; beyond and NaN, 0
    rng = np.random.default_rng(4)
    p = rng.uniform(-400, 400, (9, 2))
    ref = weights(p, 300.0, sigma)[np.triu_indices(9, 1)]
    d = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))[np.triu_indices(9, 1)]
    got = _decay(np.r_[d, 300.0, 300.0 + 1e-9, np.nan], 300.0, sigma)
    np.testing.assert_allclose(got[:-2], np.r_[ref, np.exp(-sigma)], rtol=1e-15, atol=0)
    assert got[-2] == 0.0 and got[-1] == 0.0


def test_power_one_is_exact():
    x = np.random.default_rng(2).normal(0, 1e3, 37)
    assert np.array_equal(_spow(x, 1.0), x)


def test_scalar_fallback_agrees():
    # ENCIRCLE_VECMATH=0: the scalar loop, compiled in its own cache folder
    code = "\n".join([
        "import numpy as np", "from numba import njit", "from encircle.numerics import vecmath",
        "@njit", "def f(buf, a):", "    vecmath.spow(buf, 0, 32, 32, a)",
        "x = np.random.default_rng(3).normal(0, 50, 32)", "buf = np.concatenate([x, x])",
        "f(buf, 0.6)", "print(vecmath.KEY, float(np.abs(buf[32:] - np.sign(x) * np.abs(x) ** 0.6).max()))"])
    env = dict(os.environ, ENCIRCLE_VECMATH="0")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout.split()
    assert out[0] == "scalar" and float(out[1]) == 0.0


@njit(cache=False)
def _block(law, D, lp):
    m = D.shape[0]
    S = pad(2 * m)
    P = np.ones(BLOCKS * S)
    for k in range(m):
        P[DP * S + 2 * k], P[DP * S + 2 * k + 1] = D[k, 0], D[k, 1]
        P[DV * S + 2 * k], P[DV * S + 2 * k + 1] = D[k, 2], D[k, 3]
    call_block(law, P, S, m, lp)
    out = np.empty((m, 2))
    for k in range(m):
        out[k, 0], out[k, 1] = P[F * S + 2 * k], P[F * S + 2 * k + 1]
    return out


@pytest.mark.parametrize("name", sorted(LAWS))
@pytest.mark.parametrize("tau", [-0.3, 0.0, 0.4])
def test_block_equals_the_one_pair_term(name, tau):
    law = LAWS[name](tau=tau) if name == "fractional" else LAWS[name]()
    rng = np.random.default_rng(4)
    D = np.column_stack([rng.normal(0, 100, (13, 2)), rng.normal(0, 10, (13, 2))])
    D[3] = 0.0
    got = _block(law.code(), D, law.pack())
    ref = law.pair_term(D[:, :2], D[:, 2:])
    np.testing.assert_allclose(got, ref, rtol=1e-14, atol=1e-300)
    if tau == 0.0 or name != "fractional":
        assert np.array_equal(got, ref)  # no vector power involved: bit for bit


def test_fractional_law_has_a_block_and_the_machine_is_reported():
    assert LAWS["fractional"].pairs is not None
    assert vecmath.KEY in ("scalar", "libmvec-4", "libmvec-8")

