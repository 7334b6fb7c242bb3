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

Layout, at a fixed scale so that every label is readable at the view's default zoom
(the :data:`WIDTH` x :data:`HEIGHT` box that the default blueprint shows, about one
unit a screen pixel in a 1600 x 1000 window): the root (the individual whose lineage
it is) at the top right, each generation back (``depth``) one column further on, up
to :data:`COLUMNS` generations a line; older generations go on in the line below,
which runs the other way (a snake: the first line runs leftwards from the best, the
second rightwards from the left end, and so on), so that an edge from one line into
the line above stays at the end where they meet, its edge node outside the columns,
and crosses no other node. The newest generations are on top. The nodes of a column
are ordered by the mean height of their children to keep edges short. A lineage
taller than the box goes on below it: pan or zoom out to see it.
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
#: Horizontal distance between generations and vertical distance between siblings,
#: in view units (about screen pixels at the default zoom): room for a label such as
#: ``@123456`` and for the edge node between two generations.
COLUMN = 120.0
ROW = 44.0
#: The box the default blueprint's lineage view shows (its visual bounds), centred on
#: the origin.
WIDTH = 760.0
HEIGHT = 420.0
#: Space kept free inside the box, around the layout (room for the edge nodes of the
#: edges between lines, half a column outside the columns).
MARGIN = 60.0
#: Generations per line: as many columns as fit in the box.
COLUMNS = int((WIDTH - 2 * MARGIN) // COLUMN) + 1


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
        Whether the labels are shown: always, the layout leaves room for them.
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


def _layout(nodes: pd.DataFrame, edges: pd.DataFrame) -> tuple[dict[int, tuple[float, float]],
                                                          dict[int, int]]:
    """Positions and line of every individual (see the module docstring)."""
    children: dict[int, list[int]] = {}
    for parent, child in zip(edges["parent"].tolist(), edges["child"].tolist(), strict=True):
        children.setdefault(parent, []).append(child)
    columns: dict[int, list[int]] = {}
    position: dict[int, tuple[float, float]] = {}
    for group, column in nodes.groupby("depth", sort=True):
        depth = cast(int, group)  # a value of the int column "depth"
        ids = column["id"].tolist()
        if depth > 0:
            def key(i: int) -> tuple[float, int]:
                ys = [position[c][1] for c in children.get(i, []) if c in position]
                return (float(np.mean(ys)) if ys else 0.0, i)
            ids.sort(key=key)
        columns[depth] = ids
        for row, ident in enumerate(ids):  # provisional: only the order matters here
            position[ident] = (0.0, row - (len(ids) - 1) / 2)
    right = WIDTH / 2 - MARGIN
    top = -HEIGHT / 2 + MARGIN
    line_of: dict[int, int] = {}
    depths = sorted(columns)
    for line in range(0, (max(depths) // COLUMNS + 1) if depths else 0):
        in_line = [d for d in depths if d // COLUMNS == line]
        if not in_line:
            continue
        rows = max(len(columns[d]) for d in in_line)
        middle = top + ROW * (rows - 1) / 2
        for depth in in_line:
            ids = columns[depth]
            offset = (len(ids) - 1) / 2
            for row, ident in enumerate(ids):
                step = depth % COLUMNS if line % 2 == 0 else COLUMNS - 1 - depth % COLUMNS
                position[ident] = (right - COLUMN * float(step),
                                   middle + ROW * (row - offset))
                line_of[ident] = line
        top += ROW * (rows + 1)
    return position, line_of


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
    position, line_of = _layout(nodes, edges)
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
        if x0 == x1 and line_of[parent] != line_of[child]:  # where two lines meet
            outside = -COLUMN / 2 if x1 < 0 else COLUMN / 2
            positions.append((x1 + outside, (y0 + y1) / 2))
        else:
            positions.append(((x0 + x1) / 2, (y0 + y1) / 2))
        radii.append(4.0)
        edge_colours.append(CHANGED if changed else UNCHANGED)
        links += [(str(parent), marker), (marker, str(child))]
    all_colours = np.concatenate([colours, np.array(edge_colours, dtype=np.uint8).reshape(-1, 4)])
    return LineageGraph(
        node_ids=node_ids, labels=labels, positions=np.array(positions, dtype=np.float64),
        colours=all_colours, radii=np.array(radii), edges=links, individuals=len(ids),
        show_labels=True, basis=basis, total=len(ids) if total is None else int(total),
    )
