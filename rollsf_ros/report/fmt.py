"""Number formatting shared by the report's text and its statements."""

from __future__ import annotations

import math
from typing import Any


def _num(value: Any) -> float:
    return float(value) if isinstance(value, int | float) else math.nan


def _fmt(value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return '—'
    mag = abs(value)
    if mag >= 1000:
        return f'{value:.4g}'
    if mag >= 1:
        return f'{value:.3f}'
    return f'{value:.3g}'
