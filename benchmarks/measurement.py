"""One row of the performance table: a measured value, its unit and its target."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class Target:
    """A bound a measured value is judged against.

    Parameters
    ----------
    bound : float
        The bound, in the measurement's unit.
    kind : {"at_most", "at_least", "near"}
        Met when the value is at most / at least ``bound``, or within ``tolerance``
        (relative) of it.
    tolerance : float
        Relative tolerance of a "near" target.
    """

    bound: float
    kind: Literal["at_most", "at_least", "near"] = "at_most"
    tolerance: float = 0.0

    def met(self, value: float) -> bool:
        """Whether ``value`` meets the target (never for a non-finite value).

        Parameters
        ----------
        value : float

        Returns
        -------
        bool
        """
        if not math.isfinite(value):
            return False
        if self.kind == "at_most":
            return bool(value <= self.bound)
        if self.kind == "at_least":
            return bool(value >= self.bound)
        return bool(abs(value - self.bound) <= self.tolerance * abs(self.bound))

    def text(self) -> str:
        """The target as shown in the table, e.g. ``<= 1.5`` or ``1 ± 5%``.

        Returns
        -------
        str
        """
        if self.kind == "near":
            return f"{self.bound:g} ± {100 * self.tolerance:g}%"
        return f"{'<=' if self.kind == 'at_most' else '>='} {self.bound:g}"


def at_most(bound: float) -> Target:
    """A target met by values at most ``bound``.

    Parameters
    ----------
    bound : float

    Returns
    -------
    Target
    """
    return Target(bound, "at_most")


def at_least(bound: float) -> Target:
    """A target met by values at least ``bound``.

    Parameters
    ----------
    bound : float

    Returns
    -------
    Target
    """
    return Target(bound, "at_least")


def near(bound: float, tolerance: float) -> Target:
    """A target met by values within ``tolerance`` (relative) of ``bound``.

    Parameters
    ----------
    bound : float
    tolerance : float
        E.g. 0.05 for ± 5 %.

    Returns
    -------
    Target
    """
    return Target(bound, "near", tolerance)


@dataclass(frozen=True)
class Measurement:
    """One row of the performance table.

    Parameters
    ----------
    part : str
        The suite's part that measured it ("robot", "sphere", ...).
    measurement : str
        What was measured, with its conditions (robot size, terrain, iterations ...).
    value : float
        The measured value, in ``unit``.
    unit : str
        E.g. "s", "µs/step", "%", "x".
    target : Target, optional
        The bound it is judged against, when it has one.
    """

    part: str
    measurement: str
    value: float
    unit: str
    target: Target | None = None

    @property
    def ratio(self) -> float | None:
        """``value / target.bound`` (None without a target or with a zero bound)."""
        if self.target is None or self.target.bound == 0:
            return None
        return float(self.value) / self.target.bound

    @property
    def within_target(self) -> bool | None:
        """Whether the value meets its target (None without a target)."""
        return None if self.target is None else self.target.met(float(self.value))
