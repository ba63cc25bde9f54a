"""Target motions: velocity and acceleration are the derivatives of position; the paper's
Cartesian reading matches its closed form; tabulation is exact at nodes."""

import numpy as np
import pytest

from encircle.model.targets import (
    Circle,
    ConstantVelocity,
    FromCallable,
    PaperManeuver,
    Recorded,
    Waypoints,
    tabulate,
)

MOTIONS = [
    PaperManeuver("cartesian"), PaperManeuver("unicycle"), ConstantVelocity((3.0, -4.0), (10.0, 5.0)),
    Circle((50.0, 0.0), 200.0, 12.0, 0.3),
    Waypoints([[0, 0], [200, 50], [400, -30], [600, 100]], speed=10.0),
    Recorded(np.linspace(0, 80, 81), np.column_stack([10 * np.linspace(0, 80, 81), 20 * np.sin(np.linspace(0, 80, 81) / 9)])),
    FromCallable(lambda t: np.column_stack([5 * t, np.cos(t / 7) * 30])),
]


@pytest.mark.parametrize("motion", MOTIONS, ids=lambda m: type(m).__name__ + getattr(m, "reading", ""))
def test_derivatives_are_consistent(motion):
    t = np.linspace(1.0, 70.0, 300)
    h = 1e-4
    p, v, a = motion.sample(t)
    pp, vp, _ = motion.sample(t + h)
    pm, vm, _ = motion.sample(t - h)
    np.testing.assert_allclose((pp - pm) / (2 * h), v, atol=2e-5 * max(1, np.abs(v).max()))
    np.testing.assert_allclose((vp - vm) / (2 * h), a, atol=2e-4 * max(1, np.abs(a).max()))


def test_paper_cartesian_closed_form():
    """reading decision 2: x = 10 t, y = 3.98 t - 31.7 sin(2 pi t / 50)."""
    t = np.linspace(0, 150, 301)
    p, v, a = PaperManeuver("cartesian").sample(t)
    np.testing.assert_allclose(p[:, 0], 10 * t)
    np.testing.assert_allclose(p[:, 1], 12.5 / np.pi * t - 312.5 / np.pi**2 * np.sin(2 * np.pi * t / 50))
    np.testing.assert_allclose(a[:, 1], 0.5 * np.sin(2 * np.pi * t / 50), atol=1e-14)
    np.testing.assert_allclose(v[0], [10.0, 0.0])
    assert 12.5 / np.pi == pytest.approx(3.98, abs=0.005) and 312.5 / np.pi**2 == pytest.approx(31.7, abs=0.05)


def test_paper_unicycle_reading_swings_456_degrees():
    t = np.linspace(0, 50, 5001)
    _, v, _ = PaperManeuver("unicycle").sample(t)
    heading = np.unwrap(np.arctan2(v[:, 1], v[:, 0]))
    assert np.degrees(heading.max() - heading.min()) == pytest.approx(456.0, abs=1.0)
    np.testing.assert_allclose(np.hypot(v[:, 0], v[:, 1]), 10.0)


def test_tabulate_is_exact_at_nodes():
    m = PaperManeuver("cartesian")
    tab = tabulate(m, 10.0, 0.005)
    t = np.arange(tab.shape[0]) * 0.005
    p, v, a = m.sample(t)
    np.testing.assert_array_equal(tab, np.concatenate([p, v, a], axis=1))
    assert t[-1] >= 10.0


@pytest.mark.parametrize("motion", [m for m in MOTIONS if m.closed_form_bounds(150.0) is not None],
                         ids=lambda m: type(m).__name__ + getattr(m, "reading", ""))
def test_closed_form_bounds_bound_the_motion(motion):
    # what check_bounds uses instead of sampling must be an upper bound of the sampled motion
    pmax, vmax, amax = motion.closed_form_bounds(150.0)
    p, v, a = motion.sample(np.linspace(0.0, 150.0, 20001))
    assert np.abs(p).max() <= pmax * (1 + 1e-9) + 1e-9
    assert np.hypot(*v.T).max() <= vmax * (1 + 1e-9) + 1e-9
    assert np.hypot(*a.T).max() <= amax * (1 + 1e-9) + 1e-9


def test_a_users_motion_gets_the_sampled_check():
    from encircle.errors import ValidationError
    from encircle.model.targets import TargetMotion

    class Sprint(TargetMotion):  # no bounds of its own: check_bounds samples it
        def __init__(self, speed):
            self.speed = speed

        def sample(self, t):
            t = np.asarray(t, dtype=float)
            p = np.stack([self.speed * t, 0 * t], -1)
            return p, np.stack([self.speed + 0 * t, 0 * t], -1), np.zeros_like(p)

    Sprint(20.0).check_bounds(150.0, 0.01)
    with pytest.raises(ValidationError) as e:
        Sprint(2e4).check_bounds(150.0, 0.01)
    assert str(e.value) == ("target = 'speed up to 2e+04 m/s' is out of range: must be a motion "
                            "with speed <= 1e+04 m/s on [0, t_end]")


def test_a_period_shorter_than_the_table_is_refused_naming_its_key():
    from encircle.errors import ValidationError

    PaperManeuver(period=0.2).check_bounds(10.0, None)  # no table: no period rule
    with pytest.raises(ValidationError) as e:
        PaperManeuver(period=0.1).check_bounds(10.0, 0.01)
    assert e.value.field == "target.period" and "20 steps of the target table (0.2 s" in str(e.value)
    PaperManeuver(period=0.1, amplitude=0.0).check_bounds(10.0, 0.01)  # a straight line
    with pytest.raises(ValidationError) as e:
        Circle(radius=1.0, speed=1e3).check_bounds(10.0, 0.01)
    assert e.value.field == "target.speed"
