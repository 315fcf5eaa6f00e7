"""Analysis of the evaluation tables (model §9, §14, §16; paper §Results).

Pure functions on numpy arrays and the tidy tables that :mod:`aamrepro.evaluation.evaluate` writes
(``scenarios``, ``episodes``, ``events``, ``steps``; schemas in ``docs/architecture.md``):

- pair events on distance series (:func:`events_from_distances`, model §9 [A] "events"),
- LOS duration bins 1 s, 2-3 s, 4-5 s, > 5 s (paper fig_los_duration_frequency, model §14),
- action-class shares in SAFE vs LOS agent-steps (paper fig_action_selection, claims C5/C6),
- mean observed-risk reduction by action class (paper §Conclusion, claim C7),
- Pareto scores, front and labels (paper fig_pareto_optimal, model §14 [A], claim C8),
- testing-reward stability CVs (paper tab:testing_reward_stability, claim C9),
- the representative two-agent LOS encounter (paper figs. trajectory / speed / distance),
- metrics from the air-traffic literature that the paper does not report: LOS severity,
  share of episodes with zero LOS, collisions per 1,000 flight hours.

Nothing here draws random numbers; every function is deterministic in its inputs.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from aamrepro.sim import safety
from aamrepro.sim.actions import CLASS_NAMES
from aamrepro.sim.rollout import ACTION_COUNT_COLUMNS, SPEED_DIRECTION_COLUMNS

__all__ = [
    "DEGRADATION_RISE_METRIC",
    "first_rise",
    "SCENARIO_KEYS",
    "RUN_KEYS",
    "STATE_NAMES",
    "events_from_distances",
    "duration_bin_labels",
    "duration_bin",
    "duration_histogram",
    "first_bin_largest",
    "action_shares",
    "risk_reduction",
    "pareto_front",
    "pareto_labels",
    "pareto_scores",
    "pareto_set",
    "read_pareto",
    "PARETO_COLUMNS",
    "representative_encounter",
    "encounter_window",
    "encounter_verdict",
    "stability_table",
    "select_encounter",
    "encounter_steps",
    "los_severity",
    "zero_los_share",
    "flight_hours",
    "collisions_per_1000_fh",
    "literature_metrics",
    "spearman",
    "within_group_spearman",
    "scenario_grid",
    "POLICY_COLUMNS",
    "LATER_OUTCOME_COLUMNS",
    "LOS_SPLIT_COLUMNS",
    "policy_table",
]

#: Keys that identify one evaluated scenario on every result table (docs/architecture.md).
SCENARIO_KEYS: tuple[str, ...] = ("policy", "surveillance", "n_agents", "separation_m")
#: Keys that identify one evaluated grid (a policy pair under one surveillance preset).
RUN_KEYS: tuple[str, ...] = ("policy", "surveillance")
#: Agent-step states of the action-share analysis (model §14).
STATE_NAMES: tuple[str, ...] = ("SAFE", "LOS")


def keys_present(df: pd.DataFrame, keys: Sequence[str] | None) -> list[str]:
    """The grouping keys of ``keys`` that ``df`` actually has (hand-made tables may omit some)."""
    if keys is None:
        return []
    return [k for k in keys if k in df.columns]


# --------------------------------------------------------------------------------------------
# Pair events on distance series (model §9 [A])
# --------------------------------------------------------------------------------------------
def events_from_distances(dist: np.ndarray, threshold: float | np.ndarray,
                          dt: float = 1.0) -> pd.DataFrame:
    """Pair events (maximal runs with ``dist < threshold``) of hand-made distance series.

    ``dist`` is ``(T,)`` (one pair) or ``(T, P)`` (P pairs), the true distance at each step.
    ``threshold`` is a scalar, ``(P,)`` (one threshold per pair) or ``(P, 2)`` (the two
    aircraft's own D_min): for a mixed pair either side's LOS counts (model §9), i.e. the pair
    is in LOS while ``d < max(D_min,i, D_min,j)``, so the pair threshold is the larger one.

    Returns one row per event: ``pair``, ``start`` (first step index), ``duration_s``
    (run length x ``dt``), ``min_distance_m``, ``threshold_m``, ``open_at_end`` (the run
    reaches the last step, so its true duration is unknown: right-censored).
    """
    d = np.asarray(dist, dtype=float)
    if d.ndim == 1:
        d = d[:, None]
    if d.ndim != 2:
        raise ValueError(f"dist must be (T,) or (T, P), got shape {np.shape(dist)}")
    n_pairs = d.shape[1]
    thr = np.asarray(threshold, dtype=float)
    if thr.ndim == 0:
        thr = np.full(n_pairs, float(thr))
    elif thr.ndim == 2:
        if thr.shape != (n_pairs, 2):
            raise ValueError(f"a (P, 2) threshold must be ({n_pairs}, 2), got {thr.shape}")
        thr = thr.max(axis=1)
    elif thr.shape != (n_pairs,):
        raise ValueError(f"threshold must be scalar, ({n_pairs},) or ({n_pairs}, 2); "
                         f"got {thr.shape}")
    flags = d < thr[None, :]
    ev = safety.pair_events(flags[:, None, :], d[:, None, :], dt=dt)
    out = pd.DataFrame({
        "pair": np.asarray(ev["p"], dtype=np.int64),
        "start": np.asarray(ev["start"], dtype=np.int64),
        "duration_s": np.asarray(ev["duration"], dtype=float),
        "min_distance_m": np.asarray(ev["min_distance"], dtype=float),
        "threshold_m": thr[np.asarray(ev["p"], dtype=np.int64)],
        "open_at_end": np.asarray(ev["open_at_end"], dtype=bool),
    })
    return out.sort_values(["pair", "start"], kind="stable").reset_index(drop=True)


# --------------------------------------------------------------------------------------------
# LOS duration bins (paper fig_los_duration_frequency, claim C4)
# --------------------------------------------------------------------------------------------
def duration_bin_labels(edges: Sequence[int] = (1, 3, 5)) -> list[str]:
    """Labels of the duration bins with upper edges ``edges`` (s): ``1 s, 2-3 s, 4-5 s, >5 s``.

    Bin k holds durations in ``(edges[k-1], edges[k]]`` (the first ``(0, edges[0]]``), and the
    last bin everything above ``edges[-1]``; with Delta t = 1 s durations are whole seconds.
    """
    e = [int(x) for x in edges]
    if any(b <= a for a, b in zip(e, e[1:])) or (e and e[0] < 1):
        raise ValueError(f"duration bin edges must be increasing positive integers, got {edges}")
    labels = []
    prev = 0
    for hi in e:
        lo = prev + 1
        labels.append(f"{hi} s" if lo == hi else f"{lo}-{hi} s")
        prev = hi
    labels.append(f">{e[-1]} s")
    return labels


def duration_bin(durations: np.ndarray | Sequence[float],
                 edges: Sequence[int] = (1, 3, 5)) -> np.ndarray:
    """Bin index (0 .. len(edges)) of each duration (s); see :func:`duration_bin_labels`."""
    return np.searchsorted(np.asarray(edges, dtype=float), np.asarray(durations, dtype=float),
                           side="left")


def duration_histogram(events: pd.DataFrame, edges: Sequence[int] = (1, 3, 5),
                       by: Sequence[str] | None = SCENARIO_KEYS, kind: str | None = "los",
                       index: pd.DataFrame | None = None) -> pd.DataFrame:
    """LOS-event counts per duration bin and group (paper fig_los_duration_frequency).

    ``events`` is an events table (``duration_s``, optionally ``kind``); ``kind`` filters it
    (``None`` keeps all). Events still open at the episode end are counted in the bin of their
    observed (censored) duration, as a figure of the recorded runs would show them.
    ``index`` (a table of the ``by`` keys) adds groups without any event as zero rows.
    Returns ``by`` + one column per bin label + ``total``.
    """
    labels = duration_bin_labels(edges)
    ev = events
    if kind is not None and "kind" in ev.columns:
        ev = ev[ev["kind"] == kind]
    keys = keys_present(ev, by)
    codes = duration_bin(ev["duration_s"].to_numpy(), edges)
    tmp = ev[keys].copy()
    tmp["bin"] = pd.Categorical.from_codes(codes, categories=labels)
    if keys:
        counts = tmp.groupby(keys + ["bin"], observed=False).size().unstack("bin", fill_value=0)
        counts = counts.reindex(columns=labels, fill_value=0).reset_index()
    else:
        counts = pd.DataFrame([tmp["bin"].value_counts().reindex(labels, fill_value=0)])
    counts.columns.name = None
    if index is not None and keys:
        base = index[keys].drop_duplicates()
        counts = base.merge(counts, on=keys, how="left")
        counts[labels] = counts[labels].fillna(0)
    counts[labels] = counts[labels].astype(np.int64)
    counts["total"] = counts[labels].sum(axis=1)
    return counts.reset_index(drop=True)


def first_bin_largest(hist: pd.DataFrame, labels: Sequence[str]) -> np.ndarray:
    """Whether the first duration bin is strictly the largest, per group with any event.

    ``hist`` is a :func:`duration_histogram` table, ``labels`` its bin labels
    (:func:`duration_bin_labels`). Returns one bool per row of ``hist`` with ``total > 0``
    (in row order): ``True`` where the count of ``labels[0]`` exceeds every other bin's count
    (a tie is not "largest"; claim C4). With a single bin every such row is ``True``.
    """
    labels = list(labels)
    with_events = hist[hist["total"] > 0]
    first = with_events[labels[0]].to_numpy()
    if len(labels) < 2 or not len(with_events):
        return np.ones(len(with_events), dtype=bool)
    others = with_events[labels[1:]].to_numpy().max(axis=1)
    return np.asarray(first > others, dtype=bool)


# --------------------------------------------------------------------------------------------
# Action shares and risk reduction (paper fig_action_selection, claims C5-C7)
# --------------------------------------------------------------------------------------------
def action_shares(steps: pd.DataFrame, by: Sequence[str] | None = None) -> pd.DataFrame:
    """Share of each action class in SAFE vs LOS agent-steps (model §14, claims C5/C6).

    ``steps`` has one row per agent-step in which the agent chose an action, with
    ``action_class`` (a name of :data:`CLASS_NAMES`) and ``los`` (the agent was in LOS with at
    least one aircraft at the step it chose the action). Shares are within each state (and
    group of ``by``), over all five classes, so every state's shares sum to 1 (or are NaN
    when the state has no agent-steps). Returns ``by`` + ``state``, ``action_class``,
    ``count``, ``share``.
    """
    keys = keys_present(steps, by)
    unknown = set(steps["action_class"].unique()) - set(CLASS_NAMES)
    if unknown:
        raise ValueError(f"unknown action classes {sorted(unknown)}; expected {CLASS_NAMES}")
    tmp = steps[keys].copy()
    tmp["state"] = pd.Categorical(np.where(steps["los"].to_numpy(bool), "LOS", "SAFE"),
                                  categories=STATE_NAMES)
    tmp["action_class"] = pd.Categorical(steps["action_class"], categories=CLASS_NAMES)
    counts = tmp.groupby(keys + ["state", "action_class"], observed=False).size()
    counts = counts.rename("count").reset_index()
    totals = counts.groupby(keys + ["state"], observed=False)["count"].transform("sum")
    counts["share"] = counts["count"] / totals.where(totals > 0)
    counts["state"] = counts["state"].astype(str)
    counts["action_class"] = counts["action_class"].astype(str)
    counts["count"] = counts["count"].astype(np.int64)
    return counts


def risk_reduction(steps: pd.DataFrame, by: Sequence[str] | None = None,
                   at_risk_only: bool = True, split_state: bool = False) -> pd.DataFrame:
    """Mean observed-risk reduction ``risk - risk_next`` per action class (model §9, claim C7).

    ``risk`` is the observed LOS risk of the agent when it chose the action and ``risk_next``
    the same agent's observed risk one step later (NaN where the agent had left; such rows are
    dropped). With ``at_risk_only`` (default) only agent-steps with ``risk > 0`` enter, because
    an agent with no observed neighbour inside D_min has no risk to reduce and would only add
    zeros (docs/deviations.md). Returns ``by`` (+ ``state``) + ``action_class``,
    ``mean_reduction``, ``std_reduction``, ``n``.
    """
    keys = keys_present(steps, by)
    df = steps[np.isfinite(steps["risk_next"].to_numpy(float))]
    if at_risk_only:
        df = df[df["risk"].to_numpy(float) > 0]
    tmp = df[keys].copy()
    if split_state:
        tmp["state"] = pd.Categorical(np.where(df["los"].to_numpy(bool), "LOS", "SAFE"),
                                      categories=STATE_NAMES)
    tmp["action_class"] = pd.Categorical(df["action_class"], categories=CLASS_NAMES)
    tmp["reduction"] = df["risk"].to_numpy(float) - df["risk_next"].to_numpy(float)
    group = keys + (["state"] if split_state else []) + ["action_class"]
    g = tmp.groupby(group, observed=False)["reduction"]
    out = pd.DataFrame({"mean_reduction": g.mean(), "std_reduction": g.std(ddof=1),
                        "n": g.size()}).reset_index()
    for col in ("state", "action_class"):
        if col in out.columns:
            out[col] = out[col].astype(str)
    out["n"] = out["n"].astype(np.int64)
    return out


# --------------------------------------------------------------------------------------------
# Pareto analysis (paper fig_pareto_optimal, model §14 [A], claim C8)
# --------------------------------------------------------------------------------------------
def pareto_front(capacity: np.ndarray | Sequence[float],
                 safety: np.ndarray | Sequence[float]) -> np.ndarray:
    """Boolean mask of the Pareto-optimal points when both objectives are maximised.

    A point is dominated when another point is >= in both objectives and > in at least one
    (model §14). Ties are kept: identical points (duplicates) do not dominate each other, so all
    copies of a non-dominated point are on the front.
    """
    a = np.asarray(capacity, dtype=float)
    b = np.asarray(safety, dtype=float)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError("capacity and safety must be 1-D arrays of equal length")
    ge = (a[None, :] >= a[:, None]) & (b[None, :] >= b[:, None])  # [i, j]: j >= i in both
    gt = (a[None, :] > a[:, None]) | (b[None, :] > b[:, None])
    dominated = (ge & gt).any(axis=1)
    return ~dominated


def pareto_labels(capacity: np.ndarray | Sequence[float], safety: np.ndarray | Sequence[float],
                  front: np.ndarray | None = None) -> np.ndarray:
    """``dominated`` / ``safety_dominant`` / ``capacity_dominant`` per point (paper F3 colours).

    The paper colours front points blue (safety-dominant) or yellow (capacity-dominant) without
    a definition [A]: a front point is safety-dominant when its safety score >= its capacity
    score (it lies on or below the diagonal of the safety-capacity plane), otherwise
    capacity-dominant (docs/deviations.md).
    """
    a = np.asarray(capacity, dtype=float)
    b = np.asarray(safety, dtype=float)
    on = pareto_front(a, b) if front is None else np.asarray(front, dtype=bool)
    return np.where(~on, "dominated", np.where(b >= a, "safety_dominant", "capacity_dominant"))


def pareto_scores(scenarios: pd.DataFrame, collision_weight: float = 10.0,
                  by: Sequence[str] | None = RUN_KEYS) -> pd.DataFrame:
    """Capacity and safety scores, front and labels of every scenario (model §14 [A]).

    From the ``type == "all"`` rows of a scenarios table, per grid (``by``, default policy x
    surveillance): capacity = N / max N; burden = mean LOS events per episode +
    ``collision_weight`` x mean collisions per episode; safety = 1 - burden / max burden over
    the grid (1 everywhere when the grid has no event at all). Returns the scenario keys +
    ``capacity``, ``safety``, ``burden``, ``pareto``, ``label``.
    """
    df = scenarios
    if "type" in df.columns:
        df = df[df["type"] == "all"]
    keys = keys_present(df, by)
    cols = [k for k in SCENARIO_KEYS if k in df.columns]
    out = df[cols].copy().reset_index(drop=True)
    ep = df["episodes"].to_numpy(float)
    burden = (df["los_events"].to_numpy(float)
              + collision_weight * df["collisions"].to_numpy(float)) / ep
    out["burden"] = burden
    out["capacity"] = np.nan
    out["safety"] = np.nan
    out["pareto"] = False
    out["label"] = "dominated"
    groups = out.groupby(keys, sort=False).indices if keys else {(): np.arange(len(out))}
    for idx in groups.values():
        n = out["n_agents"].to_numpy(float)[idx]
        bur = burden[idx]
        cap = n / n.max()
        worst = bur.max()
        saf = 1.0 - bur / worst if worst > 0 else np.ones_like(bur)
        front = pareto_front(cap, saf)
        out.loc[idx, "capacity"] = cap
        out.loc[idx, "safety"] = saf
        out.loc[idx, "pareto"] = front
        out.loc[idx, "label"] = pareto_labels(cap, saf, front)
    out["pareto"] = out["pareto"].astype(bool)
    return out


def pareto_set(scores: pd.DataFrame) -> list[tuple[int, float]]:
    """The Pareto-optimal ``(n_agents, separation_m)`` pairs of one grid, sorted."""
    front = scores[scores["pareto"]]
    return sorted({(int(n), float(s)) for n, s in zip(front["n_agents"], front["separation_m"])})


#: The columns of ``pareto.csv`` that :func:`pareto_set` reads.
PARETO_COLUMNS: tuple[str, ...] = ("n_agents", "separation_m", "pareto")


def read_pareto(analysis_dir: str | Path) -> pd.DataFrame:
    """The Pareto scores that notebook ``04_pareto`` writes as ``<analysis_dir>/pareto.csv``
    (:func:`pareto_scores`), for the notebooks that analyse the Pareto set (05-07). A missing
    file or column is a one-line error naming the file and the stage that makes it."""
    path = Path(analysis_dir) / "pareto.csv"
    make = ("run notebook 04_pareto first (dvc stage pareto@<study>; `dvc repro` runs it "
            "before this stage)")
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist: it is written by notebook 04_pareto; "
                                f"{make}")
    try:
        scores = pd.read_csv(path)
    except ValueError as err:  # pandas parser errors (EmptyDataError too) are ValueErrors
        raise ValueError(f"{path}: not a readable CSV ({' '.join(str(err).split())}); "
                         f"{make}") from None
    missing = [c for c in PARETO_COLUMNS if c not in scores.columns]
    if missing:
        raise ValueError(f"{path} has no column {', '.join(missing)}: not a pareto.csv of "
                         f"notebook 04_pareto; {make}")
    return scores


# --------------------------------------------------------------------------------------------
# Stability and convergence (paper tab:testing_reward_stability, §Training Convergence Check)
# --------------------------------------------------------------------------------------------
def stability_table(episodes: pd.DataFrame, by: Sequence[str] | None = SCENARIO_KEYS,
                    column: str = "reward", cv_threshold: float = 0.10) -> pd.DataFrame:
    """Mean, sample std (ddof = 1) and CV of the episode rewards per scenario (claim C9).

    ``cv = std / mean`` is the signed coefficient of variation; ``cv_abs = std / |mean|`` is
    what the verdict uses: ``stable`` iff ``cv_abs < cv_threshold`` (paper: CV < 10 %). The
    paper's rewards are all positive, where the two agree; with a negative mean the signed CV
    would be negative and trivially "< 10 %", so the magnitude is the meaningful measure
    (docs/deviations.md). A zero mean gives an infinite CV (not stable); one episode gives NaN.
    """
    keys = keys_present(episodes, by)
    g = episodes.groupby(keys, sort=True)[column] if keys else None
    if g is not None:
        out = pd.DataFrame({"episodes": g.size(), "mean": g.mean(), "std": g.std(ddof=1)})
        out = out.reset_index()
    else:
        x = episodes[column].to_numpy(float)
        out = pd.DataFrame({"episodes": [x.size], "mean": [x.mean()],
                            "std": [x.std(ddof=1) if x.size > 1 else np.nan]})
    mean = out["mean"].to_numpy(float)
    std = out["std"].to_numpy(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out["cv"] = np.where(mean != 0, std / np.where(mean != 0, mean, 1.0), np.inf)
        out["cv_abs"] = np.where(mean != 0, std / np.abs(np.where(mean != 0, mean, 1.0)), np.inf)
    out.loc[~np.isfinite(std), ["cv", "cv_abs"]] = np.nan
    out["stable"] = (out["cv_abs"] < cv_threshold).fillna(False).astype(bool)
    out["episodes"] = out["episodes"].astype(np.int64)
    return out


# --------------------------------------------------------------------------------------------
# Representative two-agent LOS encounter (paper figs. trajectory, speed, distance)
# --------------------------------------------------------------------------------------------
def select_encounter(events: pd.DataFrame, steps: pd.DataFrame | None = None,
                     scenarios: Sequence[tuple[int, float]] | None = None,
                     dt: float = 1.0) -> pd.Series | None:
    """The longest resolved LOS event without collision (model §14), or ``None``.

    Candidates are LOS events that are not open at the episode end in episodes where neither
    aircraft of the pair took part in a collision event. With ``steps`` the candidates are
    restricted to the episodes recorded there (the Pareto runs), neither aircraft may have the
    ``collided`` status in them, and the LOS must have been resolved in flight: both aircraft
    still fly the step after the run ended (a run that ends because one of them left the
    airspace is not a resolution). ``scenarios`` restricts to given ``(n_agents,
    separation_m)`` pairs. Ties in duration are broken deterministically: larger minimum
    distance (a cleaner resolution), then scenario keys, episode, start, i, j.
    """
    ep_keys = [k for k in SCENARIO_KEYS if k in events.columns] + ["episode"]
    los = events[(events["kind"] == "los") & ~events["open_at_end"].astype(bool)]
    if scenarios is not None:
        want = {(int(n), float(s)) for n, s in scenarios}
        mask = [(int(n), float(s)) in want for n, s in zip(los["n_agents"], los["separation_m"])]
        los = los[np.asarray(mask, dtype=bool)]
    # Aircraft that took part in a collision, per episode: (episode keys..., agent).
    col = events[events["kind"] == "collision"]
    bad = pd.concat([col[ep_keys + ["i"]].rename(columns={"i": "agent"}),
                     col[ep_keys + ["j"]].rename(columns={"j": "agent"})])
    if steps is not None:
        step_keys = [k for k in ep_keys if k in steps.columns]
        recorded = steps[step_keys].drop_duplicates()
        los = los.merge(recorded, on=step_keys, how="inner")
        if "status" in steps.columns:
            collided = steps[steps["status"].astype(str) == "collided"]
            bad = pd.concat([bad, collided[step_keys + ["agent"]]])
    bad = bad.drop_duplicates()
    for side in ("i", "j"):
        if len(los) == 0:
            break
        m = los.merge(bad.rename(columns={"agent": side}), on=ep_keys + [side], how="left",
                      indicator=True)
        los = m[m["_merge"] == "left_only"].drop(columns="_merge")
    if steps is not None and len(los):
        step_keys = [k for k in ep_keys if k in steps.columns]
        flying = steps[step_keys + ["agent", "t"]].drop_duplicates()
        los = los.assign(_after=(los["start"] + np.rint(los["duration_s"] / dt)).astype(np.int64))
        for side in ("i", "j"):
            los = los.merge(flying.rename(columns={"agent": side, "t": "_after"}),
                            on=step_keys + [side, "_after"], how="inner")
        los = los.drop(columns="_after")
    if len(los) == 0:
        return None
    order = ["duration_s", "min_distance_m"] + ep_keys + ["start", "i", "j"]
    asc = [False, False] + [True] * (len(order) - 2)
    return los.sort_values(order, ascending=asc, kind="stable").iloc[0]


def encounter_steps(steps: pd.DataFrame, event: pd.Series | dict[str, Any]) -> pd.DataFrame:
    """The step records of the two aircraft of ``event`` in its episode, with their distance.

    Returns the rows of agents ``i`` and ``j`` (sorted by ``t``, ``agent``) with an added
    ``pair_distance_m``: the true distance between the two at each step's start (NaN once one
    of them has left).
    """
    e = dict(event)
    keys = [k for k in SCENARIO_KEYS + ("episode",) if k in steps.columns and k in e]
    mask = np.ones(len(steps), dtype=bool)
    for k in keys:
        mask &= (steps[k] == e[k]).to_numpy()
    mask &= steps["agent"].isin([int(e["i"]), int(e["j"])]).to_numpy()
    sub = steps[mask].sort_values(["t", "agent"], kind="stable").reset_index(drop=True)
    pos = sub.pivot_table(index="t", columns="agent", values=["x", "y", "z"])
    if {int(e["i"]), int(e["j"])} <= set(sub["agent"].unique()):
        d = np.sqrt(sum((pos[(c, int(e["i"]))] - pos[(c, int(e["j"]))]) ** 2
                        for c in ("x", "y", "z")))
        sub["pair_distance_m"] = sub["t"].map(d).astype(float)
    else:
        sub["pair_distance_m"] = np.nan
    return sub


def representative_encounter(tables: Any, scenarios: Sequence[tuple[int, float]],
                             dt: float) -> tuple[pd.Series | None, str]:
    """The encounter F5-F7 show and how it was chosen (model §14, D30): ``(event, how)``.

    Three tiers over an evaluation's tables (``events``, ``steps``, ``meta``): the longest
    resolved LOS event without collision (:func:`select_encounter`) in the Pareto runs
    ``scenarios``; else in the scenario the evaluation recorded for it
    (``meta["encounter_scenario"]``, the grid's most LOS-laden) when the Pareto runs hold no
    LOS; else the longest LOS event of the recorded runs whose step records show the pair
    inside D_min (only such an event can be drawn as an LOS encounter: an aircraft that left in
    the event's step has no record of the LOS position). ``event`` is ``None`` when there is
    none (an honest empty figure rather than a non-event).
    """
    events, steps = tables.events, tables.steps
    event = select_encounter(events, steps, scenarios=scenarios, dt=dt)
    if event is not None:
        return event, "longest resolved LOS event without collision in the Pareto runs"
    extra = tables.meta.get("encounter_scenario")
    if extra:
        event = select_encounter(events, steps, scenarios=[tuple(extra)], dt=dt)
        if event is not None:
            return event, (f"longest resolved LOS event without collision in scenario "
                           f"(N={extra[0]}, s={extra[1]:g} m), the grid's most LOS-laden, "
                           "recorded because the Pareto runs hold no LOS event")
    ep = ["n_agents", "separation_m", "episode"]
    los = events[events["kind"] == "los"].merge(steps[ep].drop_duplicates(), on=ep)
    los = los.sort_values(["duration_s", "min_distance_m"], ascending=[False, False])
    for _, cand in los.head(200).iterrows():
        d = encounter_steps(steps, cand)["pair_distance_m"]
        if bool((d < float(cand["threshold_m"])).any()):
            return cand, ("longest LOS event of the recorded runs (none was resolved without "
                          "collision)")
    return None, "none: the recorded runs hold no LOS event whose step records show the LOS"


def encounter_window(steps: pd.DataFrame, event: pd.Series, dt: float,
                     margin: int) -> pd.DataFrame:
    """:func:`encounter_steps` of ``event`` from ``margin`` steps before its LOS starts to
    ``margin`` steps after it ends (the records F5-F7 draw)."""
    enc = encounter_steps(steps, event)
    t0 = int(event["start"]) - margin
    t1 = int(event["start"]) + int(event["duration_s"] / dt) + margin
    return enc[(enc["t"] >= t0) & (enc["t"] <= t1)]


def encounter_verdict(enc: pd.DataFrame, threshold_m: float,
                      d_col_m: float) -> tuple[bool, str]:
    """Whether the encounter in ``enc`` (:func:`encounter_window`) was resolved, computed from
    its distances rather than assumed: ``(resolved, a sentence saying so)``. Resolved: the pair
    goes below D_min = ``threshold_m`` and ends above it, never reaching D_col. Raises
    ``RuntimeError`` if the records never show the pair below D_min (not an LOS encounter)."""
    dist = enc[["t", "pair_distance_m"]].dropna().drop_duplicates("t").sort_values("t")
    d = dist["pair_distance_m"]
    if not bool((d < threshold_m).any()):
        raise RuntimeError(f"the selected event never shows the pair below D_min = "
                           f"{threshold_m:g} m in its step records: not a LOS encounter")
    resolved = bool(d.iloc[-1] > threshold_m and d.min() > d_col_m)
    verdict = ("resolved: the distance climbs back above D_min without reaching D_col"
               if resolved else "not resolved within the window: the distance ends below D_min "
               "(or the pair collided, or one aircraft left)")
    return resolved, f"min distance {d.min():.1f} m < D_min {threshold_m:g} m; {verdict}"


# --------------------------------------------------------------------------------------------
# Literature metrics (issue 4: beside the paper's)
# --------------------------------------------------------------------------------------------
def los_severity(events: pd.DataFrame) -> pd.Series:
    """LOS severity ``1 - d_min / D_min`` per LOS event, in [0, 1] (0 = grazing, 1 = contact).

    ``d_min`` is the event's minimum true distance, ``D_min`` its pair threshold.
    """
    los = events[events["kind"] == "los"] if "kind" in events.columns else events
    return (1.0 - los["min_distance_m"] / los["threshold_m"]).rename("severity")


def zero_los_share(episodes: pd.DataFrame,
                   by: Sequence[str] | None = SCENARIO_KEYS) -> pd.DataFrame:
    """Share of episodes without any LOS event, per group of ``by``."""
    keys = keys_present(episodes, by)
    z = (episodes["los_events"].to_numpy() == 0).astype(float)
    tmp = episodes[keys].copy()
    tmp["zero_los_share"] = z
    if not keys:
        return pd.DataFrame({"zero_los_share": [z.mean() if z.size else np.nan]})
    return tmp.groupby(keys, sort=True)["zero_los_share"].mean().reset_index()


def flight_hours(table: pd.DataFrame, dt: float = 1.0) -> np.ndarray:
    """Flight hours of each row: active agent-steps x Delta t / 3600.

    Active agent-steps are the sum of the action-count columns (each active agent chooses one
    action per step).
    """
    steps = table[list(ACTION_COUNT_COLUMNS)].to_numpy(float).sum(axis=1)
    return steps * dt / 3600.0


def collisions_per_1000_fh(collisions: float | np.ndarray, hours: float | np.ndarray) -> Any:
    """Collision (pair) events per 1,000 flight hours; NaN where no hour was flown."""
    c = np.asarray(collisions, dtype=float)
    h = np.asarray(hours, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(h > 0, 1000.0 * c / np.where(h > 0, h, 1.0), np.nan)
    return out if out.ndim else float(out)


def literature_metrics(scenarios: pd.DataFrame, episodes: pd.DataFrame, events: pd.DataFrame,
                       dt: float = 1.0, by: Sequence[str] | None = SCENARIO_KEYS
                       ) -> pd.DataFrame:
    """Per group of ``by``: LOS severity (mean, max), zero-LOS episode share, flight hours,
    collision events per 1,000 flight hours, LOS events per flight hour.

    Uses the ``type == "all"`` rows of ``scenarios``; pass ``by=RUN_KEYS`` for whole grids.
    """
    sc = scenarios[scenarios["type"] == "all"] if "type" in scenarios.columns else scenarios
    keys = keys_present(sc, by)
    tmp = sc[keys].copy()
    tmp["flight_hours"] = flight_hours(sc, dt)
    tmp["collisions"] = sc["collisions"].to_numpy(float)
    tmp["los_events"] = sc["los_events"].to_numpy(float)
    if keys:
        out = tmp.groupby(keys, sort=True)[["flight_hours", "collisions", "los_events"]].sum()
        out = out.reset_index()
    else:
        out = pd.DataFrame([tmp[["flight_hours", "collisions", "los_events"]].sum()])
    out["collisions_per_1000_fh"] = collisions_per_1000_fh(out["collisions"].to_numpy(),
                                                           out["flight_hours"].to_numpy())
    with np.errstate(divide="ignore", invalid="ignore"):
        out["los_events_per_fh"] = np.where(out["flight_hours"] > 0,
                                            out["los_events"] / out["flight_hours"], np.nan)
    sev_ev = events[events["kind"] == "los"]
    sev = sev_ev[keys_present(sev_ev, keys)].copy()
    sev["severity"] = los_severity(sev_ev).to_numpy()
    if keys and len(sev):
        g = sev.groupby(keys, sort=True)["severity"]
        s = pd.DataFrame({"severity_mean": g.mean(), "severity_max": g.max()}).reset_index()
        out = out.merge(s, on=keys, how="left")
    elif len(sev):
        out["severity_mean"] = sev["severity"].mean()
        out["severity_max"] = sev["severity"].max()
    else:
        out["severity_mean"] = np.nan
        out["severity_max"] = np.nan
    z = zero_los_share(episodes, keys if keys else None)
    if keys:
        out = out.merge(z, on=keys, how="left")
    else:
        out["zero_los_share"] = z["zero_los_share"].iloc[0]
    return out


# --------------------------------------------------------------------------------------------
# Grid summaries (paper figLOS, claims C3/C12)
# --------------------------------------------------------------------------------------------
def _rank(x: np.ndarray) -> np.ndarray:
    """Average ranks (ties share the mean rank), as Spearman's rho needs."""
    return pd.Series(x).rank(method="average").to_numpy(float)


def spearman(x: np.ndarray | Sequence[float], y: np.ndarray | Sequence[float]) -> float:
    """Spearman rank correlation (Pearson on average ranks); NaN if either side is constant."""
    rx, ry = _rank(np.asarray(x, dtype=float)), _rank(np.asarray(y, dtype=float))
    if rx.size < 2 or np.ptp(rx) == 0 or np.ptp(ry) == 0:
        return float("nan")
    return float(np.corrcoef(rx, ry)[0, 1])


def within_group_spearman(scenarios: pd.DataFrame, column: str, along: str, within: str,
                          per_episode: bool = True, type_: str = "all") -> float:
    """Mean Spearman rho of ``column`` against ``along`` inside each level of ``within``.

    "LOS events rise with s" (claim C3) is a trend along s at fixed N: the rho of each N row of
    the grid, averaged, so the much larger effect of N does not mask (or fake) the s trend.
    Rows (groups) whose values are constant give NaN and are left out; NaN if none is left.
    """
    df = scenarios[scenarios["type"] == type_] if "type" in scenarios.columns else scenarios
    val = df[column].to_numpy(float)
    if per_episode:
        val = val / df["episodes"].to_numpy(float)
    tmp = pd.DataFrame({"along": df[along].to_numpy(float), "within": df[within].to_numpy(),
                        "value": val})
    rhos = [spearman(g["along"], g["value"]) for _, g in tmp.groupby("within", sort=True)]
    rhos = [r for r in rhos if np.isfinite(r)]
    return float(np.mean(rhos)) if rhos else float("nan")


def scenario_grid(scenarios: pd.DataFrame, column: str = "los_events", per_episode: bool = True,
                  type_: str = "all") -> pd.DataFrame:
    """``column`` as an N x s table (rows n_agents, columns separation_m), for heat maps (F2).

    Expects one grid (one policy and surveillance); ``per_episode`` divides by ``episodes``.
    """
    df = scenarios[scenarios["type"] == type_] if "type" in scenarios.columns else scenarios
    run_keys = keys_present(df, RUN_KEYS)
    if run_keys and len(df[run_keys].drop_duplicates()) > 1:
        raise ValueError("scenario_grid expects one grid, got several policy/surveillance "
                         "combinations; filter first")
    val = df[column].to_numpy(float)
    if per_episode:
        val = val / df["episodes"].to_numpy(float)
    tmp = df[["n_agents", "separation_m"]].copy()
    tmp["value"] = val
    return tmp.pivot(index="n_agents", columns="separation_m", values="value").sort_index()


# --------------------------------------------------------------------------------------------
# One row per evaluated grid (moved here from aamrepro.presentation.report, issue 12)
# --------------------------------------------------------------------------------------------
#: The columns of the policy rows of the report (:func:`policy_table`'s default).
POLICY_COLUMNS: tuple[str, ...] = (
    *RUN_KEYS, "episodes", "los_events_per_episode", "los_agent_step_share", "collisions",
    "collisions_per_episode", "collisions_per_1000_fh", "los_events_per_fh", "severity_mean",
    "zero_los_share", "out_of_corridor_per_episode", "valid_exit_share", "landing_share",
    "reward_mean", "flight_hours", "invalid_exit_share", "speed_over_v0", "evtol_speed_over_v0",
    "speed_decrease_share", "speed_increase_share", "los_at_start_share",
    "los_in_flight_per_episode", "los_same_type_per_episode", "los_mixed_per_episode",
    "los_in_flight_per_fh", "landed_aircraft_share", "landed_emergency_share",
    "landed_controlled_share", "collided_share", "energy_depleted_share",
    "flying_at_horizon_share")
#: The per-aircraft outcomes added by D89-D92 (:data:`aamrepro.sim.rollout.OUTCOME_COLUMNS`
#: beyond the exits and depleted energy that older tables hold).
LATER_OUTCOME_COLUMNS: tuple[str, ...] = ("landed_emergency", "landed_controlled", "collided",
                                          "flying_at_horizon")
#: The four LOS-event splits of the scenarios table (issue 19 item 6).
LOS_SPLIT_COLUMNS: tuple[str, ...] = ("los_events_at_start", "los_events_in_flight",
                                      "los_events_same_type", "los_events_mixed")


def policy_table(runs: Sequence[Any], dt: float,
                 columns: Sequence[str] | None = POLICY_COLUMNS) -> pd.DataFrame:
    """One row per evaluated grid (policy, surveillance) of ``runs``, over the whole grid.

    ``runs`` are evaluation results (anything with ``scenarios``, ``episodes`` and ``events``
    tables); rows keep the order in which the runs were given. Totals of the ``type == "all"``
    scenario rows, :func:`literature_metrics`, the mean episode reward and rates derived from
    them (model §9, §13); ``columns`` selects (and orders) the columns, ``None`` keeps all.
    """
    runs = list(runs)
    sc = pd.concat([r.scenarios for r in runs], ignore_index=True)
    ep = pd.concat([r.episodes for r in runs], ignore_index=True)
    ev = pd.concat([r.events for r in runs], ignore_index=True)
    keys = list(RUN_KEYS)
    lit = literature_metrics(sc, ep, ev, dt=dt, by=RUN_KEYS)
    allr = sc[sc["type"] == "all"] if "type" in sc.columns else sc
    cols = ["episodes", "los_events", "los_agent_steps", "collisions", "out_of_corridor_events",
            "valid_exits", *ACTION_COUNT_COLUMNS]
    # columns that older tables (and synthetic ones) may lack: their rates are NaN there
    later = ("invalid_exits", *LOS_SPLIT_COLUMNS, *SPEED_DIRECTION_COLUMNS, "speed_ratio_sum",
             "energy_depleted", *LATER_OUTCOME_COLUMNS)
    optional = [c for c in later if c in allr.columns]
    tot = allr.groupby(keys)[cols + optional].sum().reset_index()
    for c in later:
        if c not in tot.columns:
            tot[c] = np.nan
    # every agent-step that acted chose exactly one action: a column, so that it stays aligned
    # with its keys through the merges below
    tot["agent_steps"] = tot[list(ACTION_COUNT_COLUMNS)].sum(axis=1)
    n_aircraft = (allr["n_agents"] * allr["episodes"]).groupby(
        [allr[k] for k in keys]).sum().rename("aircraft").reset_index()
    tot = tot.merge(n_aircraft, on=keys)
    rew = ep.groupby(keys)["reward"].mean().rename("reward_mean").reset_index()
    out = tot.merge(lit.drop(columns=["collisions", "los_events"]), on=keys).merge(rew, on=keys)
    out["los_events_per_episode"] = out["los_events"] / out["episodes"]
    out["collisions_per_episode"] = out["collisions"] / out["episodes"]
    out["los_agent_step_share"] = out["los_agent_steps"] / out["agent_steps"]
    out["out_of_corridor_per_episode"] = out["out_of_corridor_events"] / out["episodes"]
    out["valid_exit_share"] = out["valid_exits"] / out["aircraft"]
    out["invalid_exit_share"] = out["invalid_exits"] / out["aircraft"]
    # issue 19 item 3: how fast the policy flies, and which way it changes speed
    out["speed_over_v0"] = out["speed_ratio_sum"] / out["agent_steps"]
    # ... and the eVTOLs' alone: only they can reach the exit within 50 s, and the UAVs' speed
    # changes can hide their slow-down in the mean over both types (D80)
    ev_rows = sc[sc["type"] == "evtol"] if "type" in sc.columns else sc.iloc[:0]
    if len(ev_rows) and "speed_ratio_sum" in ev_rows.columns:
        ev_tot = ev_rows.groupby(keys)[["speed_ratio_sum", *ACTION_COUNT_COLUMNS]].sum(
            min_count=1)  # a grid whose tables lack the column stays NaN, not 0
        ev_speed = (ev_tot["speed_ratio_sum"]
                    / ev_tot[list(ACTION_COUNT_COLUMNS)].sum(axis=1)).rename(
            "evtol_speed_over_v0").reset_index()
        out = out.merge(ev_speed, on=keys, how="left")
    else:
        out["evtol_speed_over_v0"] = np.nan
    out["speed_decrease_share"] = out["n_speed_decrease"] / out["agent_steps"]
    out["speed_increase_share"] = out["n_speed_increase"] / out["agent_steps"]
    # issue 19 item 6: LOS events present at t = 0 / arisen in flight, same-type / mixed
    out["los_at_start_share"] = out["los_events_at_start"] / out["los_events"].where(
        out["los_events"] > 0)
    out["los_in_flight_per_episode"] = out["los_events_in_flight"] / out["episodes"]
    out["los_same_type_per_episode"] = out["los_events_same_type"] / out["episodes"]
    out["los_mixed_per_episode"] = out["los_events_mixed"] / out["episodes"]
    out["landing_share"] = ((out["n_emergency_landing"] + out["n_controlled_landing"])
                            / out["agent_steps"])
    # D89-D92: outcomes per aircraft (a landing ends a flight in one action, so its share of
    # the actions hides it) and the LOS events that arose in flight per hour flown
    for c in ("energy_depleted", *LATER_OUTCOME_COLUMNS):
        out[f"{c}_share"] = out[c] / out["aircraft"]
    out["landed_aircraft_share"] = (out["landed_emergency"] + out["landed_controlled"]) \
        / out["aircraft"]
    out["los_in_flight_per_fh"] = out["los_events_in_flight"] / out["flight_hours"].where(
        out["flight_hours"] > 0)
    # keep the order in which the runs were given (the main run first)
    order = {k: i for i, k in enumerate(dict.fromkeys(
        (str(p), str(v)) for r in runs for p, v in
        r.scenarios[keys].drop_duplicates().itertuples(index=False)))}
    out = out.assign(_order=[order.get((str(p), str(v)), len(order))
                             for p, v in zip(out["policy"], out["surveillance"])])
    out = out.sort_values("_order", kind="stable").drop(columns="_order").reset_index(drop=True)
    return out if columns is None else out[list(columns)]


#: The metric of the degradation curve whose rise :func:`first_rise` reports by default (the
#: report's degradation sentence, D106): in-flight LOS events per episode (D75).
DEGRADATION_RISE_METRIC: str = "los_events_in_flight"


def first_rise(curve: pd.DataFrame, metric: str = DEGRADATION_RISE_METRIC
               ) -> dict[str, str | None]:
    """Per policy of :func:`aamrepro.evaluation.degradation.cost_curve`'s tidy table (in order
    of appearance), the first level (by ``level_index``) at which ``metric`` rises measurably:
    the 95 % interval of the paired difference to the first level lies wholly above 0
    (``delta_lo > 0``; D106); None where no level does (or ``metric`` is absent)."""
    out: dict[str, str | None] = {}
    d = curve[curve["metric"] == metric]
    for pol in dict.fromkeys(curve["policy"]):
        rows = d[d["policy"] == pol].sort_values("level_index")
        up = rows[rows["delta_lo"].to_numpy(float) > 0]  # NaN (one episode) never counts
        out[str(pol)] = str(up["level"].iloc[0]) if len(up) else None
    return out
