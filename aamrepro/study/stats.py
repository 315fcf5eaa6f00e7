"""Confidence intervals over training seeds (issue 13 item 4; SPEC §18 "studies").

A study trains its DQNs with a few seeds (the primary study: 3). Each claim's metric of SPEC
§16 is computed per seed and summarised as a mean with a 95 % confidence interval over the
seeds by :func:`mean_ci`.

Method (``method="auto"``, the default):

- n = 1: no interval, ``(v, nan, nan)``;
- 2 <= n < 5: the Student t-interval, mean +- t_{(1+c)/2, n-1} s / sqrt(n) (s the sample
  standard deviation, ddof = 1). With 3 seeds a bootstrap can draw only 10 distinct resample
  means and its percentile / BCa interval is far too narrow (it never reaches beyond the
  observed range), so the t-interval, exact for normal data and conservative in width, is the
  standard choice for so few values;
- n >= 5: ``scipy.stats.bootstrap`` with the BCa method, 9,999 resamples and a fixed
  ``numpy.random.Generator`` (seed :data:`BOOTSTRAP_SEED`), so that the report is byte
  identical for the same inputs.

``method`` may also name ``"t"``, ``"percentile"``, ``"basic"`` or ``"BCa"`` explicitly. Values
that are not finite (a claim that is "not comparable" in a seed) are dropped first; ``n``
counts the finite ones. All values equal: the interval is that value (no spread).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

__all__ = ["BOOTSTRAP_SEED", "N_RESAMPLES", "T_BELOW", "ci_method", "mean_ci", "ci_summary",
           "ci_text"]

#: Seed of the bootstrap's Generator (fixed: the report is deterministic).
BOOTSTRAP_SEED: int = 20261215
#: Number of bootstrap resamples.
N_RESAMPLES: int = 9_999
#: Below this many values ``method="auto"`` uses the t-interval instead of the bootstrap.
T_BELOW: int = 5

_METHODS = ("auto", "t", "percentile", "basic", "BCa")


def _finite(values: Iterable[Any]) -> np.ndarray:
    x = np.asarray([np.nan if v is None else float(v) for v in values], dtype=float)
    return x[np.isfinite(x)]


def ci_method(n: int, method: str = "auto") -> str:
    """The method :func:`mean_ci` applies to ``n`` finite values (``"none"`` for n < 2)."""
    if method not in _METHODS:
        raise ValueError(f"method {method!r}; allowed: {', '.join(_METHODS)}")
    if n < 2:
        return "none"
    if method == "auto":
        return "t" if n < T_BELOW else "BCa"
    return method


def mean_ci(values: Iterable[Any], confidence: float = 0.95, method: str = "auto",
            *, n_resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED
            ) -> tuple[float, float, float]:
    """``(mean, lo, hi)`` of ``values`` over seeds with a ``confidence`` interval.

    See the module docstring for the method; 0 finite values give ``(nan, nan, nan)``, one gives
    ``(v, nan, nan)``.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence}; must lie in (0, 1)")
    x = _finite(values)
    n = int(x.size)
    how = ci_method(n, method)
    if n == 0:
        return (math.nan, math.nan, math.nan)
    mean = float(x.mean())
    if how == "none":
        return (mean, math.nan, math.nan)
    if np.all(x == x[0]):
        return (mean, mean, mean)
    if how == "t":
        from scipy import stats

        half = float(stats.t.ppf(0.5 + confidence / 2.0, df=n - 1)) * float(
            x.std(ddof=1)) / math.sqrt(n)
        return (mean, mean - half, mean + half)
    from scipy import stats

    res = stats.bootstrap((x,), np.mean, n_resamples=n_resamples, confidence_level=confidence,
                          method=how, vectorized=True, rng=np.random.default_rng(seed))
    lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    return (mean, lo, hi)


def ci_summary(values: Iterable[Any], confidence: float = 0.95, method: str = "auto"
               ) -> dict[str, Any]:
    """:func:`mean_ci` as a JSON-able dict: ``n``, ``mean``, ``lo``, ``hi``, ``method``,
    ``confidence``."""
    vals = list(values)
    n = int(_finite(vals).size)
    mean, lo, hi = mean_ci(vals, confidence, method)
    return {"n": n, "mean": mean, "lo": lo, "hi": hi, "method": ci_method(n, method),
            "confidence": confidence}


def ci_text(mean: float | None, lo: float | None = None, hi: float | None = None, *,
            digits: int = 3, percent: bool = False) -> str:
    """``"m [lo, hi]"`` (``percent``: the values x 100 with " %"); ``"m"`` alone without an
    interval, ``"n/a"`` without a mean."""
    def f(v: float) -> str:
        return f"{100 * v:,.{digits}f}" if percent else f"{v:,.{digits}f}"

    def ok(v: float | None) -> bool:
        return v is not None and math.isfinite(float(v))

    if not ok(mean):
        return "n/a"
    unit = " %" if percent else ""
    if not (ok(lo) and ok(hi)):
        return f"{f(float(mean))}{unit}"
    return f"{f(float(mean))}{unit} [{f(float(lo))}, {f(float(hi))}]"
