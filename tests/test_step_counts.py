"""Step counts are true counts (issue 30): the fixed steps an adaptive run takes past its
``max_steps`` budget are counted, and every step's stages are in the evaluations."""

import numpy as np

import encircle
from encircle.model.integrator import RK4, Adaptive


def _stage_identity(i):
    # each attempted step evaluates 6 stages (first same as last); a run starts with one
    # evaluation and takes a fresh one at most once a step (after a cut or a projection)
    fresh = i["rhs_evaluations"] - 1 - 6 * (i["steps"] + i["rejected"])
    return 0 <= fresh <= i["steps"]


def test_limited_run_counts_its_fixed_steps():
    s = encircle.paper_scenario("A", -0.2)  # its tail integrated: the chatter's steps
    m = Adaptive(max_steps=1000, exact_tail="integrated")
    short = encircle.simulate(s, t_end=40.0, method=m).integrator
    long = encircle.simulate(s, t_end=150.0, method=m).integrator
    assert short["limited"] and long["limited"]
    # the same budget spent, then fixed steps over the rest: more rest, more steps
    assert 1000 < short["steps"] < long["steps"]
    assert _stage_identity(short) and _stage_identity(long)


def test_rk4_counts_every_step():
    s = encircle.paper_scenario("A", 0.0)
    i = encircle.simulate(s, t_end=10.0, method=RK4(dt=0.01)).integrator
    assert i["steps"] == 1000
    assert i["rhs_evaluations"] == 4 * 1000 + 1


def test_unlimited_run_stage_identity():
    i = encircle.simulate(encircle.paper_scenario("B", -0.2), t_end=30.0).integrator
    assert not i["limited"] and _stage_identity(i)
