"""Plain-text tables: rows of strings as aligned columns (the report, Monte Carlo, budget)."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Sequence

__all__ = ['aligned_columns']


def aligned_columns(rows: Sequence[Sequence[str]], left: int = 1) -> list[str]:
    """Rows as aligned columns: the first ``left`` to the left, the rest to the right.

    Args:
        rows: Equal-length rows of cells (headers first).
        left: Columns aligned to the left.

    Returns:
        One line per row, columns two spaces apart, no trailing blanks.
    """
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return [
        '  '.join(
            c.ljust(w) if i < left else c.rjust(w)
            for i, (c, w) in enumerate(zip(r, widths, strict=True))
        ).rstrip()
        for r in rows
    ]
