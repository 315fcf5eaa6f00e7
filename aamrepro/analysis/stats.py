"""Confidence intervals over training seeds (issue 13 item 4; model §18 "studies").

A study trains its DQNs with a few seeds (the primary study: 3). Each claim's metric of
model §16 is computed per seed and summarised as a mean with a 95 % confidence interval over the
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

Shares (``scale="logit"``, issue 21 item 6): a share p in [0, 1] (LOS agent-step share, valid
exits, an action share) gets its interval on the logit scale: the values are clipped to
[:data:`LOGIT_EPS`, 1 - :data:`LOGIT_EPS`], transformed to log(p / (1 - p)), the interval of
the method above is computed there and transformed back with the logistic function, so it
always lies inside [0, 1] (a linear t-interval of three shares near 0 reaches below 0). The
centre reported stays the arithmetic mean of the shares. Differences of shares and other
quantities keep the linear scale.

:func:`interval_verdict` compares an interval with one value (a baseline's, which has no
interval: it needs no training): "better" / "worse" only when the whole interval lies on one
side of the value, else "not distinguishable" (or "no interval" with one seed).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

__all__ = ["BOOTSTRAP_SEED", "N_RESAMPLES", "T_BELOW", "LOGIT_EPS", "SCALES", "ci_method",
           "mean_ci", "ci_summary", "ci_text", "interval_verdict", "BETTER", "WORSE",
           "UNDECIDED", "NO_INTERVAL"]

#: Seed of the bootstrap's Generator (fixed: the report is deterministic).
BOOTSTRAP_SEED: int = 20261215
#: Number of bootstrap resamples.
N_RESAMPLES: int = 9_999
#: Below this many values ``method="auto"`` uses the t-interval instead of the bootstrap.
T_BELOW: int = 5

#: Shares are clipped to [LOGIT_EPS, 1 - LOGIT_EPS] before the logit (0 and 1 have none).
LOGIT_EPS: float = 1e-4
#: Scales of an interval: ``linear`` (the values as they are) or ``logit`` (shares in [0, 1]).
SCALES: tuple[str, ...] = ("linear", "logit")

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
            *, n_resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED,
            scale: str = "linear") -> tuple[float, float, float]:
    """``(mean, lo, hi)`` of ``values`` over seeds with a ``confidence`` interval.

    See the module docstring for the method; 0 finite values give ``(nan, nan, nan)``, one gives
    ``(v, nan, nan)``. ``scale="logit"``: the values are shares in [0, 1] and the interval is
    computed on their logits (module docstring); ValueError for a value outside [0, 1].
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence}; must lie in (0, 1)")
    if scale not in SCALES:
        raise ValueError(f"scale = {scale!r}; allowed: {', '.join(SCALES)}")
    x = _finite(values)
    if scale == "logit":
        if x.size and (x.min() < 0.0 or x.max() > 1.0):
            raise ValueError(f"scale = 'logit' needs shares in [0, 1]; got values in "
                             f"[{x.min():g}, {x.max():g}]")
        mean_lin = float(x.mean()) if x.size else math.nan
        if x.size < 2 or np.all(x == x[0]):
            return mean_ci(x, confidence, method, n_resamples=n_resamples, seed=seed)
        from scipy.special import expit, logit

        _, lo, hi = mean_ci(logit(np.clip(x, LOGIT_EPS, 1.0 - LOGIT_EPS)), confidence, method,
                            n_resamples=n_resamples, seed=seed)
        return (mean_lin, float(expit(lo)), float(expit(hi)))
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


def ci_summary(values: Iterable[Any], confidence: float = 0.95, method: str = "auto",
               *, scale: str = "linear") -> dict[str, Any]:
    """:func:`mean_ci` as a JSON-able dict: ``n``, ``mean``, ``lo``, ``hi``, ``method``,
    ``scale``, ``confidence``."""
    vals = list(values)
    n = int(_finite(vals).size)
    mean, lo, hi = mean_ci(vals, confidence, method, scale=scale)
    return {"n": n, "mean": mean, "lo": lo, "hi": hi, "method": ci_method(n, method),
            "scale": scale, "confidence": confidence}


BETTER, WORSE, UNDECIDED, NO_INTERVAL = "better", "worse", "not distinguishable", "no interval"


def interval_verdict(ci: dict[str, Any], value: float | None, lower_is_better: bool) -> str:
    """How an interval (a :func:`ci_summary` dict: ``mean``, ``lo``, ``hi``) compares with one
    ``value``: :data:`BETTER` if the whole interval lies on the better side of it (strictly:
    wholly below it where lower is better), :data:`WORSE` if wholly on the other side,
    :data:`UNDECIDED` if it contains the value, :data:`NO_INTERVAL` without an interval (one
    seed) or a value to compare with."""
    lo, hi = ci.get("lo"), ci.get("hi")

    def ok(v: Any) -> bool:
        return v is not None and math.isfinite(float(v))

    if not (ok(lo) and ok(hi) and ok(value)):
        return NO_INTERVAL
    lo, hi, v = float(lo), float(hi), float(value)  # type: ignore[arg-type]
    if hi < v:
        return BETTER if lower_is_better else WORSE
    if lo > v:
        return WORSE if lower_is_better else BETTER
    return UNDECIDED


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
