"""Tests of aamrepro.study.report on synthetic small tables: verdicts flip when the numbers change."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from aamrepro.config import Config
from aamrepro.study import report as rp
from aamrepro.study.evaluate import SCHEMAS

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
          policy: str = "dqn", surveillance: str = "paper") -> Tables:
    safe = safe if safe is not None else rp.PAPER["C5"]
    los_shares = los_shares if los_shares is not None else rp.PAPER["C6"]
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
            row = dict(k, episodes=EPISODES, los_events=n_los, los_agent_steps=n_los * 2,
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
                                    min_distance_m=0.5 * s, threshold_m=s, open_at_end=False))
            for q in range(n_col):
                ev_rows.append(dict(k, episode=q, i=0, j=1, type_i="uav", type_j="uav",
                                    kind="collision", start=5, duration_s=1.0,
                                    min_distance_m=5.0, threshold_m=10.0, open_at_end=False))
            # steps only for the paper's Pareto set (what the evaluation would record)
            if (n, s) in rp.PAPER_T5:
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
    return Tables(pd.DataFrame(sc_rows)[SCHEMAS["scenarios"]],
                  pd.DataFrame(ep_rows)[SCHEMAS["episodes"]],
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


def verdicts(tables: Tables, **kw: Any) -> dict[str, str]:
    out = rp.build_report(tables, Config(), **kw)
    return {c["id"]: c["verdict"] for c in out["claims"]}


@pytest.fixture(scope="module")
def paper_like() -> dict[str, str]:
    return verdicts(synth(), training_rewards=training_log())


def test_paper_like_tables_reproduce(paper_like: dict[str, str]) -> None:
    for cid in ("C1", "C2", "C3", "C4", "C5", "C6", "C7", "C8", "C9", "C10", "C12"):
        assert paper_like[cid] == rp.REPRODUCED, cid
    # the paper's means exceed the X3 reward bound: C11 cannot be compared
    assert paper_like["C11"] == rp.NOT_COMPARABLE


def test_c1_c2_flip() -> None:
    assert verdicts(synth(collisions=2))["C1"] == rp.PARTLY  # 2 in 360 episodes
    assert verdicts(synth(collisions=40))["C1"] == rp.NOT_REPRODUCED
    assert verdicts(synth(landing=3))["C2"] == rp.PARTLY
    assert verdicts(synth(landing=2_000))["C2"] == rp.NOT_REPRODUCED


def test_c3_c12_flip() -> None:
    flat_s = verdicts(synth(los=lambda n, s: 10.0 * n))
    assert flat_s["C3"] == rp.PARTLY
    down = verdicts(synth(los=lambda n, s: 1000.0 - 10 * n - s))
    assert down["C3"] == rp.NOT_REPRODUCED
    assert verdicts(synth(ooc=lambda n, s: s))["C12"] == rp.NOT_REPRODUCED
    weak = verdicts(synth(ooc=lambda n, s: float(n in (4, 18, 24))))  # rho(N) ~ 0.1, no s trend
    assert weak["C12"] == rp.PARTLY


def test_c4_c5_c6_c7_flip() -> None:
    assert verdicts(synth(durations=(3, 3, 1)))["C4"] == rp.NOT_REPRODUCED
    near = {"maintain": 0.70, "turn": 0.10, "vertical": 0.15, "landing": 0.0, "speed": 0.05}
    assert verdicts(synth(safe=near))["C5"] == rp.PARTLY
    all_maintain = {"maintain": 1.0, "turn": 0.0, "vertical": 0.0, "landing": 0.0, "speed": 0.0}
    v = verdicts(synth(los_shares=all_maintain))
    assert v["C6"] == rp.NOT_REPRODUCED and v["C5"] == rp.REPRODUCED
    v = verdicts(synth(safe=all_maintain, los_shares=all_maintain))
    assert v["C7"] == rp.NOT_COMPARABLE  # no turn or vertical agent-step at all
    assert verdicts(synth(turn_red=0.1, vert_red=0.3))["C7"] == rp.NOT_REPRODUCED


def test_c8_c9_flip() -> None:
    # LOS rises with N only: the front is (4, s_min) ... at every N, s = 150
    v = verdicts(synth(los=lambda n, s: 10.0 * n + s / 100))
    assert v["C8"] == rp.PARTLY  # 5 of the paper's 6 plus (4, 150): Jaccard 5/7
    v = verdicts(synth(los=lambda n, s: 1.0))  # every burden equal: only N = 24 rows survive
    assert v["C8"] == rp.NOT_REPRODUCED
    assert verdicts(synth(reward_cv=0.3))["C9"] == rp.NOT_REPRODUCED
    claim = rp._c8(rp.PAPER["C8"])
    assert claim.verdict == rp.REPRODUCED and claim.ours["jaccard"] == 1.0


def test_c10_c11_flip() -> None:
    t = synth()
    assert verdicts(t)["C10"] == rp.NOT_COMPARABLE  # no training log
    assert verdicts(t, training_rewards=training_log(converged=False))["C10"] == rp.PARTLY
    assert verdicts(t, training_rewards=training_log(positive=False))["C10"] == rp.PARTLY
    assert verdicts(t, training_rewards=np.zeros(50))["C10"] == rp.NOT_COMPARABLE
    ours = {k: 100.0 + 20 * k[0] for k in rp.PAPER_T5}  # within the bound and equal to ours
    assert verdicts(t, paper_means=ours)["C11"] == rp.REPRODUCED
    far = {k: 0.3 * v for k, v in ours.items()}
    assert verdicts(t, paper_means=far)["C11"] == rp.NOT_REPRODUCED


def test_report_files_and_tables(tmp_path: Path) -> None:
    main = synth()
    ideal = synth(los=lambda n, s: 0.5 * paper_burden(n, s), surveillance="ideal")
    base = synth(los=lambda n, s: 2 * paper_burden(n, s), policy="maintain", collisions=30)
    out = rp.build_report(main, Config(), others=[ideal, base],
                          training_rewards=training_log(), deviations_md="# Deviations\n\nX1")
    assert [p["policy"] for p in out["policies"]] == ["dqn", "dqn", "maintain"]
    deg = out["degradation"]
    assert deg["los_events_per_episode"]["cost"] > 0  # degraded surveillance costs LOS events
    t5 = {(r["n_agents"], r["separation_m"]): r for r in out["t5_paper_configs"]}
    assert t5[(4, 175.0)]["paper_mean"] == pytest.approx(1146.962)
    assert t5[(4, 175.0)]["ours_cv"] == pytest.approx(0.05, abs=0.02)
    assert out["reward_bound"]["per_agent_step_bound"] == pytest.approx(1.7)
    assert out["reward_bound"]["episode_bound_4_agents"] == pytest.approx(340.0)
    rp.write_report(out, tmp_path / "r.md", tmp_path / "r.json")
    md = (tmp_path / "r.md").read_text()
    assert "| C8 |" in md and "**reproduced**" in md and "## Deviations" in md
    assert "\n## Deviations (docs/deviations.md)\n\n## Deviations\n" in md  # heading nested
    back = json.loads((tmp_path / "r.json").read_text())
    assert [c["id"] for c in back["claims"]] == [f"C{i}" for i in range(1, 13)]
    assert not list(tmp_path.glob(".*tmp*"))
    # deterministic: the same tables give the same report
    again = rp.build_report(main, Config(), others=[ideal, base],
                            training_rewards=training_log(), deviations_md="# Deviations\n\nX1")
    assert rp.render_markdown(again) == md


def test_load_training_rewards(tmp_path: Path) -> None:
    assert rp.load_training_rewards(tmp_path) is None
    pd.DataFrame({"episode": [2, 1], "reward": [5.0, 3.0]}).to_csv(tmp_path / "log.csv",
                                                                   index=False)
    assert rp.load_training_rewards(tmp_path).tolist() == [3.0, 5.0]


def test_cli_evaluate_then_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from aamrepro.study.cli import main

    ev = tmp_path / "eval"
    rc = main(["evaluate", "--policy", "maintain", "--out", str(ev), "--scenarios",
               "4:150,6:150", "--episodes", "2", "--workers", "1", "--no-progress"])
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
    assert [p["policy"] for p in out["policies"]] == ["maintain", "random"]
    assert "| C1 |" in md.read_text()
    capsys.readouterr()
    assert main(["evaluate", "--policy", "dqn", "--out", str(tmp_path / "x")]) == 2
    assert "needs --train-dir" in capsys.readouterr().err
    assert main(["evaluate", "--policy", "maintain", "--out", str(tmp_path / "y"),
                 "--scenarios", "5:150"]) == 2
    assert main(["report", "--eval", str(tmp_path / "missing")]) == 2
    # an ablation section from the command line (here: the random run as the "ablation")
    assert main(["report", "--eval", str(ev), "--ablation", "no_landing", str(base),
                 "--md", str(md), "--json", str(js)]) == 0
    assert list(json.loads(js.read_text())["ablations"]) == ["no_landing"]
    assert "Ablation" in md.read_text()
    capsys.readouterr()
    assert main(["report", "--eval", str(ev), "--ablation", "no_landing"]) == 2
    assert "NAME EVAL_DIR" in capsys.readouterr().err
    assert main(["report", "--eval", str(ev), "--ablation", "x", str(tmp_path / "nope")]) == 2


def _ablation_cfg() -> Config:
    cfg = Config()
    return cfg.replace(train=cfg.train.replace(parallel_episodes=8))


def test_ablation_section_has_its_own_computed_verdicts(tmp_path: Path) -> None:
    main = synth(landing=5_000)  # landings dominate the primary run: C2 not reproduced
    abl_tables = synth(collisions=40)  # no landing, but many collisions: C1 not reproduced
    ab = rp.Ablation("no_landing", abl_tables, cfg=_ablation_cfg(),
                     training_rewards=training_log(positive=False))
    out = rp.build_report(main, Config(), training_rewards=training_log(), ablations=[ab])
    prim = {c["id"]: c["verdict"] for c in out["claims"]}
    sec = out["ablations"]["no_landing"]
    abl = {c["id"]: c["verdict"] for c in sec["claims"]}
    assert [c["id"] for c in sec["claims"]] == [f"C{i}" for i in range(1, 13)]
    assert prim["C2"] == rp.NOT_REPRODUCED and abl["C2"] == rp.REPRODUCED
    assert prim["C1"] == rp.REPRODUCED and abl["C1"] == rp.NOT_REPRODUCED
    assert prim["C10"] == rp.REPRODUCED and abl["C10"] == rp.PARTLY  # its own training log
    # the verdicts are the ones the ablation's tables give on their own
    assert abl == verdicts(abl_tables, training_rewards=training_log(positive=False))
    assert sum(sec["verdict_counts"].values()) == 12
    assert {(d["id"], d["primary"], d["ablation"]) for d in sec["changed_verdicts"]} >= {
        ("C1", rp.REPRODUCED, rp.NOT_REPRODUCED), ("C2", rp.NOT_REPRODUCED, rp.REPRODUCED),
        ("C10", rp.REPRODUCED, rp.PARTLY)}
    assert sec["title"] == "landing actions not allowed"
    assert {c["field"] for c in sec["config_changes"]} == {"train.parallel_episodes"}
    cmp_ = sec["comparison"]
    assert cmp_["landing_share"]["primary"] > 0.01 and cmp_["landing_share"]["ablation"] == 0
    assert cmp_["landing_share"]["difference"] == pytest.approx(
        -cmp_["landing_share"]["primary"])
    assert "C2 not reproduced -> reproduced" in sec["summary"]
    assert "landing share of all actions from 1.89 % to 0.00 %" in sec["summary"]
    t5 = {(r["n_agents"], r["separation_m"]): r for r in sec["t5_paper_configs"]}
    assert t5[(4, 175.0)]["paper_mean"] == pytest.approx(1146.962)
    assert np.isfinite(t5[(4, 175.0)]["ours_mean"])
    # the ablation (same policy name as the primary) gets a row of its own in the comparison
    assert [p["policy"] for p in out["policies"]] == ["dqn", "dqn_no_landing"]
    assert "ablation `no_landing` below" in out["caveats"][0]

    rp.write_report(out, tmp_path / "r.md", tmp_path / "r.json")
    md = (tmp_path / "r.md").read_text()
    # the top says the primary result first, then the ablation's, before any claim table
    top = md[:md.index("## Claims C1-C12")]
    assert top.index("**Primary result**") < top.index("**Ablation `no_landing`")
    assert "C2 not reproduced -> reproduced" in top
    assert md.count("| C2 |") == 2 and "\n## Ablation: landing actions not allowed\n" in md
    assert md.index("## Ablation: landing actions not allowed") < md.index("## Verdict rules")
    assert "### T5: testing-reward stability, ablation `no_landing`" in md
    assert "`train.parallel_episodes` = 8 (primary: 1)" in md
    back = json.loads((tmp_path / "r.json").read_text())
    assert list(back["ablations"]) == ["no_landing"]
    assert back["ablations"]["no_landing"]["verdict_counts"] == sec["verdict_counts"]


def test_report_without_ablations() -> None:
    out = rp.build_report(synth(), Config())
    assert out["ablations"] == {}
    md = rp.render_markdown(out)
    assert "## Ablation" not in md and "**Primary result**" not in md


def test_make_report_with_an_ablation(tmp_path: Path) -> None:
    from aamrepro.study.evaluate import EvalResult, write_tables

    for name, t in (("main", synth(landing=5_000)), ("abl", synth())):
        write_tables(EvalResult(t.scenarios, t.episodes, t.events, t.steps, t.meta),
                     tmp_path / name)
    pd.DataFrame({"episode": np.arange(2_000), "total_reward": training_log()}).to_csv(
        tmp_path / "train_log.csv", index=False)
    out = rp.make_report(tmp_path / "main", Config(), deviations_path=None,
                         md_path=tmp_path / "r.md", json_path=tmp_path / "r.json",
                         ablations=[{"name": "no_landing", "eval_dir": tmp_path / "abl",
                                     "train_dir": tmp_path, "cfg": _ablation_cfg()}])
    sec = out["ablations"]["no_landing"]
    assert sec["run"]["training_episodes"] == 2_000
    assert {c["id"]: c["verdict"] for c in sec["claims"]}["C2"] == rp.REPRODUCED
    with pytest.raises(FileNotFoundError, match="ablation no_landing"):
        rp.make_report(tmp_path / "main", Config(), deviations_path=None,
                       md_path=tmp_path / "r.md", json_path=tmp_path / "r.json",
                       ablations=[{"name": "no_landing", "eval_dir": tmp_path / "none"}])
