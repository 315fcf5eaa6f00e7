"""The replication report over studies: Markdown and JSON (issue 13 item 4; model §16-18).

A *study* (model §18) is a world plus policy options plus a set of training seeds. For each
study, :class:`StudyData` holds per seed the evaluation tables of the trained DQNs under the
``paper`` surveillance preset (and, where evaluated, under ``ideal``) and the training log,
plus the baselines' tables (maintain, random, geometric: no training, one grid each), the
study's :class:`~aamrepro.config.Config` and its title.

:func:`build_study_report` assembles a JSON-able dict from :mod:`aamrepro.analysis.claims`
(claims C1-C12 and their verdict rules, one seed's tables at a time, and their summary over
seeds), :mod:`aamrepro.analysis.stats` (means with 95 % confidence intervals over seeds) and
:func:`aamrepro.analysis.metrics.policy_table`; no verdict rule lives here. Its sections:

- the verdict matrix: claims C1-C12 as rows, studies as columns ("k/n" = reproduced in k of
  n seeds for a multi-seed study, the verdict itself for a one-seed study);
- "what depends on what": which claims change verdict between the reference study (the
  primary) and each other study, which are the same everywhere, which differ between seeds;
- per study: each claim's metric per seed and its mean [95 % CI], the claims table of every
  seed, the DQN against the baselines (mean [CI] over seeds for the DQN), the cost of
  degraded surveillance (DQN under ``ideal`` vs ``paper``), LOS counted on observed distances
  beside true ones (where the tables have the column :data:`OBSERVED_LOS_COLUMNS`), action
  shares per seed, T5 over seeds, and the config fields the study changes against the
  reference;
- per study also the learned policies (the DQN, the shielded DQN) against the baselines with
  verdicts computed from the intervals (issue 19 item 3), the goal check of issue 19, and
  where the LOS events come from (present at t = 0 / arisen in flight, same-type / mixed
  pairs, issue 19 item 6);
- one summary across studies (rows = studies, issue 19 item 3);
- the reward bound of model X3, the other inconsistencies X1-X6, the verdict rules, the
  interval method (logit scale for shares), and a link to ``docs/deviations.md``.

:func:`render_markdown` turns the dict into the main file ``docs/replication_report.md``
(one screen, issue 21 item 6: the claims x studies matrix with short names, a study x
headline-metric table, "what depends on what" as one row per study, the issue-19 goal line,
links to ``docs/deviations.md`` and to the details); :func:`render_details` writes the
details beside it (``docs/replication_report/<study>.md``, ``learned.md``: the learned
policies against the baselines across studies, ``methods.md``); :func:`write_report` writes
them all and the JSON atomically; :func:`load_study_data` reads the
pipeline's data layout (``data/<study>/eval/...``, ``data/runs/index.json``). The output holds
no timestamp and every interval uses a fixed seed, so the same tables give the same report
byte for byte. :func:`make_report` keeps the one-run entry point of the command line.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from aamrepro import numerics
from aamrepro.analysis import metrics as an
from aamrepro.analysis.claims import (
    CLAIM_IDS,
    CLAIM_SHORT,
    CLAIM_TEXT,
    NOT_COMPARABLE,
    PARTLY,
    RULE_TEXT,
    RULES,
    VERDICTS,
    _num,
    _pairs_text,
    _pct,
    claims_over_seeds,
    evaluate_claims,
    t5_rows,
)
from aamrepro.analysis.paper import PAPER, PAPER_T5
from aamrepro.analysis.stats import (
    BETTER,
    LOGIT_EPS,
    NO_INTERVAL,
    T_BELOW,
    ci_summary,
    ci_text,
    interval_verdict,
)
from aamrepro.config import Config
from aamrepro.evaluation.tables import (  # check_belongs re-exported: report.check_belongs
    ProvenanceError,
    check_belongs,
    jsonable,
    load_tables,
    load_training_rewards,
)
from aamrepro.files import atomic_write_text
from aamrepro.sim.actions import CLASS_NAMES

__all__ = [
    "StudyData",
    "COMPARE_METRICS",
    "OBSERVED_LOS_COLUMNS",
    "build_study_report",
    "render_markdown",
    "render_details",
    "write_report",
    "make_report",
]


@dataclass
class StudyData:
    """Everything the report needs of one study (model §18).

    ``dqn`` / ``dqn_ideal``: training seed -> evaluation tables (an
    :class:`aamrepro.evaluation.tables.EvalResult` or anything with its four tables) of the trained
    DQNs under the ``paper`` / ``ideal`` surveillance preset; ``training``: seed -> per-episode
    total training reward (claim C10; None or absent: not comparable); ``baselines``: name ->
    tables (maintain, random, geometric), in report order; ``shielded``: seed -> tables of
    the shielded DQN.
    """

    name: str
    title: str
    cfg: Config
    dqn: dict[int, Any]
    dqn_ideal: dict[int, Any] = field(default_factory=dict)
    training: dict[int, Any] = field(default_factory=dict)
    baselines: dict[str, Any] = field(default_factory=dict)
    world: str | None = None
    #: training seed -> tables of the same DQNs behind the geometric shield (``dqn_shielded``,
    #: model §19, issue 19 item 4); empty where the study has none
    shielded: dict[int, Any] = field(default_factory=dict)
    overrides: dict[str, Any] = field(default_factory=dict)
    #: the world audit's summary (``data/<study>/world/audit_summary.csv``, notebook 00), one
    #: row per (world, policy) without learning; None if the study has none
    audit: Any = None


#: Columns of the ``scenarios`` table that count LOS events on the observers' noisy distance
#: estimates (model §18): (true column, observed column, label) of the scenarios table
#: (aamrepro.evaluation.evaluate); the section is left out of tables without them.
OBSERVED_LOS_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("los_agent_steps", "los_agent_steps_observed", "LOS agent-steps"),
    ("los_agent_runs", "los_agent_runs_observed", "per-aircraft LOS runs"),
)
#: The metrics of the learned-vs-baselines table (keys of policy_table rows): (key, label,
#: digits, percent? (a share: logit-scale interval), lower is better? (None: no direction,
#: no verdict)).
COMPARE_METRICS: tuple[tuple[str, str, int, bool, bool | None], ...] = (
    ("los_events_per_episode", "LOS events / episode", 2, False, True),
    # per flight hour beside per episode: a policy that lands at once looks safest per
    # episode and is the worst per hour flown (issue 14)
    ("los_events_per_fh", "LOS events / flight hour", 1, False, True),
    ("collisions_per_1000_fh", "collisions / 1,000 flight hours", 1, False, True),
    ("collisions", "collision events (grid)", 1, False, True),
    ("landing_share", "landing share", 2, True, True),
    ("los_agent_step_share", "LOS agent-step share", 1, True, True),
    ("collisions_per_episode", "collisions / episode", 4, False, True),
    ("valid_exit_share", "valid exits", 1, True, False),
    ("invalid_exit_share", "invalid exits", 1, True, True),
    # issue 19 item 3: the DQN's eVTOLs fly near the 0.5 V0 floor; no direction (slower is
    # neither safer nor worse by itself)
    ("speed_over_v0", "mean speed / V0", 2, False, None),
    ("evtol_speed_over_v0", "eVTOL mean speed / V0", 2, False, None),
    ("speed_decrease_share", "speed decreases (of all actions)", 1, True, None),
    ("speed_increase_share", "speed increases (of all actions)", 1, True, None),
    ("reward_mean", "mean episode reward", 1, False, False),
)
#: The columns of the summary across studies (issue 19 item 3): keys of COMPARE_METRICS.
SUMMARY_METRICS: tuple[str, ...] = ("los_agent_step_share", "los_events_per_fh",
                                    "valid_exit_share", "invalid_exit_share", "speed_over_v0",
                                    "evtol_speed_over_v0", "reward_mean")
#: The baselines the summary and the goal compare with (issue 19 item 3).
SUMMARY_BASELINES: tuple[str, ...] = ("geometric", "maintain")
#: The metric on which "the learned policy resolves conflicts better than X" is decided.
RESOLVES_METRIC: str = "los_agent_step_share"
#: The atlas headline metrics (issue 21 item 6): (key, label, digits, percent?).
HEADLINE_METRICS: tuple[tuple[str, str, int, bool], ...] = (
    ("landing_share", "landing share", 2, True),
    ("los_events_per_fh", "LOS / flight hour", 1, False),
    ("valid_exit_share", "valid exits", 1, True))
#: The LOS-origin table of every study (issue 19 item 6): (key, label, digits, percent?).
LOS_ORIGIN_METRICS: tuple[tuple[str, str, int, bool], ...] = (
    ("los_events_per_episode", "LOS events / episode", 2, False),
    ("los_at_start_share", "present at t = 0", 1, True),
    ("los_in_flight_per_episode", "arisen in flight / episode", 2, False),
    ("los_same_type_per_episode", "same-type pairs / episode", 2, False),
    ("los_mixed_per_episode", "UAV-eVTOL pairs / episode", 2, False))
#: The metrics of the degraded-surveillance cost (paper preset minus ideal).
DEGRADATION_METRICS: tuple[tuple[str, int, bool], ...] = (
    ("los_events_per_episode", 3, False), ("collisions_per_episode", 4, False),
    ("los_agent_step_share", 2, True), ("severity_mean", 3, False),
    ("zero_los_share", 1, True), ("out_of_corridor_per_episode", 3, False),
    ("reward_mean", 1, False))


# --------------------------------------------------------------------------------------------
# Building the dict
# --------------------------------------------------------------------------------------------
def _policy_row(tables: Any, dt: float) -> dict[str, Any]:
    return an.policy_table([tables], dt).to_dict("records")[0]


def _flat(d: Mapping[str, Any], pre: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out.update(_flat(v, f"{pre}{k}."))
        else:
            out[pre + str(k)] = v
    return out


def _config_changes(base: Config, other: Config) -> list[dict[str, Any]]:
    """The config fields (dotted names) whose value differs between ``base`` and ``other``."""
    a, b = _flat(jsonable(base.to_dict())), _flat(jsonable(other.to_dict()))
    return [{"field": k, "reference": a.get(k), "study": b.get(k)}
            for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]


def _cell(item: Mapping[str, Any]) -> str:
    """The verdict-matrix cell of one claim in one study."""
    n, counts = int(item["n"]), item["counts"]
    if n == 0:
        return "n/a"
    if n == 1:
        return str(next(iter(item["verdicts"].values())))
    if counts.get(NOT_COMPARABLE, 0) == n:
        return NOT_COMPARABLE
    extra = [f"{counts[v]} {short}" for v, short in ((PARTLY, "partly"),
                                                     (NOT_COMPARABLE, "n/c")) if counts.get(v)]
    return f"{item['k']}/{n}" + (f" ({', '.join(extra)})" if extra else "")


def _observed_column(tables: Any) -> str | None:
    cols = set(tables.scenarios.columns)
    return next((o for t, o, _ in OBSERVED_LOS_COLUMNS if t in cols and o in cols), None)


def _observed_row(tables: Any, column: str) -> dict[str, Any]:
    """Per episode, a true count and its count on the observers' estimates (model §18): LOS
    agent-steps and per-aircraft LOS runs (an observed LOS = an observed neighbour closer
    than the threshold, i.e. observed risk > 0, on the observation that chose the step's
    action; the true LOS is on the positions after the step)."""
    sc = tables.scenarios
    allr = sc[sc["type"] == "all"] if "type" in sc.columns else sc
    episodes = float(allr["episodes"].sum())
    out: dict[str, Any] = {}
    for true_col, obs_col, _ in OBSERVED_LOS_COLUMNS:
        if true_col not in allr.columns or obs_col not in allr.columns:
            continue
        true, obs = float(allr[true_col].sum()), float(allr[obs_col].sum())
        out[true_col] = {"true_per_episode": true / episodes if episodes else math.nan,
                         "observed_per_episode": obs / episodes if episodes else math.nan,
                         "observed_over_true": obs / true if true else math.nan}
    return out


def _over(per_seed: Mapping[int, float], confidence: float, share: bool = False
          ) -> dict[str, Any]:
    """Per-seed values and their mean [CI]; ``share``: on the logit scale (stats.py)."""
    return {"per_seed": dict(per_seed),
            **ci_summary(list(per_seed.values()), confidence,
                         scale="logit" if share else "linear")}


#: The classical conflict resolvers among the baselines (issue 29): the goal compares the
#: learned policies against the best of those a study evaluated (:func:`best_classical`).
CLASSICAL_RESOLVERS: tuple[str, ...] = ("geometric", "mvp", "mvp_untuned", "vo")


def best_classical(sec: Mapping[str, Any]) -> str | None:
    """The classical resolver of a study section with the lowest LOS agent-step share (ties:
    :data:`CLASSICAL_RESOLVERS` order); None when the study evaluated none of them."""
    los = next((m["baselines"] for m in sec["comparison"]
                if m["key"] == "los_agent_step_share"), {})
    vals = {n: float(v) for n, v in los.items()
            if n in CLASSICAL_RESOLVERS and v is not None and np.isfinite(float(v))}
    return min(vals, key=lambda n: (vals[n], CLASSICAL_RESOLVERS.index(n))) if vals else None


def _goal(sec: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The goal of issue 19 for each learned policy of a study (the DQN, the shielded DQN):
    its LOS agent-step share at or below the best classical resolver's (:func:`best_classical`,
    named in the result; issue 29) with its whole 95 % interval (one seed: its value), valid
    exits at least maintain's, invalid exits fewer than that resolver's, and no collision event
    in any seed. A condition whose baseline is missing is None (unchecked)."""
    cmp_ = {m["key"]: m for m in sec["comparison"]}
    best = best_classical(sec) or "geometric"
    out = []
    for who in ("dqn", "shielded"):
        los, valid, invalid = (cmp_[k].get(who) for k in
                               ("los_agent_step_share", "valid_exit_share",
                                "invalid_exit_share"))
        coll = cmp_["collisions"].get(who)
        if not los:
            continue
        base = {k: cmp_[k]["baselines"] for k in ("los_agent_step_share", "valid_exit_share",
                                                  "invalid_exit_share")}

        def ok(v: Any) -> bool:
            return v is not None and np.isfinite(float(v))

        geo_los = base["los_agent_step_share"].get(best)
        top = los["hi"] if ok(los.get("hi")) else los["mean"]
        checks = {
            "los": bool(top <= geo_los) if ok(geo_los) and ok(top) else None,
            "valid_exits": (bool(valid["mean"] >= base["valid_exit_share"]["maintain"])
                            if ok(base["valid_exit_share"].get("maintain"))
                            and ok(valid["mean"]) else None),
            "invalid_exits": (bool(invalid["mean"] < base["invalid_exit_share"][best])
                              if ok(base["invalid_exit_share"].get(best))
                              and ok(invalid["mean"]) else None),
            "collisions": bool(all(float(v) == 0 for v in coll["per_seed"].values())),
        }
        out.append({"study": sec["name"], "policy": "dqn_shielded" if who == "shielded"
                    else "dqn", "resolver": best, "checks": checks,
                    "met": all(v is True for v in checks.values()),
                    "passed": sum(1 for v in checks.values() if v is True),
                    "interval": ok(los.get("hi"))})
    return out


def _study_section(sd: StudyData, ref: StudyData, paper_means: Any, confidence: float
                   ) -> dict[str, Any]:
    cfg = sd.cfg
    dt = cfg.env.dynamics.dt_s
    seeds = sorted(sd.dqn)
    res = {s: evaluate_claims(sd.dqn[s], cfg, sd.training.get(s), paper_means) for s in seeds}
    over = claims_over_seeds({s: res[s]["claims"] for s in seeds}, confidence)
    counts = {v: sum(1 for o in over if o["verdict"] == v) for v in VERDICTS}
    dqn_rows = {s: _policy_row(sd.dqn[s], dt) for s in seeds}
    base_rows = {b: _policy_row(t, dt) for b, t in sd.baselines.items()}
    shield_rows = {s: _policy_row(sd.shielded[s], dt) for s in seeds if s in sd.shielded}

    comparison = []
    for key, label, digits, pct, lower in COMPARE_METRICS:
        dqn = _over({s: float(r[key]) for s, r in dqn_rows.items()}, confidence, share=pct)
        shield = (_over({s: float(r[key]) for s, r in shield_rows.items()}, confidence,
                        share=pct) if shield_rows else None)
        base = {b: float(r[key]) for b, r in base_rows.items()}
        worse = sorted(b for b, v in base.items() if lower is not None and np.isfinite(v)
                       and np.isfinite(dqn["mean"])
                       and (dqn["mean"] > v if lower else dqn["mean"] < v))
        # computed from the interval, never asserted (issue 19 item 3; stats.interval_verdict)
        verdicts = ({b: interval_verdict(dqn, v, lower) for b, v in base.items()}
                    if lower is not None else {})
        shield_verdicts = ({b: interval_verdict(shield, v, lower) for b, v in base.items()}
                           if lower is not None and shield is not None else {})
        comparison.append({"key": key, "label": label, "digits": digits, "percent": pct,
                           "lower_is_better": lower, "dqn": dqn, "shielded": shield,
                           "baselines": base, "dqn_worse_than": worse, "verdicts": verdicts,
                           "shielded_verdicts": shield_verdicts})

    los_origin = []
    for who, rows in (("dqn", dqn_rows), ("dqn_shielded", shield_rows)):
        if rows:
            los_origin.append({"policy": who, "seeds": len(rows), **{
                key: _over({s: float(r[key]) for s, r in rows.items()}, confidence, share=pct)
                for key, _, _, pct in LOS_ORIGIN_METRICS}})
    for b, r in base_rows.items():
        los_origin.append({"policy": b, "seeds": None, **{
            key: {"mean": float(r[key]), "lo": None, "hi": None}
            for key, _, _, _ in LOS_ORIGIN_METRICS}})

    degradation = None
    ideal_seeds = [s for s in seeds if s in sd.dqn_ideal]
    if ideal_seeds:
        ideal_rows = {s: _policy_row(sd.dqn_ideal[s], dt) for s in ideal_seeds}
        degradation = []
        for key, digits, pct in DEGRADATION_METRICS:
            paper = {s: float(dqn_rows[s][key]) for s in ideal_seeds}
            ideal = {s: float(ideal_rows[s][key]) for s in ideal_seeds}
            degradation.append({"key": key, "digits": digits, "percent": pct,
                                "paper": _over(paper, confidence, share=pct),
                                "ideal": _over(ideal, confidence, share=pct),
                                "cost": _over({s: paper[s] - ideal[s] for s in ideal_seeds},
                                              confidence)})

    observed = None
    col = next((c for c in (_observed_column(sd.dqn[s]) for s in seeds) if c), None)
    if col is not None:
        rows = [{"policy": "dqn", "seed": s, **_observed_row(sd.dqn[s], col)} for s in seeds
                if col in sd.dqn[s].scenarios.columns]
        rows += [{"policy": b, "seed": None, **_observed_row(t, col)}
                 for b, t in sd.baselines.items() if col in t.scenarios.columns]
        observed = {"column": col, "rows": rows}

    shares = []
    for cid, state in (("C5", "SAFE"), ("C6", "LOS")):
        for cls in CLASS_NAMES:
            per = {s: next(c for c in res[s]["claims"] if c.id == cid).ours.get(cls, math.nan)
                   for s in seeds}
            shares.append({"state": state, "action_class": cls,
                           "paper": PAPER[cid][cls], **_over(per, confidence, share=True)})

    t5_seed = {s: t5_rows(res[s]["stab_all"], cfg.analysis.cv_threshold) for s in seeds}
    t5 = []
    for i, ((n, sep), (pm, ps, pcv, pst)) in enumerate(sorted(PAPER_T5.items())):
        rows = {s: t5_seed[s][i] for s in seeds}
        t5.append({"n_agents": n, "separation_m": sep, "paper_mean": pm, "paper_std": ps,
                   "paper_cv": pcv / 100.0, "paper_stable": pst,
                   "mean": _over({s: r["ours_mean"] for s, r in rows.items()}, confidence),
                   "cv": _over({s: r["ours_cv"] for s, r in rows.items()}, confidence),
                   "stable_seeds": sum(1 for r in rows.values() if r["ours_stable"]),
                   "seeds": len(rows)})

    first = res[seeds[0]]["run"] if seeds else {}
    landing = ci_summary([r["landing_share"] for r in dqn_rows.values()], confidence)["mean"]
    caveat = None
    if np.isfinite(landing) and landing > RULES["landing_caveat_share"]:
        caveat = (f"{landing:.1%} of the DQN's actions are landings (mean over seeds), which "
                  "end flights early: few collisions, short LOS events and low "
                  "out-of-corridor counts then say little about conflict resolution (C1, C4, "
                  "C12 must be read with C2).")
    return {
        "name": sd.name, "title": sd.title, "world": sd.world, "overrides": sd.overrides,
        "seeds": seeds, "config_changes": _config_changes(ref.cfg, cfg),
        "run": {k: first.get(k) for k in ("policy", "surveillance", "scenarios", "episodes",
                                          "episodes_per_scenario", "horizon", "seed",
                                          "cv_threshold")},
        "pareto_sets": {s: res[s]["run"]["pareto_set"] for s in seeds},
        "training_episodes": {s: res[s]["run"]["training_episodes"] for s in seeds},
        "verdict_counts": counts,
        "claims_over_seeds": over,
        "claims_per_seed": {s: [c.to_dict() for c in res[s]["claims"]] for s in seeds},
        "dqn_rows": dqn_rows, "baseline_rows": base_rows, "shielded_rows": shield_rows,
        "comparison": comparison, "los_origin": los_origin,
        "degradation": degradation, "observed_los": observed, "action_shares": shares,
        "t5": t5, "reward_bound": {s: res[s]["reward_bound"] for s in seeds},
        "caveat": caveat,
        "audit": _audit_rows(sd.audit),
    }


#: Columns of the world audit shown in the report (aamrepro.evaluation.audit, model §18).
AUDIT_COLUMNS: tuple[tuple[str, str, bool], ...] = (
    ("start_los_share", "start in LOS", True), ("los_agent_step_share", "LOS agent-steps", True),
    ("los_events_per_episode", "LOS events / episode", False),
    ("in_lane_share_t50", "in lane at 50 s", True),
    ("return_continuation", "return of flying from step 1 (landing: 0)", False))


def _audit_rows(audit: Any) -> list[dict[str, Any]] | None:
    if audit is None or len(audit) == 0:
        return None
    keep = ["world", "policy", *[c for c, _, _ in AUDIT_COLUMNS if c in audit.columns]]
    return [{k: (v.item() if hasattr(v, "item") else v) for k, v in row.items()}
            for row in audit[keep].to_dict("records")]


def _depends(sections: Mapping[str, dict[str, Any]], reference: str) -> dict[str, Any]:
    """Which claims change verdict between studies (issue 13 item 4 "what depends on what")."""
    verdict = {name: {o["id"]: o["verdict"] for o in sec["claims_over_seeds"]}
               for name, sec in sections.items()}
    ref = verdict[reference]
    flips = [{"id": cid, "reference": ref[cid], "study": name, "verdict": v[cid]}
             for cid in CLAIM_IDS for name, v in verdict.items()
             if name != reference and v[cid] != ref[cid]]
    robust = [cid for cid in CLAIM_IDS if len({v[cid] for v in verdict.values()}) == 1]
    seed_dependent = [{"study": name, "id": o["id"], "counts": o["counts"], "n": o["n"]}
                      for name, sec in sections.items() for o in sec["claims_over_seeds"]
                      if len(o["counts"]) > 1]
    return {"reference": reference, "verdicts": verdict, "flips": flips, "robust": robust,
            "seed_dependent": seed_dependent}


def _learned_summary(sections: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
    """One row per study (issue 19 item 3): the DQN (mean [CI] over seeds), the shielded DQN
    and the baselines of :data:`SUMMARY_BASELINES` on :data:`SUMMARY_METRICS`, the speed
    actions split into decreases and increases, the computed verdicts "better than
    geometric / maintain" on :data:`RESOLVES_METRIC`, and the goal of issue 19."""
    rows = []
    for name, sec in sections.items():
        cmp_ = {m["key"]: m for m in sec["comparison"]}
        res = cmp_[RESOLVES_METRIC]
        rows.append({
            "study": name,
            "metrics": {k: {"dqn": cmp_[k]["dqn"], "shielded": cmp_[k]["shielded"],
                            "baselines": {b: cmp_[k]["baselines"].get(b)
                                          for b in SUMMARY_BASELINES}}
                        for k in SUMMARY_METRICS},
            "speed_actions": {who: {d: cmp_[f"speed_{d}_share"][who]
                                    for d in ("decrease", "increase")}
                              for who in ("dqn", "shielded")},
            "resolves": {who: ({b: verdicts.get(b, NO_INTERVAL) for b in SUMMARY_BASELINES}
                               if present else None)
                         for who, verdicts, present in (
                             ("dqn", res["verdicts"], True),
                             ("shielded", res["shielded_verdicts"], res["shielded"] is not None))},
        })
    goal = [g for sec in sections.values() for g in sec["goal"]]
    met = [g for g in goal if g["met"]]
    best = max(goal, key=lambda g: g["passed"]) if goal else None
    return {"metrics": list(SUMMARY_METRICS), "baselines": list(SUMMARY_BASELINES),
            "resolves_metric": RESOLVES_METRIC, "rows": rows,
            "goal": {"candidates": goal, "met": met, "closest": None if met else best}}


def build_study_report(studies: Mapping[str, StudyData], *, reference: str | None = None,
                       paper_means: dict[tuple[int, float], float] | None = None,
                       confidence: float = 0.95) -> dict[str, Any]:
    """The report over ``studies`` (name -> :class:`StudyData`, in report order) as a JSON-able
    dict (see the module docstring). ``reference`` is the study the others are compared with
    (default ``primary`` if present, else the first); ``paper_means`` overrides the paper's T5
    means for C11 (tests)."""
    if not studies:
        raise ValueError("build_study_report needs at least one study")
    for name, sd in studies.items():
        if not sd.dqn:
            raise ValueError(f"study {name!r} has no DQN evaluation tables")
    reference = reference or next(iter(studies))  # the first study of the block
    if reference not in studies:
        raise ValueError(f"reference study {reference!r} is not among {list(studies)}")
    ref = studies[reference]
    sections = {name: _study_section(sd, ref, paper_means, confidence)
                for name, sd in studies.items()}
    for sec in sections.values():
        sec["goal"] = _goal(sec)
    matrix = [{"id": cid, "claim": CLAIM_TEXT[cid], "short": CLAIM_SHORT[cid],
               "cells": {name: _cell(next(o for o in sec["claims_over_seeds"]
                                          if o["id"] == cid))
                         for name, sec in sections.items()}} for cid in CLAIM_IDS]
    rb = sections[reference]["reward_bound"]
    first = rb[min(rb)]

    def over_seeds(key: str, how: Any) -> float:
        vals = [v[key] for v in rb.values() if v[key] is not None and np.isfinite(v[key])]
        return float(how(vals)) if vals else math.nan

    report = {
        "title": "Replication report",
        "reference": reference,
        "studies": list(studies),
        "verdict_counts": sections[reference]["verdict_counts"],
        "matrix": matrix,
        "depends": _depends(sections, reference),
        "sections": sections,
        "learned": _learned_summary(sections),
        "reward_bound": {
            "per_agent_step_bound": first["per_agent_step_bound"],
            "horizon": first["horizon"],
            "episode_bound_4_agents": first["episode_bound_4_agents"],
            "paper_mean_4_agents": first["paper_mean_4_agents"],
            "ours_max_step_reward": over_seeds("ours_max_step_reward", max),
            "ours_max_episode_reward_per_agent_step":
                over_seeds("ours_max_episode_reward_per_agent_step", max),
            "ours_mean_episode_reward": over_seeds("ours_mean_episode_reward", np.mean),
            "ours_min_episode_reward": over_seeds("ours_min_episode_reward", min),
        },
        "confidence": confidence,
        "rules": dict(RULES),
        "rule_text": [t.format(**RULES) for t in RULE_TEXT],
        "numerics": numerics.report_summary(studies),  # issue 18
    }
    return jsonable(report)


# --------------------------------------------------------------------------------------------
# Markdown
# --------------------------------------------------------------------------------------------
def _md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    def cell(x: Any) -> str:
        return str(x).replace("|", "\\|").replace("\n", " ")

    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(cell(x) for x in r) + " |" for r in rows]
    return out


def _fmt(x: Any, digits: int, pct: bool) -> str:
    return _pct(x, digits) if pct else _num(x, digits)


def _ci(d: Mapping[str, Any], digits: int, pct: bool) -> str:
    return ci_text(d.get("mean"), d.get("lo"), d.get("hi"), digits=digits, percent=pct)


def _verdict_line(counts: Mapping[str, int]) -> str:
    return "Verdicts: " + ", ".join(f"{v} {counts.get(v, 0)}" for v in VERDICTS) + "."


def _val(v: Any) -> str:
    if isinstance(v, list) and len(v) > 4 and v == list(range(v[0], v[0] + len(v))):
        return f"{v[0]}..{v[-1]}"
    return json.dumps(v) if isinstance(v, (list, dict)) else str(v)


def _changes_text(changes: Sequence[Mapping[str, Any]], reference: str) -> str:
    if not changes:
        return "no config change"
    return "; ".join(f"`{c['field']}` = {_val(c['study'])} ({reference}: {_val(c['reference'])})"
                     for c in changes)


def _seed_word(seeds: Sequence[Any]) -> str:
    return f"{len(seeds)} seed" + ("s" if len(seeds) != 1 else "") + (
        f" ({', '.join(str(s) for s in seeds)})" if seeds else "")


def _claims_md(claims: Sequence[Mapping[str, Any]]) -> list[str]:
    return _md_table(["id", "claim", "paper", "ours", "verdict", "why"],
                     [(c["id"], c["claim"], c["paper_text"], c["ours_text"],
                       f"**{c['verdict']}**", c["why"]) for c in claims])


def _metrics_md(sec: Mapping[str, Any]) -> list[str]:
    seeds = [str(s) for s in sec["seeds"]]
    rows = []
    for o in sec["claims_over_seeds"]:
        for j, m in enumerate(o["metrics"]):
            d, p = m["digits"], m["percent"]
            rows.append((o["id"] if j == 0 else "", m["label"],
                         *[_fmt(m["per_seed"].get(s), d, p) for s in seeds], _ci(m, d, p),
                         (", ".join(o["verdicts"].get(s, "n/a") for s in seeds) + "; "
                          + o["text"]) if j == 0 else ""))
    return _md_table(["claim", "metric", *[f"seed {s}" for s in seeds], "mean [95 % CI]",
                      "verdicts"], rows)


_VERDICT_SHORT = {BETTER: "better", "worse": "worse", "not distinguishable": "tie",
                  NO_INTERVAL: "n/i"}


def _verdict_text(v: str | None) -> str:
    return _VERDICT_SHORT.get(v or NO_INTERVAL, str(v))


def _comparison_md(sec: Mapping[str, Any]) -> list[str]:
    """The learned-vs-baselines table of a study (issue 19 item 3): the DQN and the shielded
    DQN with their intervals over seeds, every baseline, and the verdicts computed from the
    intervals (stats.interval_verdict)."""
    names = list(sec["baseline_rows"])
    shielded = any(m.get("shielded") for m in sec["comparison"])
    vs = [b for b in SUMMARY_BASELINES if b in names]
    rows = []
    for m in sec["comparison"]:
        d, p = m["digits"], m["percent"]
        lower = m["lower_is_better"]
        arrow = {True: " (lower is better)", False: " (higher is better)", None: ""}[lower]
        row = [m["label"] + arrow, _ci(m["dqn"], d, p)]
        if shielded:
            row.append(_ci(m["shielded"], d, p) if m.get("shielded") else "n/a")
        row += [_fmt(m["baselines"][b], d, p) for b in names]
        row += [_verdict_text(m["verdicts"].get(b)) if lower is not None else "" for b in vs]
        if shielded:
            row += [_verdict_text(m["shielded_verdicts"].get(b)) if lower is not None else ""
                    for b in vs]
        rows.append(row)
    header = ["metric", f"DQN ({_seed_word(sec['seeds'])})"]
    header += ["shielded DQN"] if shielded else []
    header += names + [f"DQN vs {b}" for b in vs]
    header += [f"shielded vs {b}" for b in vs] if shielded else []
    L = _md_table(header, rows)
    L += ["", "Verdicts are computed from the 95 % interval over seeds against the baseline's "
          "value (one grid, no training): better / worse = the whole interval lies on that "
          "side, tie = it contains the value, n/i = no interval (one seed). Shares have "
          "logit-scale intervals."]
    return L


def _los_origin_md(sec: Mapping[str, Any]) -> list[str]:
    """Where the LOS events come from (issue 19 item 6): present at t = 0 (the traffic model
    placed the pair in LOS; the same under every policy) or arisen in flight; same-type or
    mixed pairs."""
    rows = [(r["policy"] + (f" ({r['seeds']} seeds)" if r["seeds"] else ""),
             *[_ci(r[k], d, p) for k, _, d, p in LOS_ORIGIN_METRICS])
            for r in sec.get("los_origin") or []]
    return _md_table(["policy", *[label for _, label, _, _ in LOS_ORIGIN_METRICS]], rows)


def _study_md(sec: Mapping[str, Any], reference: str, top: str = "") -> list[str]:
    name = sec["name"]
    L = [f"# Study `{name}`: {sec['title']}", ""]
    if top:
        L += [f"Part of the [replication report]({top}).", ""]
    L += [f"World `{sec['world'] or 'n/a'}`, {_seed_word(sec['seeds'])}; config against "
          f"`{reference}`: "
          + ("(the reference)" if name == reference
             else _changes_text(sec["config_changes"], reference)) + ".", ""]
    run = sec["run"]
    L += [f"Each seed's DQNs on {run['scenarios']} scenarios x {run['episodes_per_scenario']} "
          f"episodes x {run['horizon']} steps ({_num(run['episodes'])} episodes), "
          f"evaluation seed {run['seed']}; training episodes per seed: "
          + ", ".join(f"{s}: {_num(v) if v is not None else 'no log'}"
                      for s, v in sec["training_episodes"].items()) + ".", "",
          _verdict_line(sec["verdict_counts"]) + " (over seeds: the most frequent verdict, "
          "ties to the less favourable one)", ""]
    if sec.get("caveat"):
        L += [f"**Caveat:** {sec['caveat']}", ""]
    L += [f"## Does the learned policy resolve conflicts? `{name}` (whole grid)", ""]
    L += _comparison_md(sec) + [""]
    L += [_goal_line(sec.get("goal") or [], per_study=True), ""]
    if sec.get("los_origin"):
        L += [f"## Where the LOS events come from, `{name}`", "",
              "Present at t = 0: the pair was in LOS on the reset positions (placed there by "
              "the traffic model, the same under every policy); arisen in flight: every other "
              "LOS event. Same-type: UAV-UAV or eVTOL-eVTOL; mixed: UAV-eVTOL (across the "
              "layer gap in world v2).", ""]
        L += _los_origin_md(sec) + [""]
    if sec.get("audit"):
        L += [f"## The world without learning, `{name}`", "",
              f"The world audit (notebook `00_world`, figure `figures/{name}/X0_world_audit.png`,"
              f" tables `data/{name}/world/`): maintain and the geometric resolver on a subgrid "
              "of the test grid, no learning. It says what the trained policies face: how many "
              "aircraft start in LOS, whether they stay in their lanes, and whether flying is "
              "worth more than landing at once (return 0).", ""]
        cols = [(c, label, pct) for c, label, pct in AUDIT_COLUMNS if c in sec["audit"][0]]
        L += _md_table(["world", "policy", *[label for _, label, _ in cols]],
                       [(r["world"], r["policy"],
                         *[_pct(r[c], 1) if pct else _num(r[c], 3) for c, _, pct in cols])
                        for r in sec["audit"]]) + [""]
    L += [f"## Claim metrics per seed, `{name}`", ""] + _metrics_md(sec) + [""]
    deg = sec.get("degradation")
    if deg:
        L += [f"## What degraded surveillance costs the DQN, `{name}` (paper preset minus "
              "ideal)", ""]
        L += _md_table(["metric", "paper", "ideal", "cost"],
                       [(g["key"], _ci(g["paper"], g["digits"], g["percent"]),
                         _ci(g["ideal"], g["digits"], g["percent"]),
                         _ci(g["cost"], g["digits"], g["percent"])) for g in deg]) + [""]
    obs = sec.get("observed_los")
    if obs:
        L += [f"## LOS on observed distances beside true ones, `{name}`", "",
              "LOS as each aircraft itself sees it (model §18): an observed neighbour (noisy, "
              "delayed, after dropout, the K nearest) closer than its threshold, on the "
              "observation that chose the step's action, beside the true LOS on the "
              "positions after the step. Per-aircraft runs are maximal runs of an aircraft's "
              "LOS steps (not pair events, which need both aircraft to see each other).", ""]
        rows = []
        for r in obs["rows"]:
            for true_col, _, label in OBSERVED_LOS_COLUMNS:
                v = r.get(true_col)
                if v:
                    rows.append((r["policy"], "" if r["seed"] is None else r["seed"], label,
                                 _num(v["true_per_episode"], 3),
                                 _num(v["observed_per_episode"], 3),
                                 _num(v["observed_over_true"], 3)))
        L += _md_table(["policy", "seed", "count", "true / episode", "observed / episode",
                        "observed / true"], rows) + [""]
    else:
        L += ["(These evaluation tables hold no LOS count on observed distances (columns "
              + ", ".join(f"`{o}`" for _, o, _ in OBSERVED_LOS_COLUMNS)
              + "): that comparison is not reported.)", ""]
    seeds = [str(s) for s in sec["seeds"]]
    L += [f"## Action shares per seed, `{name}` (Pareto runs, C5 / C6)", ""]
    L += _md_table(["state", "class", "paper", *[f"seed {s}" for s in seeds], "mean [95 % CI]"],
                   [(r["state"], r["action_class"], _pct(r["paper"], 0),
                     *[_pct(r["per_seed"].get(s), 1) for s in seeds], _ci(r, 1, True))
                    for r in sec["action_shares"]]) + [""]
    L += [f"## T5: testing-reward stability, `{name}`", "",
          "The paper's six configurations (tab:testing_reward_stability) beside ours: mean "
          f"episode reward and |CV| over the {run['episodes_per_scenario']} test episodes, "
          f"then mean [95 % CI] over seeds; stable if |CV| < {_pct(run['cv_threshold'], 0)}.",
          ""]
    L += _md_table(["N", "s (m)", "paper mean", "paper CV", "paper stable", "our mean",
                    "our |CV|", "stable in seeds"],
                   [(r["n_agents"], _num(r["separation_m"], 0), _num(r["paper_mean"]),
                     _pct(r["paper_cv"], 3), _num(r["paper_stable"]), _ci(r["mean"], 1, False),
                     _ci(r["cv"], 2, True), f"{r['stable_seeds']}/{r['seeds']}")
                    for r in sec["t5"]]) + [""]
    for s in seeds:
        pareto = sec["pareto_sets"][s]
        L += [f"## Claims C1-C12, `{name}`, seed {s}", "",
              f"Our Pareto set: {_pairs_text([tuple(p) for p in pareto])}.", ""]
        L += _claims_md(sec["claims_per_seed"][s]) + [""]
    return L


_GOAL_TEXT = ("a learned policy (the DQN or the shielded DQN) whose LOS agent-step share lies "
              "at or below the best classical resolver's (named per policy, issue 29) with its "
              "whole 95 % interval (one seed: its value), with valid exits at least maintain's, "
              "invalid exits fewer than that resolver's and no collision event in any seed")
_GOAL_CHECKS = {"los": "LOS share", "valid_exits": "valid exits",
                "invalid_exits": "invalid exits", "collisions": "collisions"}


def _goal_fails(g: Mapping[str, Any]) -> str:
    bad = [_GOAL_CHECKS[k] for k, v in g["checks"].items() if v is False]
    unchecked = [_GOAL_CHECKS[k] for k, v in g["checks"].items() if v is None]
    out = "fails " + ", ".join(bad) if bad else "passes every check"
    if unchecked:
        out += "; unchecked (baseline missing): " + ", ".join(unchecked)
    return out


def _goal_line(goal: Sequence[Mapping[str, Any]], per_study: bool = False) -> str:
    """The issue-19 goal as one computed sentence (over one study or all of them)."""
    head = "**Goal (issue 19)**: " + _GOAL_TEXT + " - "
    if not goal:
        return head + "not checkable (no learned policy evaluated)."
    met = [g for g in goal if g["met"]]
    where = (lambda g: f"`{g['policy']}`") if per_study else (
        lambda g: f"`{g['study']}` `{g['policy']}`")
    if met:
        return head + "**met** by " + ", ".join(
            f"{where(g)} (against `{g.get('resolver', 'geometric')}`)" for g in met) + "."
    parts = [f"{where(g)} {g['passed']}/4 against `{g.get('resolver', 'geometric')}` "
             f"({_goal_fails(g)})" for g in goal]
    return head + "**not met**: " + "; ".join(parts) + "."


def _short_ci(d: Mapping[str, Any] | None, digits: int, pct: bool) -> str:
    return _ci(d, digits, pct) if d else "n/a"


def _learned_md(report: Mapping[str, Any], top: str) -> list[str]:
    """docs/<report>/learned.md: one row per study (issue 19 item 3)."""
    learned = report["learned"]
    meta = {k: (label, d, p) for k, label, d, p, _ in COMPARE_METRICS}
    L = ["# Learned policies against the baselines, across studies", "",
         f"Part of the [replication report]({top}). Rows: studies; per metric the DQN's mean "
         "[95 % interval] over its seeds, then the shielded DQN (S, same seeds), the geometric "
         "resolver (G) and maintain (M), each one grid. Shares have logit-scale intervals.", ""]
    rows = []
    for r in learned["rows"]:
        cells = []
        for k in learned["metrics"]:
            label, d, p = meta[k]
            m = r["metrics"][k]
            b = m["baselines"]
            cells.append(f"{_short_ci(m['dqn'], d, p)}; S {_short_ci(m['shielded'], d, p)}; "
                         f"G {_fmt(b.get('geometric'), d, p)}; M {_fmt(b.get('maintain'), d, p)}")
        sp = r["speed_actions"]["dqn"]
        cells.append(f"{_short_ci(sp['decrease'], 1, True)} / "
                     f"{_short_ci(sp['increase'], 1, True)}")
        res = r["resolves"]
        cells += [f"DQN {_verdict_text(res['dqn'].get(b))}; S "
                  + (_verdict_text(res["shielded"].get(b)) if res["shielded"] else "n/a")
                  for b in learned["baselines"]]
        rows.append((f"`{r['study']}`", *cells))
    L += _md_table(["study", *[meta[k][0] for k in learned["metrics"]],
                    "DQN speed actions: decreases / increases",
                    *[f"better than {b}? ({meta[learned['resolves_metric']][0]})"
                      for b in learned["baselines"]]], rows)
    L += ["", "\"better than X?\": computed from the interval of the LOS agent-step share "
          "against X's value (better = the whole interval below it, worse = wholly above, "
          "tie = it contains the value, n/i = no interval: one seed).", "",
          _goal_line(learned["goal"]["candidates"]), ""]
    return L


def _methods_md(report: Mapping[str, Any], top: str) -> list[str]:
    ref = report["reference"]
    rb = report["reward_bound"]
    L = ["# Methods and notes of the replication report", "",
         f"Part of the [replication report]({top}).", ""]
    L += ["## Confidence intervals", "",
          f"Over the training seeds of a study: fewer than {T_BELOW} values, the Student "
          "t-interval mean +- t(0.975, n-1) s / sqrt(n) (with 2-4 seeds a bootstrap can draw "
          "only a handful of distinct resamples and never leaves the observed range); "
          f"{T_BELOW} or more, a BCa bootstrap (`scipy.stats.bootstrap`, 9,999 resamples, "
          "fixed seed). One seed: no interval. Values of seeds where a claim is not "
          "comparable are left out. Shares (LOS agent-step share, valid / invalid exits, "
          "landing and action shares) get the same interval on the logit scale, transformed "
          f"back (values clipped to [{LOGIT_EPS:g}, 1 - {LOGIT_EPS:g}] first), so it stays "
          "inside [0, 100 %]; the centre shown is the arithmetic mean "
          "(`aamrepro.analysis.stats`).", ""]
    L += ["## Reward bound (model X3)", "",
          f"With the stated reward (eq:expanded_reward) an agent earns at most "
          f"{rb['per_agent_step_bound']:g} per step (1.5 alpha + 0.2 with alpha <= 1), so a "
          f"4-agent, {rb['horizon']}-step episode cannot exceed "
          f"{_num(rb['episode_bound_4_agents'], 0)}; the paper reports a mean of "
          f"{_num(rb['paper_mean_4_agents'])} for 4 agents (T5). Ours (study `{ref}`, over its "
          f"seeds): largest single-step reward in the step records "
          f"{_num(rb['ours_max_step_reward'])}, largest episode reward per agent-step "
          f"{_num(rb['ours_max_episode_reward_per_agent_step'])}, mean episode reward "
          f"{_num(rb['ours_mean_episode_reward'], 1)} (minimum "
          f"{_num(rb['ours_min_episode_reward'], 1)}). Nothing is rescaled to match the "
          "paper.", ""]
    L += ["## Other inconsistencies of the paper (model §17)", "",
          "- X1/X5: 14 actions in the table, {0..13} in the equation, six outputs in the DQN "
          "section -> 14 network outputs.",
          "- X2: the table numbers actions 1-14, the code 0-13.",
          "- X4: the text names five Pareto configurations, the table six -> C8 compares with "
          "the table's six.",
          "- X6: the climb and descent powers add P_hover to a term that already equals the "
          "ideal induced power at zero vertical speed (about twice the hover power at V = 0; "
          "descent costs as much as climb); implemented as written.", ""]
    L += numerics.report_markdown(report.get("numerics"))
    L += ["## Verdict rules", ""] + [f"- {t}" for t in report["rule_text"]] + [""]
    L += ["## The claims in full", ""]
    L += _md_table(["id", "claim"], [(r["id"], r["claim"]) for r in report["matrix"]]) + [""]
    return L


def _flip_text(flips: Sequence[Mapping[str, Any]]) -> str:
    return ", ".join(f"{f['id']} {f['reference']} -> {f['verdict']}" for f in flips) or "none"


def render_markdown(report: Mapping[str, Any], detail: str = "replication_report",
                    deviations: str | None = "deviations.md") -> str:
    """The main file of the report (``docs/replication_report.md``) from
    :func:`build_study_report`'s dict: one screen (issue 21 item 6) - the claims x studies
    matrix with short names, a study x headline-metric table, "what depends on what" as one
    row per study, the issue-19 goal line and links to the details (:func:`render_details`,
    in the folder ``detail`` beside it) and to ``deviations`` (a relative link; None: none)."""
    ref = report["reference"]
    secs = report["sections"]
    names = report["studies"]
    L: list[str] = [f"# {report['title']}", ""]
    links = ", ".join(f"[`{n}`]({detail}/{n}.md)" for n in names)
    L += ["Computed by `aamrepro.presentation.report` from every study's evaluation tables (model "
          "§18); the paper's values are quoted constants. Per study: " + links
          + f"; learned policies across studies: [learned]({detail}/learned.md); intervals, "
          f"reward bound, verdict rules: [methods]({detail}/methods.md)"
          + (f"; deviations from the paper: [deviations]({deviations})" if deviations else "")
          + ".", ""]
    L += ["## Claims x studies", "",
          "k/n = reproduced in k of n training seeds (brackets: partly, n/c = not "
          "comparable); a one-seed study shows its verdict.", ""]
    L += _md_table(["id", "claim", *[f"`{n}`" for n in names]],
                   [(r["id"], r.get("short") or r["claim"], *[r["cells"][n] for n in names])
                    for r in report["matrix"]]) + [""]
    L += ["## Headline metrics (DQN: mean [95 % CI] over seeds)", ""]
    rows = []
    for n in names:
        cmp_ = {m["key"]: m for m in secs[n]["comparison"]}
        geo = cmp_[RESOLVES_METRIC]["verdicts"].get("geometric")
        rows.append((f"`{n}`", *[_ci(cmp_[k]["dqn"], d, p) for k, _, d, p in HEADLINE_METRICS],
                     _verdict_text(geo) if geo else "no geometric grid"))
    L += _md_table(["study", *[label for _, label, _, _ in HEADLINE_METRICS],
                    "DQN vs geometric (LOS share)"], rows) + [""]
    dep = report["depends"]
    by_study: dict[str, list[Mapping[str, Any]]] = {}
    for f in dep["flips"]:
        by_study.setdefault(f["study"], []).append(f)
    L += [f"## What depends on what (against `{ref}`)", ""]
    L += _md_table(["study", "what it changes", "claims that change verdict"],
                   [(f"`{n}`", _changes_text(secs[n]["config_changes"], ref),
                     _flip_text(by_study.get(n, []))) for n in names if n != ref]
                   or [("-", "only the reference study", "-")])
    L += ["", "Same verdict in every study: "
          + (", ".join(dep["robust"]) if dep["robust"] else "no claim") + ".", ""]
    L += [_goal_line(report["learned"]["goal"]["candidates"]), ""]
    return "\n".join(L).rstrip() + "\n"


def render_details(report: Mapping[str, Any], top: str = "../replication_report.md"
                   ) -> dict[str, str]:
    """The detail files of the report, by file name: ``<study>.md`` per study (every table of
    the study), ``learned.md`` (the summary across studies, issue 19 item 3) and
    ``methods.md`` (intervals, reward bound, inconsistencies, numerics, verdict rules);
    ``top`` is the relative link back to the main file."""
    ref = report["reference"]
    out = {f"{n}.md": "\n".join(_study_md(report["sections"][n], ref, top)).rstrip() + "\n"
           for n in report["studies"]}
    out["learned.md"] = "\n".join(_learned_md(report, top)).rstrip() + "\n"
    out["methods.md"] = "\n".join(_methods_md(report, top)).rstrip() + "\n"
    return out


def write_report(report: Mapping[str, Any], md_path: str | Path, json_path: str | Path, *,
                 deviations: str | Path | None = None) -> None:
    """Write the main Markdown file, its detail files in the folder beside it (``md_path``
    without its suffix: ``docs/replication_report/``; detail files of studies no longer in
    the report are removed) and the JSON report, each file atomically. ``deviations``: the
    deviations file to link (relative to ``md_path``), if any."""
    import os

    md = Path(md_path)
    folder = md.with_suffix("")
    folder.mkdir(parents=True, exist_ok=True)
    details = render_details(report, f"../{md.name}")
    for old in folder.glob("*.md"):
        if old.name not in details:
            old.unlink()
    for fname, text in details.items():
        atomic_write_text(folder / fname, text)
    link = (Path(os.path.relpath(Path(deviations).resolve(), md.resolve().parent)).as_posix()
            if deviations is not None else None)
    atomic_write_text(md, render_markdown(report, folder.name, link))
    atomic_write_text(Path(json_path), json.dumps(report, indent=2, sort_keys=False) + "\n")


def _role(tables: Any, where: str | Path) -> tuple[str, str]:
    """(policy, surveillance) of an evaluation: what its ``meta.json`` records (its scenarios
    table for tables without one)."""
    meta = getattr(tables, "meta", None) or {}
    sc = tables.scenarios
    pol = meta.get("policy") or (str(sc["policy"].iloc[0]) if len(sc) else Path(where).name)
    surv = meta.get("surveillance") or (str(sc["surveillance"].iloc[0]) if len(sc) else "paper")
    return str(pol), str(surv)


def make_report(eval_dir: str | Path, cfg: Config | None = None, *,
                other_dirs: Sequence[str | Path] = (), train_dir: str | Path | None = None,
                deviations_path: str | Path | None = "docs/deviations.md",
                md_path: str | Path = "docs/replication_report.md",
                json_path: str | Path = "docs/replication_report.json", seed: int | None = None
                ) -> dict[str, Any]:
    """The report of one run given by folders (the ``report`` command line, model §16).

    ``eval_dir``: the DQNs' tables (paper surveillance), reported as study ``primary`` with
    training seed ``seed`` (default ``cfg.train.seed``); ``other_dirs``: further grids - a DQN
    grid under ``ideal`` surveillance becomes that seed's ideal run, any other grid a baseline
    named by its policy. Several studies are a params file's ``studies:`` block
    (:func:`load_study_data`).

    Refused (:class:`~aamrepro.evaluation.tables.ProvenanceError`, issue 20, D78): a main run that
    is not policy ``dqn`` under ``paper`` surveillance, a folder given twice, two grids of one
    policy (or two DQN grids under ideal) among ``other_dirs``, a DQN grid under ``paper``
    there, and any grid that does not belong to its config
    (:func:`~aamrepro.evaluation.tables.check_belongs` without the grid).
    """
    cfg = cfg if cfg is not None else Config()
    seed = int(cfg.train.seed if seed is None else seed)
    primary = load_tables(eval_dir)
    if len(primary.scenarios) == 0:
        raise FileNotFoundError(f"{eval_dir} holds no evaluation tables (scenarios.parquet)")
    if _role(primary, eval_dir) != ("dqn", "paper"):
        pol, surv = _role(primary, eval_dir)
        raise ProvenanceError(f"--eval {eval_dir}: holds the evaluation of policy {pol!r} under "
                              f"surveillance {surv!r}; the main run must be policy 'dqn' under "
                              "'paper' (give baselines and the DQN under ideal with --others)")
    check_belongs(primary, cfg, eval_dir, train_dir, grid=False)
    ideal: dict[int, Any] = {}
    base: dict[str, Any] = {}
    seen: dict[Path, str] = {Path(eval_dir).resolve(): "--eval"}
    given: dict[str, Path] = {}  # role -> folder (one per role, issue 20)
    for d in other_dirs:
        where = Path(d).resolve()
        if where in seen:
            raise ProvenanceError(f"--others {d}: the same folder is given twice (also as "
                                  f"{seen[where]}); give each run once")
        seen[where] = "--others"
        t = load_tables(d)
        check_belongs(t, cfg, d, grid=False)
        pol, surv = _role(t, d)
        if (pol, surv) == ("dqn", "paper"):
            raise ProvenanceError(f"--others {d}: another evaluation of policy 'dqn' under "
                                  "'paper' (the main run's role); allowed in --others: the "
                                  "baselines and the DQN under 'ideal'")
        role = "dqn under 'ideal'" if pol == "dqn" else f"{pol!r}"
        if role in given:
            raise ProvenanceError(f"--others: two evaluations of policy {role} ({given[role]} "
                                  f"and {d}); give one per policy")
        given[role] = Path(d)
        if pol == "dqn":
            ideal[seed] = t
        else:
            base[pol] = t
    run = "run"  # one evaluation folder outside any study of params.yaml
    studies = {run: StudyData(run, "one evaluation run", cfg, {seed: primary}, ideal,
                              {seed: load_training_rewards(train_dir)}, base)}
    dev = (deviations_path if deviations_path is not None and Path(deviations_path).is_file()
           else None)
    report = build_study_report(studies)
    write_report(report, md_path, json_path, deviations=dev)
    return report
