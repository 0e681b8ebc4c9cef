"""Number formatting shared by the report's text and its statements."""

from __future__ import annotations

import math
from typing import Any

__all__ = [
    'fixed',
    'fmt',
    'num',
]


def num(value: Any) -> float:
    """A number of report.json as a float: NaN for None or anything but a number."""
    return float(value) if isinstance(value, int | float) else math.nan


def _signless_zero(text: str) -> str:
    """'-0', '-0.000': a value that rounds to zero is written without a sign."""
    return text[1:] if text.startswith('-') and not text.strip('-0.') else text


def fixed(value: float, digits: int) -> str:
    """A fixed-point number, never '-0'; '—' when not finite."""
    return _signless_zero(f'{value:.{digits}f}') if math.isfinite(value) else '—'


def fmt(value: float | None) -> str:
    """A figure for the text, never '-0'; '—' for None or a value that is not finite.

    4 significant digits from 1000, 3 decimals from 1, else 3 significant digits.
    """
    if value is None or not math.isfinite(value):
        return '—'
    mag = abs(value)
    if mag >= 1000:
        return f'{value:.4g}'
    if mag >= 1:
        return f'{value:.3f}'
    return _signless_zero(f'{value:.3g}')
