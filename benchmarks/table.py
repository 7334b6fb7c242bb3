"""The performance table: measurements as a DataFrame, as markdown, and written to a file."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.measurement import Measurement

#: The table's columns, in order.
COLUMNS = ("part", "measurement", "value", "unit", "target", "ratio", "within_target")
#: File suffixes :func:`write_table` writes.
SUFFIXES = (".csv", ".md")


def measurements_frame(measurements: Sequence[Measurement]) -> pd.DataFrame:
    """The measurements as a table.

    Parameters
    ----------
    measurements : sequence of Measurement

    Returns
    -------
    pandas.DataFrame
        Columns :data:`COLUMNS`: ``target`` as text ("<= 1.5", empty without one),
        ``ratio`` = value / target bound and ``within_target`` (True / False, None
        without a target).
    """
    rows = [{"part": m.part, "measurement": m.measurement, "value": float(m.value),
             "unit": m.unit, "target": "" if m.target is None else m.target.text(),
             "ratio": m.ratio, "within_target": m.within_target} for m in measurements]
    return pd.DataFrame(rows, columns=list(COLUMNS))


def format_number(value: object) -> str:
    """A value as shown in the markdown table: three or four significant digits.

    Parameters
    ----------
    value : object
        A number, None or NaN (shown empty), or anything else (shown as ``str``).

    Returns
    -------
    str
    """
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if not isinstance(value, int | float | np.number):
        return str(value)
    value = float(value)
    if not math.isfinite(value):
        return str(value)
    size = abs(value)
    if size >= 100 or value == int(value):
        return f"{value:.0f}"
    if size >= 10:
        return f"{value:.1f}"
    if size >= 1:
        return f"{value:.2f}"
    return f"{value:.3g}"


def markdown(frame: pd.DataFrame) -> str:
    """The table as a markdown table with aligned columns (numbers right-aligned).

    Parameters
    ----------
    frame : pandas.DataFrame
        As made by :func:`measurements_frame`.

    Returns
    -------
    str
        Header, separator and one line per row, without a final newline.
    """
    numeric = {"value", "ratio"}
    cells = [[format_number(v).replace("|", "\\|") for v in row]
             for row in frame.itertuples(index=False)]
    names = list(frame.columns)
    widths = [max([len(name)] + [len(row[i]) for row in cells]) for i, name in enumerate(names)]

    def line(values: Sequence[str]) -> str:
        padded = [v.rjust(w) if n in numeric else v.ljust(w)
                  for v, w, n in zip(values, widths, names, strict=True)]
        return "| " + " | ".join(padded) + " |"

    rule = ["-" * (w - 1) + ":" if n in numeric else "-" * w for w, n in zip(widths, names,
                                                                            strict=True)]
    return "\n".join([line(names), line(rule), *(line(row) for row in cells)])


def write_table(frame: pd.DataFrame, path: Path, header: str) -> Path:
    """Writes the table to ``path``: CSV or markdown by its suffix.

    Parameters
    ----------
    frame : pandas.DataFrame
        As made by :func:`measurements_frame`.
    path : Path
        ``FILE.csv`` (full-precision values, read back with
        ``pandas.read_csv(path, comment="#")``) or ``FILE.md``.
    header : str
        One line written first (as a ``#`` comment in a CSV file).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        For another suffix.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"{path}: the table is written as .csv or .md, not {suffix!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".csv":
        path.write_text(f"# {header}\n" + frame.to_csv(index=False), encoding="utf-8")
    else:
        path.write_text(f"{header}\n\n{markdown(frame)}\n", encoding="utf-8")
    return path
