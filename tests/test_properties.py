"""Property tests over random valid scenarios: no NaN, speeds within bounds, whatever the
graph does (links lost, groups cut off, UAVs isolated)."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from encircle import Controller, Formation, Graph, Scenario, UAVModel, simulate
from encircle.model.targets import Circle, ConstantVelocity, PaperManeuver

targets = st.sampled_from([PaperManeuver(), PaperManeuver("unicycle"), ConstantVelocity((8.0, 3.0)),
                           Circle(radius=250.0, speed=9.0)])


@st.composite
def scenarios(draw):
    n = draw(st.integers(1, 6))
    vmin = draw(st.floats(1.0, 8.0))
    vmax = vmin + draw(st.floats(2.0, 30.0))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    spread = draw(st.floats(20.0, 800.0))
    init = np.column_stack([rng.uniform(-spread, spread, (n, 2)), rng.uniform(vmin, vmax, n),
                            rng.uniform(-np.pi, np.pi, n)])
    return Scenario(
        initial=init,
        formation=Formation(n, draw(st.floats(10.0, 300.0))),
        target=draw(targets),
        graph=Graph(draw(st.floats(50.0, 1000.0)), draw(st.floats(0.0, 15.0))),
        controller=Controller(tau=draw(st.floats(-0.45, 0.45)), k1=draw(st.floats(0.1, 3.0)),
                              k2=draw(st.floats(0.1, 3.0)),
                              neighbour_accel=draw(st.sampled_from(["exact", "previous", "target"]))),
        uav=UAVModel(vmin, vmax),
    )


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios(), st.sampled_from(["adaptive", "rk4"]))
def test_no_nan_and_speeds_in_bounds(s, method):
    r = simulate(s, t_end=20.0, method=method, t_sample=0.5)
    assert np.all(np.isfinite(r.positions)) and np.all(np.isfinite(r.inputs))
    assert np.all(np.isfinite(r.lambda2))
    v = r.speeds[:, :-1]
    assert v.min() >= s.uav.v_min and v.max() <= s.uav.v_max
