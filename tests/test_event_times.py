"""Fault event times in ``Result.events`` are the times the engine applied the faults
(issue 30): the fixed-step method strikes at the first step start at or after a fault's
time, the adaptive method ends a step at it. Oracle: the trajectories themselves (a fault
struck at 20.01 s gives the same run, bit for bit, whether it was set for 20.005 s or for
20.01 s)."""

import numpy as np
import pytest

import encircle
from encircle.engine.rk4 import step_instants
from encircle.model.faults import Fault, Faults


def _with_fault(t, kind="stuck"):
    s = encircle.paper_scenario("A", -0.1)
    return s.replace(faults=Faults(faults=(Fault(uav=2, t=t, kind=kind),)))


def _fault_times(r):
    return [e["time"] for e in r.events if e["event"] == "fault"]


@pytest.mark.parametrize("kind", ["stuck", "drop"])
def test_rk4_reports_the_step_it_struck_at(kind):
    a = encircle.simulate(_with_fault(20.005, kind), t_end=25.0, method="rk4", dt=0.01)
    b = encircle.simulate(_with_fault(20.01, kind), t_end=25.0, method="rk4", dt=0.01)
    assert np.array_equal(a.positions, b.positions)  # the engine struck both at 20.01 s
    assert _fault_times(a) == _fault_times(b) == [2001 * 0.01]
    c = encircle.simulate(_with_fault(20.0, kind), t_end=25.0, method="rk4", dt=0.01)
    assert not np.array_equal(a.positions, c.positions)  # ... and not at 20.00 s
    assert _fault_times(c) == [20.0]


def test_adaptive_strikes_at_the_fault_time():
    a = encircle.simulate(_with_fault(20.005), t_end=25.0)
    b = encircle.simulate(_with_fault(20.01), t_end=25.0)
    assert not np.array_equal(a.positions, b.positions)
    assert _fault_times(a) == [20.005]


def test_step_instants():
    assert step_instants([0.0, 0.004, 0.01, 0.0100000000001, 20.005, 20.0], 0.01, 30.0) == [
        0.0, 0.01, 0.01, 0.01, 2001 * 0.01, 2000 * 0.01]
    assert step_instants([29.995], 0.01, 29.999) == [29.999]  # the last step start
