"""The fitness colour scale shared by the heatmap and the lineage graph.

Colours come from one 256-entry lookup table (viridis, as in matplotlib and the Rerun
viewer: dark purple for the low end of the range, yellow for the high end) over a
fitness range that stays fixed for the whole run, so one colour means one fitness in
every batch and view. The table is interpolated from :data:`VIRIDIS` (within 3/255 of
matplotlib's), so that logging needs no plotting library.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

#: RGBA of an empty (reachable) archive cell and of a node without fitness.
EMPTY = (72, 72, 72, 255)
#: RGBA of a cell the task declares unreachable (transparent: the view's background).
UNREACHABLE = (0, 0, 0, 0)


#: Viridis at 33 evenly spaced points of [0, 1], RGB.
VIRIDIS = (
    (68, 1, 84), (71, 13, 96), (72, 24, 106), (72, 35, 116), (71, 45, 123), (69, 55, 129),
    (66, 64, 134), (62, 73, 137), (59, 82, 139), (55, 91, 141), (51, 99, 141),
    (47, 107, 142), (44, 114, 142), (41, 122, 142), (38, 130, 142), (35, 137, 142),
    (33, 145, 140), (31, 152, 139), (31, 160, 136), (34, 167, 133), (40, 174, 128),
    (50, 182, 122), (63, 188, 115), (78, 195, 107), (94, 201, 98), (112, 207, 87),
    (132, 212, 75), (152, 216, 62), (173, 220, 48), (194, 223, 35), (216, 226, 25),
    (236, 229, 27), (253, 231, 37),
)


@cache
def lookup_table() -> np.ndarray:
    """``(256, 4)`` uint8 RGBA viridis lookup table, opaque."""
    anchors = np.array(VIRIDIS, dtype=np.float64)
    where = np.linspace(0.0, 1.0, len(anchors))
    x = np.linspace(0.0, 1.0, 256)
    rgb = np.stack([np.interp(x, where, anchors[:, c]) for c in range(3)], axis=1)
    return np.concatenate([np.round(rgb), np.full((256, 1), 255.0)], axis=1).astype(np.uint8)


@dataclass(frozen=True)
class FitnessRange:
    """A fixed fitness interval mapped onto the colour scale.

    Attributes
    ----------
    low, high : float
        Fitness shown as the first and the last colour; values outside are clipped.
    source : str
        How the range was chosen: "given", "task" or "first batch".
    """

    low: float
    high: float
    source: str = "given"

    def __post_init__(self) -> None:
        """Checks that ``low`` and ``high`` are finite and ``low < high``."""
        if not (np.isfinite(self.low) and np.isfinite(self.high) and self.low < self.high):
            raise ValueError(f"fitness range needs finite low < high, got "
                             f"({self.low}, {self.high})")

    @classmethod
    def from_values(cls, values: np.ndarray, floor: float | None = None) -> FitnessRange | None:
        """The range chosen from a first batch: ``[min - 2 w, max + w]``, ``w = max - min``.

        Elites found later in far cells are mostly worse than the first batch, and the
        best gets better: on qdmod's arm and sphere tasks the first batch's range
        widened so holds about 90 % of the final archive (the rest is clipped to the
        end colours). ``floor`` (a known lower bound of the fitness, such as the task's
        QD-score offset) caps the low end. A batch whose values are all equal gets
        ``w = max(1, |value|)``. Returns None when no value is finite.
        """
        finite = np.asarray(values, dtype=np.float64)
        finite = finite[np.isfinite(finite)]
        if not len(finite):
            return None
        low, high = float(finite.min()), float(finite.max())
        span = high - low
        if span <= 1e-12 * max(1.0, abs(high)):
            span = max(1.0, abs(high))
        start = low - 2.0 * span
        if floor is not None and np.isfinite(floor) and floor <= low:
            start = max(start, float(floor))
        return cls(start, high + span, "first batch")

    def colours(self, values: np.ndarray, empty: tuple[int, ...] = EMPTY) -> np.ndarray:
        """RGBA uint8 colours ``values.shape + (4,)``; NaN gets ``empty``."""
        values = np.asarray(values, dtype=np.float64)
        scaled = (values - self.low) / (self.high - self.low)
        index = np.clip(np.nan_to_num(scaled, nan=0.0) * 255.0, 0, 255).astype(np.int64)
        out = lookup_table()[index]
        out[np.isnan(values)] = empty
        return out


@dataclass(frozen=True)
class SeriesStyle:
    """How one metric series is drawn: its display name and colour.

    Attributes
    ----------
    name : str
        Name of the series in the viewer (hover, legend, selection panel).
    colour_name : str
        The colour in words, used in the plot titles (the plots have no legend).
    rgb : tuple of int
        The colour (sRGB, 0-255).
    short : str
        The name in a plot title, when shorter than ``name`` (default ``name``).
    width : float
        Line width (UI points). Coverage of all cells is drawn wider than coverage of
        the reachable ones, so that both show where they are equal (every cell
        reachable).
    """

    name: str
    colour_name: str
    rgb: tuple[int, int, int]
    width: float = 2.0
    short: str = ""

    @property
    def title_name(self) -> str:
        """The name used in a plot title: ``short`` if given, else ``name``."""
        return self.short or self.name


#: A name and a colour for every metric series (``metrics/<column>``). Colours are from
#: Okabe and Ito's palette for colour-blind readers, with one neutral grey; the series
#: that share a plot (:data:`qdmod.viewer.blueprint.METRIC_PLOTS`) differ by more than
#: 40 in CIE L*a*b* (:func:`lab_distance`) and each stands out from the viewer's dark
#: background.
SERIES_STYLE: dict[str, SeriesStyle] = {
    "best_fitness": SeriesStyle("best", "orange", (230, 159, 0)),
    "batch_best_fitness": SeriesStyle("batch best", "blue", (86, 180, 233), short="batch"),
    "mean_fitness": SeriesStyle("mean", "pink", (204, 121, 167)),
    "coverage": SeriesStyle("all cells", "green", (0, 158, 115), 5.0),
    "coverage_reachable": SeriesStyle("reachable", "yellow", (240, 228, 66)),
    "qd_score": SeriesStyle("QD-score", "vermilion", (213, 94, 0)),
    "num_elites": SeriesStyle("elites", "blue", (86, 180, 233)),
    "batch_size": SeriesStyle("batch size", "grey", (170, 170, 170)),
    "batch_failed": SeriesStyle("failed in batch", "vermilion", (213, 94, 0)),
    "elapsed_s": SeriesStyle("elapsed (s)", "grey", (170, 170, 170)),
}


def lab(rgb: tuple[int, int, int] | np.ndarray) -> np.ndarray:
    """CIE L*a*b* (D65) of an sRGB colour (0-255): a roughly perceptual space."""
    c = np.asarray(rgb, dtype=np.float64)[..., :3] / 255.0
    linear = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    xyz = linear @ np.array([[0.4124564, 0.2126729, 0.0193339],
                             [0.3575761, 0.7151522, 0.1191920],
                             [0.1804375, 0.0721750, 0.9503041]])
    xyz = xyz / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]),
                     200 * (f[..., 1] - f[..., 2])], axis=-1)


def lab_distance(a: tuple[int, int, int] | np.ndarray,
                 b: tuple[int, int, int] | np.ndarray) -> float:
    """CIE76 colour difference (Delta E) of two sRGB colours; about 2.3 is just noticeable."""
    return float(np.linalg.norm(lab(a) - lab(b)))
