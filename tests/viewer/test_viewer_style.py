"""The viewer's look, read back from real recordings: a name and a distinct colour per
metric series, plots without a legend over their data, a lineage graph laid out to be
read at the default zoom (labels on, nodes apart, the best in view)."""

from __future__ import annotations

import itertools
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from rerun.chunk import RrdReader

import qdmod
from qdmod.viewer import SERIES, RerunLogger
from qdmod.viewer.blueprint import METRIC_PLOTS, plot_title
from qdmod.viewer.colours import SERIES_STYLE, lab_distance
from qdmod.viewer.lineage_graph import COLUMN, COLUMNS, HEIGHT, ROW, WIDTH, lineage_graph

#: Smallest CIE76 difference between two series of one plot (about 2.3 is just
#: noticeable; Rerun's default colours for the fitness plot were within a few units).
DISTINCT = 40.0
#: The viewer's dark background (Rerun's default theme).
BACKGROUND = (13, 16, 17)


def rows_by_entity(path: Path, store: Any = None) -> dict[str, list[dict[str, Any]]]:
    """Every row of a recording (or of its blueprint ``store``), by entity path."""
    reader = RrdReader(path)
    rows: dict[str, list[dict[str, Any]]] = defaultdict(list)
    chunks = reader.stream() if store is None else reader.stream(store=store)
    for chunk in chunks:
        rows[chunk.entity_path].extend(chunk.to_record_batch().to_pylist())
    return rows


def rgb(packed: int) -> tuple[int, int, int]:
    """The RGB of a colour as Rerun stores it (0xRRGGBBAA)."""
    return (packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    directory = tmp_path_factory.mktemp("style")
    path = directory / "run.rrd"
    log = RerunLogger(save=path, min_interval=0.0, budget=None)
    with qdmod.Optimizer("map-elites", qdmod.tasks.Arm(dof=3, resolution=8), seed=3,
                         callbacks=[log], run_dir=directory,
                         strategy_params={"batch_size": 8, "init_size": 8}) as opt:
        opt.run(64)
    log.close()
    return path


def series_styles(path: Path) -> dict[str, tuple[tuple[int, int, int], str]]:
    """(colour, name) of every metric series, from its static ``SeriesLines``."""
    styles = {}
    for entity, rows in rows_by_entity(path).items():
        for row in rows:
            if row.get("SeriesLines:colors"):
                styles[entity.removeprefix("/metrics/")] = (
                    rgb(row["SeriesLines:colors"][0]), row["SeriesLines:names"][0])
    return styles


def test_every_series_has_a_name_and_a_colour_distinct_within_its_plot(
        recording: Path) -> None:
    styles = series_styles(recording)
    assert set(styles) == set(SERIES)
    for column, (colour, name) in styles.items():
        assert (colour, name) == (SERIES_STYLE[column].rgb, SERIES_STYLE[column].name)
        assert lab_distance(colour, BACKGROUND) > DISTINCT, column
    for _, columns in METRIC_PLOTS:
        names = [styles[c][1] for c in columns]
        assert len(set(names)) == len(names)
        for a, b in itertools.combinations(columns, 2):
            assert lab_distance(styles[a][0], styles[b][0]) > DISTINCT, (a, b)


def test_colour_distance_is_perceptual() -> None:
    assert lab_distance((0, 0, 0), (255, 255, 255)) == pytest.approx(100.0, abs=0.01)
    assert lab_distance((230, 159, 0), (230, 159, 0)) == 0.0
    # two oranges that the eye barely tells apart
    assert lab_distance((230, 159, 0), (228, 157, 2)) < 2.3


def test_plots_have_no_legend_over_the_data_and_titles_name_the_series(
        recording: Path) -> None:
    (blueprint,) = RrdReader(recording).blueprints()
    rows = rows_by_entity(recording, blueprint)
    names = {row["ViewBlueprint:display_name"][0]: entity for entity, entity_rows in rows.items()
             for row in entity_rows if row.get("ViewBlueprint:class_identifier") == ["TimeSeries"]}
    assert set(names) == {plot_title(t, c) for t, c in METRIC_PLOTS}
    for title in names:
        assert len(title) < 45, title  # not cut in a quarter of a 1600-pixel window
    legends = {entity.removesuffix("/PlotLegend"): row["PlotLegend:visible"]
               for entity, entity_rows in rows.items() if entity.endswith("/PlotLegend")
               for row in entity_rows}
    assert all(legends[entity] == [False] for entity in names.values())
    title = plot_title("fitness", ("best_fitness", "batch_best_fitness", "mean_fitness"))
    assert title == "fitness: best orange, batch blue, mean pink"


def test_the_lineage_view_shows_the_layout_box(recording: Path) -> None:
    (blueprint,) = RrdReader(recording).blueprints()
    bounds = [row["VisualBounds2D:range"][0] for entity_rows in
              rows_by_entity(recording, blueprint).values() for row in entity_rows
              if row.get("VisualBounds2D:range")]
    # the arm draws no genome: the lineage has the column to itself, the box twice as tall
    assert bounds == [{"x_range": [-WIDTH / 2, WIDTH / 2],
                       "y_range": [-HEIGHT / 2, 1.5 * HEIGHT]}]
    lineage = rows_by_entity(recording)["/lineage"][-1]
    assert lineage["GraphNodes:show_labels"] == [True]
    labels = lineage["GraphNodes:labels"]
    assert labels and all(labels) and all(label.startswith("@") for label, node in
                                          zip(labels, lineage["GraphNodes:node_ids"],
                                              strict=True) if ">" not in node)


def chain(generations: int, crossover_every: int = 0) -> tuple[pd.DataFrame, pd.DataFrame]:
    """An ancestry of ``generations`` + 1 individuals in a line (id = depth), with an
    extra second parent every ``crossover_every`` generations."""
    ids = list(range(generations + 1))
    nodes = pd.DataFrame({"id": ids, "birth": [100 * (generations - i) for i in ids],
                          "fitness": np.linspace(1.0, 0.0, len(ids)), "depth": ids})
    edges = [(i + 1, i, True, False) for i in range(generations)]
    if crossover_every:
        extra = len(ids)
        for child in range(0, generations, crossover_every):
            nodes.loc[len(nodes)] = [extra, 0, 0.5, child + 1]
            edges = [(p, c, ch, cr or c == child) for p, c, ch, cr in edges]
            edges.append((extra, child, False, True))
            extra += 1
    return nodes, pd.DataFrame(edges, columns=["parent", "child", "changed", "crossover"])


@pytest.mark.parametrize("generations,crossover_every", [(3, 0), (12, 0), (40, 0), (20, 3)])
def test_lineage_layout_is_readable_at_the_default_zoom(generations: int,
                                                        crossover_every: int) -> None:
    """Labels are always on, at one scale (nodes a label's width apart whatever the
    ancestry's size), and the best and the newest generations are inside the box."""
    nodes, edges = chain(generations, crossover_every)
    graph = lineage_graph(nodes, edges, None)
    assert graph.show_labels
    xy = graph.positions[:graph.individuals]
    everything = graph.positions
    for a, b in itertools.combinations(range(len(everything)), 2):
        dx, dy = np.abs(everything[a] - everything[b])
        assert dx >= COLUMN / 2 - 1e-9 or dy >= ROW * 0.29, (graph.node_ids[a],
                                                             graph.node_ids[b])
    root = xy[0]
    depths = nodes["depth"].to_numpy()
    assert root[0] == xy[:, 0].max()  # on the right, on the top line (y points down)
    assert (xy[depths >= COLUMNS, 1] > root[1]).all()
    inside = (np.abs(xy[:, 0]) <= WIDTH / 2) & (np.abs(xy[:, 1]) <= HEIGHT / 2)
    assert inside[depths < COLUMNS].all()  # the first line, at least, is in view
    assert (np.abs(xy[:, 0]) <= WIDTH / 2).all()  # lines wrap rather than run off
    if generations >= 2 * COLUMNS:
        assert inside.sum() >= 2 * COLUMNS  # more than one line fits the box
    assert (np.abs(everything[:, 0]) <= WIDTH / 2).all()  # edge nodes too
    where = dict(zip(graph.node_ids, everything, strict=True))
    for first, second in graph.edges:  # no edge passes over a node it does not join
        a, b = where[first], where[second]
        for node, p in where.items():
            if node not in (first, second):
                t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
                assert np.linalg.norm(a + t * (b - a) - p) > ROW / 4, (first, second, node)
