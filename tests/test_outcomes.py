"""Per-aircraft outcomes and LOS events by origin (aamrepro.analysis.outcomes, D89-D92)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aamrepro.analysis import metrics as an
from aamrepro.analysis import outcomes as oc
from aamrepro.sim.rollout import ACTION_COUNT_COLUMNS, OUTCOME_COLUMNS


def _scenario(sep: float, outcomes: dict[str, int], episodes: int = 2, n: int = 4,
              steps: int = 360, **extra: object) -> dict[str, object]:
    row = {"policy": "p", "surveillance": "paper", "n_agents": n, "separation_m": sep,
           "type": "all", "episodes": episodes, **{c: 0 for c in ACTION_COUNT_COLUMNS},
           **{c: 0 for c in OUTCOME_COLUMNS}, **outcomes, **extra}
    row["n_maintain"] = steps  # agent-steps: flight hours = steps x dt / 3600
    return row


def test_outcome_shares_count_aircraft_and_sum_to_one() -> None:
    # 8 aircraft: 1 landed (controlled), 1 emergency landing, 2 valid exits, 4 still flying
    sc = pd.DataFrame([_scenario(150.0, {"landed_controlled": 1, "landed_emergency": 1,
                                         "valid_exits": 2, "flying_at_horizon": 4})])
    out = oc.outcome_shares(sc).iloc[0]
    assert out["aircraft"] == 8
    assert out["landed_share"] == pytest.approx(0.25)
    assert out["valid_exits_share"] == pytest.approx(0.25)
    assert out["flying_at_horizon_share"] == pytest.approx(0.5)
    assert sum(out[f"{c}_share"] for c in OUTCOME_COLUMNS) == pytest.approx(1.0)
    assert out["missing"] == ""


def test_outcome_shares_of_older_tables_are_nan_not_zero() -> None:
    sc = pd.DataFrame([_scenario(150.0, {"valid_exits": 2})]).drop(
        columns=["landed_controlled", "landed_emergency", "collided", "flying_at_horizon"])
    out = oc.outcome_shares(sc).iloc[0]
    assert out["aircraft"] == 8  # N x episodes, the testing split
    assert out["valid_exits_share"] == pytest.approx(0.25)
    assert np.isnan(out["landed_share"]) and np.isnan(out["flying_at_horizon_share"])
    assert "landed_controlled" in out["missing"]


@settings(max_examples=50, deadline=None)
@given(st.lists(st.lists(st.integers(0, 30), min_size=len(OUTCOME_COLUMNS),
                         max_size=len(OUTCOME_COLUMNS)), min_size=1, max_size=5),
       st.sampled_from(["all", "uav", "evtol"]))
def test_outcome_shares_sum_to_one(rows: list[list[int]], type_: str) -> None:
    sc = pd.DataFrame([dict(_scenario(150.0 + 25 * k, dict(zip(OUTCOME_COLUMNS, r))),
                            type=type_) for k, r in enumerate(rows)])
    out = oc.outcome_shares(sc, type_=type_)
    total = sum(out[f"{c}_share"] for c in OUTCOME_COLUMNS)
    ok = out["aircraft"] > 0
    assert np.allclose(total[ok], 1.0)
    assert out.loc[ok, "landed_share"].between(0, 1).all()


def test_pair_type_is_order_free() -> None:
    assert oc.pair_type(["uav", "evtol", "evtol", "uav"],
                        ["uav", "uav", "evtol", "evtol"]).tolist() == [
        "uav-uav", "uav-evtol", "evtol-evtol", "uav-evtol"]


def _events(rows: list[tuple[float, bool, str, str, float, float]]) -> pd.DataFrame:
    return pd.DataFrame([{"policy": "p", "surveillance": "paper", "n_agents": 4,
                          "separation_m": sep, "episode": 0, "i": 0, "j": 1, "type_i": ti,
                          "type_j": tj, "kind": "los", "start": 0 if at0 else 5,
                          "duration_s": dur, "min_distance_m": dmin, "threshold_m": sep,
                          "open_at_end": False, "at_start": at0}
                         for sep, at0, ti, tj, dur, dmin in rows])


def test_conflict_table_by_origin_pair_type_and_threshold() -> None:
    # s = 150: one event present at reset (UAV-UAV, 50 s, d_min 75 m) and two arisen in
    # flight (UAV-eVTOL 2 s at 120 m, eVTOL-UAV 4 s at 30 m); s = 300: none.
    # 360 agent-steps of 1 s per scenario = 0.1 flight hours.
    sc = pd.DataFrame([_scenario(150.0, {}), _scenario(300.0, {})])
    ev = _events([(150.0, True, "uav", "uav", 50.0, 75.0),
                  (150.0, False, "uav", "evtol", 2.0, 120.0),
                  (150.0, False, "evtol", "uav", 4.0, 30.0)])
    ct = oc.conflict_table(sc, ev, dt=1.0)
    assert len(ct) == 2 * 3 * 4  # thresholds x origins x pair types
    row = ct.set_index(["separation_m", "origin", "pair_type"])
    fl = row.loc[(150.0, "in_flight", "uav-evtol")]
    assert fl["events"] == 2 and fl["per_episode"] == pytest.approx(1.0)
    assert fl["per_fh"] == pytest.approx(20.0)
    assert fl["duration_s_q50"] == pytest.approx(3.0) and fl["duration_s_max"] == 4.0
    assert fl["severity_max"] == pytest.approx(0.8)  # 1 - 30/150
    assert fl["severity_mean"] == pytest.approx((0.2 + 0.8) / 2)
    assert row.loc[(150.0, "at_start", "uav-uav"), "events"] == 1
    assert row.loc[(150.0, "all", "all"), "events"] == 3
    assert row.loc[(150.0, "in_flight", "uav-uav"), "events"] == 0
    empty = row.loc[(300.0, "all", "all")]
    assert empty["events"] == 0 and np.isnan(empty["duration_s_mean"])
    # the splits add up: origins and pair types partition the events
    for sep in (150.0, 300.0):
        assert row.loc[(sep, "all", "all"), "events"] == sum(
            row.loc[(sep, o, p), "events"] for o in oc.ORIGINS for p in oc.PAIR_TYPES)


def test_policy_table_counts_landings_per_aircraft_and_in_flight_per_hour() -> None:
    from tests.test_claims import synth

    t = synth(landing=6)  # 6 emergency-landing actions in one scenario
    old = an.policy_table([t], 1.0, columns=None).iloc[0]
    assert np.isnan(old["landed_aircraft_share"])  # older tables: NaN, never 0
    sc = t.scenarios.copy()
    for c in ("landed_emergency", "landed_controlled", "collided", "flying_at_horizon"):
        sc[c] = 0
    sc.loc[sc["n_emergency_landing"] > 0, "landed_emergency"] = 6  # each ended one flight
    t.scenarios = sc
    row = an.policy_table([t], 1.0, columns=None).iloc[0]
    assert row["landed_aircraft_share"] == pytest.approx(6 / row["aircraft"])
    assert row["landed_emergency_share"] == pytest.approx(6 / row["aircraft"])
    # one action per landed aircraft against 50 per flying one: the action share hides them
    assert row["landed_aircraft_share"] > 10 * row["landing_share"]
    assert row["los_in_flight_per_fh"] == pytest.approx(
        row["los_events_in_flight"] / row["flight_hours"])
