"""The numbers the documentation gives for decentralised information at scale
(``docs/howto/large-swarms.md``, "what exact assumes", and ``docs/model.md``), recomputed:
each test computes a number the way the page says it was obtained and finds it on the page
as printed.

* At ``tau = 0`` the exact solve gives each UAV ``p''_t - k1 e_i - k2 e_i'``: a UAV flies as
  it would alone with the target. The test checks that identity on a 64-UAV lattice (the
  swarm's run against each UAV's run alone), then takes the time to formation of 4096 UAVs
  from their runs alone, a batch of one-UAV runs that costs seconds where the swarm's own
  run costs minutes (measured once: the same 6.5 s).
* ``1 - rho(D^-1 A)`` of the lattices at their formation, by a sparse eigensolver, its
  power law in n, and ``rho`` of the polygons of ``benchmarks/study_rounds.py``.
"""

from pathlib import Path

import numpy as np
import pytest

import encircle
from encircle.measure.metrics import convergence_time
from encircle.outputs.report.beyond import jacobi_radius, lattice_scenario

DOCS = Path(__file__).resolve().parents[1] / "docs"
SWARMS = DOCS / "howto" / "large-swarms.md"
MODEL = DOCS / "model.md"
RUN = dict(t_end=20.0, t_sample=0.25, rtol=1e-6, atol=1e-6)  # the report's lattice runs


def _page(path: Path) -> str:
    return " ".join(path.read_text(encoding="utf-8").split())


def _sci(x: float) -> str:
    """``1.4e-2``: two digits, the exponent as a reader writes it."""
    m, e = f"{x:.1e}".split("e")
    return f"{m}e{int(e)}"


def _alone(s):
    """Each UAV of ``s`` with the target only (its link heard at any range)."""
    g = encircle.Graph(R=s.graph.R, sigma=s.graph.sigma, target_link="broadcast")
    return [encircle.Scenario(initial=s.initial[i:i + 1], target=s.target, graph=g,
                              formation=encircle.Formation(1, offsets=s.formation.offsets[i:i + 1]),
                              controller=s.controller, uav=s.uav) for i in range(s.n)]


def _errors_alone(s):
    runs = encircle.simulate_many(_alone(s), **RUN)
    return runs[0].t, np.column_stack([r.formation_error[:, 0] for r in runs])


def test_at_tau_0_the_exact_solve_flies_each_uav_as_if_alone_with_the_target():
    s = lattice_scenario(64).replace(tau=0.0)
    swarm = encircle.simulate(s, **RUN)
    t, alone = _errors_alone(s)
    assert np.array_equal(swarm.t, t)
    assert np.abs(swarm.formation_error - alone).max() < 1e-2  # measured 7.5e-4 m
    assert convergence_time(t, swarm.formation_error, 1.0) == convergence_time(t, alone, 1.0)
    # not so under a decentralised mode: there the graph matters
    prev = encircle.simulate(s.replace(neighbour_accel="rounds", rounds=2), **RUN)
    assert np.abs(prev.formation_error - alone).max() > 1.0


def test_time_to_formation_at_tau_0_as_the_pages_give_it():
    times = {}
    for n in (64, 4096):
        t, err = _errors_alone(lattice_scenario(n).replace(tau=0.0))
        times[n] = convergence_time(t, err, 1.0)
    swarms, model = _page(SWARMS), _page(MODEL)
    assert f"{times[64]:g} s at 64 UAVs and {times[4096]:g} s at 4096" in swarms, times
    assert f"{times[64]:g} s at 64 UAVs, {times[4096]:g} s at 4096" in model, times
    assert times[4096] - times[64] < 0.5 * times[64]  # "hardly grows": 4.75 -> 6.5 s


def _sparse_rho(offsets, R, sigma) -> float:
    """``rho(D^-1 A)`` at the formation (target at the origin), as
    :func:`~encircle.outputs.report.beyond.jacobi_radius` defines it, from the symmetric
    ``D^-1/2 A D^-1/2`` (the same eigenvalues) on the pairs within ``R``."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import eigsh
    from scipy.spatial import cKDTree

    n = offsets.shape[0]
    ij = cKDTree(offsets).query_pairs(R, output_type="ndarray")
    w = np.exp(-sigma * np.hypot(*(offsets[ij[:, 0]] - offsets[ij[:, 1]]).T) / R)
    A = sp.coo_matrix((np.r_[w, w], (np.r_[ij[:, 0], ij[:, 1]], np.r_[ij[:, 1], ij[:, 0]])),
                      shape=(n, n)).tocsr()
    r = np.hypot(*offsets.T)
    d = np.asarray(A.sum(axis=1)).ravel() + np.where(r <= R, np.exp(-sigma * r / R), 0.0)
    S = sp.diags(d ** -0.5) @ A @ sp.diags(d ** -0.5)
    return max(abs(eigsh(S, k=1, which=k, return_eigenvectors=False, tol=1e-12)[0])
               for k in ("LA", "SA"))


def test_jacobi_radius_of_the_lattices_and_polygons_as_the_page_gives_it():
    ns = [64, 128, 256, 512, 1024, 2048, 4096]
    gap = {}
    for n in ns:
        s = lattice_scenario(n)
        gap[n] = 1.0 - _sparse_rho(s.formation.offsets, s.graph.R, s.graph.sigma)
    s = lattice_scenario(64)  # the sparse eigensolver against the dense definition
    assert gap[64] == pytest.approx(1.0 - jacobi_radius(s.formation.offsets, 300.0, 10.0),
                                    rel=1e-6)
    slope = np.polyfit(np.log(ns), -np.log([gap[n] for n in ns]), 1)[0]
    page = _page(SWARMS)
    assert (f"`1 - rho` falls from {_sci(gap[64])} at 64 UAVs to {_sci(gap[4096])} at 4096"
            in page), gap
    assert f"grow like n^{slope:.2f}" in page, slope
    rho = {n: jacobi_radius(encircle.Formation.regular(n, 100.0).offsets, 300.0, 10.0)
           for n in (4, 16, 64)}
    assert (f"`rho` = {rho[4]:.2f} at n = 4, {rho[16]:.3f} at 16, {rho[64]:.3f} at 64"
            in page), rho


def test_rounds_needed_for_formation_as_the_page_gives_them():
    """The page's table of rounds needed (``benchmarks/study_rounds.py`` section 4), for the
    sizes a test can afford: the smallest power of two m whose run settles within 1 m by
    1.1 x the exact mode's time, at a 10 Hz control update; m/2 must not."""
    from encircle.outputs.report.beyond import settled_time

    kw = dict(t_end=20.0, t_sample=0.25, rtol=1e-6, atol=1e-6)
    page = _page(SWARMS)
    for n in (64, 256):
        t_ex = settled_time(encircle.simulate(
            lattice_scenario(n).replace(sample_period=0.1), **kw), 1.0)
        row = [f"{t_ex:g}"]
        for mode in ("rounds", "chebyshev"):
            m = int(page.split(f"| {n} | {t_ex:g} | ")[1].split(" |")[0 if mode == "rounds" else 1])
            for mm, want in ((m, True), (m // 2, False)):
                r = encircle.simulate(lattice_scenario(n, 0, mode, mm).replace(sample_period=0.1),
                                      **kw)
                tc = settled_time(r, 1.0)
                assert (bool(np.isfinite(tc)) and tc <= 1.1 * t_ex) == want, (n, mode, mm, tc)
            row.append(str(m))
        assert f"| {n} | " + " | ".join(row) + " |" in page, row
