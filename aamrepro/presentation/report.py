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
- per study also (D89-D92) how each aircraft's flight ends (seven outcomes summing to 100 %),
  the LOS events by origin, pair type and threshold column (per episode, per flight hour,
  spell-duration and severity quantiles), and the secondary reading of C4 / C6 over the
  LOS-bearing scenarios beside the primary one;
- per study also (D106) every policy's cost curve along the surveillance-degradation axis
  (notebook 10's ``data/<study>/analysis/degradation.csv``; in-flight LOS per episode and the
  LOS agent-step share per level with intervals over episodes and the paired difference to
  the paper level), where the study has one;
- one summary across studies (rows = studies, issue 19 item 3; mean episode rewards marked by
  reward definition), and the header's sentences generated from all of it;
- the reward bound of model X3, the other inconsistencies X1-X6, the verdict rules, the
  interval method (logit scale for shares), and a link to ``docs/deviations.md``.

:func:`render_markdown` turns the dict into the main file ``docs/replication_report.md``
(one screen, issue 21 item 6: the claims x studies matrix with short names, a study x
headline-metric table, "what depends on what" as one row per study, the issue-19 goal line,
links to ``docs/deviations.md`` and to the details); :func:`render_details` writes the
details beside it (``docs/replication_report/<study>.md``, ``learned.md``: the learned
policies against the baselines across studies, ``methods.md``); :func:`write_report` writes
them all and the JSON atomically; the pipeline's data layout (``data/<study>/eval/...``,
``data/runs/index.json``) is read into :class:`StudyData` by
:func:`aamrepro.orchestration.study_data.load_study_data`, a floor above. The output holds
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
from aamrepro.analysis import answer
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
from aamrepro.analysis.text import num_text, pairs_text, pct_text
from aamrepro.config import Config
from aamrepro.evaluation.tables import (  # check_belongs re-exported: report.check_belongs
    ProvenanceError,
    check_belongs,
    load_tables,
    load_training_rewards,
)
from aamrepro.files import atomic_write_text, jsonable
from aamrepro.presentation import answer as answer_text
from aamrepro.sim.actions import CLASS_NAMES

__all__ = [
    "StudyData",
    "COMPARE_METRICS",
    "OBSERVED_LOS_COLUMNS",
    "build_study_report",
    "render_markdown",
    "readme_block",
    "render_details",
    "write_report",
    "make_report",
    "numerics_markdown",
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
    #: training seed -> tables of the same DQNs behind the shield (``dqn_shielded_s<seed>``;
    #: its detector: ``pipeline.shield_detector``, D93; model §19, issue 19 item 4); empty
    #: where the study has none
    shielded: dict[int, Any] = field(default_factory=dict)
    overrides: dict[str, Any] = field(default_factory=dict)
    #: the world audit's summary (``data/<study>/world/audit_summary.csv``, notebook 00), one
    #: row per (world, policy) without learning; None if the study has none
    audit: Any = None
    #: every policy's cost curve along the degradation axis (D106, notebook 10's tidy
    #: ``data/<study>/analysis/degradation.csv``); None if the study has none (older runs)
    degradation_curve: Any = None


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
    ("landing_share", "landing actions (of all actions)", 2, True, True),
    # D89, D90: per aircraft (one landing action ends a flight, so the action share hides
    # the landings) and the LOS events that arose in flight per hour flown
    ("landed_aircraft_share", "aircraft that land", 1, True, True),
    ("los_in_flight_per_fh", "in-flight LOS events / flight hour", 1, False, True),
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
                                    "los_in_flight_per_fh", "landed_aircraft_share",
                                    "valid_exit_share", "invalid_exit_share", "speed_over_v0",
                                    "evtol_speed_over_v0", "reward_mean")
#: The baselines the summary and the goal compare with (issue 19 item 3).
SUMMARY_BASELINES: tuple[str, ...] = ("geometric", "maintain")
#: The metric on which "the learned policy resolves conflicts better than X" is decided.
RESOLVES_METRIC: str = "los_agent_step_share"
#: The atlas headline metrics (issue 21 item 6): (key, label, digits, percent?).
HEADLINE_METRICS: tuple[tuple[str, str, int, bool], ...] = (
    ("los_agent_step_share", "LOS agent-step share", 1, True),
    ("los_in_flight_per_fh", "in-flight LOS / flight hour", 1, False),
    ("landed_aircraft_share", "aircraft that land", 1, True),
    ("valid_exit_share", "valid exits", 1, True))
#: The per-aircraft outcomes of every policy (D89): (policy_table key, label); the
#: shares of one policy sum to 100 % (analysis.outcomes).
OUTCOME_METRICS: tuple[tuple[str, str], ...] = (
    ("valid_exit_share", "valid exit"), ("invalid_exit_share", "invalid exit"),
    ("landed_controlled_share", "controlled landing"),
    ("landed_emergency_share", "emergency landing"), ("collided_share", "collided"),
    ("energy_depleted_share", "energy depleted"),
    ("flying_at_horizon_share", "flying at the horizon"))
#: The conflict table per threshold column (D89): (key, label, digits); keys are
#: ``<origin>:<pair type>:<column>`` of analysis.outcomes.conflict_table.
CONFLICT_METRICS: tuple[tuple[str, str, int], ...] = (
    ("at_start:all:per_episode", "at t = 0 / episode", 2),
    ("in_flight:all:per_episode", "in flight / episode", 2),
    ("in_flight:all:per_fh", "in flight / flight hour", 1),
    ("in_flight:uav-uav:per_episode", "in flight UAV-UAV / ep.", 2),
    ("in_flight:uav-evtol:per_episode", "in flight UAV-eVTOL / ep.", 2),
    ("in_flight:evtol-evtol:per_episode", "in flight eVTOL-eVTOL / ep.", 2),
    ("all:all:duration_s_q50", "spell median (s)", 1),
    ("all:all:duration_s_q90", "spell q90 (s)", 1),
    ("in_flight:all:severity_q50", "in-flight severity median", 2),
    ("in_flight:all:severity_max", "in-flight severity max", 2))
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


def _matrix_cell(sec: Mapping[str, Any], cid: str) -> str:
    """The verdict-matrix cell of claim ``cid`` in a study; C4 and C6 show their pre-declared
    secondary reading beside the primary one (D91), never instead of it."""
    cell = _cell(next(o for o in sec["claims_over_seeds"] if o["id"] == cid))
    second = next((o for o in sec.get("secondary") or [] if o["id"] == cid), None)
    return cell + (f"; secondary: {_cell(second)}" if second else "")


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


def best_classical(sec: Mapping[str, Any]) -> str | None:
    """The classical resolver of a study section with the lowest LOS agent-step share (the
    goal's pick, issue 19; ties: ``analysis.answer.CLASSICAL_RESOLVERS`` order, by
    :func:`aamrepro.analysis.answer.lowest`); None when the study evaluated none of them."""
    los = next((m["baselines"] for m in sec["comparison"]
                if m["key"] == "los_agent_step_share"), {})
    return answer.lowest(los)


def _goal(sec: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The goal of issue 19 for each learned policy of a study (the DQN, the shielded DQN):
    its LOS agent-step share at or below the best classical resolver's (:func:`best_classical`,
    named in the result; issue 29) with its whole 95 % interval (one seed: its value), valid
    exits at least maintain's, invalid exits fewer than that resolver's, no collision event in
    any seed, and (D90) at most ``RULES["goal_landed_share"]`` of its aircraft landed (mean
    over seeds). A condition whose baseline (or, for landings, whose per-aircraft column) is
    missing is None (unchecked)."""
    cmp_ = {m["key"]: m for m in sec["comparison"]}
    best = best_classical(sec) or "geometric"
    out = []
    for who in ("dqn", "shielded"):
        los, valid, invalid = (cmp_[k].get(who) for k in
                               ("los_agent_step_share", "valid_exit_share",
                                "invalid_exit_share"))
        coll = cmp_["collisions"].get(who)
        landed = cmp_["landed_aircraft_share"].get(who)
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
            # a landed aircraft did not resolve its conflict, it left it (D90)
            "landings": (bool(landed["mean"] <= RULES["goal_landed_share"])
                         if landed and ok(landed["mean"]) else None),
        }
        # the numbers the goal line shows beside the LOS share (D89)
        values = {k: cmp_[k].get(who) for k in _GOAL_VALUES if k in cmp_}
        out.append({"study": sec["name"], "policy": "dqn_shielded" if who == "shielded"
                    else "dqn", "resolver": best, "checks": checks, "values": values,
                    "met": all(v is True for v in checks.values()),
                    "passed": sum(1 for v in checks.values() if v is True),
                    "interval": ok(los.get("hi"))})
    return out


#: The metrics the goal line shows beside each candidate (keys of COMPARE_METRICS).
_GOAL_VALUES: tuple[str, ...] = ("los_agent_step_share", "los_in_flight_per_fh",
                                 "landed_aircraft_share")


def _policy_rows(sd: StudyData, seeds: Sequence[int], dt: float
                 ) -> tuple[dict[int, Any], dict[str, Any], dict[int, Any]]:
    """The policy-table row (:func:`aamrepro.analysis.metrics.policy_table`) of the DQN per
    seed, of each baseline, and of the shielded DQN per seed where evaluated."""
    dqn_rows = {s: _policy_row(sd.dqn[s], dt) for s in seeds}
    base_rows = {b: _policy_row(t, dt) for b, t in sd.baselines.items()}
    shield_rows = {s: _policy_row(sd.shielded[s], dt) for s in seeds if s in sd.shielded}
    return dqn_rows, base_rows, shield_rows


def _compare_metric(metric: tuple[str, str, int, bool, bool | None],
                    dqn_rows: Mapping[int, Any], shield_rows: Mapping[int, Any],
                    base_rows: Mapping[str, Any], confidence: float) -> dict[str, Any]:
    """One row of the comparison (:data:`COMPARE_METRICS`): the DQN and the shielded DQN
    (mean [CI] over seeds) against each baseline, with verdicts from the intervals."""
    key, label, digits, pct, lower = metric
    dqn = _over({s: float(r[key]) for s, r in dqn_rows.items()}, confidence, share=pct)
    shield = (_over({s: float(r[key]) for s, r in shield_rows.items()}, confidence,
                    share=pct) if shield_rows else None)
    base = {b: float(r[key]) for b, r in base_rows.items()}
    worse = sorted(b for b, v in base.items() if lower is not None and np.isfinite(v)
                   and np.isfinite(dqn["mean"])
                   and (dqn["mean"] > v if lower else dqn["mean"] < v))
    # computed from the interval, never asserted (D74; stats.interval_verdict)
    verdicts = ({b: interval_verdict(dqn, v, lower) for b, v in base.items()}
                if lower is not None else {})
    shield_verdicts = ({b: interval_verdict(shield, v, lower) for b, v in base.items()}
                       if lower is not None and shield is not None else {})
    return {"key": key, "label": label, "digits": digits, "percent": pct,
            "lower_is_better": lower, "dqn": dqn, "shielded": shield,
            "baselines": base, "dqn_worse_than": worse, "verdicts": verdicts,
            "shielded_verdicts": shield_verdicts}


def _los_origin(dqn_rows: Mapping[int, Any], shield_rows: Mapping[int, Any],
                base_rows: Mapping[str, Any], confidence: float) -> list[dict[str, Any]]:
    """Where the LOS events come from (:data:`LOS_ORIGIN_METRICS`, D75) per policy: the
    learned ones as mean [CI] over seeds, the baselines as their one value."""
    out = []
    for who, rows in (("dqn", dqn_rows), ("dqn_shielded", shield_rows)):
        if rows:
            out.append({"policy": who, "seeds": len(rows), **{
                key: _over({s: float(r[key]) for s, r in rows.items()}, confidence, share=pct)
                for key, _, _, pct in LOS_ORIGIN_METRICS}})
    for b, r in base_rows.items():
        out.append({"policy": b, "seeds": None, **{
            key: {"mean": float(r[key]), "lo": None, "hi": None}
            for key, _, _, _ in LOS_ORIGIN_METRICS}})
    return out


def _degradation(sd: StudyData, seeds: Sequence[int], dqn_rows: Mapping[int, Any],
                 dt: float, confidence: float) -> list[dict[str, Any]] | None:
    """The cost of degraded surveillance (:data:`DEGRADATION_METRICS`): the DQN under
    ``paper`` against ``ideal`` over the seeds evaluated under both; None if none is."""
    ideal_seeds = [s for s in seeds if s in sd.dqn_ideal]
    if not ideal_seeds:
        return None
    ideal_rows = {s: _policy_row(sd.dqn_ideal[s], dt) for s in ideal_seeds}
    out = []
    for key, digits, pct in DEGRADATION_METRICS:
        paper = {s: float(dqn_rows[s][key]) for s in ideal_seeds}
        ideal = {s: float(ideal_rows[s][key]) for s in ideal_seeds}
        out.append({"key": key, "digits": digits, "percent": pct,
                    "paper": _over(paper, confidence, share=pct),
                    "ideal": _over(ideal, confidence, share=pct),
                    "cost": _over({s: paper[s] - ideal[s] for s in ideal_seeds}, confidence)})
    return out


#: The metrics of the degradation-curve table (D106): (cost_curve metric, label, digits,
#: percent?); a curve without one of them (an older table) shows n/a there.
DEGRADATION_CURVE_METRICS: tuple[tuple[str, str, int, bool], ...] = (
    (an.DEGRADATION_RISE_METRIC, "in-flight LOS / episode", 2, False),
    ("los_agent_step_share", "LOS agent-step share", 2, True))


def _degradation_curve(curve: Any) -> dict[str, Any] | None:
    """Notebook 10's cost curve for the JSON (D106): its levels and policies in order, one row
    per (policy, level) with the :data:`DEGRADATION_CURVE_METRICS` (mean, 95 % interval over
    episodes, the paired difference to the first level, the paper's, and its interval) and
    per policy the first level at which in-flight LOS rises measurably
    (:func:`aamrepro.analysis.metrics.first_rise`); None without a curve."""
    if curve is None or len(curve) == 0:
        return None
    curve = curve.sort_values("level_index", kind="stable")
    levels = [str(v) for v in dict.fromkeys(curve["level"])]
    kinds = (dict(zip(curve["policy"], curve["kind"])) if "kind" in curve.columns else {})
    cols = ("mean", "lo", "hi", "delta_mean", "delta_lo", "delta_hi")
    by = {(str(r["policy"]), str(r["level"]), str(r["metric"])): r
          for r in curve.to_dict("records")}
    rows = []
    for pol in (str(v) for v in dict.fromkeys(curve["policy"])):
        for level in levels:
            got = {key: by.get((pol, level, key)) for key, _, _, _ in DEGRADATION_CURVE_METRICS}
            eps = [int(r["episodes"]) for r in got.values() if r is not None]
            rows.append({"policy": pol, "kind": kinds.get(pol), "level": level,
                         "episodes": eps[0] if eps else None,
                         **{key: {c: float(r[c]) if r is not None else None for c in cols}
                            for key, r in got.items()}})
    return {"levels": levels, "reference_level": levels[0],
            "rise_metric": an.DEGRADATION_RISE_METRIC, "first_rise": an.first_rise(curve),
            "rows": rows}


def _observed_los(sd: StudyData, seeds: Sequence[int]) -> dict[str, Any] | None:
    """LOS counted on observed distances beside true ones (:func:`_observed_row`) for the DQN
    per seed and each baseline; None if no table has an observed column."""
    col = next((c for c in (_observed_column(sd.dqn[s]) for s in seeds) if c), None)
    if col is None:
        return None
    rows = [{"policy": "dqn", "seed": s, **_observed_row(sd.dqn[s], col)} for s in seeds
            if col in sd.dqn[s].scenarios.columns]
    rows += [{"policy": b, "seed": None, **_observed_row(t, col)}
             for b, t in sd.baselines.items() if col in t.scenarios.columns]
    return {"column": col, "rows": rows}


def _action_shares(res: Mapping[int, Any], seeds: Sequence[int], confidence: float
                   ) -> list[dict[str, Any]]:
    """Action-class shares in SAFE (claim C5) and LOS (C6) states: per class the paper's
    value and the DQN's mean [CI] over seeds."""
    shares = []
    for cid, state in (("C5", "SAFE"), ("C6", "LOS")):
        for cls in CLASS_NAMES:
            per = {s: next(c for c in res[s]["claims"] if c.id == cid).ours.get(cls, math.nan)
                   for s in seeds}
            shares.append({"state": state, "action_class": cls,
                           "paper": PAPER[cid][cls], **_over(per, confidence, share=True)})
    return shares


def _t5_over_seeds(res: Mapping[int, Any], seeds: Sequence[int], cfg: Config,
                   confidence: float) -> list[dict[str, Any]]:
    """Table T5 (stability per scenario of :data:`PAPER_T5`) over seeds: the paper's mean,
    std, CV and stability beside our mean [CI], CV [CI] and the number of stable seeds."""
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
    return t5


def _landing_caveat(rows: Mapping[str, Mapping[int, Any]], confidence: float) -> str | None:
    """A warning for every learned policy (``rows``: name -> seed -> policy row) whose mean
    share of *aircraft* that land exceeds ``RULES["landing_caveat_share"]`` (D90:
    keyed to aircraft; one landing action ends a flight, so the share of actions hides them);
    landings end flights early, so low LOS and collision counts say little then. Tables
    without the per-aircraft outcomes (evaluated before them) fall back on the action share
    and say so."""
    parts = []
    for who, per in rows.items():
        if not per:
            continue
        landed = ci_summary([r.get("landed_aircraft_share", math.nan) for r in per.values()],
                            confidence)["mean"]
        if np.isfinite(landed):
            if landed > RULES["landing_caveat_share"]:
                parts.append(f"{pct_text(landed, 1)} of the {who}'s aircraft land (mean over "
                             "seeds)")
            continue
        actions = ci_summary([r["landing_share"] for r in per.values()], confidence)["mean"]
        if np.isfinite(actions) and actions > 0:
            parts.append(f"the {who}'s tables hold no per-aircraft outcome (evaluated before "
                         f"them); {pct_text(actions, 2)} of its actions are landings, each "
                         "ending a flight")
    if not parts:
        return None
    return ("; ".join(parts) + ": landings end flights early, so few collisions, short LOS "
            "events and low out-of-corridor counts say little about conflict resolution (C1, "
            "C4, C12 must be read with C2 and the per-aircraft outcomes).")


def _outcomes(dqn_rows: Mapping[int, Any], shield_rows: Mapping[int, Any],
              base_rows: Mapping[str, Any], confidence: float) -> list[dict[str, Any]]:
    """Per-aircraft outcomes (:data:`OUTCOME_METRICS`, D89) per policy: the
    learned ones as mean [CI] over seeds (logit scale), the baselines as their one value;
    ``total`` is the sum of the mean shares (1 where every outcome was recorded)."""
    out = []
    for who, rows in (("dqn", dqn_rows), ("dqn_shielded", shield_rows)):
        if rows:
            out.append({"policy": who, "seeds": len(rows), **{
                key: _over({s: float(r.get(key, math.nan)) for s, r in rows.items()},
                           confidence, share=True) for key, _ in OUTCOME_METRICS}})
    for b, r in base_rows.items():
        out.append({"policy": b, "seeds": None, **{
            key: {"mean": float(r.get(key, math.nan)), "lo": None, "hi": None}
            for key, _ in OUTCOME_METRICS}})
    for row in out:
        row["total"] = float(sum(row[k]["mean"] for k, _ in OUTCOME_METRICS))
    return out


def _conflict_values(tables: Any, dt: float) -> dict[float, dict[str, float]]:
    """threshold column s -> :data:`CONFLICT_METRICS` key -> value, of one grid."""
    from aamrepro.analysis.outcomes import conflict_table

    ct = conflict_table(tables.scenarios, tables.events, dt, by=("separation_m",))
    out: dict[float, dict[str, float]] = {}
    for r in ct.to_dict("records"):
        cell = out.setdefault(float(r["separation_m"]), {})
        for key, _, _ in CONFLICT_METRICS:
            origin, pt, col = key.split(":")
            if r["origin"] == origin and r["pair_type"] == pt:
                cell[key] = float(r[col])
    return out


def _conflicts(sd: StudyData, seeds: Sequence[int], dt: float, confidence: float
               ) -> list[dict[str, Any]]:
    """LOS events by origin, pair type and threshold column (D89) per policy:
    rows (policy, s) with :data:`CONFLICT_METRICS`; the DQN and the shielded DQN as mean [CI]
    over seeds, the baselines as their value."""
    grids = [("dqn", {s: sd.dqn[s] for s in seeds}),
             ("dqn_shielded", {s: sd.shielded[s] for s in seeds if s in sd.shielded}),
             *((b, {None: t}) for b, t in sd.baselines.items())]
    out = []
    for who, per_seed in grids:
        if not per_seed:
            continue
        vals = {s: _conflict_values(t, dt) for s, t in per_seed.items()}
        for sep in sorted(set().union(*(v.keys() for v in vals.values()))):
            row: dict[str, Any] = {"policy": who, "separation_m": sep,
                                   "seeds": None if None in per_seed else len(per_seed)}
            for key, _, _ in CONFLICT_METRICS:
                per = {s: v.get(sep, {}).get(key, math.nan) for s, v in vals.items()}
                row[key] = (_over(per, confidence) if row["seeds"] else
                            {"mean": next(iter(per.values())), "lo": None, "hi": None})
            out.append(row)
    return out


def _secondary(sd: StudyData, seeds: Sequence[int], confidence: float) -> list[dict[str, Any]]:
    """The pre-declared secondary reading of C4 and C6 over the LOS-bearing scenarios of the
    grid (D91), over seeds, shown beside the primary verdicts."""
    from aamrepro.analysis.claims import secondary_readings

    per = {s: secondary_readings(sd.dqn[s], sd.cfg) for s in seeds}
    over = claims_over_seeds(per, confidence)
    return [o for o in over if o["id"] in ("C4", "C6")]


#: The config fields that define what an episode reward sums (D92): rewards, and the reward
#: claim C10, are compared only between studies that share them.
REWARD_FIELDS: tuple[str, ...] = ("env.reward", "env.exit_continues", "env.horizon")


def _reward_definition(cfg: Config) -> dict[str, Any]:
    """The reward definition of a study (:data:`REWARD_FIELDS` of its config)."""
    env = jsonable(cfg.to_dict())["env"]
    return {f: env.get(f.split(".", 1)[1]) for f in REWARD_FIELDS}


def _study_section(sd: StudyData, ref: StudyData, paper_means: Any, confidence: float
                   ) -> dict[str, Any]:
    """The report's section of one study (model §18): claims per seed and over seeds, the
    learned policies against the baselines, LOS origin, the cost of degraded surveillance,
    observed LOS, action shares, T5, the config changes against the reference study."""
    cfg = sd.cfg
    dt = cfg.env.dynamics.dt_s
    seeds = sorted(sd.dqn)
    res = {s: evaluate_claims(sd.dqn[s], cfg, sd.training.get(s), paper_means) for s in seeds}
    over = claims_over_seeds({s: res[s]["claims"] for s in seeds}, confidence)
    counts = {v: sum(1 for o in over if o["verdict"] == v) for v in VERDICTS}
    dqn_rows, base_rows, shield_rows = _policy_rows(sd, seeds, dt)
    first = res[seeds[0]]["run"] if seeds else {}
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
        # which shield the shielded grids used (meta.json's policy object, D93)
        "shield": _shield_of(sd),
        "comparison": [_compare_metric(m, dqn_rows, shield_rows, base_rows, confidence)
                       for m in COMPARE_METRICS],
        "los_origin": _los_origin(dqn_rows, shield_rows, base_rows, confidence),
        "degradation": _degradation(sd, seeds, dqn_rows, dt, confidence),
        "degradation_curve": _degradation_curve(getattr(sd, "degradation_curve", None)),
        "observed_los": _observed_los(sd, seeds),
        "action_shares": _action_shares(res, seeds, confidence),
        "t5": _t5_over_seeds(res, seeds, cfg, confidence),
        "reward_bound": {s: res[s]["reward_bound"] for s in seeds},
        "caveat": _landing_caveat({"DQN": dqn_rows, "shielded DQN": shield_rows},
                                  confidence),
        "outcomes": _outcomes(dqn_rows, shield_rows, base_rows, confidence),
        "conflicts": _conflicts(sd, seeds, dt, confidence),
        "secondary": _secondary(sd, seeds, confidence),
        "reward_definition": _reward_definition(cfg),
        "audit": _audit_rows(sd.audit),
        **_strength(sd, seeds, dt),
    }


def _strength(sd: StudyData, seeds: Sequence[int], dt: float) -> dict[str, Any]:
    """The statistics a referee accepts (issue 31 item 3, :func:`aamrepro.analysis.answer.
    strength`) and the surveillance levels at which the DQN has fewer in-flight conflicts
    than the best classical resolver (:func:`~aamrepro.analysis.answer.level_verdicts`)."""
    st = answer.strength({"dqn": sd.dqn, "shielded": sd.shielded}, sd.baselines, dt)
    return {"strength": st,
            "levels": answer.level_verdicts(getattr(sd, "degradation_curve", None),
                                            st["resolver"], seeds)}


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
    # C10 tests the training reward's scale: across reward definitions it is not comparable
    # (D92), so its verdict change there is no "flip"
    same_reward = {name: sec.get("reward_definition") == sections[reference].get(
        "reward_definition") for name, sec in sections.items()}
    flips = [{"id": cid, "reference": ref[cid], "study": name, "verdict": v[cid]}
             for cid in CLAIM_IDS for name, v in verdict.items()
             if name != reference and v[cid] != ref[cid]
             and not (cid in REWARD_CLAIMS and not same_reward[name])]
    incomparable = [{"id": cid, "study": name, "fields": _reward_fields_changed(
        sections[reference], sections[name])} for cid in REWARD_CLAIMS
        for name in verdict if not same_reward[name]]
    robust = [cid for cid in CLAIM_IDS if len({v[cid] for v in verdict.values()}) == 1
              and not (cid in REWARD_CLAIMS and not all(same_reward.values()))]
    seed_dependent = [{"study": name, "id": o["id"], "counts": o["counts"], "n": o["n"]}
                      for name, sec in sections.items() for o in sec["claims_over_seeds"]
                      if len(o["counts"]) > 1]
    return {"reference": reference, "verdicts": verdict, "flips": flips, "robust": robust,
            "seed_dependent": seed_dependent, "reward_incomparable": incomparable}


#: Claims on the training reward's scale, compared only within one reward definition (D92).
REWARD_CLAIMS: tuple[str, ...] = ("C10",)


def _reward_fields_changed(a: Mapping[str, Any], b: Mapping[str, Any]) -> list[str]:
    """The dotted reward-definition fields (:data:`REWARD_FIELDS`) where two sections differ."""
    fa = _flat(a.get("reward_definition") or {})
    fb = _flat(b.get("reward_definition") or {})
    return sorted(k for k in set(fa) | set(fb) if fa.get(k) != fb.get(k))


def _reward_labels(sections: Mapping[str, dict[str, Any]]) -> dict[str, str]:
    """study -> ``R1``, ``R2``, ...: one label per distinct reward definition, in study order
    (rewards compare only within one label, D92)."""
    seen: list[Any] = []
    out = {}
    for name, sec in sections.items():
        d = sec.get("reward_definition")
        if d not in seen:
            seen.append(d)
        out[name] = f"R{seen.index(d) + 1}"
    return out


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
    labels = _reward_labels(sections)
    for row in rows:
        row["reward_definition"] = labels[row["study"]]
    first = {lab: next(n for n in sections if labels[n] == lab) for lab in labels.values()}
    legend = {lab: {"study": n, "fields": _reward_fields_changed(sections[first["R1"]],
                                                                  sections[n])}
              for lab, n in first.items()}
    return {"metrics": list(SUMMARY_METRICS), "baselines": list(SUMMARY_BASELINES),
            "resolves_metric": RESOLVES_METRIC, "rows": rows, "reward_definitions": legend,
            "goal": {"candidates": goal, "met": met, "closest": None if met else best}}


def build_study_report(studies: Mapping[str, StudyData], *, reference: str | None = None,
                       paper_means: dict[tuple[int, float], float] | None = None,
                       confidence: float = 0.95, title: str = "Replication report"
                       ) -> dict[str, Any]:
    """The report over ``studies`` (name -> :class:`StudyData`, in report order) as a JSON-able
    dict (see the module docstring), headed ``title`` (the ``reports:`` entry's). ``reference``
    is the study the others are compared with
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
               "cells": {name: _matrix_cell(sec, cid) for name, sec in sections.items()}}
              for cid in CLAIM_IDS]
    rb = sections[reference]["reward_bound"]
    first = rb[min(rb)]

    def over_seeds(key: str, how: Any) -> float:
        vals = [v[key] for v in rb.values() if v[key] is not None and np.isfinite(v[key])]
        return float(how(vals)) if vals else math.nan

    report = {
        "title": title,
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
        # issue 31 item 4: per world, fewer in-flight conflicts than the best resolver?
        "answer": answer.world_answers(sections),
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
    return pct_text(x, digits) if pct else num_text(x, digits)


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


def _shield_of(sd: StudyData) -> str | None:
    """The registry name of the shield behind a study's shielded grids (``dqn_shielded``: the
    geometric resolver's; ``dqn_shielded_mvp``: the tuned MVP's), from their ``meta.json``;
    grids evaluated before it was recorded were the geometric shield's."""
    names = {getattr(t, "meta", {}).get("policy_object") or "dqn_shielded"
             for t in sd.shielded.values()}
    return ",".join(sorted(names)) if names else None


_SHIELD_LABEL = {"dqn_shielded": "geometric", "dqn_shielded_mvp": "MVP"}


def _shield_label(shield: str | None) -> str | None:
    """``geometric``, ``MVP`` or both joined by "/" (seeds evaluated behind different shields)."""
    if not shield:
        return None
    return "/".join(_SHIELD_LABEL.get(s, s) for s in shield.split(","))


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
    shield = _shield_label(sec.get("shield"))
    header += [f"shielded DQN ({shield} shield)" if shield else "shielded DQN"] if shielded \
        else []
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


def _study_head_md(sec: Mapping[str, Any], reference: str, top: str) -> list[str]:
    """Title, world, seeds, config changes against the reference study, the run's size and
    the verdict counts of one study."""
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
          f"episodes x {run['horizon']} steps ({num_text(run['episodes'])} episodes), "
          f"evaluation seed {run['seed']}; training episodes per seed: "
          + ", ".join(f"{s}: {num_text(v) if v is not None else 'no log'}"
                      for s, v in sec["training_episodes"].items()) + ".", "",
          _verdict_line(sec["verdict_counts"]) + " (over seeds: the most frequent verdict, "
          "ties to the less favourable one)", ""]
    if sec.get("caveat"):
        L += [f"**Caveat:** {sec['caveat']}", ""]
    return L


def _los_origin_section_md(sec: Mapping[str, Any]) -> list[str]:
    """The section on where the LOS events come from (D75), empty without its rows."""
    if not sec.get("los_origin"):
        return []
    L = [f"## Where the LOS events come from, `{sec['name']}`", "",
         "Present at t = 0: the pair was in LOS on the reset positions (placed there by "
         "the traffic model, the same under every policy); arisen in flight: every other "
         "LOS event. Same-type: UAV-UAV or eVTOL-eVTOL; mixed: UAV-eVTOL (across the "
         "layer gap in world v2).", ""]
    return L + _los_origin_md(sec) + [""]


def _audit_md(sec: Mapping[str, Any]) -> list[str]:
    """The world audit's section (:data:`AUDIT_COLUMNS`), empty without an audit."""
    if not sec.get("audit"):
        return []
    name = sec["name"]
    L = [f"## The world without learning, `{name}`", "",
         f"The world audit (notebook `00_world`, figure `figures/{name}/X0_world_audit.png`,"
         f" tables `data/{name}/world/`): maintain and the geometric resolver on a subgrid "
         "of the test grid, no learning. It says what the trained policies face: how many "
         "aircraft start in LOS, whether they stay in their lanes, and whether flying is "
         "worth more than landing at once (return 0).", ""]
    cols = [(c, label, pct) for c, label, pct in AUDIT_COLUMNS if c in sec["audit"][0]]
    return L + _md_table(["world", "policy", *[label for _, label, _ in cols]],
                         [(r["world"], r["policy"],
                           *[pct_text(r[c], 1) if pct else num_text(r[c], 3) for c, _, pct in cols])
                          for r in sec["audit"]]) + [""]


def _degradation_md(sec: Mapping[str, Any]) -> list[str]:
    """What degraded surveillance costs the DQN, empty without ``ideal`` evaluations."""
    deg = sec.get("degradation")
    if not deg:
        return []
    L = [f"## What degraded surveillance costs the DQN, `{sec['name']}` (paper preset minus "
         "ideal)", ""]
    return L + _md_table(["metric", "paper", "ideal", "cost"],
                         [(g["key"], _ci(g["paper"], g["digits"], g["percent"]),
                           _ci(g["ideal"], g["digits"], g["percent"]),
                           _ci(g["cost"], g["digits"], g["percent"])) for g in deg]) + [""]


def _degradation_curve_md(sec: Mapping[str, Any]) -> list[str]:
    """Every policy along the surveillance-degradation axis (D106), empty without a curve:
    per policy and level the in-flight LOS per episode and the LOS agent-step share with
    their 95 % intervals over episodes and the paired differences to the paper level."""
    dc = sec.get("degradation_curve")
    if not dc:
        return []
    ref = dc["reference_level"]
    L = [f"## Surveillance degradation, `{sec['name']}`: every policy along the axis", "",
         "Notebook `10_degradation` (figure `figures/" + sec["name"] + "/X2_degradation_"
         "curve.png`): each seed's DQN and every baseline flown, without retraining, under "
         "the levels " + ", ".join(f"`{lv}`" for lv in dc["levels"]) + " of "
         "`config.DEGRADATION_LEVELS` (D88) on a sub-grid of the test grid "
         "(`pipeline.degradation`). Mean per episode [95 % t-interval over episodes]; Δ = the "
         f"paired difference to `{ref}` (the levels share every traffic and noise draw) with "
         "its interval; Δ of the share in percentage points. A rise is measurable where Δ's "
         "interval lies above 0.", ""]
    header = ["policy", "level"]
    for _, label, _, pct in DEGRADATION_CURVE_METRICS:
        header += [label, f"Δ {label}" + (" (pp)" if pct else "")]
    rows = []
    for r in dc["rows"]:
        row = [r["policy"], r["level"]]
        for key, _, d, pct in DEGRADATION_CURVE_METRICS:
            v, k = r[key], 100.0 if pct else 1.0
            row.append(ci_text(v["mean"], v["lo"], v["hi"], digits=d, percent=pct))
            row.append("0 (reference)" if r["level"] == ref else ci_text(
                *[v[c] * k if v[c] is not None else None for c in
                  ("delta_mean", "delta_lo", "delta_hi")], digits=d))
        rows.append(row)
    return L + _md_table(header, rows) + ["", _degradation_sentence(sec), ""]


def _observed_md(sec: Mapping[str, Any]) -> list[str]:
    """LOS on observed distances beside true ones (model §18), or a line saying the tables
    hold no such column."""
    obs = sec.get("observed_los")
    if not obs:
        return ["(These evaluation tables hold no LOS count on observed distances (columns "
                + ", ".join(f"`{o}`" for _, o, _ in OBSERVED_LOS_COLUMNS)
                + "): that comparison is not reported.)", ""]
    L = [f"## LOS on observed distances beside true ones, `{sec['name']}`", "",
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
                             num_text(v["true_per_episode"], 3),
                             num_text(v["observed_per_episode"], 3),
                             num_text(v["observed_over_true"], 3)))
    return L + _md_table(["policy", "seed", "count", "true / episode", "observed / episode",
                          "observed / true"], rows) + [""]


def _action_shares_md(sec: Mapping[str, Any]) -> list[str]:
    """Action-class shares per seed in SAFE and LOS states (claims C5 / C6)."""
    seeds = [str(s) for s in sec["seeds"]]
    L = [f"## Action shares per seed, `{sec['name']}` (Pareto runs, C5 / C6)", ""]
    return L + _md_table(
        ["state", "class", "paper", *[f"seed {s}" for s in seeds], "mean [95 % CI]"],
        [(r["state"], r["action_class"], pct_text(r["paper"], 0),
          *[pct_text(r["per_seed"].get(s), 1) for s in seeds], _ci(r, 1, True))
         for r in sec["action_shares"]]) + [""]


def _t5_md(sec: Mapping[str, Any]) -> list[str]:
    """Table T5 (testing-reward stability) of the paper beside ours over seeds."""
    run = sec["run"]
    L = [f"## T5: testing-reward stability, `{sec['name']}`", "",
         "The paper's six configurations (tab:testing_reward_stability) beside ours: mean "
         f"episode reward and |CV| over the {run['episodes_per_scenario']} test episodes, "
         f"then mean [95 % CI] over seeds; stable if |CV| < {pct_text(run['cv_threshold'], 0)}.",
         ""]
    return L + _md_table(
        ["N", "s (m)", "paper mean", "paper CV", "paper stable", "our mean", "our |CV|",
         "stable in seeds"],
        [(r["n_agents"], num_text(r["separation_m"], 0), num_text(r["paper_mean"]),
          pct_text(r["paper_cv"], 3), num_text(r["paper_stable"]), _ci(r["mean"], 1, False),
          _ci(r["cv"], 2, True), f"{r['stable_seeds']}/{r['seeds']}")
         for r in sec["t5"]]) + [""]


def _claims_per_seed_md(sec: Mapping[str, Any]) -> list[str]:
    """Claims C1-C12 of each seed with its Pareto set."""
    L: list[str] = []
    for s in (str(s) for s in sec["seeds"]):
        pareto = sec["pareto_sets"][s]
        L += [f"## Claims C1-C12, `{sec['name']}`, seed {s}", "",
              f"Our Pareto set: {pairs_text([tuple(p) for p in pareto])}.", ""]
        L += _claims_md(sec["claims_per_seed"][s]) + [""]
    return L


def _outcomes_md(sec: Mapping[str, Any]) -> list[str]:
    """Per-aircraft outcomes of every policy (D89), empty without them."""
    rows = sec.get("outcomes") or []
    if not rows:
        return []
    L = [f"## How each aircraft's flight ends, `{sec['name']}` (share of aircraft)", "",
         "Every aircraft ends in exactly one outcome (its final status), so a row sums to "
         "100 %; a landing is no resolution of a conflict. The learned policies: mean [95 % "
         "CI] over seeds (logit scale); baselines: one grid. n/a: tables evaluated before the "
         "outcome was recorded.", ""]
    body = [(r["policy"] + (f" ({r['seeds']} seeds)" if r["seeds"] else ""),
             *[_ci(r[k], 1, True) for k, _ in OUTCOME_METRICS], pct_text(r["total"], 1))
            for r in rows]
    return L + _md_table(["policy", *[label for _, label in OUTCOME_METRICS], "sum"],
                         body) + [""]


def _conflicts_md(sec: Mapping[str, Any]) -> list[str]:
    """LOS events by origin, pair type and threshold column (D89)."""
    rows = sec.get("conflicts") or []
    if not rows:
        return []
    L = [f"## LOS events by origin, pair type and threshold, `{sec['name']}`", "",
         "Per threshold column s: LOS events present at t = 0 (placed in LOS by the traffic "
         "model) and arisen in flight, per episode and per flight hour; in-flight events by "
         "pair type; the spell durations (median, 90th percentile; an event open at the "
         "horizon is cut there) and the intrusion severity 1 - d_min / D_min of the in-flight "
         "events. Learned policies: mean [95 % CI] over seeds; baselines: one grid.", ""]
    body = [(r["policy"], num_text(r["separation_m"], 0),
             *[_ci(r[k], d, False) for k, _, d in CONFLICT_METRICS]) for r in rows]
    return L + _md_table(["policy", "s (m)", *[label for _, label, _ in CONFLICT_METRICS]],
                         body) + [""]


def _secondary_md(sec: Mapping[str, Any]) -> list[str]:
    """The pre-declared secondary reading of C4 and C6 beside the primary (D91)."""
    sec_rows = sec.get("secondary") or []
    if not sec_rows:
        return []
    primary = {o["id"]: o for o in sec["claims_over_seeds"]}
    L = [f"## C4 and C6 over the LOS-bearing scenarios, `{sec['name']}` (secondary reading)",
         "", "Declared before it was computed (D91): the primary rules over every (N, s) of the "
         "grid with an LOS event, instead of our Pareto configurations; the primary verdict "
         "stands.", ""]
    body = [(o["id"], _cell({**primary[o["id"]]}), _cell(o),
             ", ".join(o["verdicts"].get(str(s), o["verdicts"].get(s, "n/a"))
                       for s in sec["seeds"])) for o in sec_rows]
    return L + _md_table(["claim", "primary (Pareto runs)", "secondary (LOS-bearing "
                          "scenarios)", "secondary per seed"], body) + [""]


def _study_md(sec: Mapping[str, Any], reference: str, top: str = "") -> list[str]:
    """The details page of one study (``docs/replication_report/<study>.md``)."""
    name = sec["name"]
    L = _study_head_md(sec, reference, top)
    L += [f"## Does the learned policy resolve conflicts? `{name}` (whole grid)", ""]
    L += _comparison_md(sec) + [""]
    L += [_goal_line(sec.get("goal") or [], per_study=True), ""]
    L += answer_text.strength_md(sec)
    L += _outcomes_md(sec) + _los_origin_section_md(sec) + _conflicts_md(sec) + _audit_md(sec)
    L += [f"## Claim metrics per seed, `{name}`", ""] + _metrics_md(sec) + [""]
    L += _secondary_md(sec)
    L += _degradation_md(sec) + _degradation_curve_md(sec)
    L += _observed_md(sec) + _action_shares_md(sec) + _t5_md(sec)
    return L + _claims_per_seed_md(sec)


_GOAL_TEXT = ("a learned policy (the DQN or the shielded DQN) whose LOS agent-step share lies "
              "at or below the best classical resolver's (named per policy, issue 29) with its "
              "whole 95 % interval (one seed: its value), with valid exits at least maintain's, "
              "invalid exits fewer than that resolver's, no collision event in any seed and at "
              f"most {pct_text(RULES['goal_landed_share'], 0)} of its aircraft landed (a landing "
              "is no resolution)")
_GOAL_CHECKS = {"los": "LOS share", "valid_exits": "valid exits",
                "invalid_exits": "invalid exits", "collisions": "collisions",
                "landings": "landings"}


def _goal_values(g: Mapping[str, Any]) -> str:
    """The candidate's LOS share, in-flight LOS per flight hour and landed aircraft, from the
    comparison (mean [CI] over seeds), for the goal line (D89)."""
    meta = {k: (label, d, p) for k, label, d, p, _ in COMPARE_METRICS}
    return ", ".join(f"{meta[k][0]} {_ci(v, meta[k][1], meta[k][2])}"
                     for k, v in (g.get("values") or {}).items() if v)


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
            f"{where(g)} (against `{g.get('resolver', 'geometric')}`"
            + (f"; {_goal_values(g)})" if g.get("values") else ")") for g in met) + "."
    parts = [f"{where(g)} {g['passed']}/{len(g['checks'])} against "
             f"`{g.get('resolver', 'geometric')}` ({_goal_fails(g)}"
             + (f"; {_goal_values(g)})" if g.get("values") else ")") for g in goal]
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
            # rewards of different definitions are not one scale: each cell names its own
            mark = f"({r.get('reward_definition', '?')}) " if k == "reward_mean" else ""
            cells.append(f"{mark}{_short_ci(m['dqn'], d, p)}; S "
                         f"{_short_ci(m['shielded'], d, p)}; G {_fmt(b.get('geometric'), d, p)}; "
                         f"M {_fmt(b.get('maintain'), d, p)}")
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
          "Mean episode rewards compare only within one reward definition (D92: "
          + ", ".join(f"`{f}`" for f in REWARD_FIELDS) + "): "
          + "; ".join(f"{lab} = `{v['study']}`'s"
                      + (f" (changes {', '.join(f'`{x}`' for x in v['fields'])})"
                         if v["fields"] else "")
                      for lab, v in (learned.get("reward_definitions") or {}).items()) + ".",
          "", _goal_line(learned["goal"]["candidates"]), ""]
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
          f"{num_text(rb['episode_bound_4_agents'], 0)}; the paper reports a mean of "
          f"{num_text(rb['paper_mean_4_agents'])} for 4 agents (T5). Ours (study `{ref}`, over its "
          f"seeds): largest single-step reward in the step records "
          f"{num_text(rb['ours_max_step_reward'])}, largest episode reward per agent-step "
          f"{num_text(rb['ours_max_episode_reward_per_agent_step'])}, mean episode reward "
          f"{num_text(rb['ours_mean_episode_reward'], 1)} (minimum "
          f"{num_text(rb['ours_min_episode_reward'], 1)}). Nothing is rescaled to match the "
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
    L += numerics_markdown(report.get("numerics"))
    L += ["## Verdict rules", ""] + [f"- {t}" for t in report["rule_text"]] + [""]
    L += answer_text.methods_lines()
    L += ["## The claims in full", ""]
    L += _md_table(["id", "claim"], [(r["id"], r["claim"]) for r in report["matrix"]]) + [""]
    return L


def numerics_markdown(summary: Mapping[str, Any] | None) -> list[str]:
    """The report's numerics section (D55) for :func:`aamrepro.numerics.report_summary`'s dict
    (no line without one)."""
    if not summary or not summary.get("by_numerics"):
        return []
    lines = ["## Numerics (issue 18)", "",
             "The SIMD kernels the numbers were computed with (docs/reproducibility.md, "
             "\"Portable numerics\"): " + ("one setting for everything below." if not
                                             summary["mixed"] else
                                             "**the tables mix numerics**; the same seed may "
                                             "give other bits in each."), ""]
    lines += [f"- {r['numerics']}: {r['evaluations']} evaluations, {r['training_runs']} "
              "policy files of training runs" for r in summary["by_numerics"]]
    return lines + [""]


#: The metrics of the generated header sentences (D92): keys of COMPARE_METRICS.
HEADER_METRICS: tuple[str, ...] = ("los_agent_step_share", "los_in_flight_per_fh",
                                   "landed_aircraft_share", "valid_exit_share")


def _relation(verdict: str | None, lower: bool | None) -> str:
    """The comparison word of an interval verdict (stats.interval_verdict): the only source of
    "below / above / not distinguishable from" in the generated sentences."""
    if verdict == BETTER:
        return "below" if lower else "above"
    if verdict == "worse":
        return "above" if lower else "below"
    if verdict == "not distinguishable":
        return "not distinguishable from"
    return "one seed, no interval, beside"


def _metric_sentence(m: Mapping[str, Any], who: str) -> str:
    """One metric of one learned policy against the baselines of :data:`SUMMARY_BASELINES`:
    its value with its interval and, per baseline, the word its interval verdict gives."""
    d, p = m["digits"], m["percent"]
    ours = m["dqn" if who == "dqn" else "shielded"]
    if ours.get("mean") is None or not np.isfinite(float(ours["mean"])):
        return f"{m['label']} n/a (not in these tables)"
    verdicts = m["verdicts" if who == "dqn" else "shielded_verdicts"]
    base = {b: m["baselines"][b] for b in SUMMARY_BASELINES if b in m["baselines"]
            and m["baselines"][b] is not None and np.isfinite(float(m["baselines"][b]))}
    text = f"{m['label']} {_ci(ours, d, p)}"
    if not base or m["lower_is_better"] is None:
        return text
    if all(verdicts.get(b, NO_INTERVAL) == NO_INTERVAL for b in base):
        return text + " (one seed, no interval; " + ", ".join(
            f"{b} {_fmt(v, d, p)}" for b, v in base.items()) + ")"
    return text + " (" + ", ".join(f"{_relation(verdicts.get(b), m['lower_is_better'])} {b}'s "
                                   f"{_fmt(v, d, p)}" for b, v in base.items()) + ")"


def _header_sentences(report: Mapping[str, Any]) -> list[str]:
    """The report's opening sentences, generated from its dict (D92): per study
    and learned policy the :data:`HEADER_METRICS` with their intervals and the words of the
    interval rule; no number or comparison word is written by hand."""
    out = []
    for name in report["studies"]:
        cmp_ = {m["key"]: m for m in report["sections"][name]["comparison"]}
        for who, label in (("dqn", "DQN"), ("shielded", "shielded DQN")):
            if not cmp_[HEADER_METRICS[0]].get(who):
                continue
            parts = [_metric_sentence(cmp_[k], who) for k in HEADER_METRICS if k in cmp_]
            out.append(f"- `{name}`, {label}: " + "; ".join(parts) + ".")
    return out


def _degradation_sentence(sec: Mapping[str, Any]) -> str:
    """One generated sentence on a study's degradation curve (D106): per policy, the first
    level at which its in-flight LOS per episode rises measurably (the interval of the paired
    difference to the paper level above 0), or that it does at no level; empty without a
    curve."""
    dc = sec.get("degradation_curve")
    if not dc:
        return ""
    rise = dc["first_rise"]
    parts = [f"{pol} from `{lv}`" if lv else f"{pol} at no level up to `{dc['levels'][-1]}`"
             for pol, lv in rise.items()]
    return (f"- `{sec['name']}`, surveillance degradation: in-flight LOS per episode rises "
            f"measurably (paired difference to `{dc['reference_level']}`, 95 % interval above"
            " 0): " + "; ".join(parts) + ".")


def _incomparable_text(dep: Mapping[str, Any], study: str) -> str:
    """"; C10 not comparable (reward changed: ...)" for a study whose reward definition is not
    the reference's (D92), else empty."""
    rows = [r for r in dep.get("reward_incomparable") or [] if r["study"] == study]
    return "".join(f"; {r['id']} not comparable (the reward definition changes: "
                   + ", ".join(f"`{f}`" for f in r["fields"]) + ")" for r in rows)


def _flip_text(flips: Sequence[Mapping[str, Any]]) -> str:
    return ", ".join(f"{f['id']} {f['reference']} -> {f['verdict']}" for f in flips) or "none"


def readme_block(report: Mapping[str, Any], source: str = "docs/replication_report.json"
                 ) -> str:
    """The README's generated block (scripts/readme_answer.py): the answer per world in short
    (:func:`aamrepro.presentation.answer.answer_lines`), then the claims table, both from the
    report's dict (the header sentences stay in the report: the README has a length budget)."""
    names = report["studies"]
    extra: list[str] = []
    if report.get("matrix"):
        ids = [r["id"] for r in report["matrix"]]
        extra += ["", f"The paper's claims {ids[0]}-{ids[-1]} (model §16; k/n = reproduced in "
                  "k of n training seeds, in parentheses: partly):", "",
                  *_md_table(["claim", *[f"`{n}`" for n in names]],
                             [(f"{r['id']} {r.get('short') or r['claim']}",
                               *[r["cells"][n] for n in names]) for r in report["matrix"]])]
    return answer_text.readme_block(report, source, extra)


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
    L += ["## The answer", "",
          "Does a learned policy have fewer conflicts (LOS events that arise in flight, per "
          "flight hour) than the best classical resolver of its study? Generated from the "
          "report's JSON (`answer`; method: "
          f"[methods]({detail}/methods.md#how-the-answer-is-read)).", "",
          *answer_text.answer_lines(report), ""]
    L += ["## What the tables say", "",
          "Generated from the report's JSON: each value with its 95 % interval over seeds, and "
          "against a baseline the word of the interval rule (below / above = the whole "
          "interval on that side of the baseline's value; not distinguishable = it contains "
          "it).", ""] + _header_sentences(report) + [
        t for n in names if (t := _degradation_sentence(secs[n]))] + [""]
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
                     _flip_text(by_study.get(n, [])) + _incomparable_text(dep, n))
                    for n in names if n != ref]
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
    (:func:`aamrepro.orchestration.study_data.load_study_data`).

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
