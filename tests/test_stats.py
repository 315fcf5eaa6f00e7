"""Tests of aamrepro.analysis.stats: the interval over seeds against hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aamrepro.analysis import stats


def test_t_interval_of_three_values_by_hand() -> None:
    # [1, 2, 3]: mean 2, s = 1, t(0.975, 2) = 4.302653 -> 2 +- 4.302653 / sqrt(3)
    mean, lo, hi = stats.mean_ci([1.0, 2.0, 3.0])
    half = 4.302652729911275 / math.sqrt(3.0)
    assert mean == 2.0
    assert lo == pytest.approx(2.0 - half, abs=1e-9) and hi == pytest.approx(2.0 + half, abs=1e-9)
    assert stats.ci_method(3) == "t"
    # two values: t(0.975, 1) = 12.706205 -> 1.5 +- 12.706205 * 0.7071068 / sqrt(2)
    _, lo2, hi2 = stats.mean_ci([1.0, 2.0])
    assert hi2 - 1.5 == pytest.approx(12.706204736174707 * 0.5, rel=1e-9)
    assert lo2 == pytest.approx(3.0 - hi2)


def test_degenerate_cases() -> None:
    assert stats.mean_ci([5.0])[0] == 5.0 and all(map(math.isnan, stats.mean_ci([5.0])[1:]))
    assert all(map(math.isnan, stats.mean_ci([])))
    assert stats.mean_ci([2.0, 2.0, 2.0]) == (2.0, 2.0, 2.0)
    # values that are not finite (a claim not comparable in a seed) are left out
    assert stats.mean_ci([1.0, float("nan"), None, 3.0])[0] == 2.0
    assert stats.ci_summary([1.0, None, 3.0])["n"] == 2
    with pytest.raises(ValueError, match="method"):
        stats.mean_ci([1.0, 2.0], method="jackknife")
    with pytest.raises(ValueError, match="confidence"):
        stats.mean_ci([1.0, 2.0], confidence=1.5)


def test_bootstrap_from_five_values_is_deterministic() -> None:
    x = [1.0, 2.0, 4.0, 8.0, 16.0]
    assert stats.ci_method(len(x)) == "BCa"
    a, b = stats.mean_ci(x), stats.mean_ci(x)
    assert a == b  # fixed Generator seed: the report is byte identical
    mean, lo, hi = a
    assert mean == pytest.approx(6.2) and min(x) <= lo < mean < hi <= max(x)
    p = stats.mean_ci(x, method="percentile")
    assert p[1] < p[0] < p[2] and p != a
    # the t-interval on request, as by hand
    s = float(np.std(x, ddof=1))
    t = stats.mean_ci(x, method="t")
    assert t[2] - t[0] == pytest.approx(2.7764451051977987 * s / math.sqrt(5))


def test_ci_text() -> None:
    assert stats.ci_text(2.0, 1.0, 3.0, digits=1) == "2.0 [1.0, 3.0]"
    assert stats.ci_text(0.25, 0.2, 0.3, digits=1, percent=True) == "25.0 % [20.0, 30.0]"
    assert stats.ci_text(2.0, float("nan"), float("nan"), digits=2) == "2.00"
    assert stats.ci_text(None) == "n/a" and stats.ci_text(float("nan")) == "n/a"


# ------------------------------------------------------------------ shares: logit scale (21.6)
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


def test_share_interval_near_zero_stays_in_the_unit_interval() -> None:
    shares = [0.001, 0.002, 0.03]
    _, lo_lin, _ = stats.mean_ci(shares)
    assert lo_lin < 0  # the linear t-interval of three small shares reaches below 0
    mean, lo, hi = stats.mean_ci(shares, scale="logit")
    assert mean == pytest.approx(np.mean(shares))  # the centre is the arithmetic mean
    assert 0.0 <= lo < min(shares) and max(shares) < hi <= 1.0
    # by hand: the t-interval of the logits, transformed back
    z = np.log(np.array(shares) / (1 - np.array(shares)))
    _, zlo, zhi = stats.mean_ci(z)
    assert (lo, hi) == pytest.approx((1 / (1 + np.exp(-zlo)), 1 / (1 + np.exp(-zhi))))
    assert stats.ci_summary(shares, scale="logit")["scale"] == "logit"


def test_share_interval_refuses_values_outside_zero_one() -> None:
    with pytest.raises(ValueError, match="shares in \\[0, 1\\]"):
        stats.mean_ci([0.2, 1.3], scale="logit")
    with pytest.raises(ValueError, match="scale = 'log'"):
        stats.mean_ci([0.2, 0.3], scale="log")


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=2, max_size=7))
def test_share_intervals_never_leave_zero_one(shares: list[float]) -> None:
    mean, lo, hi = stats.mean_ci(shares, scale="logit")
    assert 0.0 <= lo <= hi <= 1.0
    assert 0.0 <= mean <= 1.0


def test_interval_verdict() -> None:
    ci = {"mean": 0.02, "lo": 0.01, "hi": 0.03}
    assert stats.interval_verdict(ci, 0.05, lower_is_better=True) == stats.BETTER
    assert stats.interval_verdict(ci, 0.005, lower_is_better=True) == stats.WORSE
    assert stats.interval_verdict(ci, 0.02, lower_is_better=True) == stats.UNDECIDED
    assert stats.interval_verdict(ci, 0.05, lower_is_better=False) == stats.WORSE
    assert stats.interval_verdict({"mean": 0.02, "lo": math.nan, "hi": math.nan}, 0.05,
                                  True) == stats.NO_INTERVAL
