"""The paper's figures, one function each, from runs grouped by strategy.

Every function returns a :class:`matplotlib.figure.Figure` built without pyplot (no
global state, no GUI backend: ``fig.savefig`` renders PNG with Agg and PDF with the
PDF backend; in a notebook the figure displays as usual). Strategies get colours of
the Okabe-Ito palette, safe for colour-blind readers, plus a marker each; grids use
viridis (fitness) and cividis (counts).

A band over runs is the mean's 95% t interval clipped to the quantity's range
(:data:`QUANTITY_RANGES`; a fitness to its task's floor, :func:`fitness_floor`): a
distance, a count or a QD-score is not negative and a coverage is at most 1. The true
mean lies in that range, so clipping never takes it out of the interval (the band still
covers it at least 95% of the time); it only drops values the quantity cannot have.
Axes of counts (evaluations, descriptors that count modules) get integer ticks.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Literal, cast

import numpy as np
import pandas as pd

from qdmod.optional import optional_import

with optional_import("matplotlib", extra="analysis",
                     purpose="qdmod.analysis (figures and reports)"):
    from matplotlib import colormaps, patheffects
    from matplotlib.axes import Axes
    from matplotlib.axis import XAxis, YAxis
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Colormap, ListedColormap, Normalize
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import FancyArrowPatch
    from matplotlib.ticker import MaxNLocator

from qdmod.analysis.runs import (
    AncestryGraph,
    Run,
    ancestry_graph,
    archive_table,
    curve_matrix,
    descriptor_space,
    final_table,
)
from qdmod.analysis.statistics import FitnessModel, mean_ci, pairwise_mannwhitney
from qdmod.descriptor_space import DescriptorSpace
from qdmod.representation import Representation

#: The Okabe-Ito palette, ordered so that the first colours read well as lines.
OKABE_ITO = ("#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9",
             "#000000", "#F0E442")
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
#: Edge colours of the ancestry tree: a changed body (Okabe-Ito green) or not.
CHANGED_COLOR, UNCHANGED_COLOR = "#009E73", "#000000"
_FITNESS_CMAP, _COUNT_CMAP = "viridis", "cividis"
_EMPTY_COLOR, _UNREACHABLE_COLOR = "#FFFFFF", "#D9D9D9"

#: Runs grouped by strategy, as :func:`~qdmod.analysis.runs.load_runs` returns them.
Groups = Mapping[str, Sequence[Run]]
#: An interval of values, ``(low, high)``; either end may be infinite.
Bounds = tuple[float, float]
UNBOUNDED: Bounds = (-np.inf, np.inf)
#: The values each quantity can take, by its column name (its band is clipped to them):
#: coverages are fractions, counts and QD-scores (sums of ``fitness - offset`` with the
#: offset below any fitness) are not negative. The fitness's range depends on the task
#: (:func:`fitness_floor`).
QUANTITY_RANGES: dict[str, Bounds] = {
    "coverage": (0.0, 1.0),
    "coverage_reachable": (0.0, 1.0),
    "qd_score": (0.0, np.inf),
    "num_elites": (0.0, np.inf),
    "num_ancestors": (0.0, np.inf),
    "num_ancestors_multiplicity": (0.0, np.inf),
    "log10_ancestors_multiplicity": (0.0, np.inf),  # log10(1 + count): 0 at the least
    "age": (0.0, np.inf),
    "ancestry_cells": (0.0, np.inf),
    "ancestry_coverage": (0.0, 1.0),
    "ancestry_coverage_reachable": (0.0, 1.0),
    "ancestry_qd_score": (0.0, np.inf),
}


# -- shared helpers -------------------------------------------------------------------

def strategy_styles(names: Sequence[str]) -> dict[str, dict[str, str]]:
    """A colour and a marker per strategy name, in order (cycling past eight)."""
    return {name: {"color": OKABE_ITO[i % len(OKABE_ITO)], "marker": _MARKERS[i % 8]}
            for i, name in enumerate(names)}


def _figure(ncols: int = 1, width: float = 5.0, height: float = 3.6,
            nrows: int = 1) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(width * ncols, height * nrows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    return fig, axes


def _legend(fig: Figure, styles: Mapping[str, Mapping[str, str]]) -> None:
    """One legend for the whole figure, above the panels (like the paper's)."""
    handles = [Line2D([], [], color=s["color"], marker=s["marker"], label=name)
               for name, s in styles.items()]
    fig.legend(handles=handles, loc="outside upper center", ncols=min(len(handles), 6),
               frameon=False)


def fitness_floor(groups: Groups, space: DescriptorSpace | None = None) -> float:
    """The lowest fitness the runs' tasks allow, the floor of a fitness band.

    The lowest QD-score offset of the runs' descriptor spaces (``space`` if given), which
    a task sets below its worst possible fitness (:class:`~qdmod.DescriptorSpace`): 0
    for the robot task, whose fitness is a distance. ``-inf`` (no floor) when a run's
    task cannot be rebuilt.
    """
    floors = []
    for runs in groups.values():
        for run in runs:
            try:
                floors.append(float(descriptor_space(run, space).qd_offset))
            except (KeyError, TypeError, ValueError, ImportError, OSError):
                return -np.inf
    return min(floors, default=-np.inf)


def _band(ax: Axes, x: np.ndarray, values: np.ndarray, style: Mapping[str, str],
          bounds: Bounds = UNBOUNDED) -> None:
    """Mean line and 95% CI band over runs (``values`` is ``(runs, len(x))``).

    The band is clipped to ``bounds``, the values the quantity can take.
    """
    ci = mean_ci(values, axis=0)
    marker_every = max(1, len(x) // 8)
    ax.plot(x, ci.mean, color=style["color"], marker=style["marker"], markevery=marker_every,
            markersize=4, lw=1.5)
    low, high = np.clip(ci.low, *bounds), np.clip(ci.high, *bounds)
    ax.fill_between(x, low, high, color=style["color"], alpha=0.25, lw=0)


def _integer_ticks(axis: XAxis | YAxis) -> None:
    """Ticks at whole numbers only, for an axis of counts."""
    axis.set_major_locator(MaxNLocator(integer=True))


def _scientific(ax: Axes, axis: Literal["both", "x", "y"] = "both") -> None:
    """Scientific tick labels for very small or large values (no overlapping digits)."""
    ax.ticklabel_format(axis=axis, style="sci", scilimits=(-3, 4), useMathText=True)


def _metric_panel(ax: Axes, groups: Groups, column: str, ylabel: str,
                  styles: Mapping[str, Mapping[str, str]], scale: float = 1.0,
                  bounds: Bounds | None = None) -> None:
    """Mean and CI over runs of a ``metrics.csv`` column (``bounds``: its range, scaled)."""
    bounds = QUANTITY_RANGES.get(column, UNBOUNDED) if bounds is None else bounds
    for strategy, runs in groups.items():
        grid, values = curve_matrix(runs, column)
        _band(ax, grid, values * scale, styles[strategy], bounds)
    _integer_ticks(ax.xaxis)
    ax.set_xlabel("evaluations")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    _scientific(ax)


def _table_panel(ax: Axes, table: pd.DataFrame, column: str, ylabel: str,
                 styles: Mapping[str, Mapping[str, str]],
                 bounds: Bounds | None = None) -> None:
    """Mean and CI over runs of a per-(run, evaluations) column, per strategy.

    ``bounds`` is the column's range (default: :data:`QUANTITY_RANGES`).
    """
    bounds = QUANTITY_RANGES.get(column, UNBOUNDED) if bounds is None else bounds
    for strategy, rows in table.groupby("strategy", sort=False):
        wide = rows.pivot_table(index="run", columns="evaluations", values=column,
                                aggfunc="mean", dropna=False)
        _band(ax, wide.columns.to_numpy(np.float64), wide.to_numpy(np.float64),
              styles[str(strategy)], bounds)
    _integer_ticks(ax.xaxis)
    ax.set_xlabel("evaluations")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    _scientific(ax)


def save_figure(fig: Figure, directory: str | Path, name: str,
                formats: Sequence[str] = ("png", "pdf"), dpi: int = 150) -> list[Path]:
    """Writes ``fig`` as ``directory/name.<format>`` for each format; returns the paths."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for fmt in formats:
        path = out / f"{name}.{fmt}"
        fig.savefig(path, dpi=dpi)
        paths.append(path)
    return paths


# -- performance and diversity ------------------------------------------------------

def fitness_over_evaluations(groups: Groups, floor: float | None = None) -> Figure:
    """Best fitness in the population over evaluations: mean and 95% CI per strategy.

    The band is clipped below at ``floor``, the lowest fitness the task allows (default:
    :func:`fitness_floor` of the runs; 0 for the robot task's distance).
    """
    fig, (ax,) = _figure()
    styles = strategy_styles(list(groups))
    floor = fitness_floor(groups) if floor is None else floor
    _metric_panel(ax, groups, "best_fitness", "best fitness", styles,
                  bounds=(floor, np.inf))
    _legend(fig, styles)
    return fig


def _stars(p: float) -> str:
    return "***" if p < 0.001 else "**" if p < 0.01 else "*"


def box_and_points(ax: Axes, samples: Sequence[np.ndarray], labels: Sequence[str],
                   styles: Sequence[Mapping[str, str]]) -> None:
    """Box plots of ``samples`` with every value drawn as a point, one per label.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    samples : sequence of numpy.ndarray
        One sample per box (NaN values are left out of the box).
    labels : sequence of str
        The x tick label of each box.
    styles : sequence of dict
        ``color`` and ``marker`` of each box's points (see :func:`strategy_styles`).
    """
    rng = np.random.default_rng(0)  # the same jitter every time
    ax.boxplot([np.asarray(y)[np.isfinite(y)] for y in samples],
               positions=range(len(samples)), widths=0.5, showfliers=False,
               medianprops={"color": "black"})
    for i, (y, style) in enumerate(zip(samples, styles, strict=True)):
        ax.scatter(i + rng.uniform(-0.12, 0.12, len(y)), y, color=style["color"],
                   marker=style["marker"], s=22, zorder=3, edgecolor="white", linewidth=0.5)
    ax.set_xticks(range(len(samples)), labels)


def final_fitness(groups: Groups, tests: pd.DataFrame | None = None,
                  column: str = "best_fitness", ylabel: str = "final best fitness") -> Figure:
    """Final best fitness of every repetition, per strategy, with significance marks.

    A box plot with every run as a point; brackets join the pairs whose Holm-corrected
    Mann-Whitney U test is significant (``*`` p < 0.05, ``**`` < 0.01, ``***`` < 0.001).

    Parameters
    ----------
    groups : mapping of str to sequence of Run
    tests : pandas.DataFrame, optional
        :func:`~qdmod.analysis.statistics.pairwise_mannwhitney` of the same values;
        computed when not given.
    column : str
        The metric (last row of each run's ``metrics.csv``).
    ylabel : str
    """
    final = final_table(groups)
    names = list(groups)
    samples = {s: final.loc[final["strategy"] == s, column].to_numpy(np.float64)
               for s in names}
    tests = pairwise_mannwhitney(samples) if tests is None else tests
    styles = strategy_styles(names)
    fig, (ax,) = _figure(width=max(3.5, 1.4 * len(names) + 1.5))
    box_and_points(ax, [samples[s] for s in names], names, [styles[s] for s in names])
    ax.set_ylabel(ylabel)
    ax.grid(axis="y", alpha=0.3)
    _scientific(ax, "y")
    _significance_marks(ax, tests, names, np.concatenate(list(samples.values())))
    return fig


def _significance_marks(ax: Axes, tests: pd.DataFrame, names: Sequence[str],
                        values: np.ndarray) -> None:
    values = values[np.isfinite(values)]
    if not len(values):
        return
    top, span = float(values.max()), float(np.ptp(values)) or 1.0
    significant = tests[tests["significant"].astype(bool)] if len(tests) else tests
    if not len(significant):
        ax.set_title("no significant difference (Mann-Whitney U, Holm, α = 0.05)",
                     fontsize=8)
        return
    position = {name: i for i, name in enumerate(names)}
    pairs = sorted(((position[a], position[b], p) for a, b, p in
                    zip(significant["a"], significant["b"], significant["p_holm"],
                        strict=True)), key=lambda t: abs(t[1] - t[0]))
    for level, (i, j, p) in enumerate(pairs):
        y = top + span * (0.08 + 0.12 * level)
        ax.plot([i, i, j, j], [y - 0.03 * span, y, y, y - 0.03 * span], color="black", lw=1)
        ax.text((i + j) / 2, y, _stars(p), ha="center", va="bottom")
    ax.set_ylim(top=top + span * (0.2 + 0.12 * len(pairs)))
    ax.set_title("Mann-Whitney U, Holm-corrected", fontsize=8)


def qd_metrics_over_evaluations(groups: Groups, normalize_coverage: bool = False) -> Figure:
    """Coverage (left) and QD-score (right) over evaluations: mean and 95% CI.

    Parameters
    ----------
    groups : mapping of str to sequence of Run
    normalize_coverage : bool
        Divide coverage by the largest coverage any run reached (the paper's choice);
        default: the fraction of all grid cells, as recorded.
    """
    fig, axes = _figure(ncols=2)
    styles = strategy_styles(list(groups))
    scale, label = 1.0, "coverage (fraction of cells)"
    if normalize_coverage:
        best = max(float(run.metrics["coverage"].max()) for runs in groups.values()
                   for run in runs)
        scale, label = (1.0 / best if best > 0 else 1.0), "normalised coverage"
    _metric_panel(axes[0], groups, "coverage", label, styles, scale=scale)
    _metric_panel(axes[1], groups, "qd_score", "QD-score", styles)
    _legend(fig, styles)
    return fig


def niche_values(archives: pd.DataFrame, space: DescriptorSpace, statistic: str) -> np.ndarray:
    """Per-cell statistic over runs of final archives, on the first two descriptors.

    Parameters
    ----------
    archives : pandas.DataFrame
        Rows of :func:`~qdmod.analysis.runs.archive_table` (columns ``run``, ``cell``,
        ``objective``), typically those of one strategy.
    space : DescriptorSpace
    statistic : {"max", "mean", "count"}
        Over runs, of each run's best fitness in the cell: the maximum, the mean (over
        the runs that filled the cell) or the number of runs that filled it.

    Returns
    -------
    numpy.ndarray
        ``(resolution[0], resolution[1])`` (``(resolution[0], 1)`` for one descriptor);
        NaN where no run filled the cell (0 for ``"count"``). Spaces of more than two
        descriptors are projected onto the first two.
    """
    if statistic not in ("max", "mean", "count"):
        raise ValueError(f"statistic must be 'max', 'mean' or 'count', got {statistic!r}")
    shape = _grid_shape(space)
    coords = np.unravel_index(archives["cell"].to_numpy(np.int64), space.resolution)
    flat = np.ravel_multi_index((coords[0], coords[1] if space.dim > 1 else 0 * coords[0]),
                                shape)
    per_run = (pd.DataFrame({"run": archives["run"].to_numpy(), "cell": flat,
                             "objective": archives["objective"].to_numpy(np.float64)})
               .groupby(["run", "cell"])["objective"].max().groupby(level="cell"))
    values = per_run.size() if statistic == "count" else per_run.agg(statistic)
    out = np.full(int(np.prod(shape)), 0.0 if statistic == "count" else np.nan)
    out[values.index.to_numpy(np.int64)] = values.to_numpy(np.float64)
    return out.reshape(shape)


def _grid_shape(space: DescriptorSpace) -> tuple[int, int]:
    return (space.resolution[0], space.resolution[1] if space.dim > 1 else 1)


def _grid_extent(space: DescriptorSpace) -> tuple[float, float, float, float]:
    if space.dim > 1:
        return (space.lower[0], space.upper[0], space.lower[1], space.upper[1])
    return (space.lower[0], space.upper[0], 0.0, 1.0)


def _reachable_2d(space: DescriptorSpace) -> np.ndarray | None:
    if space.reachable is None:
        return None
    mask = space.reachable
    if space.dim > 2:
        # reduced over the axes past the first two: still an array
        mask = cast(np.ndarray, mask.any(axis=tuple(range(2, space.dim))))
    return mask.reshape(_grid_shape(space))


def _draw_grid(ax: Axes, values: np.ndarray, space: DescriptorSpace, cmap: str | Colormap,
               norm: Normalize) -> None:
    """A grid of per-cell values (first descriptor on x), unreachable cells in grey."""
    extent = _grid_extent(space)
    reachable = _reachable_2d(space)
    ax.set_facecolor(_EMPTY_COLOR)
    if reachable is not None:
        grey = np.where(reachable, np.nan, 1.0)
        ax.imshow(grey.T, origin="lower", extent=extent, aspect="auto",
                  cmap=_single_colour(_UNREACHABLE_COLOR), vmin=0, vmax=1,
                  interpolation="nearest")
    ax.imshow(values.T, origin="lower", extent=extent, aspect="auto", cmap=cmap, norm=norm,
              interpolation="nearest")
    if space.dim > 1:  # square cells
        ax.set_aspect(((extent[1] - extent[0]) / space.resolution[0])
                      / ((extent[3] - extent[2]) / space.resolution[1]), adjustable="box")
    ax.set_xlabel(space.names[0])
    ax.set_ylabel(space.names[1] if space.dim > 1 else "")
    if _counts(space, 0):
        _integer_ticks(ax.xaxis)
    if space.dim == 1:
        ax.set_yticks([])
    elif _counts(space, 1):
        _integer_ticks(ax.yaxis)


def _counts(space: DescriptorSpace, i: int) -> bool:
    """Whether descriptor ``i`` is a count: unit cells centred on whole numbers."""
    width = (space.upper[i] - space.lower[i]) / space.resolution[i]
    centre = space.lower[i] + width / 2
    return bool(np.isclose(width, 1.0) and np.isclose(centre, round(centre)))


def _single_colour(colour: str) -> Colormap:
    return ListedColormap([colour])


_HEATMAP_LABELS = {"max": "maximum fitness", "mean": "mean fitness",
                   "count": "runs that filled the niche"}


def niche_heatmaps(groups: Groups, statistic: str,
                   space: DescriptorSpace | None = None) -> Figure:
    """One heatmap per strategy of a per-niche statistic over its runs' final archives.

    All panels share one colour scale (colour bar on the right); empty niches are
    white, unreachable ones grey.

    Parameters
    ----------
    groups : mapping of str to sequence of Run
    statistic : {"max", "mean", "count"}
        See :func:`niche_values`.
    space : DescriptorSpace, optional
        Default: rebuilt from the first run's config.
    """
    first = next(iter(groups.values()))[0]
    space = descriptor_space(first, space)
    archives = archive_table(groups, space)
    grids = {s: niche_values(archives[archives["strategy"] == s], space, statistic)
             for s in groups}
    finite = np.concatenate([g[np.isfinite(g)] for g in grids.values()])
    if statistic == "count":
        norm = Normalize(0, max(1.0, max(len(runs) for runs in groups.values())))
    else:
        lo, hi = (float(finite.min()), float(finite.max())) if len(finite) else (0.0, 1.0)
        norm = Normalize(lo, hi if hi > lo else lo + 1.0)
    fig, axes = _figure(ncols=len(grids), width=3.6, height=3.4)
    cmap = _COUNT_CMAP if statistic == "count" else _FITNESS_CMAP
    for ax, (strategy, grid) in zip(axes, grids.items(), strict=True):
        shown = np.where(grid > 0, grid, np.nan) if statistic == "count" else grid
        _draw_grid(ax, shown, space, cmap, norm)
        ax.set_title(f"{strategy} ({len(groups[strategy])} runs)")
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=list(axes),
                       label=_HEATMAP_LABELS[statistic], shrink=0.9)
    if statistic == "count":
        bar.locator = MaxNLocator(integer=True)
        bar.update_ticks()
    return fig


def max_fitness_heatmaps(groups: Groups, space: DescriptorSpace | None = None) -> Figure:
    """Maximum fitness of each niche over a strategy's runs (one panel per strategy)."""
    return niche_heatmaps(groups, "max", space)


def mean_fitness_heatmaps(groups: Groups, space: DescriptorSpace | None = None) -> Figure:
    """Mean fitness of each niche over the runs that filled it (one panel per strategy)."""
    return niche_heatmaps(groups, "mean", space)


def runs_per_niche_heatmaps(groups: Groups, space: DescriptorSpace | None = None) -> Figure:
    """Number of a strategy's runs that filled each niche (one panel per strategy)."""
    return niche_heatmaps(groups, "count", space)


# -- genealogy ------------------------------------------------------------------------

def _table_styles(table: pd.DataFrame, names: Sequence[str] | None) -> dict[str, dict[str, str]]:
    order = list(names) if names is not None else list(dict.fromkeys(table["strategy"]))
    return strategy_styles(order)


def ancestors_and_age(table: pd.DataFrame, names: Sequence[str] | None = None) -> Figure:
    """Population means of the number of ancestors, counted both ways, and of the age.

    Left: distinct ancestors; middle: ancestors with multiplicity, as log10 of the
    expanded ancestry tree's size (:mod:`qdmod.analysis.ancestry`); right: age. Mean
    and 95% CI over runs at each evaluation count of ``table``
    (:func:`~qdmod.analysis.runs.ancestry_table`). Age is the number of evaluations
    since the individual entered the population. ``names`` fixes the strategies'
    colour order (default: the table's order).
    """
    styles = _table_styles(table, names)
    fig, axes = _figure(ncols=3, width=4.2)
    _table_panel(axes[0], table, "num_ancestors", "distinct ancestors", styles)
    _table_panel(axes[1], table, "log10_ancestors_multiplicity",
                 "log10 ancestors with multiplicity", styles)
    _table_panel(axes[2], table, "age", "age (evaluations)", styles)
    _legend(fig, {s: styles[s] for s in dict.fromkeys(table["strategy"])})
    return fig


def ancestry_qd_metrics(table: pd.DataFrame, names: Sequence[str] | None = None) -> Figure:
    """Ancestry coverage and ancestry QD-score over evaluations.

    The left panel shows the ancestry coverage of the reachable cells, the right one the
    ancestry QD-score. Each individual's ancestors are projected into the grid (best
    ancestor per cell); the figure shows the population means, mean and 95% CI over runs.
    """
    styles = _table_styles(table, names)
    fig, axes = _figure(ncols=2)
    _table_panel(axes[0], table, "ancestry_coverage_reachable",
                 "ancestry coverage (of reachable cells)", styles)
    _table_panel(axes[1], table, "ancestry_qd_score", "ancestry QD-score", styles)
    _legend(fig, {s: styles[s] for s in dict.fromkeys(table["strategy"])})
    return fig


def fitness_prediction(table: pd.DataFrame, model: FitnessModel,
                       names: Sequence[str] | None = None,
                       floor: float = -np.inf) -> Figure:
    """The linear model's predicted maximum fitness against the observed one.

    Left, as in the paper: per strategy, the observed maximum fitness (mean and 95% CI
    band over runs) and the mean predicted fitness (dashed line) over evaluations.
    Right: every observation, predicted against observed, with the identity line and
    the model's R^2.

    Parameters
    ----------
    table : pandas.DataFrame
        The table the model was fitted on (:func:`~qdmod.analysis.runs.ancestry_table`).
    model : FitnessModel
        :func:`~qdmod.analysis.statistics.fit_fitness_model` of ``table``.
    names : sequence of str, optional
        Colour order of the strategies.
    floor : float
        The lowest fitness the task allows (:func:`fitness_floor`): the observed band's
        lower clip. Default: none.
    """
    styles = _table_styles(table, names)
    used = table.iloc[model.rows].assign(predicted=model.predicted)
    fig, axes = _figure(ncols=2)
    _table_panel(axes[0], used, "max_fitness", "maximum fitness", styles,
                 bounds=(floor, np.inf))
    for strategy, rows in used.groupby("strategy", sort=False):
        mean = rows.groupby("evaluations")["predicted"].mean()
        axes[0].plot(mean.index, mean.to_numpy(), color=styles[str(strategy)]["color"],
                     ls="--", lw=1.5)
        axes[1].scatter(rows["max_fitness"], rows["predicted"], s=16,
                        color=styles[str(strategy)]["color"],
                        marker=styles[str(strategy)]["marker"])
    lo = float(np.nanmin([used["max_fitness"].min(), used["predicted"].min()]))
    hi = float(np.nanmax([used["max_fitness"].max(), used["predicted"].max()]))
    axes[1].plot([lo, hi], [lo, hi], color="grey", lw=1, ls=":")
    axes[1].set_xlabel("observed maximum fitness")
    axes[1].set_ylabel("predicted maximum fitness")
    axes[1].set_title(f"R² = {model.rsquared:.4f} (n = {model.n})", fontsize=9)
    axes[1].grid(alpha=0.3)
    _scientific(axes[1])
    axes[0].set_title("solid and band: observed (mean, 95% CI); dashed: predicted",
                      fontsize=9)
    _legend(fig, {s: styles[s] for s in dict.fromkeys(used["strategy"])})
    return fig


# -- ancestry tree --------------------------------------------------------------------

def tree_layout(graph: AncestryGraph, sweeps: int = 4) -> dict[int, tuple[float, float]]:
    """Positions of a layered drawing: one row per generation, oldest at the top.

    ``y`` is minus the rank of the node's batch among the graph's batches; within a
    row, nodes are ordered by the barycentre of their parents (sweeping down) and of
    their children (sweeping up), ``sweeps`` times, to limit crossings, and centred.
    """
    batch = dict(zip(graph.nodes["id"].tolist(), graph.nodes["batch"].tolist(), strict=True))
    ranks = {b: r for r, b in enumerate(sorted(set(batch.values())))}
    layers: dict[int, list[int]] = {}
    for node in sorted(batch):
        layers.setdefault(ranks[batch[node]], []).append(node)
    parents: dict[int, list[int]] = {n: [] for n in batch}
    children: dict[int, list[int]] = {n: [] for n in batch}
    for p, c in zip(graph.edges["parent"].tolist(), graph.edges["child"].tolist(), strict=True):
        parents[c].append(p)
        children[p].append(c)
    x = {n: i - (len(layer) - 1) / 2 for layer in layers.values() for i, n in enumerate(layer)}
    order = sorted(layers)
    for sweep in range(sweeps):
        down = sweep % 2 == 0
        for rank in order if down else order[::-1]:
            links = parents if down else children
            layer = layers[rank]
            key = {n: np.mean([x[m] for m in links[n]]) if links[n] else x[n] for n in layer}
            layer.sort(key=lambda n: (key[n], n))
            for i, n in enumerate(layer):
                x[n] = i - (len(layer) - 1) / 2
    return {n: (x[n], -float(ranks[batch[n]])) for n in batch}


def _fitness_norm(values: np.ndarray) -> Normalize:
    finite = values[np.isfinite(values)]
    if not len(finite):
        return Normalize(0.0, 1.0)
    lo, hi = float(finite.min()), float(finite.max())
    return Normalize(lo, hi if hi > lo else lo + 1e-12)


def _draw_tree(ax: Axes, graph: AncestryGraph, pos: Mapping[int, tuple[float, float]],
               norm: Normalize, cmap: Colormap) -> list[Line2D]:
    """Draws the layered tree; returns the legend handles of its edges."""
    n = len(graph.nodes)
    size = float(np.clip(2400 / max(n, 1), 60, 420))  # marker area in points^2
    radius = np.sqrt(size) / 2
    for p, c, changed in zip(graph.edges["parent"], graph.edges["child"],
                             graph.edges["changed"], strict=True):
        ax.add_patch(FancyArrowPatch(
            pos[int(p)], pos[int(c)], arrowstyle="-|>", mutation_scale=9,
            shrinkA=radius, shrinkB=radius, lw=1.8 if changed else 0.9,
            color=CHANGED_COLOR if changed else UNCHANGED_COLOR, zorder=1))
    ids = graph.nodes["id"].tolist()
    xy = np.array([pos[i] for i in ids])
    fitness = graph.nodes["fitness"].to_numpy(np.float64)
    colours = [cmap(norm(f)) if np.isfinite(f) else _UNREACHABLE_COLOR for f in fitness]
    ax.scatter(xy[:, 0], xy[:, 1], s=size, c=colours, edgecolors="black", linewidths=0.6,
               zorder=2)
    root = ids.index(graph.root)
    ax.scatter(xy[root, 0], xy[root, 1], s=size * 1.9, facecolors="none", edgecolors="black",
               linewidths=1.6, zorder=2)
    fontsize = float(np.clip(radius * 0.8, 4.5, 8))
    for (x, y), generation, f in zip(xy, graph.nodes["batch"].tolist(), fitness, strict=True):
        shade = cmap(norm(f)) if np.isfinite(f) else (0.8, 0.8, 0.8, 1.0)
        light = 0.299 * shade[0] + 0.587 * shade[1] + 0.114 * shade[2] > 0.55
        ax.text(x, y, str(generation), ha="center", va="center", fontsize=fontsize,
                color="black" if light else "white", zorder=3)
    ax.set_xticks([])
    ranks = sorted(set(graph.nodes["batch"].tolist()))
    step = max(1, len(ranks) // 12)
    ax.set_yticks([-r for r in range(0, len(ranks), step)],
                  [str(ranks[r]) for r in range(0, len(ranks), step)])
    ax.set_ylabel("generation (batch)")
    span = xy[:, 0].max() - xy[:, 0].min() if len(xy) else 0
    ax.set_xlim(xy[:, 0].min() - 0.7 - 0.02 * span, xy[:, 0].max() + 0.7 + 0.02 * span)
    ax.set_ylim(xy[:, 1].min() - 0.7, xy[:, 1].max() + 0.7)
    for side in ("top", "right", "bottom"):
        ax.spines[side].set_visible(False)
    shown = f"{n} of {graph.total}" if n < graph.total else f"{n}"
    ax.set_title(f"ancestry of individual {graph.root} ({shown} individuals)", fontsize=9)
    what = "body" if graph.basis == "structure" else "descriptor cell"
    return [
        Line2D([], [], color=CHANGED_COLOR, lw=1.8, label=f"{what} changed"),
        Line2D([], [], color=UNCHANGED_COLOR, lw=0.9, label=f"{what} unchanged"),
        Line2D([], [], ls="", label="two arrows into a node: crossover"),
        Line2D([], [], ls="", label="number: generation (batch)"),
    ]


def _cell_centres(cells: np.ndarray, space: DescriptorSpace) -> np.ndarray:
    coords = np.unravel_index(np.asarray(cells, dtype=np.int64), space.resolution)
    lo0, hi0, lo1, hi1 = _grid_extent(space)
    w0 = (hi0 - lo0) / space.resolution[0]
    x = lo0 + (coords[0] + 0.5) * w0
    if space.dim > 1:
        y = lo1 + (coords[1] + 0.5) * (hi1 - lo1) / space.resolution[1]
    else:
        y = np.full(len(x), 0.5)
    return np.stack([x, y], axis=1)


def _zoom_box(cells: np.ndarray, space: DescriptorSpace) -> tuple[float, float, float, float]:
    """Descriptor bounds around ``cells``, padded by max(3 cells, 20% of their span)."""
    centres = _cell_centres(cells, space)
    lo0, hi0, lo1, hi1 = _grid_extent(space)
    box = []
    for axis, (lo, hi) in enumerate(((lo0, hi0), (lo1, hi1))):
        res = space.resolution[axis] if axis < space.dim else 1
        width = (hi - lo) / res
        a, b = centres[:, axis].min(), centres[:, axis].max()
        pad = max(3.5 * width, 0.2 * (b - a))
        box += [max(lo, a - pad), min(hi, b + pad)]
    return tuple(box)


def _draw_projection(ax: Axes, graph: AncestryGraph, space: DescriptorSpace,
                     background: np.ndarray | None, norm: Normalize, cmap: Colormap,
                     zoom: bool) -> None:
    shape = _grid_shape(space)
    if background is not None and len(background):
        coords = np.unravel_index(background, space.resolution)
        occupied = np.full(shape, np.nan)
        occupied[coords[0], coords[1] if space.dim > 1 else 0] = 1.0
        _draw_grid(ax, occupied, space, _single_colour("#BDBDBD"), Normalize(0, 1))
    nodes = graph.nodes[graph.nodes["cell"] >= 0]
    values = np.full(shape, np.nan)
    coords = np.unravel_index(nodes["cell"].to_numpy(np.int64), space.resolution)
    best = pd.DataFrame({"x": coords[0], "y": coords[1] if space.dim > 1 else 0,
                         "f": nodes["fitness"].to_numpy(np.float64)}).groupby(["x", "y"])["f"]
    maxima = best.max()
    for (i, j), f in zip(maxima.index, maxima, strict=True):
        values[i, j] = f
    _draw_grid(ax, values, space, cmap, norm)
    cell = dict(zip(graph.nodes["id"].tolist(), graph.nodes["cell"].tolist(), strict=True))
    moves = {(cell[int(p)], cell[int(c)]) for p, c, ch in
             zip(graph.edges["parent"], graph.edges["child"], graph.edges["changed"],
                 strict=True) if cell[int(p)] != cell[int(c)] and min(cell[int(p)],
                                                                     cell[int(c)]) >= 0}
    halo: list[patheffects.AbstractPathEffect] = [
        patheffects.withStroke(linewidth=3, foreground="white")]
    for a, b in sorted(moves):
        start, end = _cell_centres(np.array([a, b]), space)
        arrow = FancyArrowPatch(tuple(start), tuple(end), arrowstyle="-|>", mutation_scale=10,
                                lw=1.2, color="black", shrinkA=2, shrinkB=2, zorder=4)
        arrow.set_path_effects(halo)
        ax.add_patch(arrow)
    if cell[graph.root] >= 0:
        (x, y), = _cell_centres(np.array([cell[graph.root]]), space)
        ax.scatter([x], [y], marker="*", s=160, color="white", edgecolors="black",
                   linewidths=1.0, zorder=5)
    title = f"ancestry in the repertoire ({int(np.isfinite(values).sum())} cells)"
    if zoom and len(nodes):
        x0, x1, y0, y1 = _zoom_box(nodes["cell"].to_numpy(np.int64), space)
        ax.set_xlim(x0, x1)
        if space.dim > 1:
            ax.set_ylim(y0, y1)
        if (x0, x1, y0, y1) != _grid_extent(space):
            title += ", zoomed"
    ax.set_title(title, fontsize=9)


def ancestry_tree(
    run: Run,
    individual: int | None = None,
    space: DescriptorSpace | None = None,
    rep: Representation | None = None,
    max_nodes: int = 60,
    zoom: bool | None = None,
) -> Figure:
    """The ancestry tree of an individual beside its projection into the repertoire.

    Left: the individual (ringed, at the bottom) and its ancestors, one row per
    generation (batch, labelled in each node), coloured by fitness; arrows go from
    parent to child, green where the body changed (or, without genomes or a notion of
    body, the descriptor cell), black where not; a crossover child has two incoming
    arrows. Right: the grid of the first two descriptors with the run's final archive
    in light grey, the ancestry's cells coloured by their best ancestor's fitness,
    arrows between the cells of parent and child where they differ, and a star on the
    individual's cell.

    Parameters
    ----------
    run : Run
        A run with a lineage store.
    individual : int, optional
        Default: the best member of the run's final population.
    space : DescriptorSpace, optional
    rep : Representation, optional
        See :func:`~qdmod.analysis.runs.ancestry_graph`.
    max_nodes : int
        Draw at most this many individuals (those nearest the root); the title says
        how many the full ancestry holds.
    zoom : bool, optional
        Limit the repertoire panel to the ancestry's cells (with a margin). Default:
        zoom when the grid has more than 20 cells along an axis.
    """
    space = descriptor_space(run, space)
    graph = ancestry_graph(run, individual, space, rep=rep, max_nodes=max_nodes)
    pos = tree_layout(graph)
    widest = max(Counter(y for _, y in pos.values()).values())
    tree_width = float(np.clip(0.45 * widest + 1.8, 3.0, 10.0))
    fig = Figure(figsize=(tree_width + 5.6, 4.8), layout="constrained")
    axes = fig.subplots(1, 2, width_ratios=[tree_width, 4.6])
    cmap = colormaps[_FITNESS_CMAP]
    norm = _fitness_norm(graph.nodes["fitness"].to_numpy(np.float64))
    handles = _draw_tree(axes[0], graph, pos, norm, cmap)
    fig.legend(handles=handles, loc="outside lower center", ncols=4, fontsize=8,
               frameon=False)
    background = None
    if run.archive is not None:
        background = archive_table({run.strategy: [run]}, space)["cell"].to_numpy(np.int64)
    if zoom is None:
        zoom = max(space.resolution[:2]) > 20
    _draw_projection(axes[1], graph, space, background, norm, cmap, zoom)
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=list(axes), label="fitness",
                 shrink=0.85)
    fig.suptitle(f"{run.strategy}: {run.name}", fontsize=10)
    return fig



__all__ = [
    "CHANGED_COLOR",
    "OKABE_ITO",
    "UNCHANGED_COLOR",
    "ancestors_and_age",
    "ancestry_qd_metrics",
    "ancestry_tree",
    "final_fitness",
    "fitness_over_evaluations",
    "fitness_prediction",
    "max_fitness_heatmaps",
    "mean_fitness_heatmaps",
    "niche_heatmaps",
    "niche_values",
    "qd_metrics_over_evaluations",
    "runs_per_niche_heatmaps",
    "save_figure",
    "strategy_styles",
    "tree_layout",
]
