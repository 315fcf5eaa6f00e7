"""The training convergence check (model §12; paper §Training Convergence Check, claim C10).

The relative change of the 100-episode moving average of the episode reward between episodes
19,990 and 20,000; training is called converged when it is below 3 %. A top-level module
(beside :mod:`aamrepro.config`): :mod:`aamrepro.learn.train` writes it into ``metrics.json``
and the figures and claims (:mod:`aamrepro.presentation.plots`, :mod:`aamrepro.analysis.claims`)
read it, so neither layer depends on the other for it (a figure stage does not depend on the
learner).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["moving_average", "ConvergenceResult", "convergence_check"]


def moving_average(x: np.ndarray | Sequence[float], window: int,
                   min_periods: int | None = 1) -> np.ndarray:
    """Trailing moving average: value e = mean of x[e-window+1 .. e] (fewer at the start).

    ``min_periods=None`` requires a full window (NaN before it), as the convergence check does.
    """
    s = pd.Series(np.asarray(x, dtype=float))
    mp = window if min_periods is None else min_periods
    return s.rolling(window, min_periods=mp).mean().to_numpy()


@dataclass(frozen=True)
class ConvergenceResult:
    """The training convergence check (paper §Training Convergence Check, claim C10)."""

    episode_before: int  # 1-based episode number E - lag (paper: 19,990)
    episode_end: int  # 1-based episode number E (paper: 20,000)
    ma_before: float
    ma_end: float
    rel_change: float  # |ma_end - ma_before| / |ma_before|
    tol: float
    converged: bool
    ma_first: float  # first full-window moving average (paper: about -20,000)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def convergence_check(rewards: np.ndarray | Sequence[float], window: int = 100, lag: int = 10,
                      tol: float = 0.03) -> ConvergenceResult:
    """Relative change of the ``window``-episode moving average between episodes E-lag and E.

    E is the last episode; the paper compares episodes 19,990 and 20,000 of 20,000 with a
    100-episode window and calls training converged when the change is < 3 %. The change is
    relative to the earlier value, in magnitude: ``|MA_E - MA_{E-lag}| / |MA_{E-lag}|``.
    Needs at least ``window + lag`` episodes so that both averages use full windows.
    """
    r = np.asarray(rewards, dtype=float)
    if r.ndim != 1 or r.size < window + lag:
        raise ValueError(f"the convergence check needs >= window + lag = {window + lag} "
                         f"episode rewards, got {r.size}")
    ma = moving_average(r, window, min_periods=None)
    end, before = ma[-1], ma[-1 - lag]
    rel = abs(end - before) / abs(before) if before != 0 else np.inf
    return ConvergenceResult(episode_before=r.size - lag, episode_end=r.size,
                             ma_before=float(before), ma_end=float(end), rel_change=float(rel),
                             tol=float(tol), converged=bool(rel < tol),
                             ma_first=float(ma[window - 1]))
