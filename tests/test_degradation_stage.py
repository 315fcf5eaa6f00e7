"""The degradation stage (D106): ``pipeline.degradation``'s validation, the
per-episode LOS agent-step share of the cost curve, every policy of a study along the axis
(``study_degradation``), the first measurable rise, and the report's section and header
sentence read from a small hand-made curve table."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from test_claims import synth
from test_report import _write

from aamrepro.analysis.metrics import first_rise
from aamrepro.config import ConfigError, EvalConfig, world_config
from aamrepro.evaluation.degradation import episode_metrics
from aamrepro.evaluation.tables import SCHEMAS
from aamrepro.orchestration import layout
from aamrepro.orchestration.prologue import DegradationPlan, degradation_plan
from aamrepro.orchestration.study_data import load_study_data
from aamrepro.presentation import report as rp
from aamrepro.sim.rollout import ACTION_COUNT_COLUMNS

GOOD: dict[str, Any] = {"levels": ["paper", "degraded-2"], "densities": [4, 12],
                        "separations_m": [150, 350.0], "episodes": 3}


# --------------------------------------------------------------------------------------------
# pipeline.degradation
# --------------------------------------------------------------------------------------------
def test_degradation_plan_reads_a_valid_block() -> None:
    plan = degradation_plan(GOOD)
    assert plan == DegradationPlan(("paper", "degraded-2"), (4, 12), (150.0, 350.0), 3)
    ev = EvalConfig(densities=(4, 8, 12), separations_m=(150.0, 250.0, 350.0))
    assert plan.scenarios(ev) == [(4, 150.0), (4, 350.0), (12, 150.0), (12, 350.0)]


@pytest.mark.parametrize("change, match", [
    ({"levels": ["paper", "degraded-9"]}, r"levels = .*degraded-9.*allowed: a list of "
                                          r"distinct names of \['paper', 'degraded-1'"),
    ({"levels": ["degraded-1", "paper"]}, r"starts with 'degraded-1'; allowed: 'paper' first"),
    ({"levels": ["paper", "paper"]}, r"levels = .*allowed: a list of distinct names"),
    ({"levels": []}, r"levels = \[\]"),
    ({"densities": [4, 0]}, r"densities = \[4, 0\]; allowed: a non-empty list of distinct "
                            r"positive whole numbers"),
    ({"densities": [4.5]}, r"densities = \[4.5\]; allowed: .*whole numbers"),
    ({"densities": [True]}, r"densities = \[True\]"),
    ({"densities": [4, 4]}, r"densities = \[4, 4\]"),
    ({"densities": 8}, r"densities = 8; allowed"),
    ({"separations_m": [-150]}, r"separations_m = \[-150\]; allowed: .*positive numbers"),
    ({"episodes": 0}, r"episodes = 0; allowed: a whole number >= 1"),
    ({"episodes": 2.0}, r"episodes = 2.0; allowed"),
    ({"episodes": True}, r"episodes = True; allowed"),
])
def test_degradation_plan_refuses_bad_values(change: dict[str, Any], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        degradation_plan({**GOOD, **change}, "pipeline.degradation")


def test_degradation_plan_refuses_unknown_and_missing_keys() -> None:
    with pytest.raises(ConfigError, match=r"unknown keys \['episode'\], missing keys "
                                          r"\['episodes'\]; allowed: exactly levels, "
                                          r"densities, separations_m, episodes"):
        degradation_plan({k: v for k, v in GOOD.items() if k != "episodes"} | {"episode": 3})
    with pytest.raises(ConfigError, match="allowed: a mapping with keys"):
        degradation_plan(None)


def test_degradation_plan_scenarios_must_be_of_the_testing_grid() -> None:
    ev = EvalConfig(densities=(4, 12, 24), separations_m=(150.0, 250.0))
    with pytest.raises(ConfigError, match=r"separations_m = \[150.0, 350.0\] has \[350.0\], "
                                          r"which the study's testing grid lacks; allowed: "
                                          r"values of evaluate.separations_m \[150.0, 250.0\]"):
        degradation_plan(GOOD).scenarios(ev)
    with pytest.raises(ConfigError, match=r"densities = \[4, 12\] has \[12\]"):
        degradation_plan(GOOD).scenarios(EvalConfig(densities=(4,)))


def test_params_files_declare_a_valid_plan_inside_their_grids(tmp_path: Path) -> None:
    """params.yaml, the fast profile laid over it and the smoke file: each plan is valid and
    flies scenarios of its own grid."""
    import yaml

    from aamrepro.orchestration.prologue import notebook_config
    from aamrepro.params import merge_params

    root = Path(__file__).resolve().parents[1]
    base = yaml.safe_load((root / "params.yaml").read_text())
    fast = yaml.safe_load((root / "params-fast.yaml").read_text())
    # the fast profile deep-merges its file over params.yaml (scripts/layer_params.py)
    for name, data in (("paper", base), ("fast", merge_params(base, fast)),
                       ("smoke", yaml.safe_load((root / "params-smoke.yaml").read_text()))):
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(data))
        cfg, pipe = notebook_config(path)
        plan = degradation_plan(pipe["degradation"])
        assert plan.levels[0] == "paper" and plan.scenarios(cfg.evaluate), name


# --------------------------------------------------------------------------------------------
# the curve
# --------------------------------------------------------------------------------------------
def test_episode_metrics_share_is_los_agent_steps_over_acting_agent_steps() -> None:
    """Hand-computed: 3 LOS agent-steps of 12 acting agent-steps = 0.25; an episode in which
    no aircraft acted has share 0; in-flight LOS events count only those not at t = 0."""
    ep = pd.DataFrame(0, index=range(2), columns=SCHEMAS["episodes"])
    ep[["policy", "surveillance"]] = "x"
    ep["n_agents"], ep["separation_m"], ep["episode"] = 4, 150.0, [0, 1]
    ep["los_agent_steps"] = [3, 0]
    first, second = ACTION_COUNT_COLUMNS[0], ACTION_COUNT_COLUMNS[1]
    ep.loc[0, first], ep.loc[0, second] = 10, 2
    ev = pd.DataFrame({"n_agents": [4, 4], "separation_m": [150.0, 150.0], "episode": [0, 0],
                       "kind": ["los", "los"], "at_start": [True, False]})
    ep["los_events_in_flight"] = [1, 0]  # D111: the episodes table's own count, as the events
    got = episode_metrics(ep, ev)
    assert got["los_agent_step_share"].tolist() == [0.25, 0.0]
    assert got["los_events_in_flight"].tolist() == [1, 0]
    # a table evaluated before D111 has no such column: counted from the events instead
    old = episode_metrics(ep.drop(columns=["los_events_in_flight"]), ev)
    assert old["los_events_in_flight"].tolist() == [1, 0]
    assert list(old.columns) == list(got.columns)


def test_degradation_study_flies_every_policy_on_the_grid_seeds() -> None:
    """Baselines only (no training here): the tidy table per level x policy x metric, the
    ``kind`` column, the paper level equal to the grid's evaluation of those scenarios
    (common random numbers), and maintain (which reads no observation) flat."""
    from aamrepro.evaluation.evaluate import evaluate
    from aamrepro.evaluation.factory import make_policy
    from aamrepro.orchestration.study_degradation import degradation_study

    cfg = world_config("v2")
    cfg = cfg.replace(evaluate=cfg.evaluate.replace(densities=(4, 12),
                                                    separations_m=(150.0, 350.0), episodes=2))
    plan = degradation_plan({"levels": ["paper", "degraded-4"], "densities": [12],
                             "separations_m": [350], "episodes": 2})
    curve = degradation_study(cfg, {}, plan, baselines=["maintain", "geometric"], workers=1)
    assert list(dict.fromkeys(curve["policy"])) == ["maintain", "geometric"]
    assert set(curve["kind"]) == {"baseline"} and set(curve["episodes"]) == {2}
    assert len(curve) == 2 * 2 * 5  # policies x levels x metrics
    ref = evaluate(make_policy("geometric", cfg.env), cfg, scenarios=[(12, 350.0)],
                   record_steps=None, workers=1, progress=False)
    paper = curve[(curve["policy"] == "geometric") & (curve["level"] == "paper")
                  & (curve["metric"] == "los_events")]
    assert float(paper["mean"].iloc[0]) == pytest.approx(ref.episodes["los_events"].mean())
    flat = curve[curve["policy"] == "maintain"]
    assert (flat["delta_mean"] == 0).all()


# --------------------------------------------------------------------------------------------
# the report's section, from a hand-made table
# --------------------------------------------------------------------------------------------
LEVELS = ("paper", "degraded-1", "degraded-2")


def _curve(share: bool = True) -> pd.DataFrame:
    """A hand-made curve: ``dqn_s42`` rises measurably at degraded-2 (degraded-1's interval
    contains 0), ``geometric`` at degraded-1, ``maintain`` never (its Δ interval touches 0
    exactly: not above)."""
    inflight = {"dqn_s42": [(1.0, 0.8, 1.2), (1.1, -0.1, 0.3), (1.6, 0.4, 0.8)],
                "maintain": [(2.0, 1.5, 2.5), (2.0, 0.0, 0.0), (2.0, 0.0, 0.0)],
                "geometric": [(0.5, 0.3, 0.7), (0.9, 0.2, 0.6), (1.5, 0.7, 1.3)]}
    rows = []
    for pol, vals in inflight.items():
        kind = "trained" if pol.startswith("dqn") else "baseline"
        for k, (level, (m, dlo, dhi)) in enumerate(zip(LEVELS, vals)):
            d = m - vals[0][0]
            rows.append({"level": level, "level_index": k, "policy": pol,
                         "metric": "los_events_in_flight", "mean": m, "lo": m - 0.25,
                         "hi": m + 0.25, "delta_mean": d, "delta_lo": 0.0 if k == 0 else dlo,
                         "delta_hi": 0.0 if k == 0 else dhi, "episodes": 50, "kind": kind})
            if share:
                rows.append({"level": level, "level_index": k, "policy": pol,
                             "metric": "los_agent_step_share", "mean": 0.01 * (k + 1),
                             "lo": 0.005, "hi": 0.02 * (k + 1), "delta_mean": 0.01 * k,
                             "delta_lo": 0.005 * k, "delta_hi": 0.02 * k, "episodes": 50,
                             "kind": kind})
    return pd.DataFrame(rows)


def test_first_rise_is_the_first_level_whose_paired_interval_lies_above_zero() -> None:
    assert first_rise(_curve()) == {"dqn_s42": "degraded-2", "maintain": None,
                                    "geometric": "degraded-1"}
    assert first_rise(_curve(), "los_agent_step_share") == {
        "dqn_s42": "degraded-1", "maintain": "degraded-1", "geometric": "degraded-1"}
    # rows in any order: the level index decides
    assert first_rise(_curve().iloc[::-1]) == first_rise(_curve())


def _study_with_curve(tmp_path: Path, curve: pd.DataFrame | None) -> dict[str, rp.StudyData]:
    tmp_path.mkdir(parents=True, exist_ok=True)
    params = tmp_path / "params.yaml"
    params.write_text("studies:\n  primary: {title: Primary, world: v2, overrides: {}, "
                      "seeds: [42]}\n")
    data = tmp_path / "data"
    _write(synth(), data / "primary" / "eval" / "dqn_s42")
    _write(synth(policy="maintain"), data / "primary" / "eval" / "maintain")
    if curve is not None:
        out = layout.degradation_file(data, "primary")
        out.parent.mkdir(parents=True, exist_ok=True)
        curve.to_csv(out, index=False)
    return load_study_data(params, data, data / "runs")


def test_report_section_and_sentence_from_the_curve_table(tmp_path: Path) -> None:
    report = rp.build_study_report(_study_with_curve(tmp_path, _curve()))
    dc = report["sections"]["primary"]["degradation_curve"]
    assert dc["levels"] == list(LEVELS) and dc["reference_level"] == "paper"
    assert dc["first_rise"] == {"dqn_s42": "degraded-2", "maintain": None,
                                "geometric": "degraded-1"}
    assert [(r["policy"], r["level"]) for r in dc["rows"]][:4] == [
        ("dqn_s42", "paper"), ("dqn_s42", "degraded-1"), ("dqn_s42", "degraded-2"),
        ("maintain", "paper")]
    row = dc["rows"][2]
    assert row["kind"] == "trained" and row["episodes"] == 50
    assert row["los_events_in_flight"]["delta_lo"] == 0.4
    json.dumps(report)  # JSON-able
    detail = rp.render_details(report)["primary.md"]
    assert "## Surveillance degradation, `primary`: every policy along the axis" in detail
    # hand-formatted: mean [lo, hi], delta [lo, hi]; the share in %, its delta in points
    assert ("| dqn_s42 | degraded-2 | 1.60 [1.35, 1.85] | 0.60 [0.40, 0.80] | 3.00 % "
            "[0.50, 6.00] | 2.00 [1.00, 4.00] |") in detail
    assert "| maintain | paper | 2.00 [1.75, 2.25] | 0 (reference) |" in detail
    sentence = ("- `primary`, surveillance degradation: in-flight LOS per episode rises "
                "measurably (paired difference to `paper`, 95 % interval above 0): dqn_s42 "
                "from `degraded-2`; maintain at no level up to `degraded-2`; geometric from "
                "`degraded-1`.")
    assert sentence in detail
    assert sentence in rp.render_markdown(report)


def test_report_without_a_curve_or_with_an_older_one(tmp_path: Path) -> None:
    """No curve table (older runs): the study still loads, no section and no sentence; a
    table without the share metric shows n/a there."""
    report = rp.build_study_report(_study_with_curve(tmp_path / "none", None))
    assert report["sections"]["primary"]["degradation_curve"] is None
    assert "Surveillance degradation" not in rp.render_details(report)["primary.md"]
    assert "surveillance degradation:" not in rp.render_markdown(report)
    older = rp.build_study_report(_study_with_curve(tmp_path / "old", _curve(share=False)))
    detail = rp.render_details(older)["primary.md"]
    assert "| geometric | degraded-1 | 0.90 [0.65, 1.15] | 0.40 [0.20, 0.60] | n/a | n/a |" \
        in detail
