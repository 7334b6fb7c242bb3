"""The paper's figures, drawn from small real runs."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from matplotlib.colors import Normalize, to_hex
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch

import qdmod
from qdmod.analysis import ancestry_graph, ancestry_table, fit_fitness_model, load_runs
from qdmod.analysis import figures as F
from qdmod.analysis.statistics import pairwise_mannwhitney


@pytest.fixture(scope="module")
def groups(tmp_path_factory):
    root = tmp_path_factory.mktemp("figure-runs")
    dirs = []
    for strategy in ("map-elites", "ga"):
        for seed in (1, 2):
            directory = root / f"{strategy}-{seed}"
            opt = qdmod.Optimizer(strategy, qdmod.tasks.Arm(dof=3), seed=seed,
                                  run_dir=directory,
                                  strategy_params={"init_size": 60, "batch_size": 60})
            opt.run(600).save(directory)
            opt.close()
            dirs.append(directory)
    loaded = load_runs(dirs)
    yield loaded
    for runs in loaded.values():
        for run in runs:
            run.close()


@pytest.fixture(scope="module")
def table(groups):
    return ancestry_table(groups, [120, 240, 360, 480, 600])


def _saved(fig: Figure, tmp_path, name: str) -> int:
    (path,) = F.save_figure(fig, tmp_path, name, formats=("png",))
    return path.stat().st_size


FIGURES = {
    "fitness": (lambda g, t: F.fitness_over_evaluations(g), 1),
    "final": (lambda g, t: F.final_fitness(g), 1),
    "qd": (lambda g, t: F.qd_metrics_over_evaluations(g, normalize_coverage=True), 2),
    "max": (lambda g, t: F.max_fitness_heatmaps(g), 2 + 1),  # two panels + colour bar
    "mean": (lambda g, t: F.mean_fitness_heatmaps(g), 3),
    "count": (lambda g, t: F.runs_per_niche_heatmaps(g), 3),
    "ancestors": (lambda g, t: F.ancestors_and_age(t), 3),  # distinct, multiplicity, age
    "ancestry_qd": (lambda g, t: F.ancestry_qd_metrics(t), 2),
    "prediction": (lambda g, t: F.fitness_prediction(t, fit_fitness_model(t)), 2),
    "tree": (lambda g, t: F.ancestry_tree(g["ga"][0]), 3),
}


@pytest.mark.parametrize("name", list(FIGURES))
def test_every_figure_draws_and_saves(name, groups, table, tmp_path) -> None:
    make, axes = FIGURES[name]
    fig = make(groups, table)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == axes
    assert _saved(fig, tmp_path, name) > 10_000


def test_curves_have_one_line_and_band_per_strategy(groups) -> None:
    fig = F.qd_metrics_over_evaluations(groups)
    for ax in fig.axes:
        assert len(ax.lines) == 2 and len(ax.collections) == 2
        colours = {line.get_color() for line in ax.lines}
        assert colours == {F.OKABE_ITO[0], F.OKABE_ITO[1]}
    coverage = fig.axes[0].lines[0].get_ydata()
    assert np.nanmax(coverage) <= 1 and np.nanmin(coverage) >= 0
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend == ["map-elites", "ga"]


def test_niche_values_by_hand() -> None:
    space = qdmod.DescriptorSpace(("a", "b"), (0, 0), (2, 3), (2, 3))
    # Flat cell = 3 * i + j. Run r1 fills cells 0 and 4; r2 fills 0 and 5.
    archives = pd.DataFrame({"run": ["r1", "r1", "r2", "r2"], "cell": [0, 4, 0, 5],
                             "objective": [1.0, 2.0, 3.0, -1.0]})
    maximum = F.niche_values(archives, space, "max")
    assert maximum.shape == (2, 3)
    assert maximum[0, 0] == 3.0 and maximum[1, 1] == 2.0 and maximum[1, 2] == -1.0
    assert np.isnan(maximum[0, 1])
    mean = F.niche_values(archives, space, "mean")
    assert mean[0, 0] == 2.0 and mean[1, 1] == 2.0
    count = F.niche_values(archives, space, "count")
    np.testing.assert_array_equal(count, [[2, 0, 0], [0, 1, 1]])
    with pytest.raises(ValueError, match="statistic"):
        F.niche_values(archives, space, "median")


def test_final_fitness_marks_the_significant_pairs(groups) -> None:
    quiet = F.final_fitness(groups)
    assert "no significant difference" in quiet.axes[0].get_title()
    tests = pairwise_mannwhitney({"map-elites": [1, 2, 3, 4, 5], "ga": [6, 7, 8, 9, 10]})
    assert tests["significant"].all()
    marked = F.final_fitness(groups, tests=tests)
    texts = [t.get_text() for t in marked.axes[0].texts]
    assert texts == ["**"]  # p = 2/252 < 0.01
    labels = [t.get_text() for t in marked.axes[0].get_xticklabels()]
    assert labels == ["map-elites", "ga"]


def test_tree_layout_rows_are_generations(groups) -> None:
    run = groups["ga"][1]
    graph = ancestry_graph(run)
    pos = F.tree_layout(graph)
    batches = sorted(set(graph.nodes["batch"]))
    for node, batch in zip(graph.nodes["id"], graph.nodes["batch"], strict=True):
        assert pos[node][1] == -batches.index(batch)
    rows: dict[float, list[float]] = {}
    for x, y in pos.values():
        rows.setdefault(y, []).append(x)
    assert all(len(set(xs)) == len(xs) for xs in rows.values())
    assert pos[graph.root][1] == min(y for _, y in pos.values())  # the root at the bottom


def test_ancestry_tree_draws_every_edge_and_both_parents_of_a_crossover(groups) -> None:
    run = groups["ga"][0]
    individuals = run.lineage.individuals()
    child = int(individuals[individuals["operator"] == "crossover"]["id"].iloc[-1])
    graph = ancestry_graph(run, child)
    into_child = graph.edges[graph.edges["child"] == child]
    assert len(into_child) == 2 and into_child["crossover"].all()
    fig = F.ancestry_tree(run, individual=child, max_nodes=1000)
    tree, grid = fig.axes[0], fig.axes[1]
    arrows = [p for p in tree.patches if isinstance(p, FancyArrowPatch)]
    assert len(arrows) == len(graph.edges)
    colours = {to_hex(a.get_edgecolor()) for a in arrows}
    assert colours <= {F.CHANGED_COLOR.lower(), F.UNCHANGED_COLOR.lower()}
    labels = sorted(int(t.get_text()) for t in tree.texts)
    assert labels == sorted(graph.nodes["batch"].tolist())
    moves = {(a, b) for a, b, ch in zip(
        graph.edges["parent"].map(dict(zip(graph.nodes["id"], graph.nodes["cell"],
                                           strict=True))),
        graph.edges["child"].map(dict(zip(graph.nodes["id"], graph.nodes["cell"],
                                          strict=True))),
        graph.edges["changed"], strict=True) if a != b}
    assert len([p for p in grid.patches if isinstance(p, FancyArrowPatch)]) == len(moves)
    assert grid.get_xlabel() == "x" and grid.get_ylabel() == "y"


def test_strategy_styles_are_distinct_okabe_ito() -> None:
    styles = F.strategy_styles([f"s{i}" for i in range(8)])
    assert len({s["color"] for s in styles.values()}) == 8
    assert {s["color"] for s in styles.values()} == set(F.OKABE_ITO)
    assert len({s["marker"] for s in styles.values()}) == 8


def _curves(column: str, values: list[list[float]], evaluations=(1, 2, 3)) -> pd.DataFrame:
    """A per-(run, evaluations) table: run i has ``values[i]`` at every count."""
    return pd.DataFrame([{"strategy": "S", "run": f"r{i}", "evaluations": k, column: v}
                         for i, run in enumerate(values) for k, v in zip(evaluations, run,
                                                                        strict=True)]
                        ).assign(**{c: 1.0 for c in ("num_ancestors", "age",
                                                     "log10_ancestors_multiplicity",
                                                     "ancestry_coverage_reachable",
                                                     "ancestry_qd_score")
                                    if c != column})


def _band_y(ax) -> tuple[float, float]:
    """The lowest and highest y of the axes' (one) confidence band, as drawn."""
    (band,) = ax.collections
    y = np.concatenate([path.vertices[:, 1] for path in band.get_paths()])
    return float(y.min()), float(y.max())


def test_a_band_is_clipped_to_the_range_of_its_quantity() -> None:
    # 0, 0 and 3 ancestors: mean 1, 95% half-width 4.3, so the t interval starts at -3.3
    counts = _curves("num_ancestors", [[0, 0, 0], [0, 0, 0], [3, 3, 3]])
    fig = F.ancestors_and_age(counts)
    low, high = _band_y(fig.axes[0])
    assert low == 0.0
    assert high == pytest.approx(1 + 4.302653, rel=1e-6)  # t(0.975, 2 df) * sqrt(3)/sqrt(3)
    # a coverage is at most 1
    coverage = _curves("ancestry_coverage_reachable", [[0.9] * 3, [1.0] * 3, [1.0] * 3])
    assert _band_y(F.ancestry_qd_metrics(coverage).axes[0])[1] == 1.0


def test_a_distance_band_does_not_go_below_zero() -> None:
    # best fitness (m) 0, 0.05 and 0.6: 0.217 ± 0.84, drawn from 0
    rows = _curves("max_fitness", [[0.0, 0.0, 0.0], [0.05, 0.05, 0.05], [0.6, 0.6, 0.6]])
    rows["ancestry_coverage_reachable"] = [0.1, 0.2, 0.3, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8]
    rows["ancestry_qd_score"] = [1.0, 2.0, 2.5, 1.5, 2.0, 3.0, 4.0, 5.0, 7.0]
    model = fit_fitness_model(rows)
    low, _ = _band_y(F.fitness_prediction(rows, model, floor=0.0).axes[0])
    assert low == 0.0
    unclipped, _ = _band_y(F.fitness_prediction(rows, model).axes[0])
    assert unclipped < -0.5


def test_the_fitness_floor_is_the_tasks_qd_offset(groups) -> None:
    assert F.fitness_floor(groups) == pytest.approx(-(np.pi**2))  # the arm's offset
    assert F.fitness_floor({}) == -np.inf


def _integers_in_view(ticks: np.ndarray, limits: tuple[float, float]) -> bool:
    shown = ticks[(ticks >= min(limits)) & (ticks <= max(limits))]
    return len(shown) > 0 and bool(np.all(shown == np.round(shown)))


def test_axes_of_counts_get_integer_ticks() -> None:
    fig = F.ancestors_and_age(_curves("num_ancestors", [[1, 2, 3], [2, 3, 4]]))
    fig.canvas.draw()
    for ax in fig.axes:
        assert _integers_in_view(ax.get_xticks(), ax.get_xlim())  # evaluations 1 to 3
    # a grid of module counts: 1 to 3 rect modules, 0 to 2 servo modules
    space = qdmod.DescriptorSpace(("rect_modules", "servo_modules"), (0.5, -0.5),
                                  (3.5, 2.5), (3, 3))
    grid = Figure()
    ax = grid.subplots()
    F._draw_grid(ax, np.arange(9.0).reshape(3, 3), space, "viridis", Normalize(0, 8))
    grid.canvas.draw()
    assert _integers_in_view(ax.get_xticks(), ax.get_xlim())
    assert _integers_in_view(ax.get_yticks(), ax.get_ylim())
    # a continuous descriptor keeps its fractional ticks
    smooth = qdmod.DescriptorSpace(("x", "y"), (0.0, 0.0), (1.0, 1.0), (4, 4))
    ax = Figure().subplots()
    F._draw_grid(ax, np.zeros((4, 4)), smooth, "viridis", Normalize(0, 1))
    ax.figure.canvas.draw()
    assert not _integers_in_view(ax.get_xticks(), ax.get_xlim())
