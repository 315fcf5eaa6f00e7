"""Numbers as the text of claims and reports: the one home of the formatters that
:mod:`aamrepro.analysis.claims` (its "ours" texts) and :mod:`aamrepro.presentation.report`
(its tables) share, so that a number reads the same wherever it appears.

Every formatter writes ``n/a`` for a missing or non-finite value.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["pct_text", "num_text", "pairs_text", "shares_text"]


def pct_text(x: float | None, digits: int = 1) -> str:
    """A share as a percentage: ``0.1234`` -> ``"12.3 %"``."""
    return "n/a" if x is None or not np.isfinite(x) else f"{100 * x:.{digits}f} %"


def num_text(x: Any, digits: int = 3) -> str:
    """A number: booleans as yes / no, integers with thousands separators, floats with
    ``digits`` decimals."""
    if x is None:
        return "n/a"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return f"{int(x):,}"
    x = float(x)
    if not np.isfinite(x):
        return "n/a"
    return f"{x:,.{digits}f}"


def pairs_text(pairs: Sequence[tuple[int, float]]) -> str:
    """Scenarios ``(N, s)`` as ``"(4,150), (12,250)"``; ``"none"`` for no pair."""
    return ", ".join(f"({int(n)},{float(s):g})" for n, s in pairs) if pairs else "none"


def shares_text(shares: Mapping[str, float]) -> str:
    """"maintain 79 %, vertical 12 %, ..." of a class -> share dict, largest first, no zeros."""
    return ", ".join(f"{c} {100 * v:.0f} %"
                     for c, v in sorted(shares.items(), key=lambda kv: -kv[1]) if v > 0)
