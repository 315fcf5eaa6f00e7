"""Tests of aamrepro.evaluation.evaluate: a small grid end to end, schemas, determinism,
consistency."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from aamrepro.analysis.metrics import pareto_scores, pareto_set
from aamrepro.config import Config, EvalConfig
from aamrepro.evaluation.baselines import MaintainPolicy, RandomPolicy
from aamrepro.evaluation.evaluate import evaluate, record_steps
from aamrepro.evaluation.grid import Scenario, grid_scenarios, scenario_rngs, simulator_for
from aamrepro.evaluation.resolvers import GeometricResolver
from aamrepro.evaluation.scenario import run_scenario
from aamrepro.evaluation.tables import SCHEMAS, load_tables
from aamrepro.sim.rollout import ACTION_COUNT_COLUMNS, LOS_CLASS_COLUMNS, OUTCOME_COLUMNS

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cfg() -> Config:
    """2 scenarios x 3 episodes (issue 4: a small evaluation runs end to end)."""
    return Config().replace(evaluate=EvalConfig(densities=(4, 6), separations_m=(150.0,),
                                                episodes=3, seed=7, workers=1))


@pytest.fixture(scope="module")
def result(cfg: Config):  # noqa: ANN201 - EvalResult
    return evaluate(RandomPolicy(), cfg, progress=False)


def test_tables_have_exactly_the_documented_columns(result) -> None:  # noqa: ANN001
    for name in ("scenarios", "episodes", "events", "steps"):
        assert list(getattr(result, name).columns) == SCHEMAS[name], name
    assert len(result.scenarios) == 2 * 3  # 2 scenarios x (uav, evtol, all)
    assert set(result.scenarios["type"]) == {"uav", "evtol", "all"}
    assert len(result.episodes) == 2 * 3
    assert len(result.steps) > 0
    assert set(result.events["kind"]) <= {"los", "collision"}


def test_documented_columns_appear_in_architecture_doc() -> None:
    """Every column of each table is named in that table's own entry of the doc (the scenario
    keys in the line above the entries)."""
    doc = (ROOT / "docs" / "architecture.md").read_text()
    section = doc[doc.index("## Result tables"):]
    section = section[:section.index("\n## ", 1)]
    keys = set(re.findall(r"`([a-z_]+)`", section.split("\n- ")[0]))
    entries = {m.group(1): m.group(2) for m in
               re.finditer(r"^- `(\w+)\.parquet`(.*?)(?=^- |\Z)", section, re.M | re.S)}
    assert set(entries) == set(SCHEMAS)
    for table, cols in SCHEMAS.items():
        named = keys | set(re.findall(r"`([a-z_]+)`", entries[table]))
        missing = [c for c in cols if c not in named]
        assert not missing, f"{table}: {missing} not in its docs/architecture.md entry"


def test_counts_are_consistent_across_tables(result) -> None:  # noqa: ANN001
    sc = result.scenarios[result.scenarios["type"] == "all"].set_index("n_agents")
    ep = result.episodes.groupby("n_agents").sum(numeric_only=True)
    ev = result.events
    for n in (4, 6):
        assert sc.loc[n, "los_events"] == ((ev["n_agents"] == n) & (ev["kind"] == "los")).sum()
        assert sc.loc[n, "collisions"] == ((ev["n_agents"] == n)
                                           & (ev["kind"] == "collision")).sum()
        for c in ("los_events", "collisions", "n_turn", "out_of_track_events",
                  "out_of_corridor_steps", "los_events_in_flight", *OUTCOME_COLUMNS):
            assert sc.loc[n, c] == ep.loc[n, c], c
        # D111: a landing action ends a flight, so an episode's landing actions are its
        # landed aircraft (the per-episode landed share of analysis.reliable relies on it)
        assert (sc.loc[n, "n_emergency_landing"] + sc.loc[n, "n_controlled_landing"]
                == sc.loc[n, "landed_emergency"] + sc.loc[n, "landed_controlled"])
        assert sc.loc[n, "reward_mean"] == pytest.approx(ep.loc[n, "reward"] / 3)
    # per-type rewards add up; a per-type pair-event count is at least its share of the total
    by_type = result.scenarios.pivot(index="n_agents", columns="type", values="reward_mean")
    np.testing.assert_allclose(by_type["uav"] + by_type["evtol"], by_type["all"])
    both = result.scenarios.pivot(index="n_agents", columns="type", values="los_events")
    assert ((both["uav"] + both["evtol"]) >= both["all"]).all()
    assert (both[["uav", "evtol"]].max(axis=1) <= both["all"]).all()
    # steps of the recorded scenarios match the episode counts; test split N//2 eVTOLs
    st = result.steps
    for n in st["n_agents"].unique():
        s = st[st["n_agents"] == n]
        e = result.episodes[result.episodes["n_agents"] == n].set_index("episode")
        per_ep = s.groupby("episode")
        assert (per_ep["action"].apply(lambda a: (a == 0).sum()) == e["n_maintain"]).all()
        assert (per_ep["los_count"].apply(lambda c: (c > 0).sum()) == e["los_agent_steps"]).all()
        np.testing.assert_allclose(per_ep["reward"].sum(), e["reward"])
        cnt = s[s["t"] == 0].groupby(["episode", "type"])["agent"].nunique().unstack()
        assert (cnt["evtol"] == n // 2).all() and (cnt["uav"] == n - n // 2).all()
    # D89-D92: the outcomes partition the aircraft of each type row; the actions chosen in LOS
    # per class are the recorded steps with los = True of that class
    for _, row in result.scenarios.iterrows():
        n = int(row["n_agents"])
        per = {"all": n, "evtol": n // 2, "uav": n - n // 2}[row["type"]]
        assert sum(int(row[c]) for c in OUTCOME_COLUMNS) == per * int(row["episodes"])
    for n in st["n_agents"].unique():
        s = st[(st["n_agents"] == n) & st["los"]]
        row = sc.loc[n]
        for col in LOS_CLASS_COLUMNS:
            assert int(row[col]) == int((s["action_class"] == col[len("n_los_"):]).sum())
    # events: i < j, durations positive, thresholds per kind
    assert (ev["i"] < ev["j"]).all() and (ev["duration_s"] >= 1).all()
    assert (ev.loc[ev["kind"] == "los", "threshold_m"] == 150.0).all()
    assert (ev.loc[ev["kind"] == "los", "min_distance_m"] < 150.0).all()


def test_same_seed_identical_tables(cfg: Config, result) -> None:  # noqa: ANN001
    again = evaluate(RandomPolicy(), cfg, progress=False)
    for name in ("scenarios", "episodes", "events", "steps"):
        pd.testing.assert_frame_equal(getattr(result, name), getattr(again, name))
    other = evaluate(RandomPolicy(), cfg.replace(evaluate=cfg.evaluate.replace(seed=8)),
                     record_steps=None, progress=False)
    assert not other.episodes["reward"].equals(result.episodes["reward"])


def test_process_pool_matches_in_process(cfg: Config, result) -> None:  # noqa: ANN001
    pooled = evaluate(RandomPolicy(), cfg, workers=2, progress=False)
    for name in ("scenarios", "episodes", "events", "steps"):
        pd.testing.assert_frame_equal(getattr(result, name), getattr(pooled, name))


def test_pareto_steps_and_record_helper(cfg: Config, result) -> None:  # noqa: ANN001
    pairs = pareto_set(pareto_scores(result.scenarios, cfg.analysis.collision_weight))
    assert result.meta["pareto_set"] == pairs
    recorded = sorted(set(zip(result.steps["n_agents"], result.steps["separation_m"])))
    assert recorded == pairs
    again = record_steps(RandomPolicy(), cfg, pairs[:1])
    mine = result.steps[(result.steps["n_agents"] == pairs[0][0])].reset_index(drop=True)
    pd.testing.assert_frame_equal(again, mine)
    explicit = evaluate(RandomPolicy(), cfg, record_steps=[(6, 150.0)], progress=False)
    assert set(explicit.steps["n_agents"]) == {6}
    pd.testing.assert_frame_equal(explicit.episodes, result.episodes)
    with pytest.raises(ValueError):
        evaluate(RandomPolicy(), cfg, scenarios=[(5, 150.0)], progress=False)


def test_recording_does_not_change_results(cfg: Config) -> None:
    sim = simulator_for(cfg, "paper")
    sc = Scenario(1, 6, 150.0)
    a = run_scenario(sim, GeometricResolver(cfg.env), sc, 3, 11, record=False)
    b = run_scenario(sim, GeometricResolver(cfg.env), sc, 3, 11, record=True)
    for t in ("scenarios", "episodes", "events"):
        pd.testing.assert_frame_equal(a[t], b[t])
    st = b["steps"]
    # risk_next of (t, agent) is the risk of (t + 1, agent) while the agent still flies
    nxt = st[["episode", "agent", "t", "risk"]].assign(t=st["t"] - 1)
    m = st.merge(nxt, on=["episode", "agent", "t"], suffixes=("", "_later"))
    np.testing.assert_allclose(m["risk_next"], m["risk_later"])
    # 'los' at t >= 1 is the previous step's outcome
    prev = st[["episode", "agent", "t", "los_count"]].assign(t=st["t"] + 1)
    m2 = st.merge(prev, on=["episode", "agent", "t"], suffixes=("", "_prev"))
    assert (m2["los"] == (m2["los_count_prev"] > 0)).all()


def test_write_and_load_atomic(tmp_path: Path, cfg: Config) -> None:
    res = evaluate(MaintainPolicy(), cfg, surveillance="ideal", record_steps=None,
                   progress=False, out_dir=tmp_path / "run")
    files = sorted(p.name for p in (tmp_path / "run").iterdir())
    assert files == ["episodes.parquet", "events.parquet", "meta.json", "scenarios.parquet",
                     "steps.parquet"]
    back = load_tables(tmp_path / "run")
    for name in ("scenarios", "episodes", "events", "steps"):
        assert list(getattr(back, name).columns) == SCHEMAS[name]
    pd.testing.assert_frame_equal(back.scenarios, res.scenarios)
    assert back.meta["surveillance"] == "ideal" and set(back.scenarios["policy"]) == {"maintain"}
    assert len(back.steps) == 0


def test_load_tables_names_missing_files(tmp_path: Path, cfg: Config) -> None:
    with pytest.raises(FileNotFoundError, match=r"missing scenarios\.parquet, .*meta\.json"):
        load_tables(tmp_path / "nowhere")
    evaluate(MaintainPolicy(), cfg, surveillance="ideal", record_steps=None, progress=False,
             out_dir=tmp_path / "run")
    (tmp_path / "run" / "events.parquet").unlink()  # a partial folder is never read as empty
    with pytest.raises(FileNotFoundError, match=r"missing events\.parquet\)"):
        load_tables(tmp_path / "run")


def test_seeds_and_grid() -> None:
    grid = grid_scenarios(EvalConfig())
    assert len(grid) == 90 and grid[0] == Scenario(0, 4, 150.0) and grid[-1].n_agents == 24
    a1, p1 = scenario_rngs(1, 3)
    a2, p2 = scenario_rngs(1, 3)
    assert a1.random() == a2.random() and p1.random() == p2.random()
    assert scenario_rngs(1, 4)[0].random() != scenario_rngs(1, 3)[0].random()


def test_encounter_scenario_is_recorded_only_when_the_pareto_runs_hold_no_los() -> None:
    """D30: beside the Pareto set, the steps of the grid's most LOS-laden scenario are recorded
    only when no Pareto scenario holds an LOS event (so F5-F7 can show a real encounter)."""
    import pandas as pd

    from aamrepro.evaluation.evaluate import _encounter_scenario

    rows = [{"type": "all", "n_agents": n, "separation_m": s, "los_events": e}
            for n, s, e in [(4, 150.0, 0), (24, 150.0, 0), (24, 350.0, 9), (12, 350.0, 9)]]
    sc = pd.DataFrame(rows + [{**r, "type": "uav"} for r in rows])
    assert _encounter_scenario(sc, [(4, 150.0), (24, 150.0)]) == (24, 350.0)  # tie -> larger N
    assert _encounter_scenario(sc, [(12, 350.0)]) is None  # a Pareto scenario has LOS
    assert _encounter_scenario(sc.assign(los_events=0), [(4, 150.0)]) is None  # no LOS at all


def _untrained_run(cfg: Config, run: Path) -> Path:
    """A run folder with untrained UAV and eVTOL policy files recorded under ``cfg``."""
    import torch

    from aamrepro.learn.dqn import QNetwork, save_policy
    from aamrepro.sim.core import EVTOL, UAV, Simulator

    sim = Simulator(cfg.env)
    for k, name in ((UAV, "uav"), (EVTOL, "evtol")):
        net = QNetwork(sim.obs_scale(k), generator=torch.Generator().manual_seed(k))
        save_policy(run / f"policy_{name}.pt", net, kind=name, config=cfg.to_dict(), seed=0,
                    episodes=0)
    return run


def test_evaluate_study_fans_out_every_grid_and_reuses_those_on_disk(tmp_path: Path,
                                                                     cfg: Config) -> None:
    """Notebook 03's fan-out (issue 17: library, not notebook): every seed's DQNs under paper
    and ideal surveillance and the baselines, each into eval_root/<name>/, in that order; with
    recompute=False a grid already on disk for this config and these policies is read back,
    and one of another config is evaluated again."""
    from aamrepro.orchestration.study_eval import evaluate_study

    small = cfg.replace(evaluate=cfg.evaluate.replace(densities=(4,), episodes=1))
    run = _untrained_run(small, tmp_path / "run")
    root = tmp_path / "eval"
    got = evaluate_study(small, {7: run}, root, baselines=["maintain"], shielded=True,
                         local=True)
    assert list(got) == ["dqn_s7", "dqn_s7_ideal", "dqn_shielded_s7", "maintain"]
    assert set(got["dqn_shielded_s7"].scenarios["policy"]) == {"dqn_shielded_s7"}
    assert sorted(d.name for d in root.iterdir() if d.is_dir()) == sorted(got)
    assert set(got["dqn_s7_ideal"].scenarios["surveillance"]) == {"ideal"}
    assert set(got["maintain"].scenarios["policy"]) == {"maintain"}
    stamp = (root / "maintain" / "meta.json").stat().st_mtime_ns
    again = evaluate_study(small, {7: run}, root, baselines=["maintain"], dqn_ideal=False,
                           recompute=False, local=True)
    assert list(again) == ["dqn_s7", "maintain"]
    assert (root / "maintain" / "meta.json").stat().st_mtime_ns == stamp  # read, not rewritten
    pd.testing.assert_frame_equal(again["maintain"].scenarios, got["maintain"].scenarios)
    other = small.replace(evaluate=small.evaluate.replace(episodes=2))
    third = evaluate_study(other, {7: run}, root, baselines=["maintain"], dqn_ideal=False,
                           recompute=False, local=True)
    assert int(third["maintain"].scenarios["episodes"].max()) == 2  # evaluated again


def test_the_shield_detector_is_chosen_by_name_and_recorded(tmp_path: Path, cfg: Config) -> None:
    """pipeline.shield_detector (D93): the shielded grids are the MVP shield's or the geometric
    one's, meta.json says which, a grid of the other shield is never reused, and a name
    outside the allowed ones is refused naming them."""
    from aamrepro.orchestration.study_eval import evaluate_study

    small = cfg.replace(evaluate=cfg.evaluate.replace(densities=(4,), separations_m=(350.0,),
                                                      episodes=1))
    run = _untrained_run(small, tmp_path / "run")
    root = tmp_path / "eval"
    got = evaluate_study(small, {7: run}, root, dqn_ideal=False, shielded=True,
                         shield_detector="mvp", local=True)
    assert got["dqn_shielded_s7"].meta["policy_object"] == "dqn_shielded_mvp"
    geo = evaluate_study(small, {7: run}, root, dqn_ideal=False, shielded=True,
                         shield_detector="geometric", recompute=False, local=True)
    assert geo["dqn_shielded_s7"].meta["policy_object"] == "dqn_shielded"  # not reused
    with pytest.raises(ValueError, match="allowed: geometric, mvp"):
        evaluate_study(small, {7: run}, root, shielded=True, shield_detector="ssd", local=True)


def test_los_origin_and_pair_type_columns(cfg: Config) -> None:
    """Issue 19 item 6: LOS events present at t = 0 apart from those that arise in flight, and
    same-type apart from mixed pairs; the scenario counts agree with the events table."""
    res = evaluate(MaintainPolicy(), cfg.replace(evaluate=cfg.evaluate.replace(
        densities=(8,), separations_m=(350.0,))), progress=False, record_steps=None)
    sc = res.scenarios.set_index("type")
    los = res.events[res.events["kind"] == "los"]
    assert int(sc.loc["all", "los_events"]) == len(los) > 0
    assert int(sc.loc["all", "los_events_at_start"]) == int(los["at_start"].sum())
    assert sc.loc["all", "los_events_at_start"] + sc.loc["all", "los_events_in_flight"] \
        == sc.loc["all", "los_events"]
    same = los["type_i"] == los["type_j"]
    assert int(sc.loc["all", "los_events_same_type"]) == int(same.sum())
    assert sc.loc["all", "los_events_same_type"] + sc.loc["all", "los_events_mixed"] \
        == sc.loc["all", "los_events"]
    uav_same = int(((los["type_i"] == "uav") & (los["type_j"] == "uav")).sum())
    assert int(sc.loc["uav", "los_events_same_type"]) == uav_same
    assert los.loc[los["at_start"], "start"].eq(0).all()  # present at start opens at t = 0
    # under maintain at 350 m most LOS are placed by the traffic model (issue 19 item 6)
    assert sc.loc["all", "los_events_at_start"] > 0
    assert not res.events.loc[res.events["kind"] == "collision", "at_start"].any()
    # maintain never changes speed; its realised speed stays near V0
    assert int(sc.loc["all", "n_speed_decrease"]) == int(sc.loc["all", "n_speed_increase"]) == 0
    steps = sc.loc["all", list(ACTION_COUNT_COLUMNS)]
    ratio = sc.loc["all", "speed_ratio_sum"] / steps.sum()
    assert 0.5 <= ratio <= 1.5


def test_hand_built_episodes_as_tables() -> None:
    """The counts of D89-D92 on the tables of two hand-placed episodes (tests.test_rollout's
    hand_built_episodes: a pair in LOS at reset, a pair that meets in flight, a controlled
    landing, a valid exit), through run_scenario with the reset replaced."""
    from tests.test_rollout import hand_built_episodes

    sim, state, act = hand_built_episodes()

    class Placed:  # the simulator, whose reset returns the hand-placed state
        def __init__(self) -> None:
            self.cfg = sim.cfg

        def reset(self, *args, **kwargs):  # noqa: ANN002, ANN003, ANN202
            return state

        def __getattr__(self, name: str):  # noqa: ANN204
            return getattr(sim, name)

    class Hand:
        name = "hand"

        def __init__(self) -> None:
            self.calls = 0

        def act(self, obs, kind, active, rng):  # noqa: ANN001, ANN201
            a = np.zeros(kind.shape, dtype=np.int64)
            if self.calls == 0:
                a[1, 0] = 5  # controlled landing at t = 0
            self.calls += 1
            return a

    out = run_scenario(Placed(), Hand(), Scenario(0, 4, 150.0), episodes=2, seed=0)
    sc = out["scenarios"].set_index("type").loc["all"]
    assert [int(sc[c]) for c in OUTCOME_COLUMNS] == [1, 0, 0, 1, 0, 0, 6]  # 8 aircraft
    assert (int(sc["los_events"]), int(sc["los_events_at_start"]),
            int(sc["los_events_in_flight"])) == (2, 1, 1)
    ev = out["events"]
    los = ev[ev["kind"] == "los"].set_index(["i", "j"])
    assert bool(los.loc[(0, 1), "at_start"]) and not bool(los.loc[(2, 3), "at_start"])
    assert 85 < los.loc[(2, 3), "min_distance_m"] < 115
    assert int(sc["n_los_maintain"]) == 100 + 2 * int(los.loc[(2, 3), "duration_s"])
    assert int(sc["n_controlled_landing"]) == 1
