"""The archive as a heatmap: the fitness grid, its picture and the new elites on it.

Two entities hold the archive:

``archive/fitness``
    An ``rr.Tensor`` of the raw grid: shape ``resolution``, one fitness per cell in
    pyribs' cell order (``grid[i, j]`` is the cell of index ``(i, j)``), NaN where the
    cell is empty, dimensions named after the descriptors, and the run's fixed colour
    range as its value range. This is the data (the Tensor view shows the values on
    hover).
``archive/heatmap``
    An ``rr.Image`` of the same grid drawn in the fixed colour scale, the first
    descriptor along the image's width and the second upwards, with empty cells grey
    and unreachable cells transparent (the viewer's background), because the Tensor
    view paints NaN in the colour of the maximum. With more than two descriptors the
    picture shows the best over the others; with one, a single row.

The 2D view draws its picture in cell units: pixel ``(u, v)`` of the image is the cell
``(u, height - 1 - v)``. :func:`descriptor_pixels` places descriptor values in the same
units, for the new elites and the axis labels.
"""

from __future__ import annotations

import warnings

import numpy as np
from ribs.archives import GridArchive

from qdmod.descriptor_space import DescriptorSpace
from qdmod.viewer.colours import UNREACHABLE, FitnessRange


def fitness_grid(archive: GridArchive | dict[str, np.ndarray],
                 space: DescriptorSpace) -> np.ndarray:
    """The best fitness of every cell, shape ``space.resolution``, NaN where empty.

    Parameters
    ----------
    archive : GridArchive or dict
        The archive, or its ``data(["index", "objective"])``.
    space : DescriptorSpace
        The archive's descriptor space.
    """
    data = archive if isinstance(archive, dict) else archive.data(["index", "objective"])
    grid = np.full(space.cells, np.nan)
    grid[np.asarray(data["index"], dtype=np.int64)] = data["objective"]
    return grid.reshape(space.resolution)


def _plane(values: np.ndarray) -> np.ndarray:
    """A grid reduced to 2 dimensions (first descriptor, second descriptor)."""
    if values.ndim == 1:
        return values[:, None]
    if values.ndim == 2:
        return values
    with warnings.catch_warnings():  # all-NaN columns stay NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        plane: np.ndarray = np.nanmax(values.reshape(*values.shape[:2], -1), axis=2)
        return plane


def heatmap_image(grid: np.ndarray, space: DescriptorSpace,
                  colour_range: FitnessRange | None) -> np.ndarray:
    """The ``(height, width, 4)`` uint8 RGBA picture of a fitness grid.

    Parameters
    ----------
    grid : numpy.ndarray
        From :func:`fitness_grid`.
    space : DescriptorSpace
        For the reachable-cell mask.
    colour_range : FitnessRange or None
        None (no fitness seen yet) paints every cell empty.
    """
    plane = _plane(grid)
    if colour_range is None:
        colours = FitnessRange(0.0, 1.0).colours(np.full(plane.shape, np.nan))
    else:
        colours = colour_range.colours(plane)
    if space.reachable is not None:
        reachable = _plane(space.reachable.astype(np.float64)) > 0
        colours[~reachable & np.isnan(plane)] = UNREACHABLE
    return np.ascontiguousarray(colours.transpose(1, 0, 2)[::-1])


def descriptor_pixels(descriptors: np.ndarray, space: DescriptorSpace) -> np.ndarray:
    """``(n, 2)`` positions of descriptor vectors in the picture's pixel units."""
    descriptors = np.atleast_2d(np.asarray(descriptors, dtype=np.float64))
    lower = np.array(space.lower)
    upper = np.array(space.upper)
    res = np.array(space.resolution, dtype=np.float64)
    scaled = (np.clip(descriptors, lower, upper) - lower) / (upper - lower) * res
    x = scaled[:, 0]
    height = res[1] if space.dim > 1 else 1.0
    y = height - scaled[:, 1] if space.dim > 1 else np.full(len(x), 0.5)
    return np.stack([x, y], axis=1)


def cell_pixel(index: int, space: DescriptorSpace) -> tuple[float, float]:
    """Top-left corner, in the picture's pixel units, of the cell of flat ``index``."""
    cell = np.unravel_index(int(index), space.resolution)
    if space.dim == 1:
        return float(cell[0]), 0.0
    return float(cell[0]), float(space.resolution[1] - 1 - cell[1])


def axis_labels(space: DescriptorSpace) -> tuple[np.ndarray, list[str]]:
    """Positions (pixel units, outside the picture) and texts naming the axes."""
    width = space.resolution[0]
    height = space.resolution[1] if space.dim > 1 else 1
    positions = [(width / 2, height + 1.5)]
    texts = [f"{space.names[0]} \u2192  [{space.lower[0]:g}, {space.upper[0]:g}]"]
    if space.dim > 1:
        positions.append((-1.5, height / 2))
        texts.append(f"{space.names[1]} \u2191  [{space.lower[1]:g}, {space.upper[1]:g}]")
    if space.dim > 2:
        positions.append((width / 2, -1.5))
        texts.append("best over " + ", ".join(space.names[2:]))
    return np.array(positions, dtype=np.float64), texts
