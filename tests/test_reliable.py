"""Tests of aamrepro.analysis.reliable: IQM, stratified bootstrap, probability of improvement
(Agarwal et al. 2021) against hand-computed values and rliable's published test values, and
the paired per-scenario comparisons on the shared evaluation seeds."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aamrepro.analysis import reliable as R
from aamrepro.analysis.metrics import policy_table
from aamrepro.analysis.stats import BETTER, NO_INTERVAL, UNDECIDED, WORSE
from aamrepro.sim.rollout import ACTION_COUNT_COLUMNS

REPS = 4_000  # few resamples: the tests check hand-computed values, not the default's precision


# --------------------------------------------------------------------------- estimators
def test_iqm_hand_computed() -> None:
    # 8 cells: int(0.25 * 8) = 2 cut from each end -> mean(3, 4, 5, 6)
    assert R.iqm([[1, 2, 3, 4], [5, 6, 7, 8]]) == 4.5
    assert R.iqm([[1, 2, 3, 4], [5, 6, 7, 1000]]) == 4.5  # the outlier is cut
    # 10 cells: 2 cut from each end -> mean(2..7); 5 cells: 1 cut -> mean(2, 3, 4)
    assert R.iqm(np.arange(10).reshape(2, 5)) == 4.5
    assert R.iqm([[1, 2, 3, 4, 100]]) == 3.0
    assert R.iqm([1, 2, 3, 4]) == 2.5  # a 1-D list is one run's cells (it raised IndexError)


def test_rliable_published_values() -> None:
    """rliable's tests/rliable/metrics_test.py: IQM(x) = 1.5, IQM(y) = 2, P(X > Y) = 1/3."""
    x = np.array([[1, 2], [2, 2], [1, 1], [2, 1]])
    y = np.array([[1, 1], [2, 2], [3, 3]])
    assert R.iqm(x) == 1.5
    assert R.iqm(y) == 2.0
    assert R.probability_of_improvement(x, y) == pytest.approx(1 / 3)
    # by hand, task 0: x = 1 beats nothing and ties y = 1 (1/2); x = 2 beats y = 1 and ties 2
    # (3/2): (2 * 1/2 + 2 * 3/2) / 12 = 1/3; task 1 holds the same values


def test_probability_of_improvement_hand_computed() -> None:
    # x = {2, 3} vs y = {1, 2}: 2>1, 2=2 (1/2), 3>1, 3>2 -> 3.5 / 4
    assert R.probability_of_improvement([[2], [3]], [[1], [2]]) == 0.875
    # a second task that x loses everywhere: the mean over tasks (0.875 + 0) / 2
    assert R.probability_of_improvement([[2, 0], [3, 0]], [[1, 1], [2, 1]]) == 0.4375
    assert R.probability_of_improvement([[1, 5]], [[1, 5]]) == 0.5
    assert R.probability_of_improvement([[5]], [[1]]) == 1.0


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 5), st.integers(1, 5), st.integers(1, 4), st.integers(0, 10_000))
def test_vectorised_kernel_is_mann_whitney(nx: int, ny: int, tasks: int, seed: int) -> None:
    """The bootstrap's kernel (pair counts) equals scipy's Mann-Whitney U / (n_x n_y), ties
    included."""
    rng = np.random.default_rng(seed)
    x = rng.integers(0, 4, size=(nx, tasks)).astype(float)
    y = rng.integers(0, 4, size=(ny, tasks)).astype(float)
    assert R._poi_batch(x[None], y[None])[0] == pytest.approx(
        R.probability_of_improvement(x, y), abs=1e-12)


def test_stratified_bootstrap_resamples_runs_within_each_task() -> None:
    """Two runs x two tasks, mean statistic. Stratified: the task means a, b are redrawn
    independently, a in {0, 1/2, 1} and b in {10, 10.5, 11} with weights 1/4, 1/2, 1/4, so the
    mean 5 + (a' + b') / 2 takes 5, 5.25, 5.5, 5.75, 6 with weights 1, 4, 6, 4, 1 (/16): the
    quartiles are 5.25 and 5.75 (a bootstrap over whole rows never gives 5.25 or 5.75)."""
    s = np.array([[0.0, 10.0], [1.0, 11.0]])

    def mean(b: np.ndarray) -> np.ndarray:
        return b.reshape(len(b), -1).mean(axis=1)

    point, lo, hi = R.stratified_bootstrap(s, mean, reps=20_000, confidence=0.5)
    assert (point, lo, hi) == (5.5, 5.25, 5.75)
    assert R.stratified_bootstrap(s, mean, reps=20_000)[1:] == (5.0, 6.0)
    # runs that agree within each task leave nothing to resample: a zero-width interval at
    # the IQM of (0, 0, 0, 3, 3, 3, 10, 10, 10): 2 cut from each end -> (0 + 3 * 3 + 10) / 5
    assert R.iqm_ci([[0.0, 10.0, 3.0]] * 3, reps=REPS) == pytest.approx((3.8, 3.8, 3.8))


def test_bootstrap_is_deterministic_in_its_seed() -> None:
    s = np.random.default_rng(0).normal(size=(4, 6))
    a = R.iqm_ci(s, reps=REPS)
    assert a == R.iqm_ci(s, reps=REPS)
    assert a != R.iqm_ci(s, reps=REPS, seed=1)
    assert a[1] < a[0] < a[2]


def test_poi_interval() -> None:
    # one run each side: nothing to resample, the interval is the point
    assert R.poi_ci([[2.0, 0.0]], [[1.0, 1.0]], reps=REPS) == (0.5, 0.5, 0.5)
    # task 0: x = {1, 3} vs y = 2 -> resampled P in {0, 1/2, 1}; task 1 always 1
    p, lo, hi = R.poi_ci([[1.0, 5.0], [3.0, 5.0]], [[2.0, 4.0]], reps=20_000)
    assert p == 0.75
    assert (lo, hi) == (0.5, 1.0)


def test_performance_profile_hand_computed() -> None:
    prof, lo, hi = R.performance_profile([[1.0, 2.0], [3.0, 4.0]], [0.0, 2.0, 4.0], reps=REPS)
    np.testing.assert_array_equal(prof, [1.0, 0.5, 0.0])  # share strictly above tau
    assert np.all(lo <= prof) and np.all(prof <= hi)


def test_estimators_refuse_bad_input() -> None:
    with pytest.raises(ValueError, match="non-finite"):
        R.iqm([[1.0, np.nan]])
    with pytest.raises(ValueError, match="same tasks"):
        R.probability_of_improvement([[1.0, 2.0]], [[1.0]])
    with pytest.raises(ValueError, match="reps"):
        R.iqm_ci([[1.0, 2.0]], reps=0)
    with pytest.raises(ValueError, match="confidence"):
        R.poi_ci([[1.0]], [[2.0]], confidence=1.0)
    with pytest.raises(ValueError, match="taus"):
        R.performance_profile([[1.0]], [])


# --------------------------------------------------------------------------- tables
SCEN = [(4, 150.0), (4, 300.0), (6, 150.0), (6, 300.0), (8, 150.0)]


def _scenarios(policy: str, collisions: list[float], episodes: int = 2) -> pd.DataFrame:
    """A scenarios table (``type == "all"`` rows) with 100 agent-steps per scenario."""
    rows = []
    for (n, s), c in zip(SCEN, collisions):
        counts = {col: 0 for col in ACTION_COUNT_COLUMNS}
        counts[ACTION_COUNT_COLUMNS[0]] = 100
        rows.append({"policy": policy, "surveillance": "paper", "n_agents": n,
                     "separation_m": s, "type": "all", "episodes": episodes,
                     "collisions": c, "reward_mean": 0.0, **counts})
    return pd.DataFrame(rows)


def _episodes(policy: str, collisions: dict[tuple[int, float], list[float]]) -> pd.DataFrame:
    rows = []
    for (n, s), per in collisions.items():
        for e, c in enumerate(per):
            counts = {col: 0 for col in ACTION_COUNT_COLUMNS}
            counts[ACTION_COUNT_COLUMNS[0]] = 50
            rows.append({"policy": policy, "surveillance": "paper", "n_agents": n,
                         "separation_m": s, "episode": e, "collisions": c, "reward": 1.0,
                         **counts})
    return pd.DataFrame(rows)


def test_paired_difference_over_scenarios_hand_computed() -> None:
    # collisions / episode: A = 1..5, B = 0 -> d = 1..5, mean 3
    a, b = _scenarios("dqn", [2, 4, 6, 8, 10]), _scenarios("maintain", [0] * 5)
    t = R.paired_difference(a, b, "collisions_per_episode", method="t")
    # t-interval by hand: s = sqrt(2.5), t(0.975, 4) = 2.776445 -> 3 +- 1.963243
    assert t["mean"] == 3.0
    assert t["lo"] == pytest.approx(1.036757, abs=1e-6)
    assert t["hi"] == pytest.approx(4.963243, abs=1e-6)
    # five positive differences: exact two-sided p = 2 / 2^5 for both tests
    assert t["wilcoxon_p"] == pytest.approx(0.0625)
    assert t["sign_p"] == pytest.approx(0.0625)
    assert (t["n"], t["n_positive"], t["n_negative"], t["n_zero"]) == (5, 5, 0, 0)
    boot = R.paired_difference(a, b, "collisions_per_episode", reps=REPS)
    assert boot["mean"] == 3.0 and 1.0 <= boot["lo"] < 3.0 < boot["hi"] <= 5.0
    # three up, two down: the sign test's p = 1 (binomial, 3 of 5)
    mixed = R.paired_difference(_scenarios("dqn", [2, 0, 6, 0, 10]),
                                _scenarios("m", [0, 4, 0, 8, 0]), "collisions_per_episode",
                                reps=REPS)
    assert mixed["sign_p"] == pytest.approx(1.0) and mixed["mean"] == pytest.approx(0.6)
    same = R.paired_difference(a, a, "collisions_per_episode", reps=REPS)
    assert (same["mean"], same["lo"], same["hi"], same["wilcoxon_p"], same["n_zero"]) == (
        0.0, 0.0, 0.0, 1.0, 5)


def test_paired_difference_over_episodes_is_stratified_by_scenario() -> None:
    """d = 1, 2, 3 in one scenario and 4, 5, 6 in the other: the mean 3.5, and a bootstrap
    within scenarios keeps each scenario's mean inside [1, 3] and [4, 6], so the interval
    stays in [2.5, 4.5] (redrawing all six pairs together could reach 1 and 6)."""
    a = _episodes("dqn", {(4, 150.0): [1, 2, 3], (6, 150.0): [4, 5, 6]})
    b = _episodes("maintain", {(4, 150.0): [0, 0, 0], (6, 150.0): [0, 0, 0]})
    r = R.paired_difference(a, b, "collisions_per_episode", level="episodes", reps=REPS)
    assert r["mean"] == 3.5 and r["n"] == 6
    assert 2.5 <= r["lo"] < 3.5 < r["hi"] <= 4.5
    assert r["sign_p"] == pytest.approx(2 / 64)
    assert r["wilcoxon_p"] == pytest.approx(2 / 64)  # exact: six distinct |d|, all positive
    c = _episodes("dqn", {(4, 150.0): [1, 1, 1], (6, 150.0): [3, 3, 3]})
    r = R.paired_difference(c, b, "collisions_per_episode", level="episodes", reps=REPS)
    assert (r["mean"], r["lo"], r["hi"]) == (2.0, 2.0, 2.0)


def test_paired_difference_refuses_unpaired_input() -> None:
    a = _scenarios("dqn", [1] * 5)
    with pytest.raises(ValueError, match="other scenarios"):
        R.paired_difference(a, a.iloc[:4], "collisions_per_episode")
    with pytest.raises(ValueError, match="allowed"):
        R.paired_difference(a, a, "no_such_metric")
    with pytest.raises(ValueError, match="level"):
        R.paired_difference(a, a, "collisions_per_episode", level="seeds")
    # an episodes table evaluated before D111's later columns has no per-episode exits
    with pytest.raises(ValueError, match="needs the episodes table's columns valid_exits"):
        R.episode_matrix(_episodes("x", {(4, 150.0): [1]}), "valid_exit_share")
    no_value = R.ScoreMetric("x", "x", ("valid_exits",), "aircraft", False, False)
    with pytest.raises(ValueError, match="no per-episode value"):
        R.episode_matrix(_episodes("x", {(4, 150.0): [1]}), no_value)
    with pytest.raises(ValueError, match="grids"):
        R.scenario_scores(pd.concat([a, _scenarios("other", [1] * 5)]), "collisions_per_episode")
    with pytest.raises(ValueError, match="evaluate.seed"):
        R.check_common_grid({"evaluate": {"seed": 1, "episodes": 3}},
                            {"evaluate": {"seed": 2, "episodes": 3}})


# --------------------------------------------------------------------------- report rows
def _grid(policy: str, per_scenario: list[float], seed: int = 7) -> SimpleNamespace:
    """One evaluated grid with 2 episodes per scenario, collisions split evenly over them."""
    sc = _scenarios(policy, [2 * v for v in per_scenario])
    ep = _episodes(policy, {k: [v, v] for k, v in zip(SCEN, per_scenario)})
    return SimpleNamespace(scenarios=sc, episodes=ep,
                           meta={"evaluate": {"seed": seed, "episodes": 2}})


def test_comparison_row_better_worse_tie() -> None:
    a = [_grid("dqn", [0.0, 0.1, 0.0, 0.2, 0.1]), _grid("dqn", [0.1, 0.0, 0.1, 0.0, 0.1]),
         _grid("dqn", [0.0, 0.0, 0.2, 0.1, 0.0])]
    b = [_grid("maintain", [1.0, 1.5, 2.0, 2.5, 3.0])]
    row = R.comparison_row("collisions_per_episode", "dqn", a, "maintain", b, reps=REPS)
    assert row["verdict"] == BETTER
    assert (row["policy_a"], row["policy_b"], row["scenarios"]) == ("dqn", "maintain", 5)
    # P(A better) = 1: every seed has fewer collisions than maintain in every scenario
    assert (row["p_a_better"]["mean"], row["p_a_better"]["lo"]) == (1.0, 1.0)
    # IQM of A's 15 cells: 3 cut from each end of (0 x 7, 0.1 x 5, 0.2 x 3) -> 0.5 / 9
    assert row["iqm_a"]["mean"] == pytest.approx(0.5 / 9) and row["iqm_a"]["over"] == "seeds"
    # maintain's IQM over the five scenarios: 1 cut from each end -> mean(1.5, 2, 2.5)
    assert row["iqm_b"]["mean"] == 2.0 and row["iqm_b"]["over"] == "episodes"
    # paired: A's seed mean minus B per scenario, mean over scenarios
    d = np.mean([[0.0, 0.1, 0.0, 0.2, 0.1], [0.1, 0.0, 0.1, 0.0, 0.1],
                 [0.0, 0.0, 0.2, 0.1, 0.0]], axis=0) - [1.0, 1.5, 2.0, 2.5, 3.0]
    assert row["paired"]["mean"] == pytest.approx(d.mean()) and row["paired"]["hi"] < 0
    back = R.comparison_row("collisions_per_episode", "maintain", b, "dqn", a, reps=REPS)
    assert back["verdict"] == WORSE and back["p_a_better"]["mean"] == 0.0
    tie = R.comparison_row("collisions_per_episode", "dqn", b * 3, "maintain", b, reps=REPS)
    assert tie["verdict"] == UNDECIDED and tie["p_a_better"]["mean"] == 0.5
    with pytest.raises(ValueError, match="seeds"):
        R.comparison_row("collisions_per_episode", "dqn", a, "m", [_grid("m", [1] * 5, 8)])


def test_pooled_ci_hand_computed() -> None:
    """D114: the grid's ratio of totals over seeds; the IQM trims what the pool keeps. Seed 1
    has 4 collisions per episode in the last scenario only, seed 2 none: the 10 cells' IQM is
    0, the pool 8 collisions / 20 episodes = 0.4; redrawing the 2 seeds (whole, D115) gives 0,
    8 or 16 collisions (probabilities 1/4, 1/2, 1/4), so the interval is [0, 0.8]."""
    a1, a2 = _grid("dqn", [0.0, 0.0, 0.0, 0.0, 4.0]), _grid("dqn", [0.0] * 5)
    x, _ = R.score_matrix([a1, a2], "collisions_per_episode")
    assert R.iqm(x) == 0.0
    got = R.pooled_ci([a1, a2], "collisions_per_episode", reps=REPS)
    assert (got["mean"], got["lo"], got["hi"]) == (pytest.approx(0.4), 0.0, pytest.approx(0.8))
    assert (got["over"], got["statistic"], got["n"]) == ("seeds", "pooled", 2)
    assert got["per_seed"] == [pytest.approx(0.8), 0.0]  # each seed's own grid value
    one = R.pooled_ci([a1], "collisions_per_episode", reps=REPS)  # over its two episodes
    assert (one["mean"], one["lo"], one["hi"], one["over"]) == (
        pytest.approx(0.8), pytest.approx(0.8), pytest.approx(0.8), "episodes")
    other = _grid("dqn", [0.0] * 5)
    other.scenarios = other.scenarios.assign(separation_m=other.scenarios["separation_m"] + 1)
    with pytest.raises(ValueError, match="other scenarios"):
        R.pooled_ci([a1, other], "collisions_per_episode", reps=REPS)
    with pytest.raises(ValueError, match="at least one grid"):
        R.pooled_ci([], "collisions_per_episode")


def test_whole_runs_redraw_every_task_with_the_same_rows() -> None:
    """D115: two runs x two tasks as in the stratified test above, but a run spans the tasks:
    a resample is (row 0, row 0), (0, 1), (1, 0) or (1, 1), so the mean takes 5 (weight 1/4),
    5.5 (1/2) or 6 (1/4), never 5.25 or 5.75."""
    s = np.array([[0.0, 10.0], [1.0, 11.0]])

    seen: list[np.ndarray] = []

    def mean(b: np.ndarray) -> np.ndarray:
        seen.append(b.reshape(len(b), -1).mean(axis=1))
        return seen[-1]

    assert R.stratified_bootstrap(s, mean, reps=20_000, whole_runs=True) == (5.5, 5.0, 6.0)
    values, counts = np.unique(np.concatenate(seen[:-1]), return_counts=True)
    assert values.tolist() == [5.0, 5.5, 6.0]
    assert counts / counts.sum() == pytest.approx([0.25, 0.5, 0.25], abs=0.02)


def _shared_seeds() -> tuple[np.ndarray, np.ndarray]:
    """3 seeds x 90 scenarios: seeds 0 and 1 fly 1 LOS/h fewer than the baseline in every
    scenario, seed 2 1/h more (the reviewer's case: one network per seed flies every scenario)."""
    y = np.random.default_rng(0).normal(5.0, 0.5, size=(1, 90))
    return np.vstack([y[0] - 1.0, y[0] - 1.0, y[0] + 1.0]), y


def test_a_seed_effect_is_not_averaged_away_over_the_scenarios() -> None:
    """Redrawn scenario by scenario (rliable's stratified bootstrap), seed 2's effect averages
    away and P(A better) = 2/3 gets [0.61, 0.72], a verdict; redrawn whole, seeds all better or
    all worse are possible resamples, so the interval reaches 0 and 1 and no verdict is given."""
    x, y = _shared_seeds()
    assert R.poi_ci(-x, -y, reps=REPS)[1] > 0.6
    p, lo, hi = R.poi_ci(-x, -y, reps=REPS, whole_runs=True)
    assert (p, lo, hi) == (pytest.approx(2 / 3), 0.0, 1.0)
    # each seed's mean difference is -1, -1, +1: mean -1/3, t-interval over 3 seeds
    d = R.seed_differences(x, y)
    assert d["per_seed"] == [pytest.approx(-1.0), pytest.approx(-1.0), pytest.approx(1.0)]
    half = 4.302652729911275 * np.std([-1.0, -1.0, 1.0], ddof=1) / np.sqrt(3)
    assert (d["mean"], d["lo"], d["hi"]) == (pytest.approx(-1 / 3), pytest.approx(-1 / 3 - half),
                                             pytest.approx(-1 / 3 + half))
    assert (d["level"], d["method"], d["n"], d["scenarios"]) == ("seeds", "t", 3, 90)


def test_comparison_row_pairs_over_seeds() -> None:
    """The report's row (D115): A's three seeds against one baseline evaluation. Seed
    differences (mean over the 5 scenarios of A - B): 1, 3 and 6.5; their mean 3.5 with the
    t-interval 3.5 +- t(0.975, 2) sd / sqrt(3) = 3.5 +- 6.9155 covers 0: no verdict, though
    every seed has more collisions than the baseline in most scenarios."""
    base = [1.0, 1.0, 1.0, 1.0, 1.0]
    a = [_grid("dqn", [v + 1.0 for v in base]), _grid("dqn", [v + 3.0 for v in base]),
         _grid("dqn", [2.0, 2.0, 2.0, 12.0, 19.5])]
    row = R.comparison_row("collisions_per_episode", "dqn", a, "m", [_grid("m", base)],
                           reps=REPS)
    p = row["paired"]
    assert p["per_seed"] == [pytest.approx(1.0), pytest.approx(3.0), pytest.approx(6.5)]
    assert (p["mean"], p["lo"], p["hi"]) == (pytest.approx(3.5), pytest.approx(-3.4155, abs=1e-4),
                                             pytest.approx(10.4155, abs=1e-4))
    # P(dqn better) = 0 in every resample, but the paired interval covers 0: not decided
    assert row["p_a_better"]["hi"] == 0.0 and row["verdict"] == UNDECIDED
    with pytest.raises(ValueError, match="as many on both"):
        R.seed_differences(np.ones((3, 5)), np.ones((2, 5)))
    # one seed against one evaluation: no interval over seeds
    one = R.seed_differences(np.ones((1, 5)), np.zeros((1, 5)))
    assert (one["mean"], one["lo"], one["hi"]) == (1.0, None, None)


def test_comparison_verdict_needs_both_intervals() -> None:
    paired = {"lo": -2.0, "hi": -1.0}
    assert R.comparison_verdict(paired, {"lo": 0.6, "hi": 0.9}, True) == BETTER
    # the mean difference favours A, but in some seeds A loses: P(A better) reaches below 1/2
    assert R.comparison_verdict(paired, {"lo": 0.4, "hi": 0.9}, True) == UNDECIDED
    assert R.comparison_verdict(paired, {"lo": 0.1, "hi": 0.3}, False) == WORSE
    assert R.comparison_verdict(paired, None, True) == NO_INTERVAL
    assert R.comparison_verdict({"lo": None, "hi": 1.0}, {"lo": 0.6, "hi": 0.9},
                                True) == NO_INTERVAL


def test_methods_text_follows_the_constants(monkeypatch: pytest.MonkeyPatch) -> None:
    text = "\n".join(R.methods_text())
    assert f"{R.BOOT_REPS:,}" in text and str(R.SEED) in text and "trim_mean(cells, 0.25)" in text
    assert "Student t below 5 seeds" in text and "t(0.975, 2) = 4.30" in text
    monkeypatch.setattr(R, "BOOT_REPS", 1_234)
    assert "1,234 resamples" in "\n".join(R.methods_text())
    monkeypatch.setattr(R, "CONFIDENCE", 0.9)
    assert "t(0.95, 2) = 2.92" in "\n".join(R.methods_text())


# --------------------------------------------------------------------------- real tables
@pytest.fixture(scope="module")
def two_grids() -> tuple[object, object]:
    """maintain and geometric on 4 scenarios x 3 episodes of one evaluate block."""
    from aamrepro.config import Config, EvalConfig
    from aamrepro.evaluation.baselines import MaintainPolicy
    from aamrepro.evaluation.evaluate import evaluate
    from aamrepro.evaluation.resolvers import GeometricResolver

    cfg = Config().replace(evaluate=EvalConfig(densities=(8, 12), separations_m=(150.0, 300.0),
                                               episodes=3, seed=7, workers=1))
    return tuple(evaluate(p, cfg, progress=False, record_steps=None)
                 for p in (MaintainPolicy(), GeometricResolver()))


def test_episode_pooling_reproduces_the_scenarios_table(two_grids) -> None:  # noqa: ANN001
    """The per-scenario ratio pooled over the episodes table equals the scenarios table's, so
    a baseline's interval over episodes is an interval of the same statistic."""
    dt = 1.0
    for g in two_grids:
        for key in ("los_events_per_fh", "los_agent_step_share", "landing_share",
                    "collisions_per_episode", "reward_per_episode"):
            cube, idx = R.episode_matrix(g.episodes, key, dt)
            tot = cube.sum(axis=0)
            pooled = pd.Series(tot[:, 0] / tot[:, 1], index=idx)
            np.testing.assert_allclose(pooled.to_numpy(),
                                       R.scenario_scores(g.scenarios, key, dt)
                                       .loc[idx].to_numpy(), rtol=1e-12)
        ci = R.episode_interval(g.episodes, "los_events_per_fh", dt, reps=REPS)
        assert ci["mean"] == pytest.approx(R.iqm(R.score_matrix([g], "los_events_per_fh",
                                                                 dt)[0]))
        assert ci["lo"] <= ci["mean"] <= ci["hi"]
        # "pooled": the report's policy row, now with an interval over episodes
        row = policy_table([g], dt, columns=None).iloc[0]
        for key in ("los_events_per_fh", "los_agent_step_share", "landing_share"):
            pooled = R.episode_interval(g.episodes, key, dt, statistic="pooled", reps=REPS)
            assert pooled["mean"] == pytest.approx(float(row[key]), rel=1e-12)
            assert pooled["lo"] <= pooled["mean"] <= pooled["hi"]
    with pytest.raises(ValueError, match="statistic"):
        R.episode_interval(two_grids[0].episodes, "los_events_per_fh", statistic="median")


def test_paired_on_real_grids(two_grids) -> None:  # noqa: ANN001
    maintain, geometric = two_grids
    R.check_common_grid(maintain.meta, geometric.meta)
    r = R.paired_difference(geometric.episodes, maintain.episodes, "los_agent_step_share",
                            level="episodes", reps=REPS)
    assert r["n"] == 12 and r["lo"] <= r["mean"] <= r["hi"]
    row = R.comparison_row("los_in_flight_per_fh", "geometric", [geometric], "maintain",
                           [maintain], reps=REPS)
    # one grid: the IQM's interval is over its episodes (D111's per-episode in-flight LOS);
    # one run on each side: P(A better) has no interval, so no verdict
    assert row["iqm_a"]["over"] == "episodes"
    assert row["iqm_a"]["lo"] <= row["iqm_a"]["mean"] <= row["iqm_a"]["hi"]
    assert row["p_a_better"]["lo"] is None and row["verdict"] == NO_INTERVAL
    # a table evaluated before D111 lacks the column: the IQM then has no interval
    old = dataclasses.replace(geometric, episodes=geometric.episodes.drop(
        columns=["los_events_in_flight"]))
    row_old = R.comparison_row("los_in_flight_per_fh", "geometric", [old], "maintain",
                               [maintain], reps=REPS)
    assert row_old["iqm_a"]["lo"] is None and row_old["iqm_a"]["over"] is None
    assert row_old["iqm_a"]["mean"] == pytest.approx(row["iqm_a"]["mean"])
    assert math.isfinite(row["paired"]["mean"])
