"""Argument checks shared across qdmod.

Type predicates that reject bools, and checks whose messages name the parameter and the
value.

The rule: an argument of the wrong type is a ``TypeError`` (for an integer parameter,
any non-integer, ``True`` and ``2.0`` included: :func:`check_int`), one of the right type
but out of range a ``ValueError``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from numbers import Integral, Real
from typing import Any

import numpy as np


def is_integer(value: Any) -> bool:
    """An integer (numpy's included), not a bool."""
    return isinstance(value, Integral) and not isinstance(value, bool | np.bool_)


def is_real(value: Any) -> bool:
    """A real number (numpy's included), not a bool."""
    return isinstance(value, Real) and not isinstance(value, bool | np.bool_)


def check_int(name: str, value: Any, minimum: int | None = None,
              maximum: int | None = None) -> int:
    """``value`` as an int if it is an integer in ``[minimum, maximum]``.

    NumPy integers are included, bools are not. This is qdmod's one rule for integer
    arguments: a value that is not an integer (a bool, a float such as ``2.0``, a string)
    is a ``TypeError``; an integer out of range is a ``ValueError``. Both messages name
    the parameter and the value.

    Parameters
    ----------
    name : str
        The parameter, as the message names it.
    value : Any
        The argument.
    minimum, maximum : int, optional
        Inclusive bounds; None for none.

    Returns
    -------
    int
        ``value`` as a Python int.

    Raises
    ------
    TypeError
        If ``value`` is not an integer (bools and floats such as ``2.0`` included).
    ValueError
        If it is below ``minimum`` or above ``maximum``.
    """
    wanted = _integer_range(minimum, maximum)
    if not is_integer(value):
        raise TypeError(f"{name} must be {wanted}, got {shown(value)}")
    if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        raise ValueError(f"{name} must be {wanted}, got {shown(value)}")
    return int(value)


def _integer_range(minimum: int | None, maximum: int | None) -> str:
    """What a message says is wanted: "an integer >= 1", "an integer in [0, 3]" ..."""
    if minimum is not None and maximum is not None:
        return f"an integer in [{minimum}, {maximum}]"
    if minimum is not None:
        return f"an integer >= {minimum}"
    if maximum is not None:
        return f"an integer <= {maximum}"
    return "an integer"


def shown(value: Any, max_bits: int = 64) -> str:
    """``repr(value)``, huge integers and long texts cut, for an error message.

    An integer of more than ``max_bits`` bits is named by its size, not its digits.
    """
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > max_bits:
        return f"an integer of {value.bit_length()} bits"
    try:
        text = repr(value)
    except Exception:
        text = f"<{type(value).__name__}>"
    return text if len(text) <= 80 else text[:77] + "..."


def check_non_negative(name: str, value: Any) -> float:
    """``value`` as a float if it is a finite real number (not a bool) >= 0.

    Raises
    ------
    TypeError
        If ``value`` is not a real number.
    ValueError
        If it is NaN, infinite or negative.
    """
    if not is_real(value):
        raise TypeError(f"{name} must be a finite number >= 0, got {value!r}")
    try:
        finite = math.isfinite(value)
    except OverflowError:  # an int beyond float range
        finite = False
    if not (finite and value >= 0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


def int_argument(minimum: int) -> Callable[[str], int]:
    """An argparse ``type=`` parsing an integer of at least ``minimum``.

    The parser it returns raises argparse's usage error, naming what was expected and
    the text given.
    """
    import argparse

    wanted = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {value}")
        return value

    return parse


#: An argparse ``type=``: an integer >= 1.
positive_int_argument = int_argument(1)
