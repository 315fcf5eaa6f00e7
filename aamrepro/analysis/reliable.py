"""Statistics a referee accepts (issue 31 item 3): the estimators of Agarwal et al. (NeurIPS
2021, "Deep RL at the edge of the statistical precipice") and paired per-scenario comparisons.

The ``rliable`` package that implements the paper does not import beside numpy 2.4 here
(``/work/shared/TOOLING.md``), so its estimators are written on numpy / scipy, with rliable's
definitions and defaults (``rliable/metrics.py``, ``rliable/library.py``, version 1.2.0):

- a *score matrix* has one row per run (a training seed; for a baseline, which needs no
  training, its one evaluation) and one column per task (a scenario (N, s) of the testing grid,
  model §13); cell = the metric of that run on that scenario (:func:`scenario_scores`);
- :func:`iqm`, the interquartile mean: ``scipy.stats.trim_mean(scores, 0.25)`` over all
  runs x tasks cells together (``int(0.25 n)`` cells cut from each end, the mean of the rest);
- :func:`stratified_bootstrap`: each resample draws, *within each task*, as many runs as there
  are, with replacement (rliable's ``StratifiedBootstrap`` without task bootstrap); the
  interval is the percentile interval of :data:`BOOT_REPS` resamples (rliable's default
  ``reps``) with a fixed ``numpy.random.Generator`` (:data:`SEED`), so a report is byte
  identical for the same tables. ``whole_runs=True`` draws the run indices once per resample
  for every task (a cluster bootstrap over runs): rliable's per-task draw assumes independent
  runs per task (one agent trained per Atari game); here one trained network per seed flies
  every scenario, so the report's intervals over seeds redraw whole seeds (D115,
  :data:`WHOLE_SEEDS`);
- :func:`probability_of_improvement`: P(X > Y), per task the Mann-Whitney U statistic of
  X's runs against Y's over (n_x n_y) (ties count one half), averaged over tasks; its interval
  (:func:`poi_ci`) resamples X's and Y's runs independently within each task (rliable's
  ``StratifiedIndependentBootstrap``);
- :func:`performance_profile`: the share of runs x tasks cells above each threshold tau, with
  a stratified bootstrap band (:data:`PROFILE_REPS` resamples, rliable's default).

The unit of replication (D115): a learned policy's run is a training seed, and that seed's
network flies all 90 scenarios, so its scenarios are not independent runs. Redrawing seeds
scenario by scenario would mix networks and average a seed's effect away over the scenarios
(3 seeds, one of them worse everywhere: a "better" verdict with an interval far narrower than
the seeds' spread). Every interval over seeds here therefore redraws whole seeds, and the paired
difference's interval is taken over the seeds' own mean differences (:func:`comparison_row`).

Paired comparisons (common random numbers): scenario k of the grid draws its initial traffic
from ``SeedSequence([evaluate.seed, k])`` before any policy acts (``evaluation/grid.py``), so
episode e of scenario k starts from the same traffic under every policy evaluated with the same
``evaluate`` block. :func:`paired_difference` therefore compares two grids by their
per-scenario (or per-(scenario, episode)) differences: the mean difference with a bootstrap (or
t) interval, the Wilcoxon signed-rank and the sign-test p-values (scipy). Intervals for a
baseline come from its episodes (:func:`episode_interval`: episodes resampled within each
scenario, for the IQM or for the grid's pooled value of the report's policy rows), not a
point value. :func:`comparison_row` puts it together for one metric and one
pair of policies, with the verdict rule of :func:`comparison_verdict`; :func:`methods_text` is
the method as report text, generated from the constants below.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from aamrepro.analysis.stats import BETTER, BOOTSTRAP_SEED, NO_INTERVAL, UNDECIDED, WORSE
from aamrepro.sim.rollout import ACTION_COUNT_COLUMNS

__all__ = ["IQM_TRIM", "BOOT_REPS", "EPISODE_REPS", "PROFILE_REPS", "CONFIDENCE", "SEED",
           "POI_MARGIN", "WHOLE_SEEDS", "LEVELS", "ScoreMetric", "SCORE_METRICS", "iqm",
           "stratified_bootstrap", "iqm_ci",
           "probability_of_improvement", "poi_ci", "performance_profile", "scenario_scores",
           "score_matrix", "episode_matrix", "EPISODE_STATISTICS", "episode_interval",
           "check_common_grid", "paired_difference", "seed_differences",
           "paired_ratio_difference", "grid_value", "pooled_ci",
           "comparison_verdict", "comparison_row",
           "methods_text"]

#: Share of cells cut from each end by the interquartile mean (rliable's ``aggregate_iqm``).
IQM_TRIM: float = 0.25
#: Bootstrap resamples of every interval (rliable's ``get_interval_estimates`` default).
BOOT_REPS: int = 50_000
#: Bootstrap resamples of an interval over one grid's episodes in the report (D112): an
#: episodes x scenarios cube of the paper grid (50 x 90) is 1,500 times a 3-seed matrix, and
#: 5,000 resamples put the Monte-Carlo error of a 2.5 % quantile well inside the last digit
#: the report prints.
EPISODE_REPS: int = 5_000
#: Bootstrap resamples of a performance profile's band (rliable's default there).
PROFILE_REPS: int = 2_000
#: Coverage of every interval.
CONFIDENCE: float = 0.95
#: Seed of the bootstrap Generator (the one of :mod:`aamrepro.analysis.stats`).
SEED: int = BOOTSTRAP_SEED
#: P(A better) must clear one half by its whole interval for a verdict (comparison_verdict).
POI_MARGIN: float = 0.5
#: The report's intervals over training seeds redraw whole seeds (D115): one seed's network
#: flies every scenario, so its scenario cells are one run, not independent runs per task.
WHOLE_SEEDS: bool = True
#: Pairing levels of :func:`paired_difference`.
LEVELS: tuple[str, ...] = ("scenarios", "episodes")
#: Resampled values held at once (memory bound of one block of resamples, not a result).
_BLOCK_CELLS: int = 4_000_000
_KEYS: list[str] = ["n_agents", "separation_m"]


# --------------------------------------------------------------------------------------------
# Estimators on score matrices (runs x tasks)
# --------------------------------------------------------------------------------------------
def _checked(scores: Any, name: str = "scores", ndim: int = 2) -> np.ndarray:
    """``scores`` as a float array of at least ``ndim`` dimensions, every cell finite."""
    x = np.asarray(scores, dtype=float)
    if x.ndim < ndim or x.size < 1 or (x.ndim >= 2 and x.shape[1] < 1):
        raise ValueError(f"{name} must be a (runs x tasks) matrix with at least one run and "
                         f"one task; got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} holds {int((~np.isfinite(x)).sum())} non-finite value(s); "
                         "drop the scenarios without a value first")
    return x


def _check_opts(reps: int, confidence: float) -> None:
    if int(reps) < 1:
        raise ValueError(f"reps = {reps}; must be >= 1")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence}; must lie in (0, 1)")


def iqm(scores: Any) -> float:
    """The interquartile mean of all runs x tasks cells: ``trim_mean(cells, 0.25)``."""
    from scipy.stats import trim_mean

    return float(trim_mean(_checked(scores, ndim=1).ravel(), IQM_TRIM))


def _iqm_batch(sample: np.ndarray) -> np.ndarray:
    """IQM of each resample of a (B, runs, tasks) block."""
    from scipy.stats import trim_mean

    return trim_mean(sample.reshape(sample.shape[0], -1), IQM_TRIM, axis=1)


def _blocks(reps: int, cells: int) -> list[int]:
    """Sizes of the blocks in which ``reps`` resamples of ``cells`` values are drawn."""
    size = max(1, _BLOCK_CELLS // max(1, cells))
    return [min(size, reps - i) for i in range(0, reps, size)]


def _percentile(dist: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray]:
    """Percentile interval of bootstrap values (numpy's linear interpolation)."""
    lo, hi = np.quantile(dist, [(1.0 - confidence) / 2.0, (1.0 + confidence) / 2.0], axis=0)
    return lo, hi


def stratified_bootstrap(scores: Any, statistic: Callable[[np.ndarray], np.ndarray], *,
                         reps: int = BOOT_REPS, confidence: float = CONFIDENCE,
                         seed: int = SEED, whole_runs: bool = False) -> tuple[Any, Any, Any]:
    """``(point, lo, hi)`` of ``statistic`` with a stratified bootstrap percentile interval.

    ``scores`` has shape (runs, tasks, ...) (trailing axes travel with their cell, e.g. a
    numerator and a denominator); each resample draws, independently in each task (stratum),
    ``runs`` row indices with replacement; ``whole_runs``: one draw of ``runs`` row indices per
    resample, the same for every task (a run that spans the tasks stays whole, D115).
    ``statistic`` maps a block (B, runs, tasks, ...) to (B,) or (B, k); floats are returned
    for (B,).
    """
    _check_opts(reps, confidence)
    x = _checked(scores)
    n_runs, n_tasks = x.shape[:2]
    rng = np.random.default_rng(seed)
    cols = np.arange(n_tasks)
    dist = np.concatenate([statistic(x[_draw(rng, b, n_runs, n_tasks, whole_runs), cols])
                           for b in _blocks(int(reps), x.size)], axis=0)
    point = statistic(x[None])[0]
    lo, hi = _percentile(dist, confidence)
    if np.ndim(point) == 0:
        return float(point), float(lo), float(hi)
    return np.asarray(point), lo, hi


def _draw(rng: np.random.Generator, b: int, n_runs: int, n_tasks: int, whole_runs: bool
          ) -> np.ndarray:
    """(b, runs, tasks) row indices: drawn per task, or once per resample for every task."""
    if whole_runs:
        return np.broadcast_to(rng.integers(0, n_runs, size=(b, n_runs, 1)),
                               (b, n_runs, n_tasks))
    return rng.integers(0, n_runs, size=(b, n_runs, n_tasks))


def iqm_ci(scores: Any, *, reps: int = BOOT_REPS, confidence: float = CONFIDENCE,
           seed: int = SEED, whole_runs: bool = False) -> tuple[float, float, float]:
    """``(iqm, lo, hi)``: :func:`iqm` with its stratified bootstrap interval (over runs;
    ``whole_runs`` as :func:`stratified_bootstrap`)."""
    return stratified_bootstrap(scores, _iqm_batch, reps=reps, confidence=confidence,
                                seed=seed, whole_runs=whole_runs)


def _poi_batch(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) of each resample: x (B, n_x, T), y (B, n_y, T) -> (B,).

    The mean over pairs of 1[x > y] + 1/2 1[x = y] is the Mann-Whitney U statistic of x over
    (n_x n_y); the mean over tasks follows.
    """
    a, b = x[:, :, None, :], y[:, None, :, :]
    return ((a > b) + 0.5 * (a == b)).mean(axis=(1, 2)).mean(axis=1)


def _pair_shapes(x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
    xs, ys = _checked(x, "scores_x"), _checked(y, "scores_y")
    if xs.ndim != 2 or ys.ndim != 2 or xs.shape[1] != ys.shape[1]:
        raise ValueError(f"scores_x {xs.shape} and scores_y {ys.shape} must be (runs x tasks) "
                         "matrices over the same tasks")
    return xs, ys


def probability_of_improvement(scores_x: Any, scores_y: Any) -> float:
    """P(X > Y): per task the Mann-Whitney U of X's runs over Y's / (n_x n_y), averaged over
    tasks (rliable's ``probability_of_improvement``; higher scores are better)."""
    from scipy.stats import mannwhitneyu

    x, y = _pair_shapes(scores_x, scores_y)
    per_task = [0.5 if np.array_equal(x[:, t], y[:, t]) else
                float(mannwhitneyu(x[:, t], y[:, t], alternative="greater").statistic)
                / (x.shape[0] * y.shape[0]) for t in range(x.shape[1])]
    return float(np.mean(per_task))


def poi_ci(scores_x: Any, scores_y: Any, *, reps: int = BOOT_REPS,
           confidence: float = CONFIDENCE, seed: int = SEED, whole_runs: bool = False
           ) -> tuple[float, float, float]:
    """``(P(X > Y), lo, hi)``; the interval resamples X's and Y's runs independently within
    each task (stratified independent bootstrap, percentile interval); ``whole_runs``: X's
    and Y's runs each redrawn whole, the same rows in every task (D115)."""
    _check_opts(reps, confidence)
    x, y = _pair_shapes(scores_x, scores_y)
    (nx, n_tasks), ny = x.shape, y.shape[0]
    rng = np.random.default_rng(seed)
    cols = np.arange(n_tasks)
    dist = []
    for b in _blocks(int(reps), nx * ny * n_tasks):
        dist.append(_poi_batch(x[_draw(rng, b, nx, n_tasks, whole_runs), cols],
                               y[_draw(rng, b, ny, n_tasks, whole_runs), cols]))
    lo, hi = _percentile(np.concatenate(dist), confidence)
    return probability_of_improvement(x, y), float(lo), float(hi)


def performance_profile(scores: Any, taus: Sequence[float], *, reps: int = PROFILE_REPS,
                        confidence: float = CONFIDENCE, seed: int = SEED
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(profile, lo, hi)`` over ``taus``: the share of runs x tasks cells with a score above
    each tau (rliable's score distribution), with its stratified bootstrap band."""
    t = np.asarray(taus, dtype=float)
    if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)):
        raise ValueError(f"taus must be a non-empty 1-D list of finite thresholds; got {taus!r}")

    def stat(s: np.ndarray) -> np.ndarray:
        flat = s.reshape(s.shape[0], -1)
        return (flat[:, :, None] > t).mean(axis=1)

    return stratified_bootstrap(scores, stat, reps=reps, confidence=confidence, seed=seed)


# --------------------------------------------------------------------------------------------
# Scores out of the evaluation tables (model §9, §13)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ScoreMetric:
    """A metric as numerator / denominator of the result tables' columns.

    ``denominator``: ``flight_hours`` (active agent-steps x dt / 3600), ``agent_steps``,
    ``aircraft`` (N x episodes) or ``episodes``. ``per_episode``: the ``episodes`` table has
    every numerator column, so the metric has per-episode values (and baseline intervals over
    episodes).
    """

    key: str
    label: str
    numerator: tuple[str, ...]
    denominator: str
    lower_is_better: bool
    per_episode: bool


#: The metrics the comparisons know (the names of :data:`aamrepro.analysis.metrics.POLICY_COLUMNS`
#: where they exist there; ``reward_total`` is the episode reward summed over episodes).
SCORE_METRICS: dict[str, ScoreMetric] = {m.key: m for m in (
    # per episode since D111 (the episodes table's later columns; older tables lack them)
    ScoreMetric("los_in_flight_per_fh", "LOS events arisen in flight / flight hour",
                ("los_events_in_flight",), "flight_hours", True, True),
    ScoreMetric("los_events_per_fh", "LOS events / flight hour", ("los_events",),
                "flight_hours", True, True),
    ScoreMetric("los_agent_step_share", "LOS agent-step share", ("los_agent_steps",),
                "agent_steps", True, True),
    ScoreMetric("collisions_per_episode", "collisions / episode", ("collisions",),
                "episodes", True, True),
    ScoreMetric("landing_share", "landing share",
                ("n_emergency_landing", "n_controlled_landing"), "agent_steps", True, True),
    # the aircraft that land (D89, D90): a landed aircraft left its conflict, it did not
    # resolve it
    ScoreMetric("landed_aircraft_share", "aircraft that land",
                ("landed_emergency", "landed_controlled"), "aircraft", True, True),
    ScoreMetric("valid_exit_share", "valid exits", ("valid_exits",), "aircraft", False, True),
    ScoreMetric("invalid_exit_share", "invalid exits", ("invalid_exits",), "aircraft", True,
                True),
    ScoreMetric("reward_per_episode", "episode reward", ("reward_total",), "episodes", False,
                True),
)}


def _metric(metric: str | ScoreMetric) -> ScoreMetric:
    if isinstance(metric, ScoreMetric):
        return metric
    if metric not in SCORE_METRICS:
        raise ValueError(f"metric {metric!r}; allowed: {', '.join(SCORE_METRICS)}")
    return SCORE_METRICS[metric]


def _num_den(table: pd.DataFrame, m: ScoreMetric, dt: float, level: str
             ) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of ``m`` on each row of a scenarios / episodes table."""
    t = table.assign(reward_total=table["reward_mean"] * table["episodes"]
                     if level == "scenarios" else table["reward"])
    missing = [c for c in (*m.numerator, *ACTION_COUNT_COLUMNS) if c not in t.columns]
    if missing:
        raise ValueError(f"metric {m.key!r} needs the {level} table's columns "
                         f"{', '.join(missing)}")
    num = t[list(m.numerator)].to_numpy(float).sum(axis=1)
    steps = t[list(ACTION_COUNT_COLUMNS)].to_numpy(float).sum(axis=1)
    eps = t["episodes"].to_numpy(float) if level == "scenarios" else np.ones(len(t))
    den = {"flight_hours": steps * dt / 3600.0, "agent_steps": steps, "episodes": eps,
           "aircraft": t["n_agents"].to_numpy(float) * eps}[m.denominator]
    return num, den


def grid_value(scenarios: pd.DataFrame, metric: str | ScoreMetric, dt: float = 1.0) -> float:
    """``metric`` over one whole grid: the ratio of its scenarios' totals (``type == "all"``),
    as ``analysis.metrics.policy_table`` pools it; NaN when the table lacks the metric's
    columns (tables evaluated before them) or the denominator is 0."""
    m = _metric(metric)
    df = _one_grid(scenarios, "the scenarios table")
    if any(c not in df.columns for c in m.numerator):
        return float("nan")
    num, den = _num_den(df, m, dt, "scenarios")
    return float(num.sum() / den.sum()) if den.sum() > 0 else float("nan")


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def _one_grid(table: pd.DataFrame, what: str) -> pd.DataFrame:
    """The rows of one evaluated grid (``type == "all"`` for scenarios)."""
    df = table[table["type"] == "all"] if "type" in table.columns else table
    runs = df[["policy", "surveillance"]].drop_duplicates() if "policy" in df.columns else []
    if len(runs) > 1:
        raise ValueError(f"{what} holds {len(runs)} policy/surveillance grids; pass one")
    return df


def scenario_scores(scenarios: pd.DataFrame, metric: str | ScoreMetric, dt: float = 1.0
                    ) -> pd.Series:
    """The metric of each scenario of one grid, indexed by (n_agents, separation_m)."""
    m = _metric(metric)
    df = _one_grid(scenarios, "the scenarios table")
    num, den = _num_den(df, m, dt, "scenarios")
    idx = pd.MultiIndex.from_frame(df[_KEYS])
    return pd.Series(_ratio(num, den), index=idx, name=m.key).sort_index()


def _aligned(series: Sequence[pd.Series], what: str) -> pd.DataFrame:
    """Series over scenarios side by side; every one must cover the same scenarios."""
    first = series[0].index
    for i, s in enumerate(series[1:], start=1):
        if not s.index.equals(first):
            diff = sorted(set(first) ^ set(s.index))[:3]
            raise ValueError(f"{what} {i} covers other scenarios than {what} 0 (e.g. "
                             f"{diff}); pair grids of the same evaluate block")
    return pd.concat(list(series), axis=1)


def score_matrix(grids: Sequence[Any], metric: str | ScoreMetric, dt: float = 1.0
                 ) -> tuple[np.ndarray, pd.MultiIndex]:
    """(runs x scenarios) matrix of the metric over ``grids`` (anything with ``scenarios``,
    e.g. one evaluation per training seed) and the scenarios of its columns."""
    if not grids:
        raise ValueError("score_matrix needs at least one grid")
    cols = _aligned([scenario_scores(g.scenarios, metric, dt) for g in grids], "grid")
    return cols.to_numpy(float).T, pd.MultiIndex.from_tuples(cols.index, names=_KEYS)


def episode_matrix(episodes: pd.DataFrame, metric: str | ScoreMetric, dt: float = 1.0
                   ) -> tuple[np.ndarray, pd.MultiIndex]:
    """(episodes x scenarios x 2) numerator / denominator of one grid's episodes, and the
    scenarios; every scenario must hold the same episodes (the grid's ``evaluate.episodes``)."""
    m = _metric(metric)
    if not m.per_episode:
        raise ValueError(f"metric {m.key!r} has no per-episode value (the episodes table lacks "
                         f"{', '.join(m.numerator)}); per-episode metrics: "
                         f"{', '.join(k for k, v in SCORE_METRICS.items() if v.per_episode)}")
    df = _one_grid(episodes, "the episodes table").sort_values([*_KEYS, "episode"])
    num, den = _num_den(df, m, dt, "episodes")
    tmp = df[[*_KEYS, "episode"]].assign(num=num, den=den)
    wide = tmp.pivot(index="episode", columns=_KEYS, values=["num", "den"])
    if wide.isna().to_numpy().any():
        raise ValueError("the scenarios of the episodes table hold different episode numbers")
    n_sc = wide.shape[1] // 2
    cube = np.stack([wide["num"].to_numpy(float), wide["den"].to_numpy(float)], axis=-1)
    return cube, pd.MultiIndex.from_tuples(wide["num"].columns[:n_sc], names=_KEYS)


def _pooled_iqm(cube: np.ndarray) -> np.ndarray:
    """IQM over scenarios of the pooled per-scenario ratio: (B, episodes, scenarios, 2) -> (B,)."""
    from scipy.stats import trim_mean

    tot = cube.sum(axis=1)
    return trim_mean(_ratio(tot[..., 0], tot[..., 1]), IQM_TRIM, axis=1)


def _pooled_grid(cube: np.ndarray) -> np.ndarray:
    """The whole grid's ratio of totals (as ``policy_table``): (B, episodes or seeds,
    scenarios, 2) -> (B,)."""
    tot = cube.sum(axis=(1, 2))
    return _ratio(tot[..., 0], tot[..., 1])


#: What :func:`episode_interval` summarises: the IQM over scenarios of the per-scenario ratios,
#: or the grid's pooled ratio (the value of ``analysis.metrics.policy_table``).
EPISODE_STATISTICS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "iqm": _pooled_iqm, "pooled": _pooled_grid}


def episode_interval(episodes: pd.DataFrame, metric: str | ScoreMetric, dt: float = 1.0, *,
                     statistic: str = "iqm", reps: int = BOOT_REPS,
                     confidence: float = CONFIDENCE, seed: int = SEED) -> dict[str, Any]:
    """One grid's metric with an interval over its episodes, for a baseline (one evaluation,
    no seeds): episodes resampled within each scenario (stratified), the ratios pooled over the
    resampled episodes. ``statistic``: ``"iqm"`` (the IQM over scenarios of the per-scenario
    ratios) or ``"pooled"`` (the whole grid's ratio of totals, the report's policy row)."""
    if statistic not in EPISODE_STATISTICS:
        raise ValueError(f"statistic = {statistic!r}; allowed: {', '.join(EPISODE_STATISTICS)}")
    cube, _ = episode_matrix(episodes, metric, dt)
    if np.any(cube[..., 1].sum(axis=0) <= 0):
        raise ValueError("a scenario of the episodes table has a zero denominator")
    point, lo, hi = stratified_bootstrap(cube, EPISODE_STATISTICS[statistic], reps=reps,
                                         confidence=confidence, seed=seed)
    return {"mean": point, "lo": lo, "hi": hi, "over": "episodes", "statistic": statistic,
            "n": int(cube.shape[0])}


def pooled_ci(grids: Sequence[Any], metric: str | ScoreMetric, dt: float = 1.0, *,
              reps: int = BOOT_REPS, confidence: float = CONFIDENCE, seed: int = SEED
              ) -> dict[str, Any]:
    """One policy's metric over the whole grid as the report's policy row pools it (the ratio
    of totals, :func:`grid_value`) with its interval: with 2+ grids (one per training seed)
    over seeds, whole seeds redrawn (D115) and the totals pooled;
    with one grid over its episodes (:func:`episode_interval`, ``statistic="pooled"``).

    The answer's costs use it (D114): an aircraft that lands is a cost wherever it happens,
    and the IQM over scenarios trims the scenarios where landings gather."""
    m = _metric(metric)
    grids = list(grids)
    if not grids:
        raise ValueError("pooled_ci needs at least one grid")
    if len(grids) == 1:
        eps = getattr(grids[0], "episodes", None)
        if eps is None or not len(eps) or any(c not in eps.columns for c in m.numerator):
            return {"mean": grid_value(grids[0].scenarios, m, dt), "lo": None, "hi": None,
                    "over": None, "statistic": "pooled", "n": 1,
                    "why": "no per-episode columns (tables before D111)"}
        return episode_interval(eps, m, dt, statistic="pooled", reps=reps,
                                confidence=confidence, seed=seed)
    cells = []
    for g in grids:
        df = _one_grid(g.scenarios, "the scenarios table").sort_values(_KEYS)
        num, den = _num_den(df, m, dt, "scenarios")
        cells.append(pd.DataFrame({"num": num, "den": den},
                                  index=pd.MultiIndex.from_frame(df[_KEYS])))
    if any(not c.index.equals(cells[0].index) for c in cells[1:]):
        raise ValueError("the grids were evaluated on other scenarios")
    cube = np.stack([c.to_numpy(float) for c in cells])  # (seeds, scenarios, 2)
    point, lo, hi = stratified_bootstrap(cube, _pooled_grid, reps=reps, confidence=confidence,
                                         seed=seed, whole_runs=WHOLE_SEEDS)
    # with 3 seeds a bootstrap over whole seeds has 10 distinct resamples: the interval is at
    # most the seeds' range, which is given beside it
    per_seed = _ratio(cube[..., 0].sum(axis=1), cube[..., 1].sum(axis=1))
    return {"mean": point, "lo": lo, "hi": hi, "over": "seeds", "statistic": "pooled",
            "n": len(grids), "per_seed": [float(v) for v in per_seed]}


# --------------------------------------------------------------------------------------------
# Paired comparisons on the shared evaluation seeds (common random numbers)
# --------------------------------------------------------------------------------------------
_GRID_FIELDS: tuple[str, ...] = ("seed", "densities", "separations_m", "episodes")


def check_common_grid(meta_a: Mapping[str, Any] | None, meta_b: Mapping[str, Any] | None
                      ) -> None:
    """ValueError unless two evaluations' ``meta.json`` record the same testing grid and seed
    (``evaluate.seed``, densities, separations, episodes): only then does each scenario start
    from the same traffic under both policies. Metas without an ``evaluate`` block pass."""
    ea = (meta_a or {}).get("evaluate") or {}
    eb = (meta_b or {}).get("evaluate") or {}
    if not ea or not eb:
        return
    diff = [f"evaluate.{k}: {ea.get(k)!r} vs {eb.get(k)!r}" for k in _GRID_FIELDS
            if _plain(ea.get(k)) != _plain(eb.get(k))]
    if diff:
        raise ValueError("the two evaluations do not share their scenarios' seeds, so they "
                         "cannot be paired: " + "; ".join(diff))


def _plain(v: Any) -> Any:
    return [float(x) for x in v] if isinstance(v, (list, tuple)) else v


def _tests(d: np.ndarray) -> dict[str, Any]:
    """Wilcoxon signed-rank and sign-test p-values (two-sided) of paired differences."""
    from scipy.stats import binomtest, wilcoxon

    pos, neg = int((d > 0).sum()), int((d < 0).sum())
    # all differences zero: nothing to test (scipy's wilcoxon refuses), p = 1
    w = float(wilcoxon(d).pvalue) if pos + neg else 1.0
    s = float(binomtest(pos, pos + neg, 0.5).pvalue) if pos + neg else 1.0
    return {"wilcoxon_p": w, "sign_p": s, "n_positive": pos, "n_negative": neg,
            "n_zero": int(d.size - pos - neg)}


def _mean_interval(d: np.ndarray, method: str, reps: int, confidence: float, seed: int
                   ) -> tuple[float, float, float]:
    """Mean of a (runs x strata) matrix of differences with its interval: a stratified
    bootstrap (runs resampled within each column) or the t-interval over all cells."""
    if method == "t":
        from aamrepro.analysis.stats import mean_ci

        return mean_ci(d.ravel(), confidence, "t")
    return stratified_bootstrap(d, lambda s: s.reshape(s.shape[0], -1).mean(axis=1),
                                reps=reps, confidence=confidence, seed=seed)


def _episode_ratios(episodes: pd.DataFrame, m: ScoreMetric, dt: float
                    ) -> tuple[np.ndarray, pd.MultiIndex]:
    cube, idx = episode_matrix(episodes, m, dt)
    return _ratio(cube[..., 0], cube[..., 1]), idx


def paired_difference(a: pd.DataFrame, b: pd.DataFrame, metric: str | ScoreMetric,
                      dt: float = 1.0, *, level: str = "scenarios", method: str = "bootstrap",
                      reps: int = BOOT_REPS, confidence: float = CONFIDENCE, seed: int = SEED
                      ) -> dict[str, Any]:
    """Mean paired difference A - B of ``metric`` between two grids on the same seeds.

    ``level="scenarios"``: ``a`` and ``b`` are scenarios tables, one pair per scenario (N, s),
    the interval a bootstrap over scenarios; ``level="episodes"``: episodes tables, one pair
    per (scenario, episode) (episode e of scenario k starts from the same traffic under both),
    the interval a bootstrap over episodes stratified by scenario. ``method="t"``: the Student
    t-interval over the pairs instead. Also the two-sided Wilcoxon signed-rank and sign-test
    p-values over the pairs. The sign of ``mean`` is A - B whatever the metric's direction.
    """
    m = _metric(metric)
    if level not in LEVELS:
        raise ValueError(f"level = {level!r}; allowed: {', '.join(LEVELS)}")
    if method not in ("bootstrap", "t"):
        raise ValueError(f"method = {method!r}; allowed: bootstrap, t")
    if level == "scenarios":
        both = _aligned([scenario_scores(a, m, dt), scenario_scores(b, m, dt)], "table")
        d = (both.iloc[:, 0] - both.iloc[:, 1]).to_numpy(float)[:, None]  # scenarios x 1
    else:
        (ra, ia), (rb, ib) = _episode_ratios(a, m, dt), _episode_ratios(b, m, dt)
        if not ia.equals(ib) or ra.shape != rb.shape:
            raise ValueError("the two episodes tables cover other scenarios or episodes; pair "
                             "grids of the same evaluate block")
        d = ra - rb  # episodes x scenarios
    d = _checked(d, "the paired differences")
    mean, lo, hi = _mean_interval(d, method, reps, confidence, seed)
    return {"metric": m.key, "level": level, "method": method, "n": int(d.size),
            "mean": mean, "lo": lo, "hi": hi, "confidence": confidence, **_tests(d.ravel())}


def _paired_ratio_batch(cube: np.ndarray) -> np.ndarray:
    """(B, episodes, scenarios, 4: num A, den A, num B, den B) -> (B,): the mean over
    scenarios of A's ratio of totals minus B's (scenarios where either has no denominator
    left out)."""
    tot = cube.sum(axis=1)
    d = _ratio(tot[..., 0], tot[..., 1]) - _ratio(tot[..., 2], tot[..., 3])
    with np.errstate(invalid="ignore"):
        return np.nanmean(d, axis=1)


def paired_ratio_difference(a: pd.DataFrame, b: pd.DataFrame, metric: str | ScoreMetric,
                            dt: float = 1.0, *, reps: int = BOOT_REPS,
                            confidence: float = CONFIDENCE, seed: int = SEED
                            ) -> dict[str, Any]:
    """One grid of A against one grid of B evaluated on the same seeds (two episodes tables):
    the mean over scenarios of the difference of the scenarios' ratios of totals (the
    quantity :func:`comparison_row` pairs over seeds), with a percentile interval of a
    bootstrap that redraws the episodes within each scenario, *the same episodes for A and B*
    (episode e of scenario k starts from the same traffic under both). Unlike
    :func:`paired_difference` at ``level="episodes"`` (each episode's own rate), a short
    episode (a landing, an early exit) weighs by its flight time, as in the IQM and the
    report's pooled values."""
    m = _metric(metric)
    (ca, ia), (cb, ib) = episode_matrix(a, m, dt), episode_matrix(b, m, dt)
    if not ia.equals(ib) or ca.shape != cb.shape:
        raise ValueError("the two episodes tables cover other scenarios or episodes; pair "
                         "grids of the same evaluate block")
    cube = np.concatenate([ca, cb], axis=-1)
    mean, lo, hi = stratified_bootstrap(cube, _paired_ratio_batch, reps=reps,
                                        confidence=confidence, seed=seed)
    return {"metric": m.key, "level": "episodes", "method": "bootstrap (ratios of totals)",
            "n": int(ca.shape[0] * ca.shape[1]), "mean": mean, "lo": lo, "hi": hi,
            "confidence": confidence}


# --------------------------------------------------------------------------------------------
# One comparison as the report's row
# --------------------------------------------------------------------------------------------
def comparison_verdict(paired: Mapping[str, Any] | None, poi: Mapping[str, Any] | None,
                       lower_is_better: bool) -> str:
    """The verdict of A against B: :data:`BETTER` when the paired difference's interval lies
    wholly on A's better side of 0 *and* P(A better)'s interval wholly above
    :data:`POI_MARGIN`; :data:`WORSE` when both lie wholly on the other side; otherwise
    :data:`UNDECIDED` (a tie); :data:`NO_INTERVAL` when an interval is missing."""
    def ok(d: Mapping[str, Any] | None) -> bool:
        return d is not None and all(d.get(k) is not None and math.isfinite(float(d[k]))
                                     for k in ("lo", "hi"))

    if not (ok(paired) and ok(poi)):
        return NO_INTERVAL
    assert paired is not None and poi is not None
    lo, hi = float(paired["lo"]), float(paired["hi"])
    a_better = hi < 0.0 if lower_is_better else lo > 0.0
    a_worse = lo > 0.0 if lower_is_better else hi < 0.0
    if a_better and float(poi["lo"]) > POI_MARGIN:
        return BETTER
    if a_worse and float(poi["hi"]) < POI_MARGIN:
        return WORSE
    return UNDECIDED


def _iqm_entry(grids: Sequence[Any], scores: np.ndarray, m: ScoreMetric, dt: float,
               kw: Mapping[str, Any], episode_reps: int | None = None) -> dict[str, Any]:
    """IQM of one side: interval over seeds (2+ grids) or over episodes (one grid; with
    ``episode_reps`` resamples where given)."""
    if len(grids) >= 2:
        point, lo, hi = iqm_ci(scores, **kw, whole_runs=WHOLE_SEEDS)
        return {"mean": point, "lo": lo, "hi": hi, "over": "seeds", "n": len(grids)}
    episodes = getattr(grids[0], "episodes", None)
    if (m.per_episode and episodes is not None and len(episodes)
            and all(c in episodes.columns for c in m.numerator)):
        try:
            return episode_interval(episodes, m, dt,
                                    **{**kw, "reps": episode_reps or kw["reps"]})
        except ValueError as err:  # e.g. a scenario without flight time: no interval, said why
            return {"mean": iqm(scores), "lo": None, "hi": None, "over": None, "n": 1,
                    "why": str(err)}
    return {"mean": iqm(scores), "lo": None, "hi": None, "over": None, "n": 1}


def seed_differences(x: Any, y: Any, *, confidence: float = CONFIDENCE, seed: int = SEED
                     ) -> dict[str, Any]:
    """A's runs (training seeds, rows of ``x``) against B's (rows of ``y``) over the same
    scenarios (columns), paired by scenario (common random numbers): with one run on one side
    (a baseline's one evaluation), each seed s of the other side gives the difference
    ``mean over scenarios of x[s] - y`` (or ``x - y[s]``); with as many runs on both sides,
    row s of each is seed s, paired. The interval is over those seed differences with the
    package's rule for seeds (:func:`aamrepro.analysis.stats.mean_ci`: Student t below
    ``T_BELOW`` seeds, BCa from there; none for one seed). The seed is the unit (D115):
    pairing removes the scenarios' and the traffic's variation, and the interval is
    conditional on the evaluation's episodes, which every policy meets alike. The Wilcoxon
    and sign-test p-values are over the seed differences (with 3 seeds the smallest
    two-sided p-value is 0.25: they say little at that size)."""
    from aamrepro.analysis.stats import ci_method, mean_ci

    xs, ys = _pair_shapes(x, y)
    if min(xs.shape[0], ys.shape[0]) > 1 and xs.shape[0] != ys.shape[0]:
        raise ValueError(f"seed differences need one run on a side or as many on both (seed "
                         f"s against seed s); got {xs.shape[0]} and {ys.shape[0]} runs")
    d = (xs - ys).mean(axis=1)
    mean, lo, hi = mean_ci(d, confidence, "auto", seed=seed)
    ok = math.isfinite(lo) and math.isfinite(hi)
    return {"level": "seeds", "method": ci_method(d.size), "n": int(d.size),
            "scenarios": int(xs.shape[1]), "mean": mean, "lo": lo if ok else None,
            "hi": hi if ok else None, "confidence": confidence,
            "per_seed": [float(v) for v in d], **_tests(d)}


def comparison_row(metric: str | ScoreMetric, name_a: str, grids_a: Sequence[Any],
                   name_b: str, grids_b: Sequence[Any], dt: float = 1.0, *,
                   reps: int = BOOT_REPS, confidence: float = CONFIDENCE, seed: int = SEED,
                   episode_reps: int | None = None) -> dict[str, Any]:
    """The report's row of one comparison of policy A (``grids_a``: one evaluation per
    training seed) with policy B (``grids_b``; a baseline: its one evaluation) on ``metric``.

    Keys: ``metric``, ``label``, ``lower_is_better``, ``policy_a``, ``policy_b``, ``iqm_a`` /
    ``iqm_b`` (``mean``, ``lo``, ``hi``, ``over``: "seeds" or "episodes"), ``p_a_better``
    (P(A better than B) with its interval, none with one run on each side; for a
    lower-is-better metric P(-A > -B)),
    ``paired`` (:func:`seed_differences`: each seed's mean over scenarios of A minus B, the
    interval over seeds) and ``verdict`` (:func:`comparison_verdict`). The grids must share the
    evaluation seeds (:func:`check_common_grid` on their ``meta``). ``episode_reps``: the
    resamples of an interval over one grid's episodes (default ``reps``; the report uses
    :data:`EPISODE_REPS`, those cubes being far larger than a seeds x scenarios matrix).
    """
    m = _metric(metric)
    grids_a, grids_b = list(grids_a), list(grids_b)
    if not grids_a or not grids_b:
        raise ValueError("comparison_row needs at least one grid of each policy")
    for g in [*grids_a[1:], *grids_b]:
        check_common_grid(getattr(grids_a[0], "meta", None), getattr(g, "meta", None))
    x, cols = score_matrix(grids_a, m, dt)
    y, cols_b = score_matrix(grids_b, m, dt)
    if not cols.equals(cols_b):
        raise ValueError(f"{name_a} and {name_b} were evaluated on other scenarios")
    kw = {"reps": reps, "confidence": confidence, "seed": seed}
    sign = -1.0 if m.lower_is_better else 1.0
    p, p_lo, p_hi = poi_ci(sign * x, sign * y, **kw, whole_runs=WHOLE_SEEDS)
    paired = {"metric": m.key, **seed_differences(x, y, confidence=confidence, seed=seed)}
    # one run on each side: the "interval" of P(A better) has zero width and says nothing
    # about seeds, so it is withheld (and with it the verdict), as stats gives one seed none
    single = len(grids_a) == 1 and len(grids_b) == 1
    poi = {"mean": p, "lo": None if single else p_lo, "hi": None if single else p_hi}
    return {"metric": m.key, "label": m.label, "lower_is_better": m.lower_is_better,
            "policy_a": name_a, "policy_b": name_b, "scenarios": int(x.shape[1]),
            "iqm_a": _iqm_entry(grids_a, x, m, dt, kw, episode_reps),
            "iqm_b": _iqm_entry(grids_b, y, m, dt, kw, episode_reps),
            "p_a_better": poi, "paired": paired,
            "verdict": comparison_verdict(paired, poi, m.lower_is_better)}


def methods_text() -> list[str]:
    """The method of this module as Markdown lines for the report's methods page, generated
    from the constants above (so text and computation cannot drift apart)."""
    from scipy.stats import t as student_t

    from aamrepro.analysis.stats import T_BELOW

    c, q, t_ppf = f"{100 * CONFIDENCE:g} %", (1.0 + CONFIDENCE) / 2.0, student_t.ppf
    return [
        "## Aggregate statistics and paired comparisons (Agarwal et al., NeurIPS 2021)", "",
        "A score matrix has one row per run (a training seed; a baseline's one evaluation) "
        "and one column per scenario (N, s) of the testing grid; a cell is the metric of that "
        "run on that scenario (a ratio of the scenario's totals, e.g. LOS events arisen in "
        "flight per flight hour).",
        f"- Interquartile mean (IQM): the {100 * IQM_TRIM:g} % trimmed mean of all cells "
        f"(`scipy.stats.trim_mean(cells, {IQM_TRIM:g})`: int({IQM_TRIM:g} n) cells cut from "
        "each end), as rliable's `aggregate_iqm`.",
        f"- Intervals: {c} percentile intervals of a bootstrap, {BOOT_REPS:,} resamples "
        f"(rliable's default) with a fixed Generator (seed {SEED}). Over training seeds each "
        "resample redraws *whole seeds* (D115): one seed's network flies every scenario, so "
        "its scenarios are one run, not independent runs per task as rliable's stratified "
        "bootstrap assumes (one agent trained per Atari game); redrawn scenario by scenario, "
        "a seed's effect would average away over the scenarios and the interval would be "
        "far narrower than the seeds' spread. With 3 seeds a bootstrap over seeds has 10 "
        "distinct resamples, so such an interval is at most the seeds' range. A baseline "
        "(one evaluation) gets its interval from its episodes, redrawn within each scenario "
        "(the scenarios' episodes are independent draws), its ratios pooled over the "
        "redrawn episodes (for the IQM and for the whole grid's value).",
        f"- P(A better than B): per scenario the Mann-Whitney U of A's runs against B's over "
        f"(n_A n_B) (ties count one half), averaged over scenarios; its {c} interval redraws "
        "A's and B's seeds whole. For a metric where lower is better, A is better where its "
        "value is lower.",
        "- Paired differences: every policy evaluated with the same `evaluate` block meets the "
        "same initial traffic in each scenario (common random numbers), so A - B is taken per "
        "scenario; each seed's difference is its mean over the scenarios, and the mean "
        f"difference gets a {c} interval over the seeds (Student t below {T_BELOW} seeds, "
        "BCa from there), conditional on the evaluation's episodes, which every policy "
        "meets alike; with the two-sided Wilcoxon signed-rank and sign-test p-values over "
        "the seeds. One seed: the difference per (scenario, episode) pair, its interval from "
        "the episodes redrawn within each scenario; it speaks for that trained network only.",
        f"- Verdict: better when the paired difference's interval lies wholly on A's better "
        f"side of 0 and P(A better)'s interval wholly above {POI_MARGIN:g}; worse when both "
        "lie wholly on the other side; otherwise not distinguishable; no verdict with one "
        "run on each side (P(A better) then has no interval).",
        f"- With 3 seeds the t-interval of the paired difference (t({q:g}, 2) = "
        f"{t_ppf(q, 2):.2f}) carries the comparison, and P(A better) redrawn over whole seeds "
        "guards against a difference made by one seed.",
        f"- Many comparisons: every row is a {c} interval of its own, with no correction for "
        "the number of rows; the answer is decided on one metric fixed in advance "
        "(in-flight LOS per flight hour against the best classical resolver), the other "
        "rows describe its costs.", ""]
