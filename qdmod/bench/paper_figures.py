"""Figures of the benchmark suite beyond :mod:`qdmod.analysis.figures`: the transfer
experiment's final fitness per terrain, and the parameter sweep's grid per strategy."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from qdmod.analysis.figures import box_and_points, strategy_styles


def transfer_fitness(frame: pd.DataFrame, terrains: Sequence[str],
                     groups: Sequence[str]) -> Figure:
    """Final best fitness of every transfer run, one panel per terrain.

    Parameters
    ----------
    frame : pandas.DataFrame
        One row per run with columns ``terrain``, ``group`` and ``best_fitness``.
    terrains : sequence of str
        One panel each, in order.
    groups : sequence of str
        The x-axis categories (e.g. ``SOFO``, ``MOFD``, ``QDSA``, ``SOFO†``), in order.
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
    axes[0].set_ylabel("final best fitness (m)")
    return fig


def sweep_grid(frame: pd.DataFrame, strategies: Sequence[str],
               best: dict[str, tuple[float, float]] | None = None) -> Figure:
    """Mean final best fitness over the (p_morph, sigma) grid, one panel per strategy.

    Parameters
    ----------
    frame : pandas.DataFrame
        One row per sweep run: ``strategy``, ``p_morph``, ``sigma``, ``best_fitness``.
    strategies : sequence of str
        Panels, in order.
    best : dict of str to (p_morph, sigma), optional
        A combination to mark per strategy (the model's choice).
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
        for (name, p, s), value in means.items():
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
        fig.colorbar(image, ax=list(axes), label="mean final best fitness (m)")
    return fig
