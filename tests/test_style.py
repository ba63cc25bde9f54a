"""One palette and one naming: the figures, the animation and the saved results agree."""

import numpy as np
from matplotlib.colors import to_rgb

import encircle
from encircle.outputs import paper_figures, run_panels, style
from encircle.run.result import Result


def test_names_are_the_results_agent_names():
    res = encircle.simulate(encircle.paper_scenario("A", -0.1), t_end=0.5)
    assert style.agent_names(res.n) == res.agent_names == ["uav1", "uav2", "uav3", "uav4",
                                                           "target"]
    assert Result.agent_names.fget(res)[-1] == style.TARGET_NAME


def test_uav_colours_are_distinct_and_kept_by_every_module():
    rgb = np.array([to_rgb(c) for c in style.UAV_COLORS])
    d = np.linalg.norm(rgb[:, None] - rgb[None], axis=-1) + np.eye(len(rgb))
    assert d.min() > 0.15                                  # no two UAVs look alike
    assert style.uav_color(len(style.UAV_COLORS)) == style.UAV_COLORS[0]   # cycles
    assert run_panels.uav_color is style.uav_color is paper_figures.uav_color
    assert style.agent_colors(2) == [style.UAV_COLORS[0], style.UAV_COLORS[1], "#000000"]
    # away from the tau map: no UAV colour equals a paper tau colour
    assert not set(style.UAV_COLORS) & set(style.PAPER_TAU_COLORS.values())
