"""Tests of aamrepro.analysis.claims on synthetic small tables (model §16): verdicts flip when the
numbers change; claims over seeds count "reproduced in k of n" and average each metric."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
import pytest

from aamrepro.analysis import claims as cl
from aamrepro.analysis.paper import PAPER, PAPER_T5
from aamrepro.config import Config
from aamrepro.evaluation.tables import SCHEMAS
from aamrepro.sim.actions import CLASS_NAMES

DENSITIES = (4, 6, 16, 18, 20, 24)
SEPARATIONS = (150.0, 175.0, 350.0)
EPISODES = 20
CLASS_ACTION = {"maintain": 0, "turn": 1, "vertical": 3, "landing": 4, "speed": 7}


@dataclass
class Tables:
    scenarios: pd.DataFrame
    episodes: pd.DataFrame
    events: pd.DataFrame
    steps: pd.DataFrame
    meta: dict[str, Any] = field(default_factory=dict)


def paper_burden(n: int, s: float) -> float:
    """LOS events per episode whose Pareto front is exactly the paper's six (C8) and which
    rise with N and (mostly) with s (C3)."""
    if (n, s) == (4, 175.0):
        return 1.0
    return n + (s - 150.0) / 50.0


def synth(*, los: Callable[[int, float], float] = paper_burden, collisions: int = 1,
          landing: int = 0, durations: tuple[float, ...] = (1, 1, 1, 1, 2, 4, 7),
          safe: dict[str, float] | None = None, los_shares: dict[str, float] | None = None,
          turn_red: float = 0.30, vert_red: float = 0.25, reward_cv: float = 0.05,
          ooc: Callable[[int, float], float] = lambda n, s: 2.0 * n,
          policy: str = "dqn", surveillance: str = "paper",
          observed: float | None = None, later: bool = False) -> Tables:
    """Synthetic tables of one grid; ``observed`` adds the observed-LOS columns of
    ``observed`` x the true LOS events (the count on observed distances, model §18);
    ``later`` the columns of D89-D92 (the landing aircraft land, the others exit validly;
    actions chosen in LOS in the paper's C6 shares), else the tables are those of an
    evaluation made before them."""
    safe = safe if safe is not None else PAPER["C5"]
    los_shares = los_shares if los_shares is not None else PAPER["C6"]
    rng = np.random.default_rng(0)
    keys = {"policy": policy, "surveillance": surveillance}
    sc_rows, ep_rows, ev_rows, st_rows = [], [], [], []
    for n in DENSITIES:
        for s in SEPARATIONS:
            k = dict(keys, n_agents=n, separation_m=s)
            n_los = int(round(los(n, s) * EPISODES))
            n_col = collisions if (n, s) == (24, 350.0) else 0
            n_land = landing if (n, s) == (24, 350.0) else 0
            steps_total = n * 50 * EPISODES
            row = dict(k, episodes=EPISODES, los_events=n_los,
                       los_events_at_start=n_los // 2, los_events_in_flight=n_los - n_los // 2,
                       los_events_same_type=n_los, los_events_mixed=0,
                       n_speed_decrease=0, n_speed_increase=0,
                       speed_ratio_sum=float(steps_total), los_agent_steps=n_los * 2,
                       los_agent_runs=n_los,
                       los_agent_steps_observed=n_los * 3, los_agent_runs_observed=n_los * 2,
                       collisions=n_col, n_maintain=steps_total - n_land, n_turn=0,
                       n_vertical=0, n_emergency_landing=n_land, n_controlled_landing=0,
                       n_speed=0, out_of_track_steps=0, out_of_track_events=0,
                       out_of_corridor_steps=0,
                       out_of_corridor_events=int(round(ooc(n, s) * EPISODES)),
                       valid_exits=n * EPISODES, invalid_exits=0, energy_depleted=0,
                       reward_mean=0.0, reward_std=0.0)
            for t in ("uav", "evtol", "all"):
                sc_rows.append(dict(row, type=t))
            mean = 100.0 + 20 * n  # inside the X3 bound 1.7 x N x 50
            rewards = mean + reward_cv * mean * rng.standard_normal(EPISODES)
            for e in range(EPISODES):
                ep_rows.append(dict(k, episode=e, reward=rewards[e], reward_uav=rewards[e] / 2,
                                    reward_evtol=rewards[e] / 2, los_events=n_los // EPISODES,
                                    los_agent_steps=0, collisions=0,
                                    **{c: 0 for c in SCHEMAS["episodes"]
                                       if c.startswith(("n_", "out_")) and c != "n_agents"}))
            for q in range(n_los):
                ev_rows.append(dict(k, episode=q % EPISODES, i=0, j=1, type_i="uav",
                                    type_j="uav", kind="los", start=q % 40,
                                    duration_s=float(durations[q % len(durations)]),
                                    min_distance_m=0.5 * s, threshold_m=s, open_at_end=False,
                                    at_start=q < n_los // 2))
            for q in range(n_col):
                ev_rows.append(dict(k, episode=q, i=0, j=1, type_i="uav", type_j="uav",
                                    kind="collision", start=5, duration_s=1.0,
                                    min_distance_m=5.0, threshold_m=10.0, open_at_end=False,
                                    at_start=False))
            # steps only for the paper's Pareto set (what the evaluation would record)
            if (n, s) in PAPER_T5:
                for state, shares in (("SAFE", safe), ("LOS", los_shares)):
                    for cls, share in shares.items():
                        red = {"turn": turn_red, "vertical": vert_red}.get(cls, 0.1)
                        for _ in range(int(round(200 * share))):
                            st_rows.append(dict(k, episode=0, t=0, agent=0, type="uav", x=0.0,
                                                y=0.0, z=0.0, vx=0.0, vy=7.0, vz=0.0,
                                                energy=1.0, action=CLASS_ACTION[cls],
                                                action_class=cls, risk=0.5, risk_next=0.5 - red,
                                                alignment=1.0, in_lane=True,
                                                out_of_corridor=False, status="active",
                                                reward=1.7 if state == "SAFE" else -8.3,
                                                los=state == "LOS", los_count=0))
    obs_cols = ["los_agent_steps_observed", "los_agent_runs_observed"]
    sc_cols = [c for c in SCHEMAS["scenarios"] if observed is not None or c not in obs_cols]
    sc_df = pd.DataFrame(sc_rows)
    if observed is not None:
        for true_col, obs_col in (("los_agent_steps", obs_cols[0]),
                                  ("los_agent_runs", obs_cols[1])):
            sc_df[obs_col] = np.rint(observed * sc_df[true_col]).astype(int)
    later_cols = ["landed_emergency", "landed_controlled", "collided", "flying_at_horizon",
                  *(f"n_los_{c}" for c in CLASS_NAMES)]
    if later:
        land = sc_df["n_emergency_landing"]
        sc_df["valid_exits"] -= land
        sc_df["landed_emergency"] = land
        for c in ("landed_controlled", "collided", "flying_at_horizon"):
            sc_df[c] = 0
        for c in CLASS_NAMES:
            sc_df[f"n_los_{c}"] = np.rint(2 * sc_df["los_events"] * los_shares[c]).astype(int)
    else:
        sc_cols = [c for c in sc_cols if c not in later_cols]
    return Tables(sc_df[sc_cols],
                  # as evaluated before D111's per-episode outcome columns
                  pd.DataFrame(ep_rows)[[c for c in SCHEMAS["episodes"] if c in ep_rows[0]]],
                  pd.DataFrame(ev_rows)[SCHEMAS["events"]],
                  pd.DataFrame(st_rows)[SCHEMAS["steps"]], {"evaluate": {"seed": 1}})


def training_log(converged: bool = True, positive: bool = True) -> np.ndarray:
    """-20,000 rising to a plateau (500 or -500) after 2,000 episodes."""
    e = np.arange(2_000)
    plateau = 500.0 if positive else -500.0
    x = plateau + (-20_000 - plateau) * np.exp(-e / 200.0)
    if not converged:
        x[-10:] *= 3.0
    return x


def verdicts(tables: Tables, rewards: np.ndarray | None = None, **kw: Any) -> dict[str, str]:
    res = cl.evaluate_claims(tables, Config(), rewards, **kw)
    return {c.id: c.verdict for c in res["claims"]}


@pytest.fixture(scope="module")
def paper_like() -> dict[str, str]:
    return verdicts(synth(), training_log())


def test_paper_like_tables_reproduce(paper_like: dict[str, str]) -> None:
    for cid in ("C1", "C2", "C3", "C4", "C5", "C6", "C7", "C8", "C9", "C10", "C12"):
        assert paper_like[cid] == cl.REPRODUCED, cid
    # the paper's means exceed the X3 reward bound: C11 cannot be compared
    assert paper_like["C11"] == cl.NOT_COMPARABLE


def test_c1_c2_flip() -> None:
    assert verdicts(synth(collisions=2))["C1"] == cl.PARTLY  # 2 in 360 episodes
    assert verdicts(synth(collisions=40))["C1"] == cl.NOT_REPRODUCED
    assert verdicts(synth(landing=3))["C2"] == cl.PARTLY
    assert verdicts(synth(landing=2_000))["C2"] == cl.NOT_REPRODUCED


def test_c3_c12_flip() -> None:
    assert verdicts(synth(los=lambda n, s: 10.0 * n))["C3"] == cl.PARTLY
    assert verdicts(synth(los=lambda n, s: 1000.0 - 10 * n - s))["C3"] == cl.NOT_REPRODUCED
    assert verdicts(synth(ooc=lambda n, s: s))["C12"] == cl.NOT_REPRODUCED
    weak = verdicts(synth(ooc=lambda n, s: float(n in (4, 18, 24))))  # rho(N) ~ 0.1
    assert weak["C12"] == cl.PARTLY


def test_c4_c5_c6_c7_flip() -> None:
    assert verdicts(synth(durations=(3, 3, 1)))["C4"] == cl.NOT_REPRODUCED
    near = {"maintain": 0.70, "turn": 0.10, "vertical": 0.15, "landing": 0.0, "speed": 0.05}
    assert verdicts(synth(safe=near))["C5"] == cl.PARTLY
    all_maintain = {"maintain": 1.0, "turn": 0.0, "vertical": 0.0, "landing": 0.0, "speed": 0.0}
    v = verdicts(synth(los_shares=all_maintain))
    assert v["C6"] == cl.NOT_REPRODUCED and v["C5"] == cl.REPRODUCED
    v = verdicts(synth(safe=all_maintain, los_shares=all_maintain))
    assert v["C7"] == cl.NOT_COMPARABLE  # no turn or vertical agent-step at all
    assert verdicts(synth(turn_red=0.1, vert_red=0.3))["C7"] == cl.NOT_REPRODUCED


def test_c8_c9_flip() -> None:
    v = verdicts(synth(los=lambda n, s: 10.0 * n + s / 100))
    assert v["C8"] == cl.PARTLY  # 5 of the paper's 6 plus (4, 150): Jaccard 5/7
    assert verdicts(synth(los=lambda n, s: 1.0))["C8"] == cl.NOT_REPRODUCED
    assert verdicts(synth(reward_cv=0.3))["C9"] == cl.NOT_REPRODUCED
    claim = cl._c8(PAPER["C8"])
    assert claim.verdict == cl.REPRODUCED and claim.ours["jaccard"] == 1.0


def test_c10_c11_flip() -> None:
    t = synth()
    assert verdicts(t)["C10"] == cl.NOT_COMPARABLE  # no training log
    assert verdicts(t, training_log(converged=False))["C10"] == cl.PARTLY
    assert verdicts(t, training_log(positive=False))["C10"] == cl.PARTLY
    assert verdicts(t, np.zeros(50))["C10"] == cl.NOT_COMPARABLE
    ours = {k: 100.0 + 20 * k[0] for k in PAPER_T5}  # within the bound and equal to ours
    assert verdicts(t, paper_means=ours)["C11"] == cl.REPRODUCED
    far = {k: 0.3 * v for k, v in ours.items()}
    assert verdicts(t, paper_means=far)["C11"] == cl.NOT_REPRODUCED


def test_claims_over_seeds_counts_k_of_n() -> None:
    res = {seed: cl.evaluate_claims(t, Config(), training_log())["claims"]
           for seed, t in ((42, synth()), (43, synth(collisions=2)), (44, synth(collisions=40)))}
    over = {o["id"]: o for o in cl.claims_over_seeds(res)}
    assert list(over) == [f"C{i}" for i in range(1, 13)]
    c1 = over["C1"]
    assert c1["verdicts"] == {42: cl.REPRODUCED, 43: cl.PARTLY, 44: cl.NOT_REPRODUCED}
    assert (c1["k"], c1["n"], c1["text"]) == (1, 3, "reproduced in 1 of 3 seeds")
    assert c1["verdict"] == cl.NOT_REPRODUCED  # a three-way tie goes to the less favourable
    m = c1["metrics"][0]
    assert m["key"] == "collisions" and m["per_seed"] == {42: 1.0, 43: 2.0, 44: 40.0}
    assert m["method"] == "t" and m["mean"] == pytest.approx(43.0 / 3)
    half = 4.302652729911275 * float(np.std([1.0, 2.0, 40.0], ddof=1)) / np.sqrt(3)
    assert m["hi"] - m["mean"] == pytest.approx(half)
    c2 = over["C2"]
    assert (c2["k"], c2["n"], c2["verdict"]) == (3, 3, cl.REPRODUCED)
    assert c2["metrics"][0]["lo"] == c2["metrics"][0]["hi"] == 0.0  # no spread
    # one seed: no interval
    one = {o["id"]: o for o in cl.claims_over_seeds({42: res[42]})}
    assert one["C1"]["text"] == "reproduced in 1 of 1 seed" and np.isnan(
        one["C1"]["metrics"][0]["lo"])


def test_aggregate_verdict() -> None:
    R, P, N, X = cl.REPRODUCED, cl.PARTLY, cl.NOT_REPRODUCED, cl.NOT_COMPARABLE
    assert cl.aggregate_verdict([R, R, P]) == R
    assert cl.aggregate_verdict([R, N, N]) == N
    assert cl.aggregate_verdict([R, P]) == P
    assert cl.aggregate_verdict([X, X, R]) == R  # not comparable counts only if all are
    assert cl.aggregate_verdict([X]) == X and cl.aggregate_verdict([]) == X


def test_claim_texts_are_generated_from_the_papers_numbers() -> None:
    """The paper's numbers live only in aamrepro.analysis.paper: the claim texts follow them."""
    import copy

    from aamrepro.analysis.claims import CLAIM_TEXT, _claim_text
    from aamrepro.analysis.paper import PAPER

    assert CLAIM_TEXT["C5"] == ("SAFE action shares: maintain 79 %, vertical 12 %, turn 7 %, "
                                "speed 2 %")
    assert CLAIM_TEXT["C9"] == "Test-reward CVs 3.4-6.5 %, all < 10 %"
    assert CLAIM_TEXT["C11"] == "Mean test rewards 1147-2454 (see X3)"
    other = copy.deepcopy(PAPER)
    other["C1"] = {"collisions": 3, "where": [(8, 200.0)]}
    other["C6"] = {"maintain": 0.5, "turn": 0.5, "vertical": 0.0, "landing": 0.0, "speed": 0.0}
    other["C10"]["rel_change"] = 0.0123
    text = _claim_text(other)
    assert text["C1"] == "3 collisions in the whole grid (8 agents, 200 m)"
    assert text["C6"] == "LOS action shares: maintain 50 %, turn 50 %"
    assert "1.23 % < 3 %" in text["C10"]


def test_secondary_readings_of_c4_and_c6_over_los_bearing_scenarios() -> None:
    """D91: C4 and C6 over every scenario with an LOS event, beside the
    primary; C6 needs the n_los_* counts, which older tables lack (not comparable, why)."""
    from aamrepro.analysis.claims import secondary_readings
    from aamrepro.sim.actions import CLASS_NAMES
    from aamrepro.sim.rollout import LOS_CLASS_COLUMNS

    t = synth()
    c4, c6 = secondary_readings(t, Config())
    assert (c4.id, c6.id) == ("C4", "C6")
    assert c4.verdict == cl.REPRODUCED  # the 1 s bin is the largest in every LOS-bearing scenario
    assert c4.ours["scenarios"] == int((t.scenarios.query("type == 'all'")["los_events"] > 0)
                                       .sum())
    assert c6.verdict == cl.NOT_COMPARABLE and "n_los_" in c6.why
    sc = t.scenarios.copy()
    for col, cls in zip(LOS_CLASS_COLUMNS, CLASS_NAMES):  # the paper's LOS shares x 1000
        sc[col] = np.where(sc["los_events"] > 0, round(1000 * PAPER["C6"][cls]), 0)
    t.scenarios = sc
    c6 = secondary_readings(t, Config())[1]
    assert c6.verdict == cl.REPRODUCED and c6.ours["max_abs_diff_pp"] < 0.1
    assert c6.ours["scope"] == "LOS-bearing scenarios"
    sc["los_events"] = 0  # no LOS anywhere: both not comparable
    t.scenarios = sc
    assert {c.verdict for c in secondary_readings(t, Config())} == {cl.NOT_COMPARABLE}
