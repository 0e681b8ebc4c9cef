"""A node parameter's spec (name, default, unit, range, choices) and its check.

The machinery the parameter tables (:mod:`rollsf_ros.params`) are written in: a
:class:`ParamSpec` per parameter, which checks a value given for it, and the error a wrong
value raises. Nothing here imports rclpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rollsf_ros.errors import shown
from rollsf_ros.models.checks import RangeError, check_range

ParamValue = bool | int | float | str | list[float] | list[str] | list[int]


class ParameterError(ValueError):
    """A parameter or configuration value that is wrong (a user error: exit code 2)."""


# Checked before anything is built: the longest list (lanes, topics) and string (PATH_MAX).
MAX_ITEMS, MAX_TEXT = 256, 4096


def _check_size(where: str, value: Any) -> None:
    """A list of at most MAX_ITEMS, strings of at most MAX_TEXT characters."""
    if isinstance(value, list) and len(value) > MAX_ITEMS:
        msg = f'{where}: a list of {len(value)} items; at most {MAX_ITEMS}'
        raise ParameterError(msg)
    for v in value if isinstance(value, list) else [value]:
        if isinstance(v, str) and len(v) > MAX_TEXT:
            msg = f'{where}: a string of {len(v)} characters; at most {MAX_TEXT}'
            raise ParameterError(msg)


_KINDS: dict[type, str] = {
    bool: 'a bool',
    int: 'an integer',
    float: 'a double',
    str: 'a string',
    list: 'a list',
}
"""The ROS 2 parameter type names, as an error message says them."""


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter of a node: the user contract for that name.

    Args:
        name: Parameter name.
        default: Default value; its Python type fixes the ROS parameter type.
        description: What it is, in the field's words.
        unit: Unit of the value ('' when dimensionless).
        low: Lowest allowed value (numbers only).
        high: Highest allowed value (numbers only).
        choices: Allowed values (strings only).
        size: Exact length (lists only; None: any length).
    """

    name: str
    default: ParamValue
    description: str
    unit: str = ''
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    size: int | None = None

    def allowed(self) -> str:
        """The allowed values, as said in an error message."""
        if self.choices:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        if self.low is not None or self.high is not None:
            unit = f' {self.unit}' if self.unit else ''
            return f'{self.low} … {self.high}{unit}'
        if isinstance(self.default, list):
            count = f'{self.size} ' if self.size is not None else ''
            return f'a list of {count}{self._item_kind()[2:]}s'
        return _KINDS[type(self.default)]

    def _item_kind(self) -> str:
        """'a double' or 'a string': the element type of a list parameter."""
        default = self.default
        return _KINDS[type(default[0])] if isinstance(default, list) and default else 'a string'

    def check(self, node_name: str, value: Any) -> ParamValue:
        """Validate a value against this spec.

        Args:
            node_name: Node name, for the message.
            value: The value given.

        Returns:
            The value, unchanged.

        Raises:
            ParameterError: Wrong type, NaN, out of range or not among the choices; for a
                list, an element of the wrong type or not finite, or the wrong length.
        """
        where = f'{node_name}.{self.name}'
        _check_size(where, value)
        want = type(self.default)
        if want is list:
            return self._check_list(where, value)
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            msg = f'{where}: expected a double, got the integer {value} (write {value}.0)'
            raise ParameterError(msg)
        if isinstance(value, bool) is not (want is bool) or not isinstance(value, want):
            msg = (f'{where}: expected {_KINDS[want]}, got {shown(value)}; '
                   f'allowed: {self.allowed()}')
            raise ParameterError(msg)
        if isinstance(value, int | float) and not isinstance(value, bool):
            lo = -math.inf if self.low is None else self.low
            hi = math.inf if self.high is None else self.high
            try:
                check_range(where, value, lo, hi, unit=self.unit)
            except RangeError as e:
                raise ParameterError(str(e)) from None
        if self.choices and value not in self.choices:
            msg = f'{where} = {shown(value)} is not allowed; allowed: {self.allowed()}'
            raise ParameterError(msg)
        return value

    def _check_list(self, where: str, value: Any) -> ParamValue:
        """A list parameter: a list of the default's element type, finite, of its size."""
        if not isinstance(value, list):
            msg = f'{where}: expected {self.allowed()}, got {shown(value)}'
            raise ParameterError(msg)
        default = self.default
        item = type(default[0]) if isinstance(default, list) and default else str
        for v in value:
            if item is float and isinstance(v, int) and not isinstance(v, bool):
                msg = f'{where}: expected {self.allowed()}, got the integer {v} (write {v}.0)'
                raise ParameterError(msg)
            if isinstance(v, bool) is not (item is bool) or not isinstance(v, item):
                msg = f'{where}: expected {self.allowed()}, got {shown(value)}'
                raise ParameterError(msg)
            if isinstance(v, float) and not math.isfinite(v):
                msg = f'{where} = {shown(value)} holds a value that is not finite'
                raise ParameterError(msg)
        if self.size is not None and len(value) != self.size:
            msg = f'{where}: expected {self.allowed()}, got {len(value)}: {shown(value)}'
            raise ParameterError(msg)
        return value
