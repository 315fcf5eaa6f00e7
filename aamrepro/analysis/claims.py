"""The paper's claims C1-C12 and their verdict rules (model §16), apart from any rendering.

Each claim is a function of one seed's tables (an :class:`aamrepro.evaluation.tables.EvalResult`
of the trained DQNs under ``paper`` surveillance, the training log of that seed and the
study's :class:`~aamrepro.config.Config`) that returns a :class:`Claim`: the paper's value
(quoted constants of :mod:`aamrepro.analysis.paper`), ours, and a verdict - ``reproduced``,
``partly reproduced``, ``not reproduced`` or ``not comparable`` - with the reason. Every
"ours" and every verdict is computed by the rules in :data:`RULES` / :data:`RULE_TEXT`;
nothing is typed in. :func:`evaluate_claims` computes all twelve for one seed.

Over the training seeds of a study (model §18), :func:`claims_over_seeds` gives, per claim,
the verdict of every seed, "reproduced in k of n seeds", and each claim metric
(:data:`CLAIM_METRICS`) per seed with its mean and 95 % confidence interval
(:func:`aamrepro.analysis.stats.mean_ci`).

Markdown and JSON are :mod:`aamrepro.presentation.report`'s business.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from aamrepro.analysis import metrics as an
from aamrepro.analysis.paper import PAPER, PAPER_STABLE_CV, PAPER_T5
from aamrepro.analysis.stats import ci_summary
from aamrepro.analysis.text import num_text, pairs_text, pct_text, shares_text
from aamrepro.config import Config
from aamrepro.convergence import convergence_check
from aamrepro.sim.actions import CLASS_NAMES
from aamrepro.sim.rollout import ACTION_COUNT_COLUMNS

__all__ = [
    "Metric",
    "REPRODUCED",
    "PARTLY",
    "NOT_REPRODUCED",
    "NOT_COMPARABLE",
    "VERDICTS",
    "CLAIM_IDS",
    "CLAIM_TEXT",
    "CLAIM_SHORT",
    "CLAIM_METRICS",
    "RULES",
    "RULE_TEXT",
    "Claim",
    "evaluate_claims",
    "claims_over_seeds",
    "aggregate_verdict",
    "t5_rows",
    "reward_bound",
    "secondary_readings",
]

REPRODUCED = "reproduced"
PARTLY = "partly reproduced"
NOT_REPRODUCED = "not reproduced"
NOT_COMPARABLE = "not comparable"

# --------------------------------------------------------------------------------------------
# The claims (the paper's values are in aamrepro.analysis.paper, quoted from the paper: §Results,
# tab:testing_reward_stability, §Conclusion; model §16)
# --------------------------------------------------------------------------------------------
def _claim_text(p: Mapping[str, Any]) -> dict[str, str]:
    """The claims C1-C12 as one line each, with the paper's numbers of ``p`` (PAPER)."""
    (n1, s1), = p["C1"]["where"]
    ones = "One collision" if p["C1"]["collisions"] == 1 else f"{p['C1']['collisions']} collisions"
    c9, c10, c11 = p["C9"], p["C10"], p["C11"].values()
    return {
        "C1": f"{ones} in the whole grid ({n1} agents, {s1:g} m)",
        "C2": "No landing action is ever chosen",
        "C3": "LOS events rise with N and with s",
        "C4": "The 1 s duration bin is the largest in every Pareto configuration",
        "C5": f"SAFE action shares: {shares_text(p['C5'])}",
        "C6": f"LOS action shares: {shares_text(p['C6'])}",
        "C7": "Turning reduces the LOS risk slightly more than a vertical maneuver",
        "C8": "Pareto set " + ", ".join(f"({n},{s:g})" for n, s in p["C8"]),
        "C9": f"Test-reward CVs {100 * c9['cv_min']:.1f}-{100 * c9['cv_max']:.1f} %, all < "
              f"{100 * PAPER_STABLE_CV:.0f} %",
        "C10": f"Training moving average from about {c10['ma_start']:,.0f} to a stable positive "
               f"range; final relative change {100 * c10['rel_change']:.2f} % < "
               f"{100 * c10['tol']:.0f} %",
        "C11": f"Mean test rewards {min(c11):.0f}-{max(c11):.0f} (see X3)",
        "C12": "Out-of-corridor events (boundary violations) grow with N more than with s",
    }


CLAIM_TEXT: dict[str, str] = _claim_text(PAPER)
#: A few words per claim, for the claims x studies matrix that must fit on one screen
#: (issue 21 item 6); the full text is :data:`CLAIM_TEXT`.
CLAIM_SHORT: dict[str, str] = {
    "C1": "~1 collision in the grid", "C2": "no landings", "C3": "LOS rises with N and s",
    "C4": "1 s LOS bin largest", "C5": "SAFE action shares", "C6": "LOS action shares",
    "C7": "turn beats vertical", "C8": "Pareto set", "C9": "test reward stable",
    "C10": "training converges", "C11": "mean test rewards", "C12": "out-of-corridor grows with N",
}
#: C9's paper value as the claims table shows it
_C9_PAPER = (f"{100 * PAPER['C9']['cv_min']:.3f}-{100 * PAPER['C9']['cv_max']:.3f} %, "
             "all stable")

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
    "landing_caveat_share": 0.01,  # share of the aircraft that land, above which a caveat is
    # shown (D90: keyed to aircraft, not to actions)
    "goal_landed_share": 0.01,  # the goal of issue 19: at most this share of aircraft land
    "secondary_scope": "LOS-bearing scenarios",  # C4/C6 secondary reading (D91)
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
    "C12: boundary violations = out-of-corridor events + invalid exits (model §11 counts them "
    "together); reproduced if they rise with N (rho >= {trend_rho_min}) and more strongly than "
    "with s; partly if the N trend is the stronger but below the threshold.",
    "Secondary reading of C4 and C6 (declared before it was computed, D91): the same "
    "rules over the {secondary_scope} of the whole grid (every (N, s) with at least one LOS "
    "event; C6 on the per-scenario counts of actions chosen in LOS) instead of our Pareto "
    "configurations; shown beside the primary verdict, never replacing it.",
    "Goal (issue 19, with D90's landing check): at most {goal_landed_share:.0%} of a "
    "learned policy's aircraft land (mean over seeds); a landing is no resolution.",
    "Caveat: shown where more than {landing_caveat_share:.0%} of a policy's aircraft land "
    "(per aircraft, not per action: one landing action ends a flight).",
]


@dataclass
class Claim:
    """One claim of model §16 with the paper's value, ours and the verdict."""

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
def _all_rows(scenarios: pd.DataFrame) -> pd.DataFrame:
    return scenarios[scenarios["type"] == "all"] if "type" in scenarios.columns else scenarios


def _in_pairs(df: pd.DataFrame, pairs: Sequence[tuple[int, float]]) -> pd.DataFrame:
    want = {(int(n), float(s)) for n, s in pairs}
    mask = [(int(n), float(s)) in want for n, s in zip(df["n_agents"], df["separation_m"])]
    return df[np.asarray(mask, dtype=bool)] if len(df) else df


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
                 f"{PAPER['C1']['collisions']} collision, at "
                 + ", ".join(f"({n}, {s:g})" for n, s in PAPER["C1"]["where"]),
                 f"{total} collision event(s)" + (f" in {len(where)} scenario(s): "
                                                  f"{pairs_text(where[:8])}"
                                                  + (" ..." if len(where) > 8 else "")
                                                  if where else ""), verdict, why)


def _c2(sc_all: pd.DataFrame) -> Claim:
    landing = int(sc_all["n_emergency_landing"].sum() + sc_all["n_controlled_landing"].sum())
    actions = int(sc_all[list(ACTION_COUNT_COLUMNS)].to_numpy().sum())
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
                 "0 landing actions", f"{landing:,} landing actions ({pct_text(share, 2)})",
                 verdict, why)


def _trend(sc: pd.DataFrame, column: str) -> tuple[float, float]:
    rho_n = an.within_group_spearman(sc, column, along="n_agents", within="separation_m")
    rho_s = an.within_group_spearman(sc, column, along="separation_m", within="n_agents")
    return rho_n, rho_s


def _c3(sc: pd.DataFrame) -> Claim:
    rho_n, rho_s = _trend(sc, "los_events")
    thr = RULES["trend_rho_min"]
    ours = {"rho_n": rho_n, "rho_s": rho_s}
    text = f"rho(N) = {num_text(rho_n, 2)}, rho(s) = {num_text(rho_s, 2)}"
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
    ours = {c: float(sub.loc[c, "share"]) if n else float("nan") for c in CLASS_NAMES}
    ours_d: dict[str, Any] = dict(ours)
    ours_d["agent_steps"] = n
    paper_text = ", ".join(f"{c} {100 * paper[c]:.0f} %" for c in CLASS_NAMES if paper[c] > 0)
    if n == 0:
        return Claim(cid, CLAIM_TEXT[cid], paper, ours_d, paper_text, "no agent-steps",
                     NOT_COMPARABLE, f"no {state} agent-steps in the recorded (Pareto) runs")
    diff_pp = {c: 100 * (ours[c] - paper[c]) for c in CLASS_NAMES}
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
    ours_text = ", ".join(f"{c} {100 * ours[c]:.1f} %" for c in CLASS_NAMES)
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
    ours["turn_minus_vertical"] = ours["turn_mean"] - ours["vertical_mean"]
    text = (f"turn {num_text(ours['turn_mean'], 4)} (n = {ours['turn_n']:,}), vertical "
            f"{num_text(ours['vertical_mean'], 4)} (n = {ours['vertical_n']:,})")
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
                 pairs_text(sorted(paper_set)), pairs_text(sorted(mine)), verdict,
                 f"{len(inter)} in common, Jaccard overlap {jac:.2f}")


def _c9(stab_pareto: pd.DataFrame, cv_threshold: float) -> Claim:
    if len(stab_pareto) == 0:
        return Claim("C9", CLAIM_TEXT["C9"], PAPER["C9"], {}, _C9_PAPER,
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
    return Claim("C9", CLAIM_TEXT["C9"], PAPER["C9"], ours, _C9_PAPER,
                 f"|CV| {pct_text(ours['cv_min'])} - {pct_text(ours['cv_max'])}", verdict, why)


def _c10(rewards: np.ndarray | None, cfg: Config) -> Claim:
    tc = cfg.train
    paper = PAPER["C10"]
    ptext = (f"MA {paper['ma_start']:,.0f} -> positive; {100 * paper['rel_change']:.2f} % < "
             f"{100 * paper['tol']:.0f} %")
    if rewards is None:
        return Claim("C10", CLAIM_TEXT["C10"], paper, {}, ptext, "no training log",
                     NOT_COMPARABLE, "no training log was given to the report")
    r = np.asarray(rewards, dtype=float)
    if r.size < tc.convergence_window + tc.convergence_lag:
        return Claim("C10", CLAIM_TEXT["C10"], paper, {"episodes": int(r.size)}, ptext,
                     f"{r.size} episodes", NOT_COMPARABLE,
                     f"the log has {r.size} episodes, fewer than window + lag = "
                     f"{tc.convergence_window + tc.convergence_lag}")
    res = convergence_check(r, tc.convergence_window, tc.convergence_lag,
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
    text = (f"MA {num_text(res.ma_first, 1)} -> {num_text(res.ma_end, 1)}; change "
            f"{pct_text(res.rel_change, 2)}")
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
            "ours_max": max(ours_vals) if ours_vals else float("nan"),
            "ours_mean": float(np.mean(ours_vals)) if ours_vals else float("nan")}
    ptext = (f"{min(paper_means.values()):,.0f}-{max(paper_means.values()):,.0f}")
    otext = (f"{num_text(ours['ours_min'], 0)} - {num_text(ours['ours_max'], 0)} "
             "(same configurations)")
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
    # "Corridor-boundary violations": out-of-corridor events plus invalid exits, which model §11
    # counts with them (an invalid exit leaves the corridor other than through the exit face).
    sc = sc.assign(boundary_events=sc["out_of_corridor_events"] + sc["invalid_exits"])
    rho_n, rho_s = _trend(sc, "boundary_events")
    allr = _all_rows(sc)
    ours = {"rho_n": rho_n, "rho_s": rho_s,
            "out_of_corridor_events": int(allr["out_of_corridor_events"].sum()),
            "invalid_exits": int(allr["invalid_exits"].sum())}
    text = f"rho(N) = {num_text(rho_n, 2)}, rho(s) = {num_text(rho_s, 2)}"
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
# Tables the claims are computed from
# --------------------------------------------------------------------------------------------
def t5_rows(stab_all: pd.DataFrame, cv_threshold: float) -> list[dict[str, Any]]:
    """T5 (model §15): the paper's six configurations beside ours (``stab_all``: the
    :func:`aamrepro.analysis.metrics.stability_table` of the whole grid)."""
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



def reward_bound(cfg: Config, primary: Any) -> dict[str, Any]:
    """The reward bound of model X3 beside our largest rewards in ``primary``'s tables."""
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


def evaluate_claims(tables: Any, cfg: Config, rewards: np.ndarray | Sequence[float] | None,
                    paper_means: dict[tuple[int, float], float] | None = None
                    ) -> dict[str, Any]:
    """Claims C1-C12 (model §16) of one seed and what they are computed from.

    ``tables``: the seed's evaluation tables (DQNs, ``paper`` surveillance); ``rewards``: its
    per-episode training reward (C10; None: not comparable); ``paper_means`` overrides the
    paper's T5 means for C11 (tests). Returns ``claims`` (twelve :class:`Claim`), ``counts``
    (verdict -> number), ``run`` (facts of the grid), ``steps`` (the Pareto runs' step
    records), ``stab_all`` / ``stab_pareto`` (model §14 stability), ``reward_bound`` (X3) and
    ``shares`` (SAFE / LOS action shares).
    """
    rewards = None if rewards is None else np.asarray(rewards, dtype=float)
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
    bound = reward_bound(cfg, tables)
    claims = [
        _c1(sc_all), _c2(sc_all), _c3(sc), _c4(tables.events, ours_pareto, ac.duration_bins),
        _shares_claim("C5", shares, "SAFE"), _shares_claim("C6", shares, "LOS"), _c7(steps),
        _c8(ours_pareto), _c9(stab_pareto, ac.cv_threshold), _c10(rewards, cfg),
        _c11(stab_all, bound["per_agent_step_bound"], cfg.env.horizon,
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
            "stab_all": stab_all, "stab_pareto": stab_pareto, "reward_bound": bound,
            "shares": shares}



_evaluate_claims = evaluate_claims  # the name report.py used before the split


def _los_bearing(scenarios: pd.DataFrame) -> list[tuple[int, float]]:
    """The (N, s) of the grid with at least one LOS event (``type == "all"`` rows)."""
    sc = _all_rows(scenarios)
    hit = sc[sc["los_events"] > 0]
    return sorted({(int(n), float(s)) for n, s in zip(hit["n_agents"], hit["separation_m"])})


def secondary_readings(tables: Any, cfg: Config) -> list[Claim]:
    """C4 and C6 over the LOS-bearing scenarios of the whole grid (D91): the
    rules of the primary claims (``RULES``), another scope. The primary reading asks the
    paper's question on our Pareto configurations, which may hold no LOS event at all (then
    "not comparable"); this pre-declared secondary one says what the rest of the grid shows.
    C6 reads the ``n_los_<class>`` counts of the scenarios table
    (:data:`aamrepro.sim.rollout.LOS_CLASS_COLUMNS`); tables evaluated before them exist give
    "not comparable" with that reason."""
    from aamrepro.sim.rollout import LOS_CLASS_COLUMNS

    pairs = _los_bearing(tables.scenarios)
    c4 = (_c4(tables.events, pairs, cfg.analysis.duration_bins) if pairs else
          Claim("C4", CLAIM_TEXT["C4"], PAPER["C4"], {}, "all LOS-bearing scenarios",
                "no LOS event", NOT_COMPARABLE, "no LOS event anywhere in the grid"))
    sc = _all_rows(tables.scenarios)
    if not all(c in sc.columns for c in LOS_CLASS_COLUMNS):
        c6 = Claim("C6", CLAIM_TEXT["C6"], PAPER["C6"], {}, "", "no counts", NOT_COMPARABLE,
                   "the tables were evaluated before the per-scenario counts of actions in "
                   "LOS (n_los_*) existed: evaluate again")
    else:
        sub = _in_pairs(sc, pairs)
        counts = sub[list(LOS_CLASS_COLUMNS)].to_numpy(float).sum(axis=0) if len(sub) else \
            np.zeros(len(LOS_CLASS_COLUMNS))
        tot = counts.sum()
        shares = pd.DataFrame({"state": "LOS", "action_class": list(CLASS_NAMES),
                               "count": counts.astype(np.int64),
                               "share": counts / tot if tot else np.nan})
        c6 = _shares_claim("C6", shares, "LOS")
    for c in (c4, c6):
        c.ours = {**c.ours, "scope": RULES["secondary_scope"], "scenarios": len(pairs)}
    return [c4, c6]


# --------------------------------------------------------------------------------------------
# Over the seeds of a study (model §18)
# --------------------------------------------------------------------------------------------
#: The verdicts, best first.
VERDICTS: tuple[str, ...] = (REPRODUCED, PARTLY, NOT_REPRODUCED, NOT_COMPARABLE)
#: The claim ids in report order.
CLAIM_IDS: tuple[str, ...] = tuple(CLAIM_TEXT)


@dataclass(frozen=True)
class Metric:
    """One number of a claim's ``ours`` that is averaged over seeds."""

    key: str
    label: str
    percent: bool = False
    digits: int = 3
    #: a share in [0, 1]: its interval over seeds is taken on the logit scale (stats.py)
    share: bool = False


#: Per claim, the numbers of its ``ours`` that the report gives per seed and as a mean with a
#: 95 % confidence interval over seeds (the first is the claim's headline metric).
CLAIM_METRICS: dict[str, tuple[Metric, ...]] = {
    "C1": (Metric("collisions", "collision events in the grid", digits=1),
           Metric("per_episode", "collision events per episode", digits=4)),
    "C2": (Metric("share", "landing share of all actions", True, 2, share=True),),
    "C3": (Metric("rho_n", "rho(N) of LOS events", digits=2),
           Metric("rho_s", "rho(s) of LOS events", digits=2)),
    "C4": (Metric("share_one_second_largest", "Pareto configs with the 1 s bin largest",
                  True, 0, share=True),),
    "C5": (Metric("max_abs_diff_pp", "max |ours - paper| SAFE share (pp)", digits=1),
           Metric("maintain", "SAFE maintain share", True, 1, share=True)),
    "C6": (Metric("max_abs_diff_pp", "max |ours - paper| LOS share (pp)", digits=1),
           Metric("turn", "LOS turn share", True, 1, share=True)),
    "C7": (Metric("turn_minus_vertical", "risk reduction turn - vertical", digits=4),),
    "C8": (Metric("jaccard", "Jaccard overlap with the paper's Pareto set", digits=2),),
    "C9": (Metric("stable_share", "stable Pareto configs", True, 0, share=True),
           Metric("cv_max", "largest |CV|", True, 2)),
    "C10": (Metric("rel_change", "final relative change of the moving average", True, 2),
            Metric("ma_end", "final moving average", digits=1)),
    "C11": (Metric("ours_mean", "mean test reward on the paper's configurations", digits=1),),
    "C12": (Metric("rho_n", "rho(N) of boundary violations", digits=2),
            Metric("rho_s", "rho(s) of boundary violations", digits=2)),
}

# Ties of the modal verdict are broken towards the less favourable verdict (a replication
# should not round up): not reproduced, partly, reproduced, then not comparable.
_TIE_ORDER: tuple[str, ...] = (NOT_REPRODUCED, PARTLY, REPRODUCED, NOT_COMPARABLE)


def _get(c: Any, name: str) -> Any:
    return c[name] if isinstance(c, Mapping) else getattr(c, name)


def _value(x: Any) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v if math.isfinite(v) else math.nan


def aggregate_verdict(verdicts: Sequence[str]) -> str:
    """One verdict for a claim over seeds: the most frequent one; ties go to the less
    favourable verdict (not reproduced < partly < reproduced; not comparable only where every
    tied verdict is). "not comparable" seeds count only when no seed is comparable."""
    comparable = [v for v in verdicts if v != NOT_COMPARABLE]
    pool = comparable or list(verdicts)
    if not pool:
        return NOT_COMPARABLE
    best = max(pool.count(v) for v in set(pool))
    return next(v for v in _TIE_ORDER if pool.count(v) == best)


def claims_over_seeds(per_seed: Mapping[int, Sequence[Any]], confidence: float = 0.95
                      ) -> list[dict[str, Any]]:
    """Claims C1-C12 over the seeds of one study (issue 13 item 4).

    ``per_seed``: seed -> that seed's twelve claims (:class:`Claim` or their dicts). Per claim:
    ``verdicts`` (seed -> verdict), ``counts`` (verdict -> seeds), ``k`` (seeds reproduced),
    ``n`` (seeds), ``text`` ("reproduced in k of n seeds"), ``verdict``
    (:func:`aggregate_verdict`) and ``metrics``: per :data:`CLAIM_METRICS` entry the value per
    seed and :func:`aamrepro.analysis.stats.ci_summary` over seeds (mean, lo, hi, method).
    Seeds are taken in increasing order.
    """
    seeds = sorted(per_seed)
    by_seed = {s: {_get(c, "id"): c for c in per_seed[s]} for s in seeds}
    out = []
    for cid in CLAIM_IDS:
        got = {s: by_seed[s][cid] for s in seeds if cid in by_seed[s]}
        verdicts = {s: str(_get(c, "verdict")) for s, c in got.items()}
        vals = list(verdicts.values())
        counts = {v: vals.count(v) for v in VERDICTS if v in vals}
        k, n = counts.get(REPRODUCED, 0), len(vals)
        metrics = []
        for m in CLAIM_METRICS.get(cid, ()):
            per = {s: _value((_get(c, "ours") or {}).get(m.key)) for s, c in got.items()}
            metrics.append({"key": m.key, "label": m.label, "percent": m.percent,
                            "digits": m.digits, "per_seed": per,
                            **ci_summary(list(per.values()), confidence,
                                         scale="logit" if m.share else "linear")})
        out.append({"id": cid, "claim": CLAIM_TEXT[cid], "verdicts": verdicts,
                    "counts": counts, "k": k, "n": n,
                    "text": f"reproduced in {k} of {n} seed" + ("s" if n != 1 else ""),
                    "verdict": aggregate_verdict(vals), "metrics": metrics})
    return out
