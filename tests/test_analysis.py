"""Tests of aamrepro.analysis.metrics on hand-made series and tables (issue 4, "must be shown")."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from aamrepro.analysis import metrics as an
from aamrepro.convergence import convergence_check, moving_average

# --------------------------------------------------------------------------------------------
# Pair events on hand-made distance series
# --------------------------------------------------------------------------------------------


def test_events_split_by_gaps_and_open_at_end() -> None:
    # threshold 200 m: LOS at t = 1-2, 4, and 7-9 (still open at the last step).
    d = np.array([300, 150, 120, 250, 199, 200, 210, 100, 50, 80], dtype=float)
    ev = an.events_from_distances(d, 200.0)
    assert ev["start"].tolist() == [1, 4, 7]
    assert ev["duration_s"].tolist() == [2.0, 1.0, 3.0]
    assert ev["min_distance_m"].tolist() == [120.0, 199.0, 50.0]
    assert ev["open_at_end"].tolist() == [False, False, True]
    assert (ev["threshold_m"] == 200.0).all()
    # d == threshold is not a LOS (strict '<', P eq:pairwise_los_indicator)
    assert 5 not in ev["start"].tolist()


def test_events_duration_uses_dt() -> None:
    ev = an.events_from_distances(np.array([100.0, 100.0, 500.0]), 150.0, dt=0.5)
    assert ev["duration_s"].tolist() == [1.0]
    assert not ev["open_at_end"].any()


def test_events_run_open_from_start_to_end() -> None:
    ev = an.events_from_distances(np.full(5, 10.0), 150.0)
    assert len(ev) == 1 and ev["start"].iloc[0] == 0 and ev["duration_s"].iloc[0] == 5.0
    assert bool(ev["open_at_end"].iloc[0])


def test_events_mixed_pair_either_side_counts() -> None:
    # Two pairs over the same series; pair 0 is a mixed pair with D_min 150 / 300 m, pair 1
    # a pair with 150 / 150 m. At 200 m the mixed pair is in LOS (the 300 m side), the other
    # is not.
    series = np.array([400, 200, 200, 120, 400], dtype=float)
    d = np.stack([series, series], axis=1)
    thr = np.array([[150.0, 300.0], [150.0, 150.0]])
    ev = an.events_from_distances(d, thr)
    mixed = ev[ev["pair"] == 0]
    same = ev[ev["pair"] == 1]
    assert mixed["start"].tolist() == [1] and mixed["duration_s"].tolist() == [3.0]
    assert mixed["threshold_m"].tolist() == [300.0]
    assert same["start"].tolist() == [3] and same["duration_s"].tolist() == [1.0]
    assert same["threshold_m"].tolist() == [150.0]


def test_events_no_event_and_shape_errors() -> None:
    ev = an.events_from_distances(np.full(4, 999.0), 150.0)
    assert len(ev) == 0
    assert list(ev.columns) == ["pair", "start", "duration_s", "min_distance_m", "threshold_m",
                                "open_at_end"]
    with pytest.raises(ValueError):
        an.events_from_distances(np.zeros((2, 2, 2)), 1.0)
    with pytest.raises(ValueError):
        an.events_from_distances(np.zeros((3, 2)), np.ones(3))


# --------------------------------------------------------------------------------------------
# Duration bins
# --------------------------------------------------------------------------------------------


def test_duration_bins_labels_and_edges() -> None:
    assert an.duration_bin_labels((1, 3, 5)) == ["1 s", "2-3 s", "4-5 s", ">5 s"]
    d = [1, 2, 3, 4, 5, 6, 50, 0.5]
    assert an.duration_bin(d).tolist() == [0, 1, 1, 2, 2, 3, 3, 0]
    with pytest.raises(ValueError):
        an.duration_bin_labels((3, 1))


def test_duration_histogram_groups_and_zero_rows() -> None:
    events = pd.DataFrame({
        "n_agents": [4, 4, 4, 4, 6], "separation_m": [150.0] * 5,
        "kind": ["los", "los", "los", "collision", "los"],
        "duration_s": [1.0, 1.0, 7.0, 2.0, 3.0],
    })
    index = pd.DataFrame({"n_agents": [4, 6, 8], "separation_m": [150.0] * 3})
    h = an.duration_histogram(events, by=("n_agents", "separation_m"), index=index)
    h = h.set_index("n_agents")
    assert h.loc[4, ["1 s", "2-3 s", "4-5 s", ">5 s"]].tolist() == [2, 0, 0, 1]
    assert h.loc[6, ["1 s", "2-3 s", "4-5 s", ">5 s"]].tolist() == [0, 1, 0, 0]
    assert h.loc[8, "total"] == 0  # a scenario without events is a zero row
    assert h.loc[4, "total"] == 3  # the collision event is not a LOS event


# --------------------------------------------------------------------------------------------
# Action shares and risk reduction on a hand-made steps log
# --------------------------------------------------------------------------------------------


def _steps_log() -> pd.DataFrame:
    rows = (
        # (action_class, los, risk, risk_next)
        [("maintain", False, 0.0, 0.0)] * 6
        + [("turn", False, 0.0, 0.0)] * 2
        + [("vertical", False, 0.2, 0.1)] * 2
        + [("turn", True, 0.8, 0.2)] * 3
        + [("maintain", True, 0.5, 0.5)] * 1
        + [("vertical", True, 0.6, 0.4), ("speed", True, 0.4, np.nan)]
    )
    return pd.DataFrame(rows, columns=["action_class", "los", "risk", "risk_next"])


def test_action_shares_safe_vs_los() -> None:
    sh = an.action_shares(_steps_log()).set_index(["state", "action_class"])
    safe = sh.loc["SAFE"]
    assert safe.loc["maintain", "share"] == pytest.approx(0.6)
    assert safe.loc["turn", "share"] == pytest.approx(0.2)
    assert safe.loc["vertical", "share"] == pytest.approx(0.2)
    assert safe.loc["speed", "share"] == 0 and safe.loc["landing", "count"] == 0
    los = sh.loc["LOS"]
    assert los.loc["turn", "share"] == pytest.approx(0.5)
    assert los.loc["maintain", "share"] == pytest.approx(1 / 6)
    assert los["share"].sum() == pytest.approx(1.0)
    assert len(sh) == 10  # all 5 classes in both states


def test_action_shares_rejects_unknown_class() -> None:
    with pytest.raises(ValueError):
        an.action_shares(pd.DataFrame({"action_class": ["fly"], "los": [True]}))


def test_risk_reduction_by_class() -> None:
    rr = an.risk_reduction(_steps_log()).set_index("action_class")
    assert rr.loc["turn", "mean_reduction"] == pytest.approx(0.6)
    assert rr.loc["vertical", "mean_reduction"] == pytest.approx((0.1 * 2 + 0.2) / 3)
    assert rr.loc["maintain", "mean_reduction"] == pytest.approx(0.0)
    assert rr.loc["speed", "n"] == 0  # risk_next NaN (agent left) is dropped
    all_rows = an.risk_reduction(_steps_log(), at_risk_only=False).set_index("action_class")
    assert all_rows.loc["maintain", "n"] == 7
    split = an.risk_reduction(_steps_log(), split_state=True)
    assert set(split["state"]) == {"SAFE", "LOS"}


# --------------------------------------------------------------------------------------------
# Pareto
# --------------------------------------------------------------------------------------------


def test_pareto_front_with_ties_and_duplicates() -> None:
    cap = np.array([1.0, 1.0, 0.5, 0.5, 0.2, 0.2, 0.5, 0.9])
    saf = np.array([0.1, 0.1, 0.6, 0.6, 1.0, 0.9, 0.5, 0.1])
    # 0 and 1 are duplicates on the front; 2 and 3 duplicates on the front;
    # 5 is dominated by 4 (same capacity, less safety: a tie in one objective);
    # 6 is dominated by 2; 7 by 0 (tie in safety, less capacity).
    front = an.pareto_front(cap, saf)
    assert front.tolist() == [True, True, True, True, True, False, False, False]
    labels = an.pareto_labels(cap, saf)
    assert labels.tolist() == ["capacity_dominant", "capacity_dominant", "safety_dominant",
                               "safety_dominant", "safety_dominant", "dominated", "dominated",
                               "dominated"]


def test_pareto_front_brute_force_random() -> None:
    rng = np.random.default_rng(0)
    a = rng.integers(0, 4, 40).astype(float)
    b = rng.integers(0, 4, 40).astype(float)
    front = an.pareto_front(a, b)
    for i in range(40):
        dom = any(a[j] >= a[i] and b[j] >= b[i] and (a[j] > a[i] or b[j] > b[i])
                  for j in range(40))
        assert front[i] == (not dom)


def test_pareto_scores_definitions() -> None:
    sc = pd.DataFrame({
        "policy": "p", "surveillance": "paper", "type": "all",
        "n_agents": [4, 4, 8, 8], "separation_m": [150.0, 350.0, 150.0, 350.0],
        "episodes": [10, 10, 10, 10],
        "los_events": [0, 10, 20, 30], "collisions": [0, 0, 0, 1],
    })
    s = an.pareto_scores(sc, collision_weight=10.0)
    assert s["capacity"].tolist() == [0.5, 0.5, 1.0, 1.0]
    # burden per episode: 0, 1, 2, 3 + 10 * 0.1 = 4 -> safety 1 - burden / 4
    assert s["safety"].tolist() == pytest.approx([1.0, 0.75, 0.5, 0.0])
    assert s["pareto"].tolist() == [True, False, True, False]
    assert an.pareto_set(s) == [(4, 150.0), (8, 150.0)]
    # Without collision weight, (8, 350) has burden 3 and is still dominated by (8, 150).
    s0 = an.pareto_scores(sc, collision_weight=0.0)
    assert s0["safety"].tolist() == pytest.approx([1.0, 2 / 3, 1 / 3, 0.0])


def test_pareto_scores_no_events_all_safe() -> None:
    sc = pd.DataFrame({"type": "all", "n_agents": [4, 8], "separation_m": [150.0, 150.0],
                       "episodes": [5, 5], "los_events": [0, 0], "collisions": [0, 0]})
    s = an.pareto_scores(sc)
    assert s["safety"].tolist() == [1.0, 1.0]
    assert s["pareto"].tolist() == [False, True]


# --------------------------------------------------------------------------------------------
# Stability and convergence
# --------------------------------------------------------------------------------------------


def test_stability_cv_matches_numpy() -> None:
    rng = np.random.default_rng(3)
    r1 = rng.normal(1000, 60, 50)
    r2 = rng.normal(-200, 40, 50)
    ep = pd.DataFrame({"n_agents": np.repeat([4, 6], 50), "reward": np.concatenate([r1, r2])})
    st = an.stability_table(ep, by=("n_agents",)).set_index("n_agents")
    assert st.loc[4, "std"] == pytest.approx(np.std(r1, ddof=1))
    assert st.loc[4, "cv"] == pytest.approx(np.std(r1, ddof=1) / np.mean(r1))
    assert bool(st.loc[4, "stable"])
    # negative mean: the signed CV is negative; the verdict uses the magnitude
    assert st.loc[6, "cv"] < 0
    assert st.loc[6, "cv_abs"] == pytest.approx(np.std(r2, ddof=1) / abs(np.mean(r2)))
    assert not bool(st.loc[6, "stable"])  # |CV| ~ 20 %
    assert st.loc[4, "episodes"] == 50


def test_stability_zero_mean_and_single_episode() -> None:
    ep = pd.DataFrame({"k": [1, 1, 2], "reward": [-1.0, 1.0, 5.0]})
    st = an.stability_table(ep, by=("k",)).set_index("k")
    assert np.isinf(st.loc[1, "cv_abs"]) and not st.loc[1, "stable"]
    assert np.isnan(st.loc[2, "cv"]) and not st.loc[2, "stable"]


def test_convergence_check() -> None:
    r = np.concatenate([np.full(100, -20_000.0), np.full(200, 100.0)])
    # the last 10 episodes rise from 100 to 130: MA_E - MA_{E-10} = 10 * 30 / 100 = 3
    r[-10:] = 130.0
    res = convergence_check(r, window=100, lag=10, tol=0.03)
    assert res.episode_end == 300 and res.episode_before == 290
    assert res.ma_before == pytest.approx(100.0)
    assert res.ma_end == pytest.approx(103.0)
    assert res.rel_change == pytest.approx(0.03)
    assert not res.converged  # 3 % is not < 3 %
    assert convergence_check(r, tol=0.031).converged
    assert res.ma_first == pytest.approx(-20_000.0)
    with pytest.raises(ValueError):
        convergence_check(np.zeros(50), window=100, lag=10)


def test_moving_average() -> None:
    x = np.arange(1, 6, dtype=float)
    assert moving_average(x, 2).tolist() == [1.0, 1.5, 2.5, 3.5, 4.5]
    full = moving_average(x, 3, min_periods=None)
    assert np.isnan(full[:2]).all() and full[2:].tolist() == [2.0, 3.0, 4.0]


# --------------------------------------------------------------------------------------------
# Encounter selection and literature metrics
# --------------------------------------------------------------------------------------------


def _events_table() -> pd.DataFrame:
    cols = ["n_agents", "separation_m", "episode", "i", "j", "kind", "start", "duration_s",
            "min_distance_m", "threshold_m", "open_at_end"]
    rows = [
        (4, 150.0, 0, 0, 1, "los", 3, 9.0, 80.0, 150.0, True),   # longest but open at end
        (4, 150.0, 0, 2, 3, "los", 1, 8.0, 60.0, 150.0, False),  # 2 collides later
        (4, 150.0, 0, 2, 3, "collision", 5, 1.0, 8.0, 10.0, False),
        (4, 150.0, 1, 0, 1, "los", 0, 6.0, 90.0, 150.0, False),  # winner (tie, larger d_min)
        (4, 150.0, 1, 1, 2, "los", 0, 6.0, 70.0, 150.0, False),
        (6, 150.0, 0, 0, 1, "los", 0, 7.0, 75.0, 150.0, False),  # not in the recorded runs
    ]
    return pd.DataFrame(rows, columns=cols)


def _flying(episode: int, agents: list[int], ts: list[int]) -> pd.DataFrame:
    rows = [(4, 150.0, episode, a, t, "active") for a in agents for t in ts]
    return pd.DataFrame(rows, columns=["n_agents", "separation_m", "episode", "agent", "t",
                                       "status"])


def test_select_encounter_longest_resolved_without_collision() -> None:
    ev = _events_table()
    # agents 0-3 fly every step of episodes 0 and 1
    steps = pd.concat([_flying(0, [0, 1, 2, 3], list(range(20))),
                       _flying(1, [0, 1, 2, 3], list(range(20)))])
    best = an.select_encounter(ev, steps)
    assert (best["episode"], best["i"], best["j"]) == (1, 0, 1)
    # if agent 1 left at the step the event ended (t = 6), that LOS was not resolved in flight
    left = steps[~((steps["episode"] == 1) & (steps["agent"] == 1) & (steps["t"] >= 6))]
    assert an.select_encounter(ev, left) is None
    # without the steps restriction, the 6-agent event (7 s) wins
    assert an.select_encounter(ev)["n_agents"] == 6
    assert an.select_encounter(ev, scenarios=[(4, 150.0)])["episode"] == 1
    assert an.select_encounter(ev[ev["kind"] == "collision"]) is None


def test_encounter_steps_distance() -> None:
    steps = pd.DataFrame({
        "episode": [0] * 6, "t": [0, 0, 1, 1, 0, 1], "agent": [0, 1, 0, 1, 2, 2],
        "x": [0.0, 30.0, 0.0, 60.0, 5.0, 5.0], "y": [0.0, 40.0, 0.0, 80.0, 5.0, 5.0],
        "z": [0.0] * 6,
    })
    sub = an.encounter_steps(steps, {"episode": 0, "i": 0, "j": 1})
    assert set(sub["agent"]) == {0, 1}
    assert sub.groupby("t")["pair_distance_m"].first().tolist() == [50.0, 100.0]


def _pair_steps(episode: int, dist: list[float]) -> pd.DataFrame:
    """Step records of agents 0 and 1 of episode ``episode`` at distances ``dist`` (x axis)."""
    rows = []
    for t, d in enumerate(dist):
        rows += [(4, 150.0, episode, 0, t, 0.0, "active"), (4, 150.0, episode, 1, t, d, "active")]
    return pd.DataFrame(rows, columns=["n_agents", "separation_m", "episode", "agent", "t", "x",
                                       "status"]).assign(y=0.0, z=0.0)


def test_representative_encounter_falls_back_in_three_tiers() -> None:
    """Notebook 07's choice (issue 17: library, not notebook): a resolved event of the Pareto
    runs, else of the recorded encounter scenario, else any drawable LOS event, else none."""
    from types import SimpleNamespace

    ev = _events_table()
    steps = pd.concat([_flying(0, [0, 1, 2, 3], list(range(20))),
                       _flying(1, [0, 1, 2, 3], list(range(20)))])
    tables = SimpleNamespace(events=ev, steps=steps, meta={})
    event, how = an.representative_encounter(tables, [(4, 150.0)], dt=1.0)
    assert (event["episode"], event["i"], event["j"]) == (1, 0, 1)
    assert how == "longest resolved LOS event without collision in the Pareto runs"
    # the Pareto runs are elsewhere: the recorded encounter scenario's event
    tables.meta = {"encounter_scenario": [4, 150.0]}
    event, how = an.representative_encounter(tables, [(24, 350.0)], dt=1.0)
    assert event["episode"] == 1 and "(N=4, s=150 m), the grid's most LOS-laden" in how
    # nothing resolved: the longest LOS event whose records show the pair inside D_min
    open_only = ev[ev["open_at_end"] | (ev["kind"] != "los")].assign(threshold_m=150.0)
    tables = SimpleNamespace(events=open_only, steps=_pair_steps(0, [200.0, 100.0, 120.0]),
                             meta={})
    event, how = an.representative_encounter(tables, [(4, 150.0)], dt=1.0)
    assert (event["i"], event["j"]) == (0, 1) and how.startswith("longest LOS event of")
    # the records never show the pair inside D_min: no encounter, said so
    tables.steps = _pair_steps(0, [200.0, 180.0, 190.0])
    assert an.representative_encounter(tables, [(4, 150.0)], dt=1.0) == (
        None, "none: the recorded runs hold no LOS event whose step records show the LOS")


def test_encounter_window_and_verdict() -> None:
    steps = _pair_steps(0, [400.0, 350.0, 250.0, 200.0, 320.0, 400.0, 420.0])
    event = pd.Series({"n_agents": 4, "separation_m": 150.0, "episode": 0, "i": 0, "j": 1,
                       "start": 2, "duration_s": 2.0})
    enc = an.encounter_window(steps, event, dt=1.0, margin=1)
    assert sorted(enc["t"].unique()) == [1, 2, 3, 4, 5]
    resolved, text = an.encounter_verdict(enc, 300.0, 10.0)
    assert resolved and text.startswith("min distance 200.0 m < D_min 300 m; resolved")
    resolved, text = an.encounter_verdict(enc[enc["t"] <= 3], 300.0, 10.0)
    assert not resolved and "not resolved within the window" in text
    assert not an.encounter_verdict(enc, 300.0, 250.0)[0]  # reached D_col: not resolved
    with pytest.raises(RuntimeError, match="never shows the pair below D_min = 150 m"):
        an.encounter_verdict(enc, 150.0, 10.0)


def test_literature_metrics() -> None:
    ev = _events_table()
    sev = an.los_severity(ev)
    assert len(sev) == 5
    assert sev.iloc[0] == pytest.approx(1 - 80 / 150)
    sc = pd.DataFrame({
        "policy": "p", "surveillance": "paper", "n_agents": [4, 6], "separation_m": 150.0,
        "type": "all", "episodes": [2, 1], "los_events": [4, 1], "collisions": [1, 0],
        "n_maintain": [360, 0], "n_turn": [0, 3600], "n_vertical": 0,
        "n_emergency_landing": 0, "n_controlled_landing": 0, "n_speed": [0, 3600],
    })
    eps = pd.DataFrame({"policy": "p", "surveillance": "paper", "n_agents": [4, 4, 6],
                        "separation_m": 150.0, "episode": [0, 1, 0], "los_events": [0, 4, 1]})
    evp = ev.assign(policy="p", surveillance="paper")
    m = an.literature_metrics(sc, eps, evp).set_index("n_agents")
    assert m.loc[4, "flight_hours"] == pytest.approx(0.1)
    assert m.loc[4, "collisions_per_1000_fh"] == pytest.approx(10_000.0)
    assert m.loc[6, "collisions_per_1000_fh"] == 0.0
    assert m.loc[4, "zero_los_share"] == 0.5 and m.loc[6, "zero_los_share"] == 0.0
    assert m.loc[4, "severity_max"] == pytest.approx(1 - 60 / 150)
    whole = an.literature_metrics(sc, eps, evp, by=an.RUN_KEYS)
    assert len(whole) == 1 and whole["flight_hours"].iloc[0] == pytest.approx(2.1)
    assert np.isnan(an.collisions_per_1000_fh(1, 0.0))


def test_spearman_and_grid() -> None:
    assert an.spearman([1, 2, 3, 4], [10, 20, 30, 40]) == pytest.approx(1.0)
    assert an.spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    assert np.isnan(an.spearman([1, 2, 3], [5, 5, 5]))
    sc = pd.DataFrame({"type": "all", "n_agents": [4, 4, 6, 6],
                       "separation_m": [150.0, 175.0, 150.0, 175.0],
                       "episodes": 2, "los_events": [2, 4, 6, 8]})
    g = an.scenario_grid(sc)
    assert g.loc[6, 175.0] == 4.0 and g.shape == (2, 2)


def test_policy_table_splits_out_the_evtols_speed() -> None:
    """evtol_speed_over_v0 reads the eVTOL scenario rows alone (D80): eVTOLs at half their V0
    beside UAVs at V0 give 0.5 there, while speed_over_v0 stays the mean over all aircraft."""
    from tests.test_claims import synth

    t = synth()
    sc = t.scenarios.copy()
    ev = sc["type"] == "evtol"
    sc.loc[ev, "speed_ratio_sum"] = 0.5 * sc.loc[ev, "speed_ratio_sum"]
    t.scenarios = sc
    row = an.policy_table([t], 1.0).iloc[0]
    assert row["evtol_speed_over_v0"] == pytest.approx(0.5)
    assert row["speed_over_v0"] == pytest.approx(1.0)  # the "all" rows are untouched
    no_types = synth()
    no_types.scenarios = no_types.scenarios[no_types.scenarios["type"] == "all"]
    assert np.isnan(an.policy_table([no_types], 1.0).iloc[0]["evtol_speed_over_v0"])
