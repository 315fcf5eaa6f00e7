"""Tests of aamrepro.analysis.answer and aamrepro.presentation.answer (issue 31 items 3, 4):
the best classical resolver, the statistics rows, the one-seed and level verdicts, the answer
per world and its text (hand-built tables where a value is checked by hand, a small real grid
where the pieces must fit together)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from aamrepro.analysis import answer as A
from aamrepro.analysis.stats import BETTER, NO_INTERVAL, UNDECIDED, WORSE
from aamrepro.presentation import answer as T
from aamrepro.sim.rollout import ACTION_COUNT_COLUMNS

REPS = 400


def _grid(los_in_flight: list[int], maintain_steps: int = 3600, landed: int = 0,
          valid: int = 1) -> SimpleNamespace:
    """A scenarios table of len(los_in_flight) scenarios (N = 2, 1 episode each)."""
    rows = []
    for k, v in enumerate(los_in_flight):
        rows.append({"policy": "p", "surveillance": "paper", "n_agents": 2,
                     "separation_m": 150.0 + 25 * k, "type": "all", "episodes": 1,
                     "los_events_in_flight": v, "los_agent_steps": v,
                     **{c: 0 for c in ACTION_COUNT_COLUMNS}, "n_maintain": maintain_steps,
                     "landed_emergency": landed, "landed_controlled": 0,
                     "valid_exits": valid, "invalid_exits": 0, "reward_mean": 0.0})
    return SimpleNamespace(scenarios=pd.DataFrame(rows), episodes=None, meta={})


def test_pooled_value_is_the_ratio_of_totals() -> None:
    # 2 + 4 in-flight LOS events over 2 x 3600 agent-steps of 1 s = 2 flight hours -> 3 / h
    assert A.pooled_value(_grid([2, 4]), "los_in_flight_per_fh", 1.0) == pytest.approx(3.0)
    # dt = 2 s doubles the hours flown
    assert A.pooled_value(_grid([2, 4]), "los_in_flight_per_fh", 2.0) == pytest.approx(1.5)
    # 1 of 2 aircraft landed in each of the two scenarios
    assert A.pooled_value(_grid([0, 0], landed=1), "landed_aircraft_share", 1.0) == 0.5
    old = _grid([1])
    old.scenarios = old.scenarios.drop(columns=["landed_emergency"])
    assert np.isnan(A.pooled_value(old, "landed_aircraft_share", 1.0))


def test_best_resolver_is_the_lowest_classical_one() -> None:
    base = {"maintain": _grid([0, 0]), "geometric": _grid([4, 4]), "mvp": _grid([2, 2]),
            "vo": _grid([3, 1])}
    # maintain is lowest but no resolver; mvp and vo tie at 2 / h: mvp comes first
    assert A.best_resolver(base, 1.0) == "mvp"
    base["vo"] = _grid([1, 1])
    assert A.best_resolver(base, 1.0) == "vo"
    assert A.best_resolver({"maintain": _grid([0])}, 1.0) is None


def test_one_seed_verdict_reads_the_paired_interval() -> None:
    v = A.one_seed_verdict
    assert v({"lo": -2.0, "hi": -0.5}, True) == BETTER
    assert v({"lo": 0.5, "hi": 2.0}, True) == WORSE
    assert v({"lo": -0.5, "hi": 2.0}, True) == UNDECIDED
    assert v({"lo": 0.5, "hi": 2.0}, False) == BETTER  # higher is better (valid exits)
    assert v(None, True) == NO_INTERVAL and v({"lo": None, "hi": 1.0}, True) == NO_INTERVAL
    # two seeds: the seed-level verdict decides, not the episodes
    assert A.decided({"seeds": 2, "verdict": WORSE, "lower_is_better": True,
                      "paired_episodes": {"lo": -2.0, "hi": -1.0}}) == WORSE
    assert A.decided({"seeds": 1, "verdict": NO_INTERVAL, "lower_is_better": True,
                      "paired_episodes": {"lo": -2.0, "hi": -1.0}}) == BETTER


def _curve(rows: list[tuple[str, str, float, float, float]]) -> pd.DataFrame:
    levels = {"paper": 0, "degraded-1": 1}
    return pd.DataFrame([{"level": lv, "level_index": levels[lv], "policy": p,
                          "metric": A.LEVEL_METRIC, "mean": m, "lo": lo, "hi": hi,
                          "episodes": 10} for lv, p, m, lo, hi in rows])


def test_level_verdicts_need_every_seed() -> None:
    curve = _curve([("paper", "mvp", 3.0, 2.5, 3.5), ("paper", "dqn_s1", 1.0, 0.5, 2.0),
                    ("paper", "dqn_s2", 1.5, 1.0, 2.4),
                    ("degraded-1", "mvp", 3.0, 2.5, 3.5), ("degraded-1", "dqn_s1", 1.0, 0.5, 2.0),
                    ("degraded-1", "dqn_s2", 2.6, 2.0, 3.0)])
    out = A.level_verdicts(curve, "mvp", [1, 2])
    assert [o["level"] for o in out] == ["paper", "degraded-1"]
    assert out[0]["verdict"] == A.FEWER and out[0]["dqn_mean"] == pytest.approx(1.25)
    # seed 2's interval [2.0, 3.0] overlaps the resolver's [2.5, 3.5]
    assert out[1]["verdict"] == A.MIXED and out[1]["per_seed"] == {1: A.FEWER, 2: A.MIXED}
    worse = _curve([("paper", "mvp", 1.0, 0.5, 1.5), ("paper", "dqn_s1", 3.0, 2.0, 4.0)])
    assert A.level_verdicts(worse, "mvp", [1])[0]["verdict"] == A.MORE
    # one seed below, one above: they disagree, which is not "not distinguishable"
    split = _curve([("paper", "mvp", 3.0, 2.5, 3.5), ("paper", "dqn_s1", 1.0, 0.5, 2.0),
                    ("paper", "dqn_s2", 5.0, 4.0, 6.0)])
    assert A.level_verdicts(split, "mvp", [1, 2])[0]["verdict"] == A.SPLIT
    # seed 2 missing at that level: no verdict on seed 1 alone
    missing = curve[curve["policy"] != "dqn_s2"]
    assert {o["verdict"] for o in A.level_verdicts(missing, "mvp", [1, 2])} == {A.INCOMPLETE}
    assert A.level_verdicts(None, "mvp", [1]) == [] and A.level_verdicts(curve, None, [1]) == []


def test_curve_name_is_the_layouts() -> None:
    from aamrepro.orchestration.layout import dqn_eval_name

    assert A.CURVE_NAME.format(seed=43) == dqn_eval_name(43)


def _episodes(rows: list[tuple[int, float, int, int]], policy: str) -> pd.DataFrame:
    """An episodes table from (scenario index, in-flight LOS, maintain steps, episode)."""
    return pd.DataFrame([{"policy": policy, "surveillance": "paper", "n_agents": 2,
                          "separation_m": 150.0 + 25 * k, "episode": e,
                          "los_events_in_flight": v, **{c: 0 for c in ACTION_COUNT_COLUMNS},
                          "n_maintain": steps, "reward": 0.0} for k, v, steps, e in rows])


def test_one_seed_pairs_ratios_of_totals_not_episode_rates() -> None:
    """A's short episodes (1 LOS in 100 steps) would dominate a mean of per-episode rates
    (36 / h each); its ratio of totals is 0.97 / h against B's 4.00 / h: A has fewer."""
    from aamrepro.analysis import reliable as R

    a = _episodes([(0, 1, 100, 0), (0, 0, 3600, 1)] * 1, "a")
    b = _episodes([(0, 4, 3600, 0), (0, 4, 3600, 1)], "b")
    a = pd.concat([a.assign(episode=a["episode"] + 2 * i) for i in range(10)])
    b = pd.concat([b.assign(episode=b["episode"] + 2 * i) for i in range(10)])
    r = R.paired_ratio_difference(a, b, "los_in_flight_per_fh", reps=REPS)
    # 10 LOS over 37,000 s against 80 LOS over 72,000 s
    assert r["mean"] == pytest.approx(10 / (37000 / 3600) - 80 / 20)
    assert r["hi"] < 0 and r["n"] == 20
    assert A.one_seed_verdict(r, True) == BETTER
    rates = R.paired_difference(a, b, "los_in_flight_per_fh", level="episodes", reps=REPS)
    assert rates["lo"] > 0  # the per-episode mean says the opposite: why it is not used


# --------------------------------------------------------------------------- real tables
@pytest.fixture(scope="module")
def grids() -> dict[str, object]:
    """maintain, random, the geometric resolver, MVP and two random 'seeds' that never land on 4
    scenarios x 3 episodes of one evaluate block (the same traffic under each)."""
    from aamrepro.config import Config, EvalConfig
    from aamrepro.evaluation.baselines import MaintainPolicy, RandomPolicy
    from aamrepro.evaluation.evaluate import evaluate
    from aamrepro.evaluation.factory import make_policy
    from aamrepro.evaluation.resolvers import GeometricResolver

    cfg = Config().replace(evaluate=EvalConfig(densities=(8, 12), separations_m=(150.0, 300.0),
                                               episodes=3, seed=7, workers=1))
    pols = {"maintain": MaintainPolicy(), "random": RandomPolicy(),
            "geometric": GeometricResolver(),
            "mvp": make_policy("mvp", cfg.env), "s1": RandomPolicy(actions=[0, 1, 2, 3]),
            "s2": RandomPolicy(actions=[0, 6, 7, 10])}
    return {k: evaluate(p, cfg, progress=False, record_steps=None) for k, p in pols.items()}


def test_strength_on_real_grids(grids) -> None:  # noqa: ANN001
    base = {k: grids[k] for k in ("maintain", "geometric", "mvp")}
    st = A.strength({"dqn": {1: grids["s1"], 2: grids["s2"]}, "shielded": {}}, base, 1.0,
                    reps=REPS, episode_reps=REPS)
    assert st["resolver"] == A.best_resolver(base, 1.0) in ("geometric", "mvp")
    assert st["resolvers"] == ["geometric", "mvp"]
    # every metric against the resolver, the answer metric against maintain too
    assert [(r["metric"], r["policy_b"]) for r in st["rows"]] == [
        *[(k, st["resolver"]) for k in A.STRENGTH_METRICS], (A.ANSWER_METRIC, "maintain")]
    for r in st["rows"]:
        assert r["seeds"] == 2 and r["paired_episodes"] is None  # 2 seeds: no episode pairing
        assert r["iqm_a"]["over"] == "seeds" and r["iqm_b"]["over"] == "episodes"
    for name, row in st["baselines"].items():
        for key in A.STRENGTH_METRICS:
            d = row[key]
            assert d["lo"] <= d["mean"] <= d["hi"], (name, key)
            assert d["mean"] == pytest.approx(A.pooled_value(base[name], key, 1.0))
    one = A.strength({"dqn": {1: grids["s1"]}}, base, 1.0, reps=REPS, episode_reps=REPS)
    pe = one["rows"][0]["paired_episodes"]
    assert pe["level"] == "episodes" and pe["n"] == 4 * 3 and pe["lo"] <= pe["mean"] <= pe["hi"]
    # its point is the seed-level paired mean (scenario ratios, A minus B)
    two = A.strength({"dqn": {1: grids["s1"], 2: grids["s1"]}}, base, 1.0, reps=REPS,
                     episode_reps=REPS)
    assert pe["mean"] == pytest.approx(two["rows"][0]["paired"]["mean"])
    only = A.strength({"dqn": {1: grids["s1"]}}, {"maintain": grids["maintain"]}, 1.0,
                      reps=REPS, episode_reps=REPS)
    assert only["resolver"] is None and only["rows"] == []
    assert T.strength_md({"strength": only}) == []


def _section(name: str, world: str, st: dict, levels: list | None = None) -> dict:
    return {"name": name, "world": world, "strength": st, "levels": levels or []}


def test_world_answers_and_their_text(grids) -> None:  # noqa: ANN001
    base = {k: grids[k] for k in ("maintain", "geometric", "mvp")}
    st = A.strength({"dqn": {1: grids["s1"], 2: grids["s2"]}}, base, 1.0, reps=REPS,
                    episode_reps=REPS)
    lv = [{"level": "paper", "verdict": A.FEWER, "per_seed": {1: A.FEWER}},
          {"level": "degraded-1", "verdict": A.MIXED, "per_seed": {1: A.MIXED}}]
    report = {"answer": A.world_answers({"a": _section("a", "v2", st, lv),
                                         "b": _section("b", "inflight", st),
                                         "c": _section("c", "v2", {"resolver": None})})}
    assert [w["world"] for w in report["answer"]] == ["v2", "inflight"]
    item = report["answer"][0]["items"][0]
    main = next(r for r in st["rows"] if r["metric"] == A.ANSWER_METRIC
                and r["policy_b"] == st["resolver"])
    assert item["study"] == "a" and item["answer"] == {
        BETTER: A.FEWER, WORSE: A.MORE, UNDECIDED: A.MIXED}[main["verdict"]]
    lines = T.answer_lines(report)
    assert len(lines) == 2 and lines[0].startswith("- **World `v2`**, study `a`, DQN (2 seeds")
    word = {A.FEWER: "**fewer**", A.MORE: "**more**",
            A.MIXED: "**not measurably fewer or more**"}[item["answer"]]
    assert word in lines[0] and f"`{st['resolver']}`" in lines[0]
    assert "fewer at `paper`; not distinguishable at `degraded-1`" in lines[0]
    assert "along the surveillance" not in lines[1].lower()  # no curve for study b
    # the costs (D114): pooled shares of all aircraft, the seeds' range beside the interval
    land = next(r for r in st["rows"] if r["metric"] == "landed_aircraft_share")
    lo, hi = (f"{100 * v:.2f}" for v in sorted(land["pooled_a"]["per_seed"]))
    assert "Costs (shares of all aircraft over the grid): aircraft that land " in lines[0]
    assert f"(seeds {lo}-{hi} %) against" in lines[0]
    block = T.readme_block(report)
    assert block.startswith(T.README_BEGIN) and block.endswith(T.README_END)
    assert T.answer_lines({"answer": []})[0].startswith("No study of this report")
    md = "\n".join(T.strength_md({"strength": st}))
    assert md.count("\n| dqn |") == len(st["rows"]) and "| maintain |" in md


def test_a_clearly_better_policy_reads_fewer(grids) -> None:  # noqa: ANN001
    """The geometric resolver as the 'learned' policy (two copies as seeds) against MVP and
    maintain, and MVP as the only resolver: whatever the data say, the word follows the
    paired interval, and a policy compared with itself is not distinguishable."""
    base = {"maintain": grids["maintain"], "mvp": grids["mvp"]}
    same = A.strength({"dqn": {1: grids["mvp"], 2: grids["mvp"]}}, base, 1.0, reps=REPS,
                      episode_reps=REPS)
    row = same["rows"][0]
    assert row["paired"]["mean"] == 0 and row["verdict"] == UNDECIDED
    item = A.world_answers({"s": _section("s", "v2", same)})[0]["items"][0]
    assert item["answer"] == A.MIXED
    assert "**not measurably fewer or more** in-flight LOS events per flight hour than `mvp`" in (
        T.answer_lines({"answer": [{"world": "v2", "items": [item]}]})[0])
    # a hand-made verdict: "better" on the answer metric reads "fewer", and a DQN that
    # lands more than the resolver gets no level verdicts
    def landing(excess: float) -> dict:
        return {**same, "rows": [
            {**r, "verdict": BETTER} if r["metric"] == A.ANSWER_METRIC
            else {**r, "verdict": WORSE, "paired": {**r["paired"], "mean": excess}}
            for r in same["rows"]]}

    lv = [{"level": "paper", "verdict": A.FEWER, "per_seed": {1: A.FEWER}}]
    # 0.5 points more landings than the resolver: below the 1 % margin, levels kept
    kept = A.world_answers({"s": _section("s", "v2", landing(0.005), lv)})[0]["items"][0]
    assert kept["levels"] == lv and kept["levels_withheld"] is None
    it = A.world_answers({"s": _section("s", "v2", landing(0.05), lv)})[0]["items"][0]
    assert it["answer"] == A.FEWER and it["levels"] == [] and "5.0 points" in it["levels_withheld"]
    # 1.04 points over the margin of 1 shows its second decimal (atlas state_velocity read
    # "by 1.0 points, above the margin of 1" before)
    near = A.world_answers({"s": _section("s", "v2", landing(0.0104), lv)})[0]["items"][0]
    assert ("1.04 points more of its aircraft, averaged over the scenarios, above the margin "
            "of 1 point)") in near["levels_withheld"]
    # a value a hair above the margin still reads above it, and another margin is plural
    assert A._points_above(1.00004, 1.0) == "1.00004"
    assert A._points_above(1 + 1e-12, 1.0) == repr(1 + 1e-12)
    assert A.points_text(1.0) == "1 point" and A.points_text(2.5) == "2.5 points"
    line = T.answer_lines({"answer": [{"world": "v2", "items": [it]}]})[0]
    assert "**fewer** in-flight LOS events per flight hour than `mvp`" in line
    assert "Surveillance levels not compared per episode" in line


def test_report_carries_the_answer_and_the_table(grids) -> None:  # noqa: ANN001
    """The report's header opens with the answer and a study's detail page has the table."""
    from aamrepro.config import Config
    from aamrepro.presentation import report as rp

    sd = rp.StudyData("s", "a study", Config(), {1: grids["s1"], 2: grids["s2"]},
                      baselines={k: grids[k] for k in ("maintain", "random", "geometric",
                                                        "mvp")}, world="v2")
    report = rp.build_study_report({"s": sd})
    assert report["answer"][0]["world"] == "v2"
    md = rp.render_markdown(report)
    assert "## The answer" in md and "- **World `v2`**, study `s`, DQN (2 seeds" in md
    assert "## Statistics a referee accepts" in rp.render_details(report)["s.md"]
    assert "## How the answer is read" in rp.render_details(report)["methods.md"]
    block = rp.readme_block(report)
    assert "| C1 " in block and "- **World `v2`**, `s`, DQN (2 seeds): **" in block
    assert "Costs (shares of all aircraft over the grid): aircraft that land" in block
    costs = [r for r in report["sections"]["s"]["strength"]["rows"]
             if r["metric"] in A.COST_METRICS]
    assert costs and all(r["pooled_a"]["statistic"] == "pooled" for r in costs)
