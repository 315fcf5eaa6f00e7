"""The paper's question answered by the numbers (issue 31 items 3 and 4): per study, the
learned policies against the best classical resolver with the statistics of
:mod:`aamrepro.analysis.reliable` (interquartile mean with stratified bootstrap intervals,
the probability of improvement, paired per-scenario differences on the shared evaluation
seeds, baselines with intervals over their episodes), and per world the answer the report's
header and the README state.

The question (model §1, §16): does a learned policy have fewer conflicts than the field's
classical resolvers? A conflict counts here as an LOS event that *arises in flight*
(:data:`ANSWER_METRIC`, D75: one present at t = 0 is the traffic generator's, not the
policy's) per flight hour flown (a policy that lands at once looks safest per episode,
issue 14). Its costs are the aircraft that land (a landed aircraft left its conflict, it did
not resolve it, D90) and the valid and invalid exits (:data:`COST_METRICS`). "The best
classical resolver" of a study is the one of :data:`CLASSICAL_RESOLVERS` it evaluated with the
lowest :data:`ANSWER_METRIC` over the whole grid (:func:`best_resolver`, D112), so the learned
policy meets the strongest opponent on the answer's own metric. Surveillance levels: each
seed's DQN against that resolver along the degradation axis (D106's cost curve, a sub-grid,
per episode, intervals over episodes): a level counts as *fewer* when every seed's interval
lies wholly below the resolver's, *more* when wholly above (:func:`level_verdicts`; unpaired,
so conservative).

Every function is pure over tables and dicts; the text is written by
:mod:`aamrepro.presentation.answer`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from aamrepro.analysis import reliable as rl
from aamrepro.analysis.stats import BETTER, NO_INTERVAL, UNDECIDED, WORSE
from aamrepro.sim.rollout import ACTION_COUNT_COLUMNS

__all__ = ["ANSWER_METRIC", "COST_METRICS", "STRENGTH_METRICS", "CLASSICAL_RESOLVERS",
           "LEARNED", "LEVEL_METRIC", "FEWER", "MORE", "MIXED", "pooled_value",
           "best_resolver", "strength", "one_seed_verdict", "decided", "level_verdicts",
           "world_answers"]

#: The metric on which the answer is decided (issue 31 item 4): in-flight LOS / flight hour.
ANSWER_METRIC: str = "los_in_flight_per_fh"
#: What the answer's policy pays for it (issue 31 item 4: "at what cost in landings and
#: exits"), keys of :data:`aamrepro.analysis.reliable.SCORE_METRICS`.
COST_METRICS: tuple[str, ...] = ("landed_aircraft_share", "valid_exit_share",
                                 "invalid_exit_share")
#: Every metric of the statistics table: the answer's, the LOS agent-step share (the goal of
#: issue 19 is on it) and the costs.
STRENGTH_METRICS: tuple[str, ...] = (ANSWER_METRIC, "los_agent_step_share", *COST_METRICS)
#: The classical conflict resolvers among the baselines (issue 29).
CLASSICAL_RESOLVERS: tuple[str, ...] = ("geometric", "mvp", "mvp_untuned", "vo")
#: The learned policies of a study section: (key of the section's grids, label).
LEARNED: tuple[tuple[str, str], ...] = (("dqn", "DQN"), ("shielded", "shielded DQN"))
#: The metric of the degradation curve the levels are read on (D106: per episode).
LEVEL_METRIC: str = "los_events_in_flight"
#: Level verdicts of :func:`level_verdicts`.
FEWER, MORE, MIXED = "fewer", "more", "not distinguishable"


def pooled_value(grid: Any, metric: str, dt: float) -> float:
    """``metric`` over the whole grid (the ratio of its scenario totals, as
    ``analysis.metrics.policy_table`` pools them)."""
    m = rl.SCORE_METRICS[metric]
    df = grid.scenarios
    df = df[df["type"] == "all"] if "type" in df.columns else df
    ok = [c for c in m.numerator if c in df.columns]
    if len(ok) < len(m.numerator):
        return float("nan")
    num = df[list(m.numerator)].to_numpy(float).sum()
    steps = df[list(ACTION_COUNT_COLUMNS)].to_numpy(float).sum()
    eps = df["episodes"].to_numpy(float)
    den = {"flight_hours": steps * dt / 3600.0, "agent_steps": steps,
           "episodes": eps.sum(), "aircraft": float((df["n_agents"] * eps).sum())
           }[m.denominator]
    return float(num / den) if den > 0 else float("nan")


def best_resolver(baselines: Mapping[str, Any], dt: float, metric: str = ANSWER_METRIC
                  ) -> str | None:
    """The classical resolver (:data:`CLASSICAL_RESOLVERS`) among ``baselines`` (name ->
    tables) with the lowest ``metric`` over the grid (ties: that tuple's order); None when
    none was evaluated or none has a finite value (D112)."""
    vals = {n: pooled_value(baselines[n], metric, dt) for n in CLASSICAL_RESOLVERS
            if n in baselines}
    vals = {n: v for n, v in vals.items() if np.isfinite(v)}
    return min(vals, key=lambda n: (vals[n], CLASSICAL_RESOLVERS.index(n))) if vals else None


def _baseline_intervals(baselines: Mapping[str, Any], dt: float, reps: int
                        ) -> dict[str, dict[str, Any]]:
    """Every baseline's value of each :data:`STRENGTH_METRICS` over the grid, with its 95 %
    interval over episodes (redrawn within each scenario; none for tables evaluated before
    D111's per-episode columns)."""
    out: dict[str, dict[str, Any]] = {}
    for name, g in baselines.items():
        row = {}
        for key in STRENGTH_METRICS:
            m = rl.SCORE_METRICS[key]
            eps = getattr(g, "episodes", None)
            none = {"mean": pooled_value(g, key, dt), "lo": None, "hi": None,
                    "over": None, "statistic": "pooled", "n": 1}
            if eps is None or not len(eps) or not all(c in eps.columns for c in m.numerator):
                row[key] = {**none, "why": "no per-episode columns (tables before D111)"}
                continue
            try:
                row[key] = rl.episode_interval(eps, m, dt, statistic="pooled", reps=reps)
            except ValueError as err:  # a scenario without flight time: no interval, said why
                row[key] = {**none, "why": str(err)}
        out[name] = row
    return out


def strength(learned: Mapping[str, Mapping[int, Any]], baselines: Mapping[str, Any],
             dt: float, *, reps: int = rl.BOOT_REPS, episode_reps: int = rl.EPISODE_REPS
             ) -> dict[str, Any]:
    """The statistics table of one study: for each learned policy (``learned``: ``"dqn"`` /
    ``"shielded"`` -> seed -> tables; empty ones skipped) and each :data:`STRENGTH_METRICS`,
    :func:`aamrepro.analysis.reliable.comparison_row` against the best classical resolver
    (:func:`best_resolver`) and, on :data:`ANSWER_METRIC`, against ``maintain`` (doing
    nothing); and every baseline's grid value with its interval over episodes. ``resolver``
    is None (and ``rows`` empty) when the study evaluated no classical resolver."""
    best = best_resolver(baselines, dt)
    rows: list[dict[str, Any]] = []
    for who, _ in LEARNED:
        grids = [learned.get(who, {})[s] for s in sorted(learned.get(who, {}))]
        if not grids:
            continue
        against = [(best, key) for key in STRENGTH_METRICS] if best else []
        if "maintain" in baselines:
            against.append(("maintain", ANSWER_METRIC))
        for base, key in against:
            if not _has([*grids, baselines[base]], key):
                continue  # tables evaluated before the metric's columns (D89): no row
            row = rl.comparison_row(key, who, grids, base, [baselines[base]], dt,
                                    reps=reps, episode_reps=episode_reps)
            rows.append({**row, "seeds": len(grids),
                         "paired_episodes": _paired_episodes(grids, baselines[base], key, dt,
                                                             episode_reps)})
    return {"metric": ANSWER_METRIC, "resolver": best, "rows": rows,
            "resolvers": [n for n in CLASSICAL_RESOLVERS if n in baselines],
            "baselines": _baseline_intervals(baselines, dt, episode_reps)}


def _has(grids: Sequence[Any], key: str) -> bool:
    """Every grid's scenarios table has the columns of metric ``key``."""
    need = rl.SCORE_METRICS[key].numerator
    return all(c in g.scenarios.columns for g in grids for c in need)


def _paired_episodes(grids: Sequence[Any], base: Any, key: str, dt: float, reps: int
                     ) -> dict[str, Any] | None:
    """One seed against a baseline, paired per (scenario, episode) (the same initial traffic
    under both, common random numbers): the interval is over episodes, so it speaks for this
    trained policy, not for the learner over seeds; None with 2+ seeds (the seed-level
    comparison decides) or tables without the metric's per-episode columns (before D111)."""
    m = rl.SCORE_METRICS[key]
    a, b = getattr(grids[0], "episodes", None), getattr(base, "episodes", None)
    if len(grids) != 1 or a is None or b is None or not len(a) or not len(b):
        return None
    if not all(c in t.columns for t in (a, b) for c in m.numerator):
        return None
    return rl.paired_difference(a, b, m, dt, level="episodes", reps=reps)


def one_seed_verdict(paired: Mapping[str, Any] | None, lower_is_better: bool) -> str:
    """The verdict of a one-seed comparison from its paired episode difference alone
    (:func:`_paired_episodes`): better when its interval lies wholly on the better side of 0,
    worse when wholly on the other, else not distinguishable; no interval without one."""
    if paired is None or paired.get("lo") is None or paired.get("hi") is None:
        return NO_INTERVAL
    lo, hi = float(paired["lo"]), float(paired["hi"])
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return NO_INTERVAL
    if (hi < 0) if lower_is_better else (lo > 0):
        return BETTER
    if (lo > 0) if lower_is_better else (hi < 0):
        return WORSE
    return UNDECIDED


def decided(row: Mapping[str, Any] | None) -> str:
    """A statistics row's verdict: over seeds where the study has 2+, else over one seed's
    paired episodes (:func:`one_seed_verdict`)."""
    if row is None:
        return NO_INTERVAL
    if row.get("seeds", 0) >= 2:
        return str(row["verdict"])
    return one_seed_verdict(row.get("paired_episodes"), bool(row["lower_is_better"]))


def level_verdicts(curve: pd.DataFrame | None, resolver: str | None,
                   seeds: Sequence[int], metric: str = LEVEL_METRIC) -> list[dict[str, Any]]:
    """Per surveillance level of a study's degradation curve (D106): each seed's DQN
    (``dqn_s<seed>``) against ``resolver`` on ``metric`` (per episode, intervals over
    episodes). :data:`FEWER` when every seed's interval lies wholly below the resolver's,
    :data:`MORE` when wholly above, else :data:`MIXED`; ``[]`` without a curve or resolver."""
    if curve is None or len(curve) == 0 or resolver is None:
        return []
    c = curve[curve["metric"] == metric]
    out = []
    for level in dict.fromkeys(c.sort_values("level_index", kind="stable")["level"]):
        at = c[c["level"] == level].set_index("policy")
        if resolver not in at.index:
            continue
        r = at.loc[resolver]
        per = {}
        for s in seeds:
            name = f"dqn_s{s}"
            if name in at.index:
                d = at.loc[name]
                per[int(s)] = (FEWER if d["hi"] < r["lo"] else MORE if d["lo"] > r["hi"]
                               else MIXED)
        if not per:
            continue
        vals = set(per.values())
        verdict = vals.pop() if len(vals) == 1 else MIXED
        dq = at.loc[[f"dqn_s{s}" for s in per]]
        out.append({"level": str(level), "verdict": verdict, "per_seed": per,
                    "dqn_mean": float(dq["mean"].mean()), "resolver_mean": float(r["mean"]),
                    "resolver_lo": float(r["lo"]), "resolver_hi": float(r["hi"]),
                    "episodes": int(r["episodes"])})
    return out


def _row(strength_: Mapping[str, Any], who: str, metric: str, base: str | None
         ) -> dict[str, Any] | None:
    return next((r for r in strength_["rows"] if r["policy_a"] == who
                 and r["metric"] == metric and r["policy_b"] == base), None)


#: What a comparison verdict of the answer metric means for "fewer conflicts".
_ANSWER_WORD: dict[str, str] = {BETTER: FEWER, WORSE: MORE, UNDECIDED: MIXED,
                                NO_INTERVAL: NO_INTERVAL}


def world_answers(sections: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The answer per world (issue 31 item 4), from the report's study sections (each with
    ``strength`` and ``levels``): one entry per world in study order, one item per study of
    that world and learned policy, with the answer word (:data:`FEWER`, :data:`MORE`,
    :data:`MIXED`, or no interval), the answer metric's comparison row, the cost rows and the
    level verdicts."""
    worlds: dict[str, list[dict[str, Any]]] = {}
    for name, sec in sections.items():
        st = sec.get("strength")
        if not st or st.get("resolver") is None:
            continue
        for who, label in LEARNED:
            main = _row(st, who, ANSWER_METRIC, st["resolver"])
            if main is None:
                continue
            worlds.setdefault(str(sec.get("world")), []).append({
                "study": name, "policy": who, "label": label, "seeds": main["seeds"],
                "resolver": st["resolver"], "answer": _ANSWER_WORD[decided(main)],
                "over": "seeds" if main["seeds"] >= 2 else "episodes of one seed",
                "main": main,
                "against_maintain": _row(st, who, ANSWER_METRIC, "maintain"),
                "costs": {k: _row(st, who, k, st["resolver"]) for k in COST_METRICS},
                # the degradation curve flies the DQN alone, not behind the shield
                "levels": (sec.get("levels") or []) if who == "dqn" else []})
    return [{"world": w, "items": items} for w, items in worlds.items()]
