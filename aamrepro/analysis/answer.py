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
classical resolver" of a study here is the one of :data:`CLASSICAL_RESOLVERS` it evaluated
with the lowest :data:`ANSWER_METRIC` over the whole grid (:func:`best_resolver`, D112), so
the learned policy meets the strongest opponent on the answer's own metric.

Verdicts: with two or more seeds the one of :func:`aamrepro.analysis.reliable.comparison_row`
(D104); with one seed the paired difference of ratios of totals over (scenario, episode) pairs
(:func:`aamrepro.analysis.reliable.paired_ratio_difference`), which speaks for that trained
policy, not for the learner. Surveillance levels (:func:`level_verdicts`): each seed's DQN
against that resolver along the degradation axis (D106's cost curve, a sub-grid, in-flight LOS
per episode, intervals over episodes), only where the DQN does not land more aircraft than the
resolver by more than :data:`LEVELS_LANDED_MARGIN` (per episode, landing flatters; issue 14).

Every function is pure over tables and dicts; the text is written by
:mod:`aamrepro.presentation.answer`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from aamrepro.analysis import reliable as rl
from aamrepro.analysis.claims import RULES
from aamrepro.analysis.stats import BETTER, NO_INTERVAL, UNDECIDED, WORSE

__all__ = ["ANSWER_METRIC", "COST_METRICS", "STRENGTH_METRICS", "CLASSICAL_RESOLVERS",
           "LEARNED", "LEVEL_METRIC", "CURVE_NAME", "LEVELS_LANDED_MARGIN", "FEWER", "MORE",
           "MIXED", "SPLIT",
           "INCOMPLETE", "points_text", "pooled_value", "lowest", "best_resolver", "strength",
           "one_seed_verdict", "decided", "level_verdicts", "world_answers"]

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
#: A seed's DQN in the degradation curve (``orchestration.layout.dqn_eval_name``'s name for
#: the paper-surveillance grid; tests/test_answer.py checks the two agree).
CURVE_NAME: str = "dqn_s{seed}"
#: The surveillance levels are read per episode, so they are withheld where the learned
#: policy lands more of its aircraft than the resolver by more than this share (the goal's
#: landing bound of issue 19, D90).
LEVELS_LANDED_MARGIN: float = RULES["goal_landed_share"]
#: Level verdicts of :func:`level_verdicts`: every seed's interval below / above the
#: resolver's; some seed's overlaps it; the seeds disagree (one below, one above); some seed
#: is missing at that level.
FEWER, MORE, MIXED, SPLIT, INCOMPLETE = ("fewer", "more", "not distinguishable",
                                         "seeds disagree", "not every seed evaluated")


def pooled_value(grid: Any, metric: str, dt: float) -> float:
    """``metric`` over the whole grid (:func:`aamrepro.analysis.reliable.grid_value`)."""
    return rl.grid_value(grid.scenarios, metric, dt)


def lowest(values: Mapping[str, Any], order: Sequence[str] = CLASSICAL_RESOLVERS
           ) -> str | None:
    """The name in ``order`` with the lowest finite value of ``values`` (ties: ``order``'s
    first); None when none has one. The one rule that picks "the best resolver"."""
    vals = {n: float(v) for n, v in values.items()
            if n in order and v is not None and np.isfinite(float(v))}
    return min(vals, key=lambda n: (vals[n], list(order).index(n))) if vals else None


def best_resolver(baselines: Mapping[str, Any], dt: float, metric: str = ANSWER_METRIC
                  ) -> str | None:
    """The classical resolver (:data:`CLASSICAL_RESOLVERS`) among ``baselines`` (name ->
    tables) with the lowest ``metric`` over the grid (:func:`lowest`); None when none was
    evaluated or none has a finite value (D112)."""
    return lowest({n: pooled_value(g, metric, dt) for n, g in baselines.items()})


def _baseline_intervals(baselines: Mapping[str, Any], dt: float, reps: int
                        ) -> dict[str, dict[str, Any]]:
    """Every baseline's value of each :data:`STRENGTH_METRICS` over the grid, with its 95 %
    interval over episodes (redrawn within each scenario); without one, ``why`` says why."""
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


def _has(grids: Sequence[Any], key: str) -> bool:
    """Every grid's scenarios table has the columns of metric ``key``."""
    need = rl.SCORE_METRICS[key].numerator
    return all(c in g.scenarios.columns for g in grids for c in need)


def _paired_episodes(grids: Sequence[Any], base: Any, key: str, dt: float, reps: int
                     ) -> dict[str, Any] | None:
    """One seed against a baseline, paired per (scenario, episode) (the same initial traffic
    under both): :func:`aamrepro.analysis.reliable.paired_ratio_difference`. None with 2+
    seeds (the seed-level comparison decides); ``{"why": ...}`` where it cannot be taken."""
    if len(grids) != 1:
        return None
    m = rl.SCORE_METRICS[key]
    a, b = getattr(grids[0], "episodes", None), getattr(base, "episodes", None)
    if (a is None or b is None or not len(a) or not len(b)
            or not all(c in t.columns for t in (a, b) for c in m.numerator)):
        return {"why": "one seed, and its tables have no per-episode columns (before D111)"}
    try:
        return rl.paired_ratio_difference(a, b, m, dt, reps=reps)
    except ValueError as err:
        return {"why": str(err)}


def _comparison(key: str, who: str, grids: Sequence[Any], base: str, table: Any, dt: float,
                reps: int, episode_reps: int) -> dict[str, Any]:
    """One statistics row (:func:`aamrepro.analysis.reliable.comparison_row` plus the
    one-seed pairing); a comparison the tables cannot give is a row with ``why``."""
    try:
        row = rl.comparison_row(key, who, grids, base, [table], dt, reps=reps,
                                episode_reps=episode_reps)
    except ValueError as err:  # e.g. grids of other evaluate blocks: said, not fatal
        return {"metric": key, "label": rl.SCORE_METRICS[key].label, "policy_a": who,
                "policy_b": base, "seeds": len(grids), "verdict": NO_INTERVAL,
                "lower_is_better": rl.SCORE_METRICS[key].lower_is_better, "why": str(err),
                "iqm_a": {}, "iqm_b": {}, "paired": {}, "p_a_better": {},
                "paired_episodes": None}
    return {**row, "seeds": len(grids),
            "paired_episodes": _paired_episodes(grids, table, key, dt, episode_reps)}


def strength(learned: Mapping[str, Mapping[int, Any]], baselines: Mapping[str, Any],
             dt: float, *, reps: int = rl.BOOT_REPS, episode_reps: int = rl.EPISODE_REPS
             ) -> dict[str, Any]:
    """The statistics table of one study: for each learned policy (``learned``: ``"dqn"`` /
    ``"shielded"`` -> seed -> tables; empty ones skipped) and each :data:`STRENGTH_METRICS`
    a comparison (:func:`_comparison`) against the best classical resolver
    (:func:`best_resolver`) and, on :data:`ANSWER_METRIC`, against ``maintain`` (doing
    nothing); and every baseline's grid value with its interval over episodes. ``resolver``
    is None and ``rows`` empty when the study evaluated no classical resolver."""
    best = best_resolver(baselines, dt)
    rows: list[dict[str, Any]] = []
    for who, _ in LEARNED if best else ():
        grids = [learned.get(who, {})[s] for s in sorted(learned.get(who, {}))]
        if not grids:
            continue
        against = [(best, key) for key in STRENGTH_METRICS]
        if "maintain" in baselines:
            against.append(("maintain", ANSWER_METRIC))
        rows += [_comparison(key, who, grids, base, baselines[base], dt, reps, episode_reps)
                 for base, key in against if _has([*grids, baselines[base]], key)]
    intervals = _baseline_intervals(baselines, dt, episode_reps)
    for row in rows:  # the costs pooled over the grid, where they gather (D114)
        if row["metric"] in COST_METRICS:
            grids = [learned[row["policy_a"]][s] for s in sorted(learned[row["policy_a"]])]
            row["pooled_a"] = rl.pooled_ci(grids, row["metric"], dt, reps=(
                reps if len(grids) >= 2 else episode_reps))
            row["pooled_b"] = intervals[row["policy_b"]][row["metric"]]
    return {"metric": ANSWER_METRIC, "resolver": best, "rows": rows,
            "resolvers": [n for n in CLASSICAL_RESOLVERS if n in baselines],
            "baselines": intervals}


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
    if row.get("seeds", 0) >= 2 or row.get("why"):
        return str(row["verdict"])
    return one_seed_verdict(row.get("paired_episodes"), bool(row["lower_is_better"]))


def _seed_word(d: Mapping[str, Any], r: Mapping[str, Any]) -> str:
    return FEWER if d["hi"] < r["lo"] else MORE if d["lo"] > r["hi"] else MIXED


def level_verdicts(curve: pd.DataFrame | None, resolver: str | None,
                   seeds: Sequence[int], metric: str = LEVEL_METRIC) -> list[dict[str, Any]]:
    """Per surveillance level of a study's degradation curve (D106): each seed's DQN
    (:data:`CURVE_NAME`) against ``resolver`` on ``metric`` (per episode, intervals over
    episodes). :data:`FEWER` / :data:`MORE` when every seed's interval lies wholly below /
    above the resolver's, :data:`SPLIT` when some lie below and some above,
    :data:`INCOMPLETE` when a seed is missing there, else :data:`MIXED`; ``[]`` without a
    curve or resolver."""
    if curve is None or len(curve) == 0 or resolver is None:
        return []
    c = curve[curve["metric"] == metric]
    out = []
    for level in dict.fromkeys(c.sort_values("level_index", kind="stable")["level"]):
        at = c[c["level"] == level].set_index("policy")
        if resolver not in at.index:
            continue
        r = at.loc[resolver]
        names = {int(s): CURVE_NAME.format(seed=s) for s in seeds}
        per = {s: _seed_word(at.loc[n], r) for s, n in names.items() if n in at.index}
        if not per:
            continue
        words = set(per.values())
        verdict = (INCOMPLETE if len(per) < len(names) else words.pop() if len(words) == 1
                   else SPLIT if {FEWER, MORE} <= words else MIXED)
        dq = at.loc[[names[s] for s in per]]
        out.append({"level": str(level), "verdict": verdict, "per_seed": per,
                    "dqn_mean": float(dq["mean"].mean()), "resolver_mean": float(r["mean"]),
                    "resolver_lo": float(r["lo"]), "resolver_hi": float(r["hi"]),
                    "episodes": int(r["episodes"])})
    return out


def _row(strength_: Mapping[str, Any], who: str, metric: str, base: str | None
         ) -> dict[str, Any] | None:
    """The statistics row of ``who`` against ``base`` on ``metric``, if the table has it."""
    return next((r for r in strength_["rows"] if r["policy_a"] == who
                 and r["metric"] == metric and r["policy_b"] == base), None)


#: What a comparison verdict of the answer metric means for "fewer conflicts".
_ANSWER_WORD: dict[str, str] = {BETTER: FEWER, WORSE: MORE, UNDECIDED: MIXED,
                                NO_INTERVAL: NO_INTERVAL}


def _excess_landing(row: Mapping[str, Any] | None) -> float:
    """How many more of its aircraft the learned policy lands than the resolver: the paired
    mean difference of the landed share, the mean over scenarios (and over seeds with 2+,
    D115; over one seed's (scenario, episode) pairs with one seed)."""
    if row is None:
        return float("nan")
    d = row.get("paired") if row.get("seeds", 0) >= 2 else row.get("paired_episodes")
    return float((d or {}).get("mean", float("nan")))


def _levels_or_why(sec: Mapping[str, Any], costs: Mapping[str, Any]) -> dict[str, Any]:
    """The DQN's level verdicts, withheld (with the reason) where it lands measurably more
    aircraft than the resolver, by more than :data:`LEVELS_LANDED_MARGIN`: per episode, an
    aircraft that lands at once has no conflict left to have."""
    landed = costs.get("landed_aircraft_share")
    excess = _excess_landing(landed)
    if landed is not None and decided(landed) == WORSE and excess > LEVELS_LANDED_MARGIN:
        margin = 100 * LEVELS_LANDED_MARGIN
        return {"levels": [], "levels_withheld": (
            "its aircraft land more often than the resolver's ("
            f"{_points_above(100 * excess, margin)} points more of its aircraft, averaged "
            f"over the scenarios, above the margin of {points_text(margin)}), and per "
            "episode a landed aircraft has no conflict left")}
    return {"levels": sec.get("levels") or [], "levels_withheld": None}


def points_text(points: float) -> str:
    """``"1 point"``, ``"2.5 points"``: a margin in percentage points, in words."""
    return f"{points:g} point{'' if points == 1 else 's'}"


def _points_above(value: float, margin: float) -> str:
    """``value`` (> ``margin``) with the fewest decimals, one at least, that still read above
    the margin: 1.04 over a margin of 1 prints "1.04", not "1.0" (a sentence that says
    "above" must show it); a value closer to the margin than 1e-8 prints in full."""
    for digits in range(1, 9):
        if round(value, digits) > margin:
            return f"{value:.{digits}f}"
    return repr(float(value))


def world_answers(sections: Mapping[str, Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The answer per world (issue 31 item 4), from the report's study sections (each with
    ``strength`` and ``levels``): one entry per world in study order, one item per study of
    that world and learned policy, with the answer word (:data:`FEWER`, :data:`MORE`,
    :data:`MIXED`, or no interval), the answer metric's comparison row, the cost rows and the
    level verdicts (the DQN's; the curve does not fly the shielded DQN)."""
    worlds: dict[str, list[dict[str, Any]]] = {}
    for name, sec in sections.items():
        st = sec.get("strength")
        if not st or st.get("resolver") is None:
            continue
        for who, label in LEARNED:
            main = _row(st, who, ANSWER_METRIC, st["resolver"])
            if main is None:
                continue
            costs = {k: _row(st, who, k, st["resolver"]) for k in COST_METRICS}
            levels = (_levels_or_why(sec, costs) if who == "dqn"
                      else {"levels": [], "levels_withheld": None})
            worlds.setdefault(str(sec.get("world")), []).append({
                "study": name, "policy": who, "label": label, "seeds": main["seeds"],
                "resolver": st["resolver"], "answer": _ANSWER_WORD[decided(main)],
                "over": "seeds" if main["seeds"] >= 2 else "episodes of one seed",
                "main": main, "against_maintain": _row(st, who, ANSWER_METRIC, "maintain"),
                "costs": costs, **levels})
    return [{"world": w, "items": items} for w, items in worlds.items()]
