"""The replication report: the paper's claims beside ours, with computed verdicts (issue 4).

:func:`build_report` takes the result tables of the main run (the trained DQNs under the
``paper`` surveillance preset, from :mod:`aamrepro.study.evaluate`), optionally the baseline runs and
the DQNs under ``ideal`` surveillance, and the training log, and returns a JSON-able dict:

- claims C1-C12 of SPEC §16: the paper's value (constants below, quoted from the paper's
  §Results and §Conclusion), ours, and a verdict - ``reproduced``, ``partly reproduced``,
  ``not reproduced`` or ``not comparable`` - with the reason. Every "ours" and every verdict
  is computed from the tables by the rules in :data:`RULES`; nothing is typed in;
- T5, the testing-reward stability table, for the paper's six configurations beside the
  paper's values, and for our own Pareto set;
- the DQN against the baselines (and DQN under ``ideal`` vs ``paper`` surveillance: what the
  degradation costs), with the literature metrics of :mod:`aamrepro.study.analysis`;
- the reward bound of SPEC X3 and the other inconsistencies X1-X6;
- the text of ``docs/deviations.md``;
- ``ablations``: for each ablation run (for example ``no_landing``: the landing actions not
  allowed, docs/deviations.md D13), the same claims C1-C12 computed from its own tables, its
  T5 beside the paper's, the config fields it changes, and a computed comparison with the
  primary run (landing share, LOS events and collisions per episode, mean reward, ...).

The primary run is SPEC's replication; the report states its result first, then the
ablations'.

:func:`render_markdown` turns the dict into ``docs/replication_report.md``; :func:`write_report`
writes both files atomically. The output holds no timestamp, so the same tables give the same
report byte for byte.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from aamrepro.config import Config
from aamrepro.files import atomic_write_text
from aamrepro.study import analysis as an
from aamrepro.study.paper import PAPER, PAPER_T5  # re-exported: report.PAPER, report.PAPER_T5

__all__ = [
    "REPRODUCED",
    "PARTLY",
    "NOT_REPRODUCED",
    "NOT_COMPARABLE",
    "PAPER",
    "PAPER_T5",
    "RULES",
    "Claim",
    "Ablation",
    "ABLATION_TITLES",
    "build_report",
    "render_markdown",
    "write_report",
    "load_training_rewards",
    "policy_table",
    "POLICY_COLUMNS",
    "make_report",
]

REPRODUCED = "reproduced"
PARTLY = "partly reproduced"
NOT_REPRODUCED = "not reproduced"
NOT_COMPARABLE = "not comparable"

# --------------------------------------------------------------------------------------------
# The claims (the paper's values are in aamrepro.study.paper, quoted from shared/paper: §Results,
# tab:testing_reward_stability, §Conclusion; SPEC §16)
# --------------------------------------------------------------------------------------------
CLAIM_TEXT: dict[str, str] = {
    "C1": "One collision in the whole grid (14 agents, 350 m)",
    "C2": "No landing action is ever chosen",
    "C3": "LOS events rise with N and with s",
    "C4": "The 1 s duration bin is the largest in every Pareto configuration",
    "C5": "SAFE action shares: maintain 79 %, vertical 12 %, turn 7 %, speed 2 %",
    "C6": "LOS action shares: turn 33 %, maintain 29 %, speed 25 %, vertical 13 %",
    "C7": "Turning reduces the LOS risk slightly more than a vertical maneuver",
    "C8": "Pareto set (4,175), (6,150), (16,150), (18,150), (20,150), (24,150)",
    "C9": "Test-reward CVs 3.4-6.5 %, all < 10 %",
    "C10": "Training moving average from about -20,000 to a stable positive range; final "
           "relative change 2.76 % < 3 %",
    "C11": "Mean test rewards 1147-2454 (see X3)",
    "C12": "Out-of-corridor events (boundary violations) grow with N more than with s",
}

#: Verdict rules (thresholds of the computed verdicts); rendered into the report.
RULES: dict[str, Any] = {
    "trend_rho_min": 0.5,  # C3/C12: mean within-group Spearman rho that counts as "rises"
    "collision_rate_partly": 0.01,  # C1: collision events per episode still "nearly zero"
    "landing_share_partly": 0.001,  # C2: share of landing actions still "practically none"
    "share_tol_pp": 5.0,  # C5/C6: max |difference| (percentage points) for "reproduced"
    "share_partly_pp": 15.0,  # C5/C6: ... for "partly" (or the same most frequent class)
    "min_samples": 10,  # C7: agent-steps per class needed to compare risk reductions
    "jaccard_partly": 0.5,  # C8: overlap of the Pareto sets for "partly"
    "reward_rel_tol": 0.25,  # C11: relative difference of mean rewards for "reproduced"
    "c4_partly_share": 0.5,  # C4: share of Pareto configurations for "partly"
    "c9_partly_share": 0.5,  # C9: share of stable Pareto configurations for "partly"
    "c11_partly_share": 0.5,  # C11: share of means within reward_rel_tol for "partly"
    "landing_caveat_share": 0.01,  # landing share of all actions above which a caveat is shown
}

RULE_TEXT: list[str] = [
    "C1: reproduced if the grid has at most one collision event; partly if collision events "
    "per episode <= {collision_rate_partly}; else not reproduced.",
    "C2: reproduced if no landing action is chosen; partly if landing actions are <= "
    "{landing_share_partly:.1%} of all actions; else not reproduced.",
    "C3: a quantity 'rises with N' if the mean Spearman rho of its per-episode value against N "
    "inside each s column is >= {trend_rho_min} (and likewise along s inside each N row); "
    "reproduced if it rises with both, partly if with one.",
    "C4: reproduced if the 1 s bin holds strictly more events than every other bin in all of "
    "our Pareto configurations; partly if in >= {c4_partly_share:.0%} of them.",
    "C5/C6: reproduced if every class share is within {share_tol_pp} percentage points of the "
    "paper's; partly if within {share_partly_pp} pp or the most frequent class is the same.",
    "C7: reproduced if the mean observed-risk reduction of turn agent-steps (at risk > 0) "
    "exceeds that of vertical ones; not comparable with fewer than {min_samples} agent-steps "
    "in either class.",
    "C8: reproduced if our Pareto set equals the paper's six; partly if their Jaccard overlap "
    "is >= {jaccard_partly}.",
    "C9: reproduced if every Pareto configuration of ours has |CV| < the stability threshold; "
    "partly if >= {c9_partly_share:.0%} do.",
    "C10: reproduced if the training log converges by the paper's check and its final moving "
    "average is positive and above the first; partly if one of the two holds.",
    "C11: not comparable where the paper's mean exceeds the reward bound of X3; otherwise "
    "reproduced if our means on the paper's configurations are within {reward_rel_tol:.0%} of "
    "the paper's, partly if at least half are.",
    "C12: boundary violations = out-of-corridor events + invalid exits (SPEC §11 counts them "
    "together); reproduced if they rise with N (rho >= {trend_rho_min}) and more strongly than "
    "with s; partly if the N trend is the stronger but below the threshold.",
]


@dataclass
class Claim:
    """One claim of SPEC §16 with the paper's value, ours and the verdict."""

    id: str
    claim: str
    paper: Any
    ours: dict[str, Any]
    paper_text: str
    ours_text: str
    verdict: str
    why: str
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------
def _pct(x: float, digits: int = 1) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{100 * x:.{digits}f} %"


def _num(x: Any, digits: int = 3) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return f"{int(x):,}"
    x = float(x)
    if not np.isfinite(x):
        return "n/a"
    return f"{x:,.{digits}f}"


def _pairs_text(pairs: Sequence[tuple[int, float]]) -> str:
    return ", ".join(f"({int(n)},{float(s):g})" for n, s in pairs) if pairs else "none"


def _all_rows(scenarios: pd.DataFrame) -> pd.DataFrame:
    return scenarios[scenarios["type"] == "all"] if "type" in scenarios.columns else scenarios


def _in_pairs(df: pd.DataFrame, pairs: Sequence[tuple[int, float]]) -> pd.DataFrame:
    want = {(int(n), float(s)) for n, s in pairs}
    mask = [(int(n), float(s)) in want for n, s in zip(df["n_agents"], df["separation_m"])]
    return df[np.asarray(mask, dtype=bool)] if len(df) else df


def _jsonable(obj: Any) -> Any:
    """Plain JSON types; NaN/inf -> None; tuples -> lists; numpy scalars -> Python."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    return obj


# --------------------------------------------------------------------------------------------
# The claims
# --------------------------------------------------------------------------------------------
def _c1(sc_all: pd.DataFrame) -> Claim:
    total = int(sc_all["collisions"].sum())
    episodes = int(sc_all["episodes"].sum())
    where = sorted((int(n), float(s)) for n, s, c in
                   zip(sc_all["n_agents"], sc_all["separation_m"], sc_all["collisions"]) if c > 0)
    rate = total / episodes if episodes else float("nan")
    if total <= PAPER["C1"]["collisions"]:
        verdict, why = REPRODUCED, f"{total} collision event(s) in {episodes:,} episodes"
    elif rate <= RULES["collision_rate_partly"]:
        verdict, why = PARTLY, (f"{total} collision events ({rate:.4f} per episode): rare, but "
                                "more than the paper's one")
    else:
        verdict, why = NOT_REPRODUCED, f"{total} collision events ({rate:.3f} per episode)"
    return Claim("C1", CLAIM_TEXT["C1"], PAPER["C1"],
                 {"collisions": total, "episodes": episodes, "per_episode": rate,
                  "scenarios_with_collisions": where},
                 "1 collision, at (14, 350)",
                 f"{total} collision event(s)" + (f" in {len(where)} scenario(s): "
                                                  f"{_pairs_text(where[:8])}"
                                                  + (" ..." if len(where) > 8 else "")
                                                  if where else ""), verdict, why)


def _c2(sc_all: pd.DataFrame) -> Claim:
    landing = int(sc_all["n_emergency_landing"].sum() + sc_all["n_controlled_landing"].sum())
    actions = int(sc_all[list(an.ACTION_COUNT_COLUMNS)].to_numpy().sum())
    share = landing / actions if actions else float("nan")
    if landing == 0:
        verdict, why = REPRODUCED, f"no landing action in {actions:,} agent-steps"
    elif share <= RULES["landing_share_partly"]:
        verdict, why = PARTLY, f"{landing} landing actions ({share:.3%} of all actions)"
    else:
        verdict, why = NOT_REPRODUCED, f"{landing:,} landing actions ({share:.2%} of all actions)"
    return Claim("C2", CLAIM_TEXT["C2"], PAPER["C2"],
                 {"landing_actions": landing, "emergency": int(sc_all["n_emergency_landing"].sum()),
                  "controlled": int(sc_all["n_controlled_landing"].sum()), "actions": actions,
                  "share": share},
                 "0 landing actions", f"{landing:,} landing actions ({_pct(share, 2)})",
                 verdict, why)


def _trend(sc: pd.DataFrame, column: str) -> tuple[float, float]:
    rho_n = an.within_group_spearman(sc, column, along="n_agents", within="separation_m")
    rho_s = an.within_group_spearman(sc, column, along="separation_m", within="n_agents")
    return rho_n, rho_s


def _c3(sc: pd.DataFrame) -> Claim:
    rho_n, rho_s = _trend(sc, "los_events")
    thr = RULES["trend_rho_min"]
    ours = {"rho_n": rho_n, "rho_s": rho_s}
    text = f"rho(N) = {_num(rho_n, 2)}, rho(s) = {_num(rho_s, 2)}"
    if not (np.isfinite(rho_n) or np.isfinite(rho_s)):
        return Claim("C3", CLAIM_TEXT["C3"], PAPER["C3"], ours, "rises with N and s", text,
                     NOT_COMPARABLE, "LOS events do not vary over the grid")
    up_n, up_s = bool(rho_n >= thr), bool(rho_s >= thr)
    verdict = REPRODUCED if up_n and up_s else PARTLY if up_n or up_s else NOT_REPRODUCED
    why = (f"rises with N: {'yes' if up_n else 'no'}, with s: {'yes' if up_s else 'no'} "
           f"(mean within-group Spearman rho >= {thr})")
    return Claim("C3", CLAIM_TEXT["C3"], PAPER["C3"], ours, "rises with N and s", text, verdict,
                 why)


def _c4(events: pd.DataFrame, pareto: Sequence[tuple[int, float]], edges: Sequence[int]
        ) -> Claim:
    labels = an.duration_bin_labels(edges)
    idx = pd.DataFrame(pareto, columns=["n_agents", "separation_m"])
    hist = an.duration_histogram(_in_pairs(events, pareto), edges=edges,
                                 by=("n_agents", "separation_m"), index=idx)
    with_events = hist[hist["total"] > 0]
    largest = an.first_bin_largest(hist, labels)
    share = float(largest.mean()) if len(with_events) else float("nan")
    rows = hist.to_dict("records")
    ours = {"share_one_second_largest": share, "configs": len(hist),
            "configs_with_los": len(with_events), "histogram": rows}
    text = (f"1 s bin largest in {int(largest.sum())} of {len(with_events)} Pareto "
            f"configurations with LOS" if len(with_events) else "no LOS event")
    if not len(with_events):
        return Claim("C4", CLAIM_TEXT["C4"], PAPER["C4"], ours, "all Pareto configurations",
                     text, NOT_COMPARABLE, "no LOS event in our Pareto configurations")
    verdict = (REPRODUCED if share == 1.0 else PARTLY if share >= RULES["c4_partly_share"]
               else NOT_REPRODUCED)
    longest = {lab: int(with_events[lab].sum()) for lab in labels}
    why = "events per bin over the Pareto runs: " + ", ".join(f"{k}: {v}"
                                                              for k, v in longest.items())
    return Claim("C4", CLAIM_TEXT["C4"], PAPER["C4"], ours, "all Pareto configurations", text,
                 verdict, why)


def _shares_claim(cid: str, shares: pd.DataFrame, state: str) -> Claim:
    paper = PAPER[cid]
    sub = shares[shares["state"] == state].set_index("action_class")
    n = int(sub["count"].sum()) if len(sub) else 0
    ours = {c: float(sub.loc[c, "share"]) if n else float("nan") for c in an.CLASS_NAMES}
    ours_d: dict[str, Any] = dict(ours)
    ours_d["agent_steps"] = n
    paper_text = ", ".join(f"{c} {100 * paper[c]:.0f} %" for c in an.CLASS_NAMES if paper[c] > 0)
    if n == 0:
        return Claim(cid, CLAIM_TEXT[cid], paper, ours_d, paper_text, "no agent-steps",
                     NOT_COMPARABLE, f"no {state} agent-steps in the recorded (Pareto) runs")
    diff_pp = {c: 100 * (ours[c] - paper[c]) for c in an.CLASS_NAMES}
    worst = max(abs(v) for v in diff_pp.values())
    top_paper = max(paper, key=lambda c: paper[c])
    top_ours = max(ours, key=lambda c: ours[c])
    if worst <= RULES["share_tol_pp"]:
        verdict = REPRODUCED
    elif worst <= RULES["share_partly_pp"] or top_paper == top_ours:
        verdict = PARTLY
    else:
        verdict = NOT_REPRODUCED
    ours_d["max_abs_diff_pp"] = worst
    ours_d["most_frequent"] = top_ours
    why = (f"max |difference| {worst:.1f} pp; most frequent class: ours {top_ours}, paper "
           f"{top_paper}; {n:,} {state} agent-steps")
    ours_text = ", ".join(f"{c} {100 * ours[c]:.1f} %" for c in an.CLASS_NAMES)
    return Claim(cid, CLAIM_TEXT[cid], paper, ours_d, paper_text, ours_text, verdict, why)


def _c7(steps: pd.DataFrame) -> Claim:
    if len(steps) == 0:
        return Claim("C7", CLAIM_TEXT["C7"], PAPER["C7"], {}, "turn > vertical", "no step records",
                     NOT_COMPARABLE, "no step records (steps table empty)")
    rr = an.risk_reduction(steps).set_index("action_class")
    turn, vert = rr.loc["turn"], rr.loc["vertical"]
    ours = {"turn_mean": float(turn["mean_reduction"]), "turn_n": int(turn["n"]),
            "vertical_mean": float(vert["mean_reduction"]), "vertical_n": int(vert["n"]),
            "by_class": rr.reset_index().to_dict("records")}
    text = (f"turn {_num(ours['turn_mean'], 4)} (n = {ours['turn_n']:,}), vertical "
            f"{_num(ours['vertical_mean'], 4)} (n = {ours['vertical_n']:,})")
    m = RULES["min_samples"]
    if ours["turn_n"] < m or ours["vertical_n"] < m:
        return Claim("C7", CLAIM_TEXT["C7"], PAPER["C7"], ours, "turn > vertical", text,
                     NOT_COMPARABLE, f"fewer than {m} at-risk agent-steps with a turn or a "
                     "vertical maneuver")
    better = ours["turn_mean"] > ours["vertical_mean"]
    return Claim("C7", CLAIM_TEXT["C7"], PAPER["C7"], ours, "turn > vertical", text,
                 REPRODUCED if better else NOT_REPRODUCED,
                 "mean risk - risk_next over agent-steps with observed risk > 0: turn "
                 + ("exceeds" if better else "does not exceed") + " vertical")


def _c8(ours_set: Sequence[tuple[int, float]]) -> Claim:
    paper_set = {(int(n), float(s)) for n, s in PAPER["C8"]}
    mine = {(int(n), float(s)) for n, s in ours_set}
    inter, union = paper_set & mine, paper_set | mine
    jac = len(inter) / len(union) if union else float("nan")
    if mine == paper_set:
        verdict = REPRODUCED
    elif jac >= RULES["jaccard_partly"]:
        verdict = PARTLY
    else:
        verdict = NOT_REPRODUCED
    return Claim("C8", CLAIM_TEXT["C8"], PAPER["C8"],
                 {"pareto_set": sorted(mine), "common": sorted(inter), "jaccard": jac},
                 _pairs_text(sorted(paper_set)), _pairs_text(sorted(mine)), verdict,
                 f"{len(inter)} in common, Jaccard overlap {jac:.2f}")


def _c9(stab_pareto: pd.DataFrame, cv_threshold: float) -> Claim:
    if len(stab_pareto) == 0:
        return Claim("C9", CLAIM_TEXT["C9"], PAPER["C9"], {}, "3.436-6.512 %, all stable",
                     "no Pareto configuration", NOT_COMPARABLE, "empty Pareto set")
    cv = stab_pareto["cv_abs"].to_numpy(float)
    stable = stab_pareto["stable"].to_numpy(bool)
    share = float(stable.mean())
    ours = {"cv_min": float(np.nanmin(cv)), "cv_max": float(np.nanmax(cv)),
            "stable_share": share, "configs": len(stab_pareto)}
    verdict = (REPRODUCED if share == 1.0 else PARTLY if share >= RULES["c9_partly_share"]
               else NOT_REPRODUCED)
    neg = int((stab_pareto["mean"] < 0).sum())
    why = (f"{int(stable.sum())} of {len(stab_pareto)} Pareto configurations have |CV| < "
           f"{cv_threshold:.0%}" + (f"; {neg} have a negative mean reward (|CV| = std/|mean|)"
                                    if neg else ""))
    return Claim("C9", CLAIM_TEXT["C9"], PAPER["C9"], ours, "3.436-6.512 %, all stable",
                 f"|CV| {_pct(ours['cv_min'])} - {_pct(ours['cv_max'])}", verdict, why)


def _c10(rewards: np.ndarray | None, cfg: Config) -> Claim:
    tc = cfg.train
    paper = PAPER["C10"]
    ptext = "MA -20,000 -> positive; 2.76 % < 3 %"
    if rewards is None:
        return Claim("C10", CLAIM_TEXT["C10"], paper, {}, ptext, "no training log",
                     NOT_COMPARABLE, "no training log was given to the report")
    r = np.asarray(rewards, dtype=float)
    if r.size < tc.convergence_window + tc.convergence_lag:
        return Claim("C10", CLAIM_TEXT["C10"], paper, {"episodes": int(r.size)}, ptext,
                     f"{r.size} episodes", NOT_COMPARABLE,
                     f"the log has {r.size} episodes, fewer than window + lag = "
                     f"{tc.convergence_window + tc.convergence_lag}")
    res = an.convergence_check(r, tc.convergence_window, tc.convergence_lag,
                               tc.convergence_tol)
    ours = res.to_dict()
    ours["episodes"] = int(r.size)
    rises = bool(res.ma_end > 0 and res.ma_end > res.ma_first)
    verdict = (REPRODUCED if res.converged and rises else PARTLY if res.converged or rises
               else NOT_REPRODUCED)
    why = (f"converged: {'yes' if res.converged else 'no'} (relative change "
           f"{res.rel_change:.2%} between episodes {res.episode_before:,} and "
           f"{res.episode_end:,}); final moving average positive and above the first: "
           f"{'yes' if rises else 'no'}")
    if r.size != paper["episodes"]:
        why += f"; the log has {r.size:,} episodes, the paper {paper['episodes']:,}"
    text = (f"MA {_num(res.ma_first, 1)} -> {_num(res.ma_end, 1)}; change "
            f"{_pct(res.rel_change, 2)}")
    return Claim("C10", CLAIM_TEXT["C10"], paper, ours, ptext, text, verdict, why)


def _c11(stab_all: pd.DataFrame, bound_per_agent_step: float, horizon: int,
         paper_means: dict[tuple[int, float], float]) -> Claim:
    rows = []
    for (n, s), pm in sorted(paper_means.items()):
        bound = bound_per_agent_step * n * horizon
        hit = stab_all[(stab_all["n_agents"] == n) & np.isclose(stab_all["separation_m"], s)]
        ours_mean = float(hit["mean"].iloc[0]) if len(hit) else float("nan")
        rows.append({"n_agents": n, "separation_m": s, "paper_mean": pm, "bound": bound,
                     "paper_exceeds_bound": bool(pm > bound), "ours_mean": ours_mean})
    exceed = [r for r in rows if r["paper_exceeds_bound"]]
    ours_vals = [r["ours_mean"] for r in rows if np.isfinite(r["ours_mean"])]
    ours = {"configs": rows, "ours_min": min(ours_vals) if ours_vals else float("nan"),
            "ours_max": max(ours_vals) if ours_vals else float("nan")}
    ptext = (f"{min(paper_means.values()):,.0f}-{max(paper_means.values()):,.0f}")
    otext = f"{_num(ours['ours_min'], 0)} - {_num(ours['ours_max'], 0)} (same configurations)"
    if exceed:
        return Claim("C11", CLAIM_TEXT["C11"], paper_means, ours, ptext, otext, NOT_COMPARABLE,
                     f"the paper's mean exceeds the reward bound {bound_per_agent_step:g} x N x "
                     f"T of X3 in {len(exceed)} of {len(rows)} configurations, so its reward "
                     "cannot be the stated one")
    ok = [abs(r["ours_mean"] - r["paper_mean"]) <= RULES["reward_rel_tol"] * abs(r["paper_mean"])
          for r in rows if np.isfinite(r["ours_mean"])]
    if not ok:
        return Claim("C11", CLAIM_TEXT["C11"], paper_means, ours, ptext, otext, NOT_COMPARABLE,
                     "the paper's configurations are not in our grid")
    share = float(np.mean(ok))
    verdict = (REPRODUCED if share == 1.0 else PARTLY if share >= RULES["c11_partly_share"]
               else NOT_REPRODUCED)
    return Claim("C11", CLAIM_TEXT["C11"], paper_means, ours, ptext, otext, verdict,
                 f"{sum(ok)} of {len(ok)} means within {RULES['reward_rel_tol']:.0%} of the "
                 "paper's")


def _c12(sc: pd.DataFrame) -> Claim:
    # "Corridor-boundary violations": out-of-corridor events plus invalid exits, which SPEC §11
    # counts with them (an invalid exit leaves the corridor other than through the exit face).
    sc = sc.assign(boundary_events=sc["out_of_corridor_events"] + sc["invalid_exits"])
    rho_n, rho_s = _trend(sc, "boundary_events")
    allr = _all_rows(sc)
    ours = {"rho_n": rho_n, "rho_s": rho_s,
            "out_of_corridor_events": int(allr["out_of_corridor_events"].sum()),
            "invalid_exits": int(allr["invalid_exits"].sum())}
    text = f"rho(N) = {_num(rho_n, 2)}, rho(s) = {_num(rho_s, 2)}"
    if not (np.isfinite(rho_n) or np.isfinite(rho_s)):
        return Claim("C12", CLAIM_TEXT["C12"], PAPER["C12"], ours, "N more than s", text,
                     NOT_COMPARABLE, "out-of-corridor events and invalid exits do not vary over "
                     "the grid")
    # no variation along one axis (NaN) counts as no trend along it
    rn = rho_n if np.isfinite(rho_n) else 0.0
    rs = rho_s if np.isfinite(rho_s) else 0.0
    stronger = rn > rs
    if stronger and rn >= RULES["trend_rho_min"]:
        verdict = REPRODUCED
    elif stronger:
        verdict = PARTLY
    else:
        verdict = NOT_REPRODUCED
    why = (f"N trend {'stronger' if stronger else 'not stronger'} than the s trend; "
           f"rises with N: {'yes' if rn >= RULES['trend_rho_min'] else 'no'}")
    return Claim("C12", CLAIM_TEXT["C12"], PAPER["C12"], ours, "N more than s", text, verdict,
                 why)


# --------------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------------
def _t5(stab_all: pd.DataFrame, cv_threshold: float) -> list[dict[str, Any]]:
    rows = []
    for (n, s), (pm, ps, pcv, pst) in sorted(PAPER_T5.items()):
        hit = stab_all[(stab_all["n_agents"] == n) & np.isclose(stab_all["separation_m"], s)]
        r = hit.iloc[0] if len(hit) else None
        rows.append({
            "n_agents": n, "separation_m": s, "paper_mean": pm, "paper_std": ps,
            "paper_cv": pcv / 100.0, "paper_stable": pst,
            "ours_mean": float(r["mean"]) if r is not None else float("nan"),
            "ours_std": float(r["std"]) if r is not None else float("nan"),
            "ours_cv": float(r["cv_abs"]) if r is not None else float("nan"),
            "ours_stable": bool(r["stable"]) if r is not None else None,
        })
    return rows


#: The columns of the policy rows of the report (:func:`policy_table`'s default).
POLICY_COLUMNS: tuple[str, ...] = (
    *an.RUN_KEYS, "episodes", "los_events_per_episode", "los_agent_step_share", "collisions",
    "collisions_per_episode", "collisions_per_1000_fh", "severity_mean", "zero_los_share",
    "out_of_corridor_per_episode", "valid_exit_share", "landing_share", "reward_mean",
    "flight_hours")


def policy_table(runs: Sequence[Any], dt: float,
                 columns: Sequence[str] | None = POLICY_COLUMNS) -> pd.DataFrame:
    """One row per evaluated grid (policy, surveillance) of ``runs``, over the whole grid.

    ``runs`` are evaluation results (anything with ``scenarios``, ``episodes`` and ``events``
    tables); rows keep the order in which the runs were given. Totals of the ``type == "all"``
    scenario rows, :func:`aamrepro.study.analysis.literature_metrics`, the mean episode reward and
    rates derived from them; ``columns`` selects (and orders) the columns, ``None`` keeps all.
    """
    runs = list(runs)
    sc = pd.concat([r.scenarios for r in runs], ignore_index=True)
    ep = pd.concat([r.episodes for r in runs], ignore_index=True)
    ev = pd.concat([r.events for r in runs], ignore_index=True)
    keys = list(an.RUN_KEYS)
    lit = an.literature_metrics(sc, ep, ev, dt=dt, by=an.RUN_KEYS)
    allr = _all_rows(sc)
    cols = ["episodes", "los_events", "los_agent_steps", "collisions", "out_of_corridor_events",
            "valid_exits", *an.ACTION_COUNT_COLUMNS]
    tot = allr.groupby(keys)[cols].sum().reset_index()
    # every agent-step that acted chose exactly one action: a column, so that it stays aligned
    # with its keys through the merges below
    tot["agent_steps"] = tot[list(an.ACTION_COUNT_COLUMNS)].sum(axis=1)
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
    out["landing_share"] = ((out["n_emergency_landing"] + out["n_controlled_landing"])
                            / out["agent_steps"])
    # keep the order in which the runs were given (the main run first)
    order = {k: i for i, k in enumerate(dict.fromkeys(
        (str(p), str(v)) for r in runs for p, v in
        r.scenarios[keys].drop_duplicates().itertuples(index=False)))}
    out = out.assign(_order=[order.get((str(p), str(v)), len(order))
                             for p, v in zip(out["policy"], out["surveillance"])])
    out = out.sort_values("_order", kind="stable").drop(columns="_order").reset_index(drop=True)
    return out if columns is None else out[list(columns)]


def _policy_table(runs: Sequence[Any], dt: float) -> list[dict[str, Any]]:
    """:func:`policy_table` as records (the report's ``policies`` rows)."""
    return policy_table(runs, dt).to_dict("records")


def _degradation(policies: list[dict[str, Any]], policy: str) -> dict[str, Any] | None:
    by = {(r["policy"], r["surveillance"]): r for r in policies}
    paper, ideal = by.get((policy, "paper")), by.get((policy, "ideal"))
    if paper is None or ideal is None:
        return None
    out: dict[str, Any] = {"policy": policy}
    for k in ("los_events_per_episode", "collisions_per_episode", "los_agent_step_share",
              "severity_mean", "zero_los_share", "reward_mean", "out_of_corridor_per_episode"):
        a, b = float(paper[k]), float(ideal[k])
        out[k] = {"paper": a, "ideal": b, "cost": a - b,
                  "relative": (a - b) / abs(b) if b not in (0.0,) and np.isfinite(b)
                  else float("nan")}
    return out


def _reward_bound(cfg: Config, primary: Any) -> dict[str, Any]:
    from aamrepro.sim.reward import max_step_reward

    bound = float(max_step_reward(cfg.env.reward))
    t = cfg.env.horizon
    ep = primary.episodes
    per_agent_step = ep["reward"] / (ep["n_agents"] * t)
    steps = primary.steps
    return {
        "per_agent_step_bound": bound,
        "horizon": t,
        "episode_bound_4_agents": bound * 4 * t,
        "paper_mean_4_agents": PAPER_T5[(4, 175.0)][0],
        "ours_max_episode_reward_per_agent_step": float(per_agent_step.max())
        if len(ep) else float("nan"),
        "ours_max_step_reward": float(steps["reward"].max()) if len(steps) else float("nan"),
        "ours_mean_episode_reward": float(ep["reward"].mean()) if len(ep) else float("nan"),
        "ours_min_episode_reward": float(ep["reward"].min()) if len(ep) else float("nan"),
    }


# --------------------------------------------------------------------------------------------
# Build, render, write
# --------------------------------------------------------------------------------------------
@dataclass
class Ablation:
    """One ablation run for the report: its evaluation tables (an
    :class:`aamrepro.study.evaluate.EvalResult`), its config, its training rewards (claim C10)."""

    name: str
    tables: Any
    cfg: Config | None = None
    training_rewards: np.ndarray | Sequence[float] | None = None
    title: str | None = None


#: Section titles of the known ablations ("Ablation: <title>"); others use their name.
ABLATION_TITLES: dict[str, str] = {"no_landing": "landing actions not allowed"}

#: The metrics of the primary-vs-ablation comparison (keys of :func:`_policy_table` rows):
#: (key, label, digits, percent?).
COMPARE_METRICS: list[tuple[str, str, int, bool]] = [
    ("landing_share", "landing share of all actions", 2, True),
    ("los_events_per_episode", "LOS events per episode", 2, False),
    ("collisions_per_episode", "collision events per episode", 4, False),
    ("los_agent_step_share", "LOS agent-step share", 1, True),
    ("out_of_corridor_per_episode", "out-of-corridor events per episode", 2, False),
    ("valid_exit_share", "valid exits (share of aircraft)", 1, True),
    ("reward_mean", "mean episode reward", 1, False),
]


def _evaluate_claims(tables: Any, cfg: Config, rewards: np.ndarray | None,
                     paper_means: dict[tuple[int, float], float] | None) -> dict[str, Any]:
    """Claims C1-C12 of one run and what they are computed from."""
    ac = cfg.analysis
    sc = tables.scenarios
    sc_all = _all_rows(sc)
    scores = an.pareto_scores(sc, ac.collision_weight)
    ours_pareto = an.pareto_set(scores)
    stab_all = an.stability_table(tables.episodes, by=("n_agents", "separation_m"),
                                  cv_threshold=ac.cv_threshold)
    stab_pareto = _in_pairs(stab_all, ours_pareto)
    steps = _in_pairs(tables.steps, ours_pareto)
    shares = an.action_shares(steps) if len(steps) else pd.DataFrame(
        {"state": [], "action_class": [], "count": [], "share": []})
    reward_bound = _reward_bound(cfg, tables)
    claims = [
        _c1(sc_all), _c2(sc_all), _c3(sc), _c4(tables.events, ours_pareto, ac.duration_bins),
        _shares_claim("C5", shares, "SAFE"), _shares_claim("C6", shares, "LOS"), _c7(steps),
        _c8(ours_pareto), _c9(stab_pareto, ac.cv_threshold), _c10(rewards, cfg),
        _c11(stab_all, reward_bound["per_agent_step_bound"], cfg.env.horizon,
             paper_means if paper_means is not None else PAPER["C11"]),
        _c12(sc),
    ]
    counts: dict[str, int] = {}
    for c in claims:
        counts[c.verdict] = counts.get(c.verdict, 0) + 1
    meta = tables.meta if isinstance(getattr(tables, "meta", None), dict) else {}
    run = {"policy": str(sc["policy"].iloc[0]) if len(sc) else "?",
           "surveillance": str(sc["surveillance"].iloc[0]) if len(sc) else "?",
           "scenarios": int(len(sc_all)), "episodes": int(sc_all["episodes"].sum()),
           "episodes_per_scenario": int(sc_all["episodes"].max()) if len(sc_all) else 0,
           "horizon": cfg.env.horizon, "seed": meta.get("evaluate", {}).get("seed"),
           "cv_threshold": ac.cv_threshold,
           "pareto_set": ours_pareto,
           "training_episodes": None if rewards is None else int(rewards.size)}
    return {"claims": claims, "counts": counts, "run": run, "steps": steps,
            "stab_all": stab_all, "stab_pareto": stab_pareto, "reward_bound": reward_bound}


def _config_changes(base: Config, other: Config) -> list[dict[str, Any]]:
    """The config fields (dotted names) whose value differs between ``base`` and ``other``."""
    def flat(d: dict[str, Any], pre: str = "") -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in d.items():
            if isinstance(v, dict):
                out.update(flat(v, f"{pre}{k}."))
            else:
                out[pre + k] = v
        return out

    a, b = flat(_jsonable(base.to_dict())), flat(_jsonable(other.to_dict()))
    return [{"field": k, "primary": a.get(k), "ablation": b.get(k)}
            for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]


def _label_run(tables: Any, policy: str) -> Any:
    """``tables`` with its ``policy`` column set to ``policy`` (for the comparison table)."""
    from types import SimpleNamespace

    def relabel(df: pd.DataFrame) -> pd.DataFrame:
        return df.assign(policy=policy) if "policy" in df.columns else df

    return SimpleNamespace(scenarios=relabel(tables.scenarios),
                           episodes=relabel(tables.episodes), events=relabel(tables.events),
                           steps=relabel(tables.steps), meta=getattr(tables, "meta", {}))


def _compare_text(name: str, primary: dict[str, Any], ablation: dict[str, Any],
                  primary_claims: Sequence[Claim], ablation_claims: Sequence[Claim]) -> str:
    """The one-paragraph summary of the primary-vs-ablation difference (all computed)."""
    def fmt(key: str, digits: int, pct: bool) -> tuple[str, str]:
        a, b = primary.get(key), ablation.get(key)
        f = (lambda x: _pct(x, digits)) if pct else (lambda x: _num(x, digits))
        return f(a), f(b)

    parts = []
    for key, label, digits, pct in COMPARE_METRICS:
        a, b = fmt(key, digits, pct)
        parts.append(f"{label} from {a} to {b}")
    changed = [(p, q) for p, q in zip(primary_claims, ablation_claims) if p.verdict != q.verdict]
    text = (f"Against the primary run, the ablation `{name}` changes the "
            + ", ".join(parts[:-1]) + f", and the {parts[-1]} (whole grid). ")
    if changed:
        text += ("Verdicts that differ: " + "; ".join(
            f"{p.id} {p.verdict} -> {q.verdict}" for p, q in changed)
            + f"; the other {len(primary_claims) - len(changed)} claims keep their verdict.")
    else:
        text += "Every claim keeps its verdict."
    return text


def build_report(primary: Any, cfg: Config | None = None, *, others: Sequence[Any] = (),
                 training_rewards: np.ndarray | Sequence[float] | None = None,
                 deviations_md: str | None = None,
                 paper_means: dict[tuple[int, float], float] | None = None,
                 ablations: Sequence[Ablation] = ()) -> dict[str, Any]:
    """The report as a JSON-able dict (see the module docstring).

    ``primary`` is the :class:`aamrepro.study.evaluate.EvalResult` of the main run (the claims are
    about it: the trained DQNs under ``paper`` surveillance, SPEC's defaults); ``others`` are
    further runs (baselines, the DQNs under ``ideal``) for the comparison table;
    ``training_rewards`` the per-episode total training reward (claim C10); ``paper_means``
    overrides the paper's T5 means for claim C11 (tests). Each of ``ablations`` gets the same
    claims C1-C12 computed from its own tables (with its own config), its T5 beside the
    paper's, and a computed comparison with the primary run (key ``ablations``).
    """
    cfg = cfg if cfg is not None else Config()
    ac = cfg.analysis
    rewards = None if training_rewards is None else np.asarray(training_rewards, dtype=float)
    main = _evaluate_claims(primary, cfg, rewards, paper_means)
    claims, counts, steps = main["claims"], main["counts"], main["steps"]
    stab_all, stab_pareto = main["stab_all"], main["stab_pareto"]
    pol_name = main["run"]["policy"]
    runs = [primary, *others]
    policies = _policy_table(runs, cfg.env.dynamics.dt_s)
    action_use = None
    if len(steps):
        from aamrepro.sim.actions import ACTION_NAMES, PAPER_NUMBER

        st = steps.assign(state=np.where(steps["los"].to_numpy(bool), "LOS", "SAFE"))
        cnt = st.groupby(["action", "state"]).size().unstack(fill_value=0)
        action_use = [{"index": a, "paper_number": int(PAPER_NUMBER[a]),
                       "name": ACTION_NAMES[a],
                       "SAFE": int(cnt.loc[a, "SAFE"]) if a in cnt.index and "SAFE" in cnt
                       else 0,
                       "LOS": int(cnt.loc[a, "LOS"]) if a in cnt.index and "LOS" in cnt
                       else 0} for a in range(len(ACTION_NAMES))]
    caveats = []
    c2 = next(c for c in claims if c.id == "C2")
    if np.isfinite(c2.ours["share"]) and c2.ours["share"] > RULES["landing_caveat_share"]:
        caveats.append(
            f"{c2.ours['share']:.1%} of the main run's actions are landings, which end flights "
            "early: few collisions, short LOS events and low out-of-corridor counts then say "
            "little about conflict resolution (C1, C4, C12 must be read with C2)."
            + (" The ablation `no_landing` below shows the result with the landing actions "
               "not allowed." if any(a.name == "no_landing" for a in ablations) else ""))

    primary_row = policies[0]  # the primary run's row (runs keep their order)
    abl_out: dict[str, Any] = {}
    for ab in ablations:
        acfg = ab.cfg if ab.cfg is not None else cfg
        arew = None if ab.training_rewards is None else np.asarray(ab.training_rewards, float)
        res = _evaluate_claims(ab.tables, acfg, arew, paper_means)
        row = _policy_table([ab.tables], acfg.env.dynamics.dt_s)[0]
        # the ablation's row in the comparison table, under a name of its own
        key = (res["run"]["policy"], res["run"]["surveillance"])
        if key in {(p["policy"], p["surveillance"]) for p in policies}:
            label = f"{res['run']['policy']}_{ab.name}"
            policies += _policy_table([_label_run(ab.tables, label)], acfg.env.dynamics.dt_s)
        else:
            policies.append(row)
        comparison = {k: {"primary": primary_row.get(k), "ablation": row.get(k),
                          "difference": (float(row[k]) - float(primary_row[k]))
                          if row.get(k) is not None and primary_row.get(k) is not None
                          else None}
                      for k, *_ in COMPARE_METRICS}
        abl_out[ab.name] = {
            "name": ab.name,
            "title": ab.title or ABLATION_TITLES.get(ab.name, ab.name),
            "config_changes": _config_changes(cfg, acfg),
            "run": res["run"],
            "verdict_counts": res["counts"],
            "claims": [c.to_dict() for c in res["claims"]],
            "t5_paper_configs": _t5(res["stab_all"], acfg.analysis.cv_threshold),
            "t5_our_pareto": res["stab_pareto"].to_dict("records"),
            "comparison": comparison,
            "changed_verdicts": [{"id": p.id, "primary": p.verdict, "ablation": q.verdict}
                                 for p, q in zip(claims, res["claims"])
                                 if p.verdict != q.verdict],
            "summary": _compare_text(ab.name, primary_row, row, claims, res["claims"]),
        }

    report = {
        "title": "Replication report",
        "caveats": caveats,
        "run": main["run"],
        "verdict_counts": counts,
        "claims": [c.to_dict() for c in claims],
        "t5_paper_configs": _t5(stab_all, ac.cv_threshold),
        "t5_our_pareto": stab_pareto.to_dict("records"),
        "policies": policies,
        "degradation": _degradation(policies, pol_name),
        "reward_bound": main["reward_bound"],
        "action_use": action_use,
        "ablations": abl_out,
        "rules": dict(RULES),
        "rule_text": [t.format(**RULES) for t in RULE_TEXT],
        "deviations_md": deviations_md,
    }
    return _jsonable(report)


def _md_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    def cell(x: Any) -> str:
        return str(x).replace("|", "\\|").replace("\n", " ")

    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(cell(x) for x in r) + " |" for r in rows]
    return out


def _verdict_line(counts: dict[str, int]) -> str:
    return "Verdicts: " + ", ".join(f"{v} {counts.get(v, 0)}" for v in
                                    (REPRODUCED, PARTLY, NOT_REPRODUCED, NOT_COMPARABLE)) + "."


def _run_line(run: dict[str, Any]) -> str:
    return (f"policy `{run['policy']}`, surveillance `{run['surveillance']}`, "
            f"{run['scenarios']} scenarios x {run['episodes_per_scenario']} episodes x "
            f"{run['horizon']} steps ({run['episodes']:,} episodes), evaluation seed "
            f"{run['seed']}; training log: "
            + (f"{run['training_episodes']:,} episodes." if run["training_episodes"]
               else "not given."))


def _claims_md(claims: Sequence[dict[str, Any]]) -> list[str]:
    return _md_table(["id", "claim", "paper", "ours", "verdict", "why"],
                     [(c["id"], c["claim"], c["paper_text"], c["ours_text"],
                       f"**{c['verdict']}**", c["why"]) for c in claims])


def _t5_md(t5_paper: Sequence[dict[str, Any]], t5_ours: Sequence[dict[str, Any]],
           pareto: Sequence[Sequence[Any]]) -> list[str]:
    L = _md_table(["N", "s (m)", "paper mean", "paper std", "paper CV", "paper stable",
                   "our mean", "our std", "our CV", "our stable"],
                  [(r["n_agents"], _num(r["separation_m"], 0), _num(r["paper_mean"]),
                    _num(r["paper_std"]), _pct(r["paper_cv"], 3), _num(r["paper_stable"]),
                    _num(r["ours_mean"]), _num(r["ours_std"]), _pct(r["ours_cv"], 3),
                    _num(r["ours_stable"])) for r in t5_paper])
    L += ["", f"Our Pareto set ({_pairs_text([tuple(p) for p in pareto])}):", ""]
    L += _md_table(["N", "s (m)", "mean", "std", "CV", "stable"],
                   [(r["n_agents"], _num(r["separation_m"], 0), _num(r["mean"]), _num(r["std"]),
                     _pct(r["cv_abs"], 3), _num(r["stable"])) for r in t5_ours])
    return L


def _changes_text(changes: Sequence[dict[str, Any]]) -> str:
    def val(v: Any) -> str:
        if isinstance(v, list) and len(v) > 4 and v == list(range(v[0], v[0] + len(v))):
            return f"{v[0]}..{v[-1]}"
        return json.dumps(v) if isinstance(v, (list, dict)) else str(v)

    if not changes:
        return "no config change"
    return "; ".join(f"`{c['field']}` = {val(c['ablation'])} (primary: {val(c['primary'])})"
                     for c in changes)


def _ablation_md(ab: dict[str, Any]) -> list[str]:
    L = [f"## Ablation: {ab['title']}", "",
         f"Ablation `{ab['name']}`, the same pipeline with these departures from the primary "
         f"run: {_changes_text(ab['config_changes'])}. Run: {_run_line(ab['run'])}", "",
         _verdict_line(ab["verdict_counts"]), ""]
    L += [f"### Claims C1-C12: ablation `{ab['name']}`", ""]
    L += _claims_md(ab["claims"]) + [""]
    L += [f"### T5: testing-reward stability, ablation `{ab['name']}`", ""]
    L += _t5_md(ab["t5_paper_configs"], ab["t5_our_pareto"], ab["run"]["pareto_set"]) + [""]
    L += ["### Primary run against the ablation (whole grid)", ""]
    rows = []
    for key, label, digits, pct in COMPARE_METRICS:
        v = ab["comparison"][key]
        f = (lambda x, d=digits: _pct(x, d)) if pct else (lambda x, d=digits: _num(x, d))
        diff = v["difference"]
        rows.append((label, f(v["primary"]), f(v["ablation"]),
                     ("n/a" if diff is None else
                      (f"{100 * diff:+.{digits}f} pp" if pct else f"{diff:+,.{digits}f}"))))
    L += _md_table(["metric", "primary", f"ablation `{ab['name']}`", "ablation - primary"],
                   rows)
    L += ["", ab["summary"], ""]
    return L


def render_markdown(report: dict[str, Any]) -> str:
    """``docs/replication_report.md`` from :func:`build_report`'s dict."""
    run = report["run"]
    ablations = list((report.get("ablations") or {}).values())
    L: list[str] = [f"# {report['title']}", ""]
    L += ["Generated by `aamrepro.study.report` from the evaluation tables; every number and verdict "
          "below is computed from them (the paper's values are quoted constants). Re-running "
          "the pipeline regenerates this file.", ""]
    if ablations:
        L += ["## Summary: the primary result (SPEC), then the ablation"
              + ("s" if len(ablations) > 1 else ""), ""]
    L += [("**Primary result** (SPEC's defaults). " if ablations else "")
          + f"Main run: {_run_line(run)}", "", _verdict_line(report["verdict_counts"]), ""]
    if report.get("caveats"):
        L += [f"**Caveat:** {c}" for c in report["caveats"]] + [""]
    for ab in ablations:
        L += [f"**Ablation `{ab['name']}`: {ab['title']}** "
              f"({_changes_text(ab['config_changes'])}). "
              + _verdict_line(ab["verdict_counts"]), "", ab["summary"], ""]

    L += ["## Claims C1-C12 (SPEC §16)" + (": primary run" if ablations else ""), ""]
    L += _claims_md(report["claims"])
    L += [""]

    L += ["## T5: testing-reward stability", "",
          "The paper's six configurations (tab:testing_reward_stability) beside ours on the "
          "same configurations. CV = sample std (ddof = 1) / |mean| of the "
          f"{run['episodes_per_scenario']} episode rewards; stable if < "
          f"{100 * run['cv_threshold']:g} %.", ""]
    L += _t5_md(report["t5_paper_configs"], report["t5_our_pareto"], run["pareto_set"])
    L += [""]

    L += ["## DQN against baselines (whole grid)", "",
          "Same grid, same seeds, same degraded observations (baselines: maintain-only, uniform "
          "random over the 14 actions, geometric CPA/MVP resolver); `dqn` under `ideal` "
          "surveillance shows what the degradation costs. Literature metrics: LOS severity = "
          "mean 1 - d_min/D_min per LOS event; zero-LOS share = episodes without LOS; collisions "
          "per 1,000 flight hours (active agent-steps x dt).", ""]
    L += _md_table(["policy", "surveillance", "LOS events / ep", "LOS agent-step share",
                    "collisions", "collisions / 1000 FH", "LOS severity", "zero-LOS episodes",
                    "out-of-corridor / ep", "valid exits", "landing share", "mean reward"],
                   [(p["policy"], p["surveillance"], _num(p["los_events_per_episode"], 2),
                     _pct(p["los_agent_step_share"]), _num(p["collisions"]),
                     _num(p["collisions_per_1000_fh"], 1), _num(p["severity_mean"], 3),
                     _pct(p["zero_los_share"]), _num(p["out_of_corridor_per_episode"], 2),
                     _pct(p["valid_exit_share"]), _pct(p["landing_share"], 2),
                     _num(p["reward_mean"], 1)) for p in report["policies"]])
    deg = report["degradation"]
    L += [""]
    if deg is not None:
        L += [f"What degraded surveillance costs `{deg['policy']}` (paper preset minus ideal):",
              ""]
        L += _md_table(["metric", "paper", "ideal", "cost", "relative"],
                       [(k, _num(v["paper"], 4), _num(v["ideal"], 4), _num(v["cost"], 4),
                         _pct(v["relative"])) for k, v in deg.items() if isinstance(v, dict)])
    else:
        L += ["(No run of the main policy under the `ideal` preset was given: the cost of "
              "degradation is not reported.)"]
    L += [""]

    rb = report["reward_bound"]
    L += ["## Reward bound (SPEC X3)", "",
          f"With the stated reward (eq:expanded_reward) an agent earns at most "
          f"{rb['per_agent_step_bound']:g} per step (1.5 alpha + 0.2 with alpha <= 1), so a "
          f"4-agent, {rb['horizon']}-step episode cannot exceed "
          f"{_num(rb['episode_bound_4_agents'], 0)}; the "
          f"paper reports a mean of {_num(rb['paper_mean_4_agents'])} for 4 agents (T5). "
          f"Ours: largest single-step reward in the step records "
          f"{_num(rb['ours_max_step_reward'])}, largest episode reward per agent-step "
          f"{_num(rb['ours_max_episode_reward_per_agent_step'])}, mean episode reward "
          f"{_num(rb['ours_mean_episode_reward'], 1)} (minimum "
          f"{_num(rb['ours_min_episode_reward'], 1)}). Nothing is rescaled to match the "
          "paper.", ""]
    L += ["## Other inconsistencies of the paper (SPEC §17)", "",
          "- X1/X5: 14 actions in the table, {0..13} in the equation, six outputs in the DQN "
          "section -> 14 network outputs.",
          "- X2: the table numbers actions 1-14, the code 0-13; the action-use table below "
          "shows both.",
          "- X4: the text names five Pareto configurations, the table six -> C8 compares with "
          "the table's six.",
          "- X6: the climb and descent powers add P_hover to a term that already equals the "
          "ideal induced power at zero vertical speed (about twice the hover power at V = 0; "
          "descent costs as much as climb); implemented as written.", ""]
    if report.get("action_use"):
        L += ["Action use in the Pareto runs (agent-steps):", ""]
        L += _md_table(["code index", "paper number", "action", "SAFE", "LOS"],
                       [(a["index"], a["paper_number"], a["name"], _num(a["SAFE"]),
                         _num(a["LOS"])) for a in report["action_use"]])
        L += [""]
    for ab in ablations:
        L += _ablation_md(ab)
    L += ["## Verdict rules", ""] + [f"- {t}" for t in report["rule_text"]] + [""]
    L += ["## Deviations (docs/deviations.md)", ""]
    dev = report.get("deviations_md")
    if dev:
        for line in dev.splitlines():
            L.append("#" + line if line.startswith("#") else line)  # nest its headings
    else:
        L.append("(docs/deviations.md was not found.)")
    return "\n".join(L).rstrip() + "\n"


def write_report(report: dict[str, Any], md_path: str | Path, json_path: str | Path) -> None:
    """Write the Markdown and the JSON report, each atomically."""
    atomic_write_text(Path(md_path), render_markdown(report))
    atomic_write_text(Path(json_path), json.dumps(report, indent=2, sort_keys=False) + "\n")


#: not "episodes.*": that name is the evaluation table (aamrepro.study.evaluate), not a training log
_LOG_NAMES = ("log.parquet", "train_log.parquet", "log.csv", "train_log.csv")
_REWARD_COLUMNS = ("reward", "total_reward", "episode_reward", "reward_total")


def load_training_rewards(train_dir: str | Path | None) -> np.ndarray | None:
    """The per-episode total training reward from the log that :mod:`aamrepro.learn.train` writes.

    Looks for a log file (:data:`_LOG_NAMES`) with a reward column (:data:`_REWARD_COLUMNS`),
    ordered by its ``episode`` column when there is one. None if there is none.
    """
    if train_dir is None:
        return None
    d = Path(train_dir)
    for name in _LOG_NAMES:
        p = d / name
        if not p.is_file():
            continue
        df = pd.read_parquet(p) if p.suffix == ".parquet" else pd.read_csv(p)
        if "episode" in df.columns:
            df = df.sort_values("episode")
        for col in _REWARD_COLUMNS:
            if col in df.columns:
                return df[col].to_numpy(float)
    return None


def make_report(eval_dir: str | Path, cfg: Config | None = None, *,
                other_dirs: Sequence[str | Path] = (), train_dir: str | Path | None = None,
                deviations_path: str | Path | None = "docs/deviations.md",
                md_path: str | Path = "docs/replication_report.md",
                json_path: str | Path = "docs/replication_report.json",
                ablations: Sequence[dict[str, Any]] = ()) -> dict[str, Any]:
    """Load the tables written by :func:`aamrepro.study.evaluate.evaluate` and write the report.

    ``ablations``: one mapping per ablation with ``name``, ``eval_dir`` (its evaluation
    tables), optionally ``train_dir`` (its training log, claim C10), ``cfg`` (its
    :class:`Config`; default ``cfg``) and ``title``.
    """
    from aamrepro.study.evaluate import load_tables

    primary = load_tables(eval_dir)
    if len(primary.scenarios) == 0:
        raise FileNotFoundError(f"{eval_dir} holds no evaluation tables (scenarios.parquet)")
    others = [load_tables(d) for d in other_dirs]
    abl = []
    for a in ablations:
        try:
            tables = load_tables(a["eval_dir"])
        except FileNotFoundError as exc:
            raise FileNotFoundError(f"ablation {a['name']}: {exc}") from None
        if len(tables.scenarios) == 0:
            raise FileNotFoundError(f"ablation {a['name']}: {a['eval_dir']} holds no "
                                    "evaluation tables (scenarios.parquet)")
        abl.append(Ablation(name=str(a["name"]), tables=tables, cfg=a.get("cfg"),
                            training_rewards=load_training_rewards(a.get("train_dir")),
                            title=a.get("title")))
    dev = None
    if deviations_path is not None and Path(deviations_path).is_file():
        dev = Path(deviations_path).read_text()
    report = build_report(primary, cfg, others=others,
                          training_rewards=load_training_rewards(train_dir), deviations_md=dev,
                          ablations=abl)
    write_report(report, md_path, json_path)
    return report
