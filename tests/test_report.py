"""Tests of aamrepro.presentation.report on synthetic small tables: the report over studies (issue
13 item 4) - the verdict matrix, k-of-n cells, what flips between studies, the DQN against the
baselines with intervals, determinism, and the loader of the pipeline's data layout."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_claims import Tables, paper_burden, synth, training_log

from aamrepro.analysis import claims as cl
from aamrepro.config import Config
from aamrepro.evaluation.tables import EvalResult, load_training_rewards, write_tables
from aamrepro.orchestration.study_data import load_study_data
from aamrepro.presentation import report as rp

SEEDS = (42, 43, 44)


def _other_cfg() -> Config:
    cfg = Config()
    return cfg.replace(train=cfg.train.replace(parallel_episodes=8))


def studies(observed: float | None = None) -> dict[str, rp.StudyData]:
    """``primary``: 3 seeds whose C1 verdicts are reproduced / partly / not reproduced, with
    ideal runs and the three baselines; ``literal``: 1 seed that lands (C2 flips)."""
    dqn = {42: synth(observed=observed), 43: synth(collisions=2, observed=observed),
           44: synth(collisions=40, observed=observed)}
    ideal = {s: synth(los=lambda n, s_: 0.5 * paper_burden(n, s_), surveillance="ideal")
             for s in SEEDS}
    base = {"maintain": synth(los=lambda n, s: 2 * paper_burden(n, s), policy="maintain",
                              collisions=30, observed=observed),
            "random": synth(los=lambda n, s: 3 * paper_burden(n, s), policy="random",
                            collisions=60),
            "geometric": synth(los=lambda n, s: 0.5 * paper_burden(n, s), policy="geometric",
                               collisions=0)}
    primary = rp.StudyData("primary", "World v2 (primary)", Config(), dqn, ideal,
                           {s: training_log() for s in SEEDS}, base, world="v2")
    literal = rp.StudyData("literal", "World literal", _other_cfg(), {42: synth(landing=5_000)},
                           training={42: training_log(positive=False)},
                           baselines={"maintain": base["maintain"]}, world="literal")
    return {"primary": primary, "literal": literal}


@pytest.fixture(scope="module")
def report() -> dict:
    return rp.build_study_report(studies())


def _detail(report: dict, name: str) -> str:
    """One detail file of the report (``<study>``, ``learned`` or ``methods``)."""
    return rp.render_details(report)[f"{name}.md"]


def test_matrix_rows_and_columns(report: dict) -> None:
    assert report["studies"] == ["primary", "literal"] and report["reference"] == "primary"
    assert [r["id"] for r in report["matrix"]] == [f"C{i}" for i in range(1, 13)]
    assert all(list(r["cells"]) == ["primary", "literal"] for r in report["matrix"])
    cells = {r["id"]: r["cells"] for r in report["matrix"]}
    assert cells["C1"]["primary"] == "1/3 (1 partly)"  # reproduced / partly / not reproduced
    assert cells["C2"]["primary"] == "3/3" and cells["C2"]["literal"] == cl.NOT_REPRODUCED
    assert cells["C11"]["primary"] == cl.NOT_COMPARABLE  # the paper's means exceed X3's bound
    assert cells["C1"]["literal"] == cl.REPRODUCED  # one seed: the verdict itself
    md = rp.render_markdown(report)
    assert "| id | claim | `primary` | `literal` |" in md
    # short claim names on the main file, the full text in methods.md
    assert "| C1 | ~1 collision in the grid | 1/3 (1 partly) | reproduced |" in md
    assert "| C1 | One collision in the whole grid (14 agents, 350 m) |" in _detail(
        report, "methods")
    assert md.index("## Claims x studies") < md.index("## Headline metrics") \
        < md.index("## What depends on what")
    assert "## Study" not in md and "## Reward bound" not in md  # details live beside it
    assert "[deviations](deviations.md)" in md  # linked, not embedded (issue 21 item 6)
    assert "[`primary`](replication_report/primary.md)" in md
    assert "## Reward bound (model X3)" in _detail(report, "methods")


def test_main_file_fits_on_one_screen(report: dict) -> None:
    """Issue 21 item 6: the main file is short - matrix, headline table, one row per study of
    "what depends on what", the goal line; no per-seed or per-study tables."""
    md = rp.render_markdown(report)
    assert len(md.splitlines()) <= 12 + 2 * 15 + 12  # 12 claims + a few tables' rows
    assert max(len(line) for line in md.splitlines()) < 1000
    rows = [line for line in md.splitlines() if line.startswith("| `literal` |")]
    assert len(rows) == 2  # its headline row and its depends row
    assert rows[1].startswith("| `literal` | `train.parallel_episodes` = 8 (primary: 1) | ")
    assert "C2 reproduced -> not reproduced" in rows[1]


def test_per_seed_metrics_and_intervals(report: dict) -> None:
    sec = report["sections"]["primary"]
    assert sec["seeds"] == [42, 43, 44]
    c1 = next(o for o in sec["claims_over_seeds"] if o["id"] == "C1")
    m = c1["metrics"][0]
    assert m["per_seed"] == {"42": 1.0, "43": 2.0, "44": 40.0} and m["method"] == "t"
    half = 4.302652729911275 * np.std([1.0, 2.0, 40.0], ddof=1) / np.sqrt(3)
    assert (m["lo"], m["hi"]) == pytest.approx((43 / 3 - half, 43 / 3 + half))
    assert c1["text"] == "reproduced in 1 of 3 seeds"
    md = _detail(report, "primary")
    assert "| C1 | collision events in the grid | 1.0 | 2.0 | 40.0 | 14.3 [-40.9, 69.6] | " \
           "reproduced, partly reproduced, not reproduced; reproduced in 1 of 3 seeds |" in md
    assert md.count("## Claims C1-C12, `primary`, seed ") == 3
    assert "## Claims C1-C12, `literal`, seed 42" in _detail(report, "literal")


def test_baselines_degradation_and_depends(report: dict) -> None:
    sec = report["sections"]["primary"]
    assert list(sec["baseline_rows"]) == ["maintain", "random", "geometric"]
    cmp_ = {m["key"]: m for m in sec["comparison"]}
    assert set(cmp_) >= {"los_events_per_episode", "collisions", "landing_share",
                         "los_agent_step_share"}
    col = cmp_["collisions"]
    assert col["dqn"]["mean"] == pytest.approx(43 / 3) and col["baselines"]["geometric"] == 0
    assert col["dqn_worse_than"] == ["geometric"]  # the DQN collides more than geometric
    assert "geometric" in cmp_["los_events_per_episode"]["dqn_worse_than"]
    deg = {g["key"]: g for g in sec["degradation"]}
    assert deg["los_events_per_episode"]["cost"]["mean"] > 0  # degraded surveillance costs
    assert report["sections"]["literal"]["degradation"] is None
    dep = report["depends"]
    flips = {(f["id"], f["study"]): (f["reference"], f["verdict"]) for f in dep["flips"]}
    assert flips[("C2", "literal")] == (cl.REPRODUCED, cl.NOT_REPRODUCED)
    assert ("C10", "literal") in flips and "C3" in dep["robust"]
    assert {(d["study"], d["id"]) for d in dep["seed_dependent"]} == {("primary", "C1")}
    changes = report["sections"]["literal"]["config_changes"]
    assert [c["field"] for c in changes] == ["train.parallel_episodes"]
    assert "`train.parallel_episodes` = 8 (primary: 1)" in rp.render_markdown(report)
    assert "**Caveat:**" in _detail(report, "literal")


def test_observed_los_section_only_with_its_column(report: dict) -> None:
    md = _detail(report, "primary")
    assert "LOS on observed distances beside" not in md
    assert "hold no LOS count on observed distances" in md
    with_obs = rp.build_study_report(studies(observed=0.5))
    obs = with_obs["sections"]["primary"]["observed_los"]
    assert obs["column"] == "los_agent_steps_observed"
    assert [r["policy"] for r in obs["rows"]] == ["dqn", "dqn", "dqn", "maintain"]
    row = obs["rows"][0]
    assert row["los_agent_steps"]["observed_over_true"] == pytest.approx(0.5, abs=0.01)
    assert row["los_agent_runs"]["observed_over_true"] == pytest.approx(0.5, abs=0.01)
    assert "## LOS on observed distances beside true ones, `primary`" in \
        _detail(with_obs, "primary")


def test_report_is_byte_identical(tmp_path: Path, report: dict) -> None:
    (tmp_path / "one").mkdir()
    (tmp_path / "two").mkdir()
    rp.write_report(report, tmp_path / "one" / "r.md", tmp_path / "one" / "r.json")
    again = rp.build_study_report(studies())
    rp.write_report(again, tmp_path / "two" / "r.md", tmp_path / "two" / "r.json")
    one, two = tmp_path / "one", tmp_path / "two"
    assert (one / "r.md").read_bytes() == (two / "r.md").read_bytes()
    details = sorted(p.name for p in (one / "r").iterdir())
    assert details == ["learned.md", "literal.md", "methods.md", "primary.md"]
    for name in details:
        assert (one / "r" / name).read_bytes() == (two / "r" / name).read_bytes()
    assert (one / "r.json").read_bytes() == (two / "r.json").read_bytes()
    back = json.loads((one / "r.json").read_text())
    assert back["verdict_counts"] == report["sections"]["primary"]["verdict_counts"]
    assert not list(tmp_path.glob(".*tmp*"))


def test_load_training_rewards(tmp_path: Path) -> None:
    assert load_training_rewards(tmp_path) is None
    pd.DataFrame({"episode": [2, 1], "reward": [5.0, 3.0]}).to_csv(tmp_path / "log.csv",
                                                                   index=False)
    assert load_training_rewards(tmp_path).tolist() == [3.0, 5.0]
    pd.DataFrame({"episode": [1, 2], "total_reward": [7.0, 8.0]}).to_csv(
        tmp_path / "train_log.csv", index=False)  # what aamrepro.learn.train writes
    assert load_training_rewards(tmp_path).tolist() == [7.0, 8.0]


def _write(t: Tables, d: Path) -> None:
    write_tables(EvalResult(t.scenarios, t.episodes, t.events, t.steps, t.meta), d)


def test_load_study_data(tmp_path: Path) -> None:
    params = tmp_path / "params.yaml"
    params.write_text("studies:\n"
                      "  primary: {title: Primary, world: v2, overrides: {}, seeds: [42, 43]}\n"
                      "  literal: {title: Literal, world: literal, overrides: {}, seeds: [42]}\n")
    data, runs = tmp_path / "data", tmp_path / "data" / "runs"
    for study, seeds in (("primary", (42, 43)), ("literal", (42,))):
        for s in seeds:
            _write(synth(), data / study / "eval" / f"dqn_s{s}")
    _write(synth(surveillance="ideal"), data / "primary" / "eval" / "dqn_s42_ideal")
    _write(synth(policy="maintain"), data / "primary" / "eval" / "maintain")
    (runs / "k1").mkdir(parents=True)
    pd.DataFrame({"episode": np.arange(2_000), "total_reward": training_log()}).to_csv(
        runs / "k1" / "train_log.csv", index=False)
    (runs / "index.json").write_text(json.dumps({"primary": {"42": "k1"}}))
    got = load_study_data(params, data, runs)
    assert list(got) == ["primary", "literal"]
    p = got["primary"]
    assert sorted(p.dqn) == [42, 43] and list(p.dqn_ideal) == [42]
    assert list(p.baselines) == ["maintain"] and p.title == "Primary" and p.world == "v2"
    assert p.training[42].size == 2_000 and p.training[43] is None
    assert got["literal"].cfg.env.corridor.lane_gap_m == 0.0  # the literal world's config
    out = rp.build_study_report(got)
    cells = {r["id"]: r["cells"] for r in out["matrix"]}
    assert list(cells["C1"]) == ["primary", "literal"]
    c10 = next(o for o in out["sections"]["primary"]["claims_over_seeds"] if o["id"] == "C10")
    assert c10["verdicts"] == {"42": cl.REPRODUCED, "43": cl.NOT_COMPARABLE}
    # a study of the studies: block must have its tables
    (data / "literal" / "eval" / "dqn_s42" / "scenarios.parquet").unlink()
    with pytest.raises(FileNotFoundError, match="dqn_s42"):
        load_study_data(params, data, runs)


def test_make_report_of_one_run(tmp_path: Path) -> None:
    """The one-run report (the command line's --eval): an ideal DQN grid is that seed's ideal
    run, any other grid a baseline; several studies are a params file's block instead."""
    for name, t in (("main", synth(landing=5_000)), ("ideal", synth(surveillance="ideal")),
                    ("maintain", synth(policy="maintain"))):
        _write(t, tmp_path / name)
    pd.DataFrame({"episode": np.arange(2_000), "total_reward": training_log()}).to_csv(
        tmp_path / "train_log.csv", index=False)
    out = rp.make_report(tmp_path / "main", Config(), deviations_path=None,
                         other_dirs=[tmp_path / "ideal", tmp_path / "maintain"],
                         train_dir=tmp_path, md_path=tmp_path / "r.md",
                         json_path=tmp_path / "r.json")
    assert out["studies"] == ["run"]
    prim = out["sections"]["run"]
    assert list(prim["baseline_rows"]) == ["maintain"] and prim["degradation"] is not None
    assert prim["training_episodes"] == {"42": 2_000}
    cells = {r["id"]: r["cells"] for r in out["matrix"]}
    assert cells["C2"] == {"run": cl.NOT_REPRODUCED}
    with pytest.raises(TypeError, match="ablations"):
        rp.make_report(tmp_path / "main", Config(), ablations=[])  # type: ignore[call-arg]
    with pytest.raises(FileNotFoundError):
        rp.make_report(tmp_path / "none", Config(), deviations_path=None,
                       md_path=tmp_path / "r.md", json_path=tmp_path / "r.json")


def test_cli_evaluate_then_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from aamrepro.orchestration.cli import main

    ev = tmp_path / "eval"
    # the main run must be a DQN grid under paper surveillance (issue 20): maintain stands in
    rc = main(["evaluate", "--policy", "maintain", "--policy-name", "dqn", "--out", str(ev),
               "--scenarios", "4:150,6:150", "--episodes", "2", "--workers", "1",
               "--no-progress"])
    assert rc == 0 and (ev / "scenarios.parquet").is_file()
    base = tmp_path / "baselines" / "random"
    base.parent.mkdir()
    assert main(["evaluate", "--policy", "random", "--out", str(base), "--scenarios", "4:150",
                 "--episodes", "2", "--workers", "1", "--record-steps", "none",
                 "--no-progress"]) == 0
    md, js = tmp_path / "r.md", tmp_path / "r.json"
    assert main(["report", "--eval", str(ev), "--baselines-dir", str(tmp_path / "baselines"),
                 "--md", str(md), "--json", str(js)]) == 0
    out = json.loads(js.read_text())
    assert list(out["sections"]["run"]["baseline_rows"]) == ["random"]
    assert "| C1 |" in md.read_text()
    capsys.readouterr()
    assert main(["report", "--eval", str(tmp_path / "missing"), "--md", str(md),
                 "--json", str(js)]) == 2
    with pytest.raises(SystemExit):  # --study (further one-run sections) is gone: issue 17
        main(["report", "--eval", str(ev), "--study", "no_landing", str(base),
              "--md", str(md), "--json", str(js)])


def test_report_links_the_world_audit() -> None:
    """Issue 10 item 3: a study's section shows its world audit (no learning) and links it."""
    import pandas as pd

    st = studies()
    st["primary"].audit = pd.DataFrame([
        {"world": "v2", "policy": "maintain", "start_los_share": 0.28,
         "los_agent_step_share": 0.16, "los_events_per_episode": 3.7, "in_lane_share_t50": 1.0,
         "return_continuation": 4.8},
        {"world": "literal", "policy": "maintain", "start_los_share": 0.97,
         "los_agent_step_share": 0.84, "los_events_per_episode": 38.4,
         "in_lane_share_t50": 0.03, "return_continuation": -977.0}])
    rep = rp.build_study_report(st)
    sec = _detail(rep, "primary")
    assert "## The world without learning, `primary`" in sec
    assert "figures/primary/X0_world_audit.png" in sec
    assert "| literal | maintain | 97.0 % |" in sec
    assert "The world without learning" not in _detail(rep, "literal")  # it has no audit


# ------------------------------------------------------------------ issue 19 items 3, 4 and 6
def _with_shield(goal: bool) -> dict[str, rp.StudyData]:
    """``primary`` with a shielded DQN per seed (a quarter of the traffic's LOS burden, no
    collision) and a geometric resolver that leaves the corridor (3 invalid exits a cell)."""
    st = studies()
    geo = st["primary"].baselines["geometric"]
    geo.scenarios["invalid_exits"] = 3
    factor = 0.25 if goal else 0.75  # geometric's burden is 0.5 x
    st["primary"].shielded = {
        s: synth(los=lambda n, s_: factor * paper_burden(n, s_), policy="dqn_shielded_s42",
                 collisions=0, later=True) for s in SEEDS}
    return st


def test_learned_vs_baselines_table_with_computed_verdicts() -> None:
    rep = rp.build_study_report(_with_shield(goal=True))
    sec = rep["sections"]["primary"]
    cmp_ = {m["key"]: m for m in sec["comparison"]}
    los = cmp_["los_agent_step_share"]
    # DQN seeds carry twice geometric's burden and half maintain's: computed, not asserted
    assert los["verdicts"]["geometric"] == "worse" and los["verdicts"]["maintain"] == "better"
    # the synthetic seeds are identical (a zero-width interval) at half geometric's burden
    assert los["shielded_verdicts"]["geometric"] == "better"
    assert cmp_["speed_over_v0"]["verdicts"] == {}  # no direction: no verdict
    assert 0.0 <= los["dqn"]["lo"] <= los["dqn"]["hi"] <= 1.0 and los["dqn"]["scale"] == "logit"
    md = _detail(rep, "primary")
    assert "## Does the learned policy resolve conflicts? `primary` (whole grid)" in md
    assert "| metric | DQN (3 seeds (42, 43, 44)) | shielded DQN (geometric shield) | " \
           "maintain | random | geometric | DQN vs geometric | DQN vs maintain | " \
           "shielded vs geometric | shielded vs maintain |" in md
    assert "| invalid exits (lower is better) |" in md and "| mean speed / V0 |" in md
    assert "| eVTOL mean speed / V0 |" in md


def test_summary_across_studies_and_goal() -> None:
    rep = rp.build_study_report(_with_shield(goal=True))
    learned = rep["learned"]
    assert [r["study"] for r in learned["rows"]] == ["primary", "literal"]
    row = learned["rows"][0]
    assert set(row["metrics"]) == set(rp.SUMMARY_METRICS)
    assert row["metrics"]["los_agent_step_share"]["baselines"]["geometric"] == pytest.approx(
        rep["sections"]["primary"]["baseline_rows"]["geometric"]["los_agent_step_share"])
    assert row["resolves"]["dqn"]["geometric"] == "worse"
    assert learned["rows"][1]["resolves"]["shielded"] is None  # literal has no shielded grid
    met = learned["goal"]["met"]
    assert [(g["study"], g["policy"]) for g in met] == [("primary", "dqn_shielded")]
    main = rp.render_markdown(rep)
    assert "**met** by `primary` `dqn_shielded`" in main
    table = _detail(rep, "learned")
    assert table.count("\n| `") == 2  # one row per study
    assert "DQN worse; S " in table
    # the shielded DQN above geometric's LOS share: the goal is not met, and says why
    rep2 = rp.build_study_report(_with_shield(goal=False))
    assert not rep2["learned"]["goal"]["met"]
    shield = next(g for g in rep2["learned"]["goal"]["candidates"]
                  if g["policy"] == "dqn_shielded")
    assert shield["checks"] == {"los": False, "valid_exits": True, "invalid_exits": True,
                                "collisions": True, "landings": True}
    assert ("`primary` `dqn_shielded` 4/5 against `geometric` (fails LOS share;"
            in rp.render_markdown(rep2))


def test_best_classical_resolver_by_name() -> None:
    """The goal compares against the classical resolver with the lowest LOS share (issue 29),
    never maintain or random, and names it."""
    sec = {"comparison": [{"key": "los_agent_step_share", "baselines": {
        "maintain": 0.001, "random": 0.2, "geometric": 0.05, "mvp": 0.03, "vo": float("nan")}}]}
    assert rp.best_classical(sec) == "mvp"
    sec["comparison"][0]["baselines"]["vo"] = 0.03  # a tie: registry order (mvp first)
    assert rp.best_classical(sec) == "mvp"
    assert rp.best_classical({"comparison": [{"key": "los_agent_step_share",
                                              "baselines": {"maintain": 0.1}}]}) is None


def test_los_origin_table() -> None:
    rep = rp.build_study_report(studies())
    rows = {r["policy"]: r for r in rep["sections"]["primary"]["los_origin"]}
    assert list(rows) == ["dqn", "maintain", "random", "geometric"]
    # synth: half of every scenario's LOS events present at t = 0, all same-type
    assert rows["dqn"]["los_at_start_share"]["mean"] == pytest.approx(0.5, abs=0.01)
    assert rows["maintain"]["los_mixed_per_episode"]["mean"] == 0.0
    md = _detail(rep, "primary")
    assert "## Where the LOS events come from, `primary`" in md
    assert "| policy | LOS events / episode | present at t = 0 | arisen in flight / episode |" \
        in md


def test_load_study_data_reads_the_shielded_grids(tmp_path: Path) -> None:
    params = tmp_path / "params.yaml"
    params.write_text("studies:\n"
                      "  primary: {title: Primary, world: v2, overrides: {}, seeds: [42]}\n")
    data = tmp_path / "data"
    _write(synth(policy="dqn_s42"), data / "primary" / "eval" / "dqn_s42")
    _write(synth(policy="dqn_shielded_s42"), data / "primary" / "eval" / "dqn_shielded_s42")
    got = load_study_data(params, data, tmp_path / "runs")
    assert list(got["primary"].shielded) == [42]
    assert rp.build_study_report(got)["sections"]["primary"]["shielded_rows"]


# --------------------------------------------------------------------------------------------
# Issue 28: outcomes per aircraft, conflicts by origin, words from the interval rule
# --------------------------------------------------------------------------------------------
def _later_studies() -> dict[str, rp.StudyData]:
    """``studies()`` with the issue-28 columns; ``literal``'s DQN lands 5,000 aircraft-actions
    (one per landed aircraft) and pays progress (another reward definition)."""
    st = _with_shield(goal=True)
    st["primary"].dqn = {42: synth(later=True), 43: synth(collisions=2, later=True),
                         44: synth(collisions=40, later=True)}
    lit = st["literal"]
    lit.dqn = {42: synth(landing=500, later=True)}
    lit.cfg = lit.cfg.replace(env=lit.cfg.env.replace(
        reward=lit.cfg.env.reward.replace(progress=True)))
    return st


def test_header_sentences_use_the_interval_rule_words() -> None:
    rep = rp.build_study_report(_later_studies())
    md = rp.render_markdown(rep)
    head = md[md.index("## What the tables say"):md.index("## Claims x studies")]
    cmp_ = {m["key"]: m for m in rep["sections"]["primary"]["comparison"]}
    # the DQN's LOS share is worse than geometric's and better than maintain's by the rule
    assert cmp_["los_agent_step_share"]["verdicts"] == {"maintain": "better", "random": "better",
                                                       "geometric": "worse"}
    assert "above geometric's 2.2 %, below maintain's 8.7 %" in head
    # equal valid exits: the interval contains the value -> never "above" / "below"
    assert "valid exits 100.0 % [100.0, 100.0] (not distinguishable from geometric's" in head
    # a one-seed study gets no comparison word at all
    lit = next(line for line in head.splitlines() if line.startswith("- `literal`"))
    assert "one seed, no interval; maintain" in lit
    assert " above " not in lit and " below " not in lit
    # every number of the header is in the JSON it was made from
    share = cmp_["landed_aircraft_share"]["dqn"]["mean"]
    assert f"aircraft that land {100 * share:.1f} %" in head


def test_outcomes_sum_to_one_and_the_caveat_counts_aircraft() -> None:
    rep = rp.build_study_report(_later_studies())
    lit = rep["sections"]["literal"]
    dqn = next(r for r in lit["outcomes"] if r["policy"] == "dqn")
    assert dqn["total"] == pytest.approx(1.0)
    landed = dqn["landed_emergency_share"]["mean"]
    allr = synth().scenarios.query("type == 'all'")
    aircraft = float((allr["n_agents"] * allr["episodes"]).sum())
    assert landed == pytest.approx(500 / aircraft)  # per aircraft: 500 of the grid's aircraft
    assert landed > 0.01 and "of the DQN's aircraft land" in lit["caveat"]
    assert rep["sections"]["primary"]["caveat"] is None
    md = _detail(rep, "literal")
    assert "## How each aircraft's flight ends, `literal` (share of aircraft)" in md
    # older tables: the caveat falls back on the actions and says so
    old = rp.build_study_report(studies())["sections"]["literal"]["caveat"]
    assert "hold no per-aircraft outcome" in old
    # the goal counts a landing as a failure
    goal = next(g for g in rep["learned"]["goal"]["candidates"] if g["study"] == "literal")
    assert goal["checks"]["landings"] is False


def test_conflicts_by_threshold_and_pair_type() -> None:
    rep = rp.build_study_report(_later_studies())
    rows = rep["sections"]["primary"]["conflicts"]
    dqn150 = next(r for r in rows if r["policy"] == "dqn" and r["separation_m"] == 150.0)
    # synth: half of the LOS events at t = 0, all UAV-UAV, severity 0.5
    assert dqn150["at_start:all:per_episode"]["mean"] == pytest.approx(
        dqn150["in_flight:all:per_episode"]["mean"], rel=0.2)
    assert dqn150["in_flight:uav-evtol:per_episode"]["mean"] == 0.0
    assert dqn150["in_flight:all:severity_q50"]["mean"] == pytest.approx(0.5)
    assert {r["policy"] for r in rows} == {"dqn", "dqn_shielded", "maintain", "random",
                                           "geometric"}
    assert "## LOS events by origin, pair type and threshold, `primary`" in _detail(
        rep, "primary")


def test_rewards_and_c10_only_within_one_reward_definition() -> None:
    rep = rp.build_study_report(_later_studies())
    dep = rep["depends"]
    assert not any(f["id"] == "C10" for f in dep["flips"])
    assert dep["reward_incomparable"] == [{"id": "C10", "study": "literal",
                                           "fields": ["env.reward.progress"]}]
    assert "C10" not in dep["robust"]
    md = rp.render_markdown(rep)
    assert "C10 not comparable (the reward definition changes: `env.reward.progress`)" in md
    learned = _detail(rep, "learned")
    assert "(R1) " in learned and "(R2) " in learned
    assert "R2 = `literal`'s (changes `env.reward.progress`)" in learned


def test_secondary_c4_c6_beside_the_primary() -> None:
    rep = rp.build_study_report(_later_studies())
    cells = {r["id"]: r["cells"] for r in rep["matrix"]}
    assert cells["C4"]["primary"] == "3/3; secondary: 3/3"
    assert cells["C6"]["primary"].startswith("3/3; secondary: ")
    assert "; secondary" not in cells["C5"]["primary"]
    assert "(secondary reading)" in _detail(rep, "primary")
