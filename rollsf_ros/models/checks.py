"""The one range rule of the package, and its one message shape.

Every range check (a model configuration's fields, a node parameter, a command-line
option) goes through :func:`check_range`; its error says
``<name> must be <requirement>, got <value>``, e.g. ``duration_s must be in (0, 7200] s,
got -1.0``. A caller that names the value its own way (argparse, a node-qualified
parameter) re-labels a :class:`RangeError` with its ``requirement``.
"""

from __future__ import annotations

import contextlib
import math
from numbers import Integral


class RangeError(ValueError):
    """A value outside its allowed range (or not a number).

    Attributes:
        name: The value's name, as given to :func:`check_range`.
        requirement: What the value must be, e.g. ``'in (0, 7200] s'``.
        value: The value given.
    """

    def __init__(self, name: str, requirement: str, value: object) -> None:
        super().__init__(f'{name} must be {requirement}, got {value!r}')
        self.name = name
        self.requirement = requirement
        self.value = value


def interval(
    lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False, allow_inf: bool = False
) -> str:
    """The range ``lo``..``hi`` in interval notation, e.g. ``'[0, 100000)'``.

    An infinite bound is open unless ``allow_inf`` (±inf itself is a value allowed).
    """
    left = '(' if lo_open or (math.isinf(lo) and not allow_inf) else '['
    right = ')' if hi_open or (math.isinf(hi) and not allow_inf) else ']'
    return f'{left}{lo:.12g}, {hi:.12g}{right}'  # 12 digits: 0.1/1e-6 shows 100000


def check_range(
    name: str,
    value: object,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = '',
    allow_inf: bool = False,
) -> float:
    """Return ``value`` as a float, or raise naming the parameter and its allowed range.

    Args:
        name: Parameter name, as the user writes it.
        value: The value given (a number, or text of one).
        lo: Lower bound (``-inf``: none).
        hi: Upper bound (``inf``: none).
        lo_open: Exclude ``lo``.
        hi_open: Exclude ``hi``.
        unit: Unit for the message.
        allow_inf: Accept ±inf (within the bounds).

    Returns:
        The value as a float.

    Raises:
        RangeError: Not a number (bools are not), NaN, infinite, or out of range.
    """
    v = math.nan  # not a number (bools are not): NaN
    if not isinstance(value, bool):
        with contextlib.suppress(TypeError, ValueError, OverflowError):
            v = float(value)  # type: ignore[arg-type]
    number = not math.isnan(v) and (allow_inf or not math.isinf(v))
    # an int is compared as it is (exact beyond 2**53: a stamp in ns)
    x = value if isinstance(value, int) else v
    if number and (x > lo if lo_open else x >= lo) and (x < hi if hi_open else x <= hi):
        return v
    allowed = interval(lo, hi, lo_open=lo_open, hi_open=hi_open, allow_inf=allow_inf)
    allowed += f' {unit}' if unit else ''
    if number:
        raise RangeError(name, f'in {allowed}', value)
    kind = 'a number' if allow_inf else 'a finite number'
    unbounded = math.isinf(lo) and math.isinf(hi)
    raise RangeError(name, kind if unbounded else f'{kind} in {allowed}', value)


def check_integer(name: str, value: object, lo: float = -math.inf, hi: float = math.inf) -> int:
    """Return ``value`` as an int, or raise as :func:`check_range` does (bools are not ints).

    Raises:
        RangeError: Not an integer (a float is not, even 2.0), or out of ``[lo, hi]``.
    """
    if not isinstance(value, Integral) or isinstance(value, bool):
        raise RangeError(name, f'an integer in {interval(lo, hi)}', value)
    check_range(name, int(value), lo, hi)
    return int(value)
