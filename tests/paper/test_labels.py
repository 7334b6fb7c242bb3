"""Labels of the suite's tables and figures: the surrogate's fitness has no unit."""

from __future__ import annotations

import numpy as np
import pandas as pd

from qdmod.analysis.report import markdown_table, summary_table
from qdmod.paper.figures import RobotPanel, best_robots, sweep_grid
from qdmod.paper.plan import SURROGATE_TASK, plan
from qdmod.paper.report import fitness_label, is_surrogate, summary_metrics
from qdmod.paper.scales import SCALES

SMOKE = SCALES["smoke"]
ROBOT = plan(SMOKE, ("performance", "sweep"))
SURROGATE = plan(SMOKE, ("performance", "sweep"), SURROGATE_TASK)


def _runs() -> pd.DataFrame:
    return pd.DataFrame({"strategy": ["SOFO", "SOFO", "QDSA", "QDSA"],
                         "best_fitness": [1.0, 2.0, 3.0, 4.0],
                         "coverage_reachable": [0.1, 0.2, 0.3, 0.4],
                         "qd_score": [5.0, 6.0, 7.0, 8.0]})


def test_a_surrogate_table_says_surrogate_fitness_without_a_unit() -> None:
    assert is_surrogate(SURROGATE) and not is_surrogate(ROBOT)
    metrics = {k: v for k, v in summary_metrics(SURROGATE).items() if k in _runs()}
    header = markdown_table(summary_table(_runs(), metrics, ["SOFO", "QDSA"])).splitlines()[0]
    assert "best surrogate fitness" in header
    assert "(m)" not in header and " m " not in header
    physics = {k: v for k, v in summary_metrics(ROBOT).items() if k in _runs()}
    assert "best fitness (m)" in markdown_table(
        summary_table(_runs(), physics, ["SOFO", "QDSA"])).splitlines()[0]
    assert fitness_label(SURROGATE, "mean final best fitness") == \
        "mean final best surrogate fitness"
    assert fitness_label(ROBOT, "mean best fitness") == "mean best fitness (m)"


def test_a_surrogate_robots_caption_says_surrogate_fitness() -> None:
    image = np.zeros((8, 8, 3), np.uint8)
    panels = [RobotPanel("QDSA", "r3", 1.2345, {"rect_modules": 2.0}, image,
                         surrogate=True),
              RobotPanel("SOFO", "r1", 0.5, {"rect_modules": 1.0}, image)]
    fig = best_robots(panels, ["SOFO", "QDSA"])
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titles == ["r1: 0.500 m\nrect modules 1", "r3: surrogate fitness 1.234\nrect modules 2"]


def test_a_checked_robots_caption_gives_its_median_and_verdict() -> None:
    image = np.zeros((8, 8, 3), np.uint8)
    lucky = RobotPanel("SOFO", "r2", 2.0006, {"rect_modules": 8.0}, image, median=1.2297,
                       verdict="lucky start")
    assert lucky.caption == "r2: 2.001 m, median 1.230, lucky start"
    assert RobotPanel("SOFO", "r2", 2.0006, {}, image, verdict="walks").caption == \
        "r2: 2.001 m, walks"
    assert RobotPanel("QDSA", "r0", 0.5, {}, image, median=0.25,
                      surrogate=True).caption == "r0: surrogate fitness 0.500, median 0.250"


def test_the_sweep_grid_takes_its_fitness_label() -> None:
    sweep = pd.DataFrame({"strategy": "QDSA", "p_morph": [0.1, 0.1, 0.4, 0.4],
                          "sigma": [0.01, 0.05, 0.01, 0.05], "best_fitness": [1, 2, 3, 4.0]})
    fig = sweep_grid(sweep, ["QDSA"], label=fitness_label(SURROGATE, "mean final best fitness"))
    assert fig.axes[-1].get_ylabel() == "mean final best surrogate fitness"
