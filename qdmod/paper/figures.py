"""Figures of the benchmark suite beyond :mod:`qdmod.analysis.figures`.

The transfer experiment's final fitness per terrain, the parameter sweep's grid per
strategy, and the paper's best-robots figure.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from qdmod.optional import optional_import

with optional_import("matplotlib", extra="analysis",
                     purpose="the paper's report (qdmod.paper)"):
    from matplotlib.figure import Figure

from qdmod.analysis.figures import box_and_points, strategy_styles


def transfer_fitness(frame: pd.DataFrame, terrains: Sequence[str],
                     groups: Sequence[str],
                     ylabel: str = "final best fitness (m)") -> Figure:
    """Final best fitness of every transfer run, one panel per terrain.

    Parameters
    ----------
    frame : pandas.DataFrame
        One row per run with columns ``terrain``, ``group`` and ``best_fitness``.
    terrains : sequence of str
        One panel each, in order.
    groups : sequence of str
        The x-axis categories (e.g. ``SOFO``, ``MOFD``, ``QDSA``, ``SOFO†``), in order.
    ylabel : str
        The fitness axis's label (with the task's unit, if it has one).
    """
    styles = strategy_styles(list(dict.fromkeys(g.rstrip("†") for g in groups)))
    fig = Figure(figsize=(1.0 + 1.3 * len(groups) * len(terrains), 3.6),
                 layout="constrained")
    axes = fig.subplots(1, len(terrains), squeeze=False, sharey=True)[0]
    for ax, terrain in zip(axes, terrains, strict=True):
        part = frame[frame["terrain"] == terrain]
        samples = [part.loc[part["group"] == g, "best_fitness"].to_numpy(np.float64)
                   for g in groups]
        box_and_points(ax, samples, groups, [styles[g.rstrip("†")] for g in groups])
        ax.set_title(f"{terrain} terrain")
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel(ylabel)
    return fig


def sweep_grid(frame: pd.DataFrame, strategies: Sequence[str],
               best: dict[str, tuple[float, float]] | None = None,
               label: str = "mean final best fitness (m)") -> Figure:
    """Mean final best fitness over the (p_morph, sigma) grid, one panel per strategy.

    Parameters
    ----------
    frame : pandas.DataFrame
        One row per sweep run: ``strategy``, ``p_morph``, ``sigma``, ``best_fitness``.
    strategies : sequence of str
        Panels, in order.
    best : dict of str to (p_morph, sigma), optional
        A combination to mark per strategy (the model's choice).
    label : str
        The colour bar's label (with the task's unit, if it has one).
    """
    p_values = np.sort(frame["p_morph"].unique())
    s_values = np.sort(frame["sigma"].unique())
    means = frame.groupby(["strategy", "p_morph", "sigma"])["best_fitness"].mean()
    low, high = float(np.nanmin(means)), float(np.nanmax(means))
    fig = Figure(figsize=(1.2 + 2.6 * len(strategies), 3.2), layout="constrained")
    axes = fig.subplots(1, len(strategies), squeeze=False)[0]
    image = None
    for ax, strategy in zip(axes, strategies, strict=True):
        grid = np.full((len(s_values), len(p_values)), np.nan)
        for (name, p, s), value in zip(means.index, means, strict=True):
            if name == strategy:
                grid[np.searchsorted(s_values, s), np.searchsorted(p_values, p)] = value
        image = ax.imshow(grid, origin="lower", cmap="viridis", vmin=low,
                          vmax=high if high > low else low + 1e-9, aspect="auto")
        for (row, col), value in np.ndenumerate(grid):
            if np.isfinite(value):
                ax.text(col, row, f"{value:.2f}", ha="center", va="center", fontsize=7,
                        color="white" if value < (low + high) / 2 else "black")
        if best and strategy in best:
            p, s = best[strategy]
            ax.scatter([np.searchsorted(p_values, p)], [np.searchsorted(s_values, s)],
                       s=260, facecolors="none", edgecolors="#D55E00", linewidths=2)
        ax.set_xticks(range(len(p_values)), [f"{p:g}" for p in p_values])
        ax.set_yticks(range(len(s_values)), [f"{s:g}" for s in s_values])
        ax.set_xlabel("morphological mutation probability")
        ax.set_title(strategy)
    axes[0].set_ylabel("controller sigma")
    if image is not None:
        fig.colorbar(image, ax=list(axes), label=label)
    return fig


@dataclass(frozen=True)
class RobotPanel:
    """One robot of :func:`best_robots`.

    Attributes
    ----------
    strategy : str
        The row it belongs to (the paper's label).
    run : str
        Its run, e.g. ``r3``.
    fitness : float
        Its recorded fitness: metres under physics, the surrogate's formula (no unit)
        when ``surrogate``.
    descriptors : mapping of str to float
        Its descriptor values, by name.
    image : numpy.ndarray or None
        Its picture (``(h, w, 3)`` uint8); None with ``note`` saying why.
    note : str
    surrogate : bool
        Whether it was evolved on the surrogate task: its caption then says "surrogate
        fitness", without a unit.
    median : float
        Its median fitness over the re-evaluation's fresh starts (``reevaluation.csv``;
        NaN when the run was not re-evaluated).
    verdict : str
        Its ``qdmod audit`` verdict (``audit.csv``; empty when the run was not audited).
    """

    strategy: str
    run: str
    fitness: float
    descriptors: Mapping[str, float]
    image: np.ndarray | None = None
    note: str = ""
    surrogate: bool = False
    median: float = math.nan
    verdict: str = ""

    @property
    def caption(self) -> str:
        """Its title line: the run and the recorded fitness, e.g. ``r3: 1.234 m``.

        With a re-evaluation and an audit it adds both, so a lucky or chaotic best robot
        says so under its picture: ``r3: 1.234 m, median 1.180, chaotic``. A
        surrogate-evolved robot reads ``r3: surrogate fitness 1.234``; a robot without a
        fitness (not pictured) just its run.
        """
        if not np.isfinite(self.fitness):
            return self.run
        if self.surrogate:
            caption = f"{self.run}: surrogate fitness {self.fitness:.3f}"
        else:
            caption = f"{self.run}: {self.fitness:.3f} m"
        if np.isfinite(self.median):
            caption += f", median {self.median:.3f}"
        return caption + (f", {self.verdict}" if self.verdict else "")


def best_robots(panels: Sequence[RobotPanel], strategies: Sequence[str]) -> Figure:
    """The paper's best-robots figure: per strategy, the best robot of each of its best runs.

    Each strategy is a row; each robot is shown with its fitness and descriptors.

    Parameters
    ----------
    panels : sequence of RobotPanel
        In the order they are drawn within a row (best run first).
    strategies : sequence of str
        The rows, in order.
    """
    rows = [[q for q in panels if q.strategy == s] for s in strategies]
    ncols = max(1, max((len(r) for r in rows), default=1))
    fig = Figure(figsize=(2.6 * ncols + 0.6, 2.4 * len(strategies)), layout="constrained")
    axes = fig.subplots(len(strategies), ncols, squeeze=False)
    for i, (strategy, row) in enumerate(zip(strategies, rows, strict=True)):
        for j in range(ncols):
            ax = axes[i][j]
            ax.set_xticks([])
            ax.set_yticks([])
            if j == 0:
                ax.set_ylabel(strategy, fontsize=12)
            if j >= len(row):
                ax.set_axis_off()
                continue
            panel = row[j]
            if panel.image is not None:
                ax.imshow(panel.image)
            else:
                ax.text(0.5, 0.5, panel.note, ha="center", va="center", wrap=True,
                        transform=ax.transAxes, fontsize=8)
            values = ", ".join(f"{name.replace('_', ' ')} {value:g}"
                               for name, value in panel.descriptors.items())
            ax.set_title(f"{panel.caption}\n{values}", fontsize=8)
    return fig
