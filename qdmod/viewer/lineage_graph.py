"""The lineage of one individual as a directed graph for ``rr.GraphNodes`` / ``rr.GraphEdges``.

The ancestry itself is :func:`qdmod.analysis.ancestry_graph`'s (the paper's ancestry
tree): every ancestor through both parents, each parent -> child edge flagged
``crossover`` (the child has two parents) and ``changed`` (the body changed, judged by
the representation's ``structure_changed`` on the stored genomes, else the descriptor
cell changed).

Rerun draws every edge alike, so each edge goes through a small *edge node* whose
colour and label carry its flags: parent ``p`` -> child ``c`` is drawn as
``p -> "p>c" -> c``, the edge node labelled "\u0394" (red) when the body or cell changed
and "=" (grey) when not, prefixed by "\u00d7" for a crossover. Node ids are the
individuals' ids as text; edge nodes are the only ids with a ``>``.

Layout: the root (the individual whose lineage it is) on the right, each generation back
(``depth``) one column further left, the nodes of a column ordered by the mean height of
their children to keep edges short; centred on the origin and squeezed, when larger,
into the :data:`WIDTH` x :data:`HEIGHT` box the default blueprint shows. Labels are
shown while there is room for them (otherwise on hover only).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
import pandas as pd

from qdmod.viewer.colours import EMPTY, FitnessRange

#: Colours (RGBA) of the edge nodes: the body (or cell) changed / did not change.
CHANGED = (235, 87, 64, 255)
UNCHANGED = (150, 150, 150, 255)
#: Labels of the edge nodes: body (or cell) changed / not, prefixed by CROSSOVER.
CHANGED_LABEL = "\u0394"
UNCHANGED_LABEL = "="
CROSSOVER = "\u00d7"
#: Horizontal distance between generations and vertical distance between siblings.
COLUMN = 120.0
ROW = 50.0
#: The box every layout fits in (the lineage view's visual bounds).
WIDTH = 1000.0
HEIGHT = 460.0
#: Labels are shown while columns are at least this far apart and rows this far.
LABEL_COLUMN = 70.0
LABEL_ROW = 30.0


@dataclass(frozen=True)
class LineageGraph:
    """Everything ``rr.GraphNodes`` and ``rr.GraphEdges`` need, individuals first.

    Attributes
    ----------
    node_ids, labels : list of str
    positions : numpy.ndarray
        ``(n, 2)``.
    colours : numpy.ndarray
        ``(n, 4)`` uint8.
    radii : numpy.ndarray
        ``(n,)``.
    edges : list of tuple of str
        Directed ``(from, to)`` pairs, through the edge nodes.
    individuals : int
        The first ``individuals`` nodes are individuals, the rest edge nodes.
    show_labels : bool
        Whether the layout leaves room for the labels.
    basis : str
        What "changed" means: "structure" or "cell".
    total : int
        Individuals in the full ancestry (more than drawn when truncated).
    """

    node_ids: list[str]
    labels: list[str]
    positions: np.ndarray
    colours: np.ndarray
    radii: np.ndarray
    edges: list[tuple[str, str]]
    individuals: int
    show_labels: bool
    basis: str
    total: int


def _layout(nodes: pd.DataFrame, edges: pd.DataFrame) -> dict[int, tuple[float, float]]:
    """Column by depth, rows ordered by the mean row of each node's children."""
    children: dict[int, list[int]] = {}
    for parent, child in zip(edges["parent"].tolist(), edges["child"].tolist(), strict=True):
        children.setdefault(parent, []).append(child)
    position: dict[int, tuple[float, float]] = {}
    for group, column in nodes.groupby("depth", sort=True):
        depth = cast(int, group)  # a value of the int column "depth"
        ids = column["id"].tolist()
        if depth > 0:
            def key(i: int) -> tuple[float, int]:
                ys = [position[c][1] for c in children.get(i, []) if c in position]
                return (float(np.mean(ys)) if ys else 0.0, i)
            ids.sort(key=key)
        offset = (len(ids) - 1) / 2
        for row, ident in enumerate(ids):
            position[ident] = (-COLUMN * float(depth), ROW * (row - offset))
    return position


def _fit(position: dict[int, tuple[float, float]]) -> tuple[dict[int, tuple[float, float]],
                                                            bool]:
    """The layout centred on the origin, squeezed into WIDTH x HEIGHT; room for labels."""
    xy = np.array(list(position.values()), dtype=np.float64).reshape(-1, 2)
    low, high = xy.min(axis=0), xy.max(axis=0)
    extent = np.maximum(high - low, 1e-9)
    scale = np.minimum(1.0, np.array([WIDTH, HEIGHT]) / extent)
    centre = (low + high) / 2
    fitted: dict[int, tuple[float, float]] = {}
    for i, p in position.items():
        x, y = (np.array(p) - centre) * scale
        fitted[i] = (float(x), float(y))
    room = scale[0] * COLUMN >= LABEL_COLUMN and scale[1] * ROW >= LABEL_ROW
    return fitted, bool(room)


def lineage_graph(nodes: pd.DataFrame, edges: pd.DataFrame, colour_range: FitnessRange | None,
                  basis: str = "cell", total: int | None = None) -> LineageGraph:
    """The drawable graph of an ancestry.

    Parameters
    ----------
    nodes, edges : pandas.DataFrame
        As :class:`qdmod.analysis.AncestryGraph` holds them (``nodes``: ``id``,
        ``birth``, ``fitness``, ``depth``; ``edges``: ``parent``, ``child``,
        ``changed``, ``crossover``).
    colour_range : FitnessRange or None
        Colours the individuals by fitness (grey without a range).
    basis : str
    total : int, optional
        Size of the full ancestry; default ``len(nodes)``.

    Returns
    -------
    LineageGraph
        Laid out as the module docstring says.
    """
    position, room = _fit(_layout(nodes, edges))
    ids = nodes["id"].astype(np.int64).tolist()
    fitness = nodes["fitness"].to_numpy(np.float64)
    if colour_range is None:
        colours = np.tile(np.array(EMPTY, dtype=np.uint8), (len(ids), 1))
    else:
        colours = colour_range.colours(fitness)
    node_ids = [str(i) for i in ids]
    labels = [f"@{b}" for b in nodes["birth"].astype(np.int64).tolist()]
    positions = [position[i] for i in ids]
    radii = [14.0 if d == 0 else 9.0 for d in nodes["depth"].tolist()]
    edge_colours, links = [], []
    for parent, child, changed, crossover in zip(
            edges["parent"].tolist(), edges["child"].tolist(), edges["changed"].tolist(),
            edges["crossover"].tolist(), strict=True):
        marker = f"{parent}>{child}"
        node_ids.append(marker)
        labels.append((CROSSOVER if crossover else "")
                      + (CHANGED_LABEL if changed else UNCHANGED_LABEL))
        (x0, y0), (x1, y1) = position[parent], position[child]
        positions.append(((x0 + x1) / 2, (y0 + y1) / 2))
        radii.append(4.0)
        edge_colours.append(CHANGED if changed else UNCHANGED)
        links += [(str(parent), marker), (marker, str(child))]
    all_colours = np.concatenate([colours, np.array(edge_colours, dtype=np.uint8).reshape(-1, 4)])
    return LineageGraph(
        node_ids=node_ids, labels=labels, positions=np.array(positions, dtype=np.float64),
        colours=all_colours, radii=np.array(radii), edges=links, individuals=len(ids),
        show_labels=room, basis=basis, total=len(ids) if total is None else int(total),
    )
