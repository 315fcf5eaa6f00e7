"""The DVC pipeline: its declaration is consistent (fast checks), and its fast profile runs end
to end in a scratch copy of the repository with every declared output present and sound
(marker ``pipeline``)."""

from __future__ import annotations

import functools
import json
import os
import struct
import subprocess
from pathlib import Path
from typing import Any

import pytest
import yaml

from aamrepro.orchestration.dvcdeps import (
    OPTIONAL_MODULES,
    STAGE_EXCEPTIONS,
    dep_covers,
    module_closure,
    stage_module_deps,
)
from aamrepro.orchestration.prologue import notebook_config
from aamrepro.presentation import plots
from tests import fast_runs

ROOT = Path(__file__).resolve().parents[1]
DVC_YAML = yaml.safe_load((ROOT / "dvc.yaml").read_text())
PARAMS = yaml.safe_load((ROOT / "params.yaml").read_text())
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _expand(node: Any, key: str, item: Any) -> Any:
    """DVC's foreach interpolation of ``${key}``, ``${item}`` (a list's entry),
    ``${item.world}``, ``${item.seeds[0]}``."""
    if isinstance(node, dict):
        return {_expand(k, key, item): _expand(v, key, item) for k, v in node.items()}
    if isinstance(node, list):
        return [_expand(v, key, item) for v in node]
    if isinstance(node, str):
        node = node.replace("${key}", key)
        if isinstance(item, dict):
            return (node.replace("${item.world}", str(item["world"]))
                    .replace("${item.seeds[0]}", str(item["seeds"][0])))
        return node.replace("${item}", str(item))
    return node


def expand_stages(params: dict[str, Any], spec: dict[str, Any] | None = None) -> dict[str, Any]:
    """Every stage of dvc.yaml (or ``spec``), the ``foreach: ${studies}`` ones as
    ``<stage>@<study>``, the ``foreach: ${publish}`` one over the published studies."""
    out: dict[str, Any] = {}
    for name, st in (spec or DVC_YAML)["stages"].items():
        if "foreach" in st:
            assert st["foreach"] in ("${studies}", "${publish}"), name
            block = params[st["foreach"][2:-1]]
            items = block.items() if isinstance(block, dict) else ((s, s) for s in block)
            for key, item in items:
                out[f"{name}@{key}"] = _expand(st["do"], key, item)
        else:
            out[name] = st
    return out


STAGES: dict[str, Any] = expand_stages(PARAMS)
#: the foreach stages over the studies: the per-study part of the pipeline
STUDY_STAGES = tuple(n for n, st in DVC_YAML["stages"].items()
                     if st.get("foreach") == "${studies}")
#: the report stages, one per entry of params.yaml's reports: block (issue 31)
REPORT_STAGES = {"report": "replication", "learner_report": "learner",
                 "atlas_report": "atlas", "answer_report": "answer"}


def _paths(entries: list[Any] | None) -> list[str]:
    out = []
    for e in entries or []:
        out.append(next(iter(e)) if isinstance(e, dict) else str(e))
    return out


def declared_outputs() -> list[str]:
    """Every ``outs`` and ``metrics`` path of every stage."""
    paths: list[str] = []
    for st in STAGES.values():
        paths += _paths(st.get("outs")) + _paths(st.get("metrics"))
    return paths


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) from a PNG's IHDR chunk; raises if the file is not a PNG."""
    head = path.read_bytes()[:24]
    if head[:8] != PNG_MAGIC or head[12:16] != b"IHDR":
        raise ValueError(f"{path} is not a PNG file")
    return struct.unpack(">II", head[16:24])


# --------------------------------------------------------------------------------------------
# fast checks of the declaration
# --------------------------------------------------------------------------------------------
def test_params_files_are_valid_configs() -> None:
    """params.yaml holds the paper-scale package defaults (world v2) but for the one
    documented departure D40 (train.parallel_episodes = 8); each study's config is its world's
    on top (model §18); the fast profile is small and still long enough for the convergence
    check."""
    from aamrepro.config import Config, world_config
    from aamrepro.orchestration.studies import study_config

    cfg, pipe = notebook_config(ROOT / "params.yaml")
    d40 = Config().replace(train=Config().train.replace(parallel_episodes=8))
    assert cfg == d40, "params.yaml should hold the package defaults (D40 aside)"
    for key in ("baselines", "dqn_ideal", "shielded", "encounter_margin_s"):
        assert key in pipe
    assert study_config(ROOT / "params.yaml", "primary", 42) == world_config("v2", base=d40)
    # literal: the first version's world and protocol (one episode at a time), i.e. the first
    # version's primary configuration exactly
    assert study_config(ROOT / "params.yaml", "literal", 42) == world_config("literal")
    fast = yaml.safe_load((ROOT / "params-fast.yaml").read_text())
    cfg_fast, _ = notebook_config(ROOT / "params.yaml", fast)
    assert cfg_fast.train.episodes < cfg.train.episodes
    assert cfg_fast.train.episodes >= cfg_fast.train.convergence_window + \
        cfg_fast.train.convergence_lag


def test_params_yaml_lists_every_config_field() -> None:
    """params.yaml documents the paper-scale run completely: every Config field, at its
    default (add a new field to params.yaml when adding it to aamrepro.config)."""
    from aamrepro.config import Config

    def missing(ref: dict[str, Any], got: dict[str, Any], pre: str = "") -> list[str]:
        out = []
        for k, v in ref.items():
            if k not in got:
                out.append(pre + k)
            elif isinstance(v, dict):
                out += missing(v, got[k], f"{pre}{k}.")
        return out

    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    absent = missing(Config().to_dict(), params)
    assert not absent, f"params.yaml lacks {absent}"


def _leaves(d: dict[str, Any], pre: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_leaves(v, f"{pre}{k}."))
        else:
            out[pre + k] = v
    return out


def test_studies_params() -> None:
    """The studies (model §18, issue 13, issue 31): primary = world v2, all 14 actions, 3 seeds
    (its runs are the replication's); literal = the first version's world, 1 seed; each atlas
    study varies exactly one assumption from primary; the answer's 5- and 10-seed studies
    share their first seeds' runs with the 3-seed studies of the same config."""
    from aamrepro.orchestration.studies import load_studies, study_config, study_runs

    path = ROOT / "params.yaml"
    studies = load_studies(path)
    assert list(studies)[:2] == ["primary", "literal"]
    assert studies["primary"].world == "v2" and studies["primary"].seeds == (42, 43, 44)
    assert studies["primary"].overrides == {}
    assert studies["literal"].world == "literal" and studies["literal"].seeds == (42,)
    primary = study_config(path, studies["primary"], 42)
    assert primary.dqn.allowed_actions == tuple(range(14))
    expect = {"spacing_50": "env.corridor.lane_gap_m", "spacing_150": "env.corridor.lane_gap_m",
              "spacing_250": "env.corridor.lane_gap_m",
              "state_velocity": "env.dynamics.velocity_model",
              "hold_gamma": "env.dynamics.gamma_model", "no_landing": "dqn.allowed_actions"}
    assert set(PARAMS["reports"]["atlas"]["studies"]) == {"primary", "literal", *expect}
    base = _leaves(primary.to_dict())
    for name, field in expect.items():
        got = _leaves(study_config(path, studies[name], 42).to_dict())
        diff = sorted(k for k in base if base[k] != got[k])
        assert diff == [field], (name, diff)
    gaps = {n: study_config(path, studies[n], 42).env.corridor
            for n in ("spacing_50", "spacing_150", "spacing_250")}
    assert [g.lane_width_m + g.lane_gap_m for g in gaps.values()] == [50.0, 150.0, 250.0]
    keys = {(sp.study, sp.seed): sp.key for sp in study_runs(path, studies)}
    for more, fewer in (("primary_5", "primary"), ("threshold_observed_5", "threshold_observed"),
                        ("resolvable_progress_10", "resolvable_progress"),
                        ("rp_without_progress", "resolvable")):
        assert studies[more].seeds[:3] == studies[fewer].seeds, more
        assert all(keys[(more, s)] == keys[(fewer, s)] for s in studies[fewer].seeds), more
    assert studies["resolvable_progress_10"].seeds == tuple(range(42, 52))
    assert studies["resolvable_progress_inflight"].world == "inflight"
    # leave one out: each rp_without_* differs from resolvable_progress in one field
    rp = _leaves(study_config(path, studies["resolvable_progress"], 42).to_dict())
    for name in (n for n in studies if n.startswith("rp_without_")):
        got = _leaves(study_config(path, studies[name], 42).to_dict())
        assert len([k for k in rp if rp[k] != got[k]]) == 1, name


def test_reports_block_names_its_studies_and_stages() -> None:
    """Issue 31: every report of params.yaml's reports: block is a stage of dvc.yaml over
    exactly its studies (deps data/<study>, params studies.<study>), as
    scripts/sync_dvc_deps.py writes them (its --check passes); the replication keeps today's
    paths; the published studies are primary and the best learner study."""
    assert {k: v for k, v in REPORT_STAGES.items()} == {
        stage: name for name in PARAMS["reports"]
        for stage in [("report" if name == "replication" else f"{name}_report")]}
    assert PARAMS["reports"]["replication"]["studies"] == ["primary", "literal"]
    for stage, name in REPORT_STAGES.items():
        st = STAGES[stage]
        studies = PARAMS["reports"][name]["studies"]
        data = [d for d in st["deps"] if d.startswith("data/")]
        assert data == [f"data/{s}" for s in studies], stage
        assert [p for p in st["params"] if p.startswith("studies.")] == [
            f"studies.{s}" for s in studies]
        assert f"reports.{name}" in st["params"] and f"-p report {name}" in st["cmd"]
        assert PARAMS["reports"][name]["md"] in _paths(st["outs"])
    assert {"docs/replication_report.md", "docs/replication_report.json",
            "figures/verdict_matrix.png"} <= set(_paths(STAGES["report"]["outs"]))
    assert _paths(STAGES["report"]["metrics"]) == ["docs/replication_metrics.json"]
    assert PARAMS["publish"] == ["primary", "resolvable_progress"]
    assert "resolvable_progress" in PARAMS["reports"]["learner"]["studies"]
    assert _paths(STAGES["policies@resolvable_progress"]["outs"]) == [
        "policies/resolvable_progress"]
    # what scripts/sync_dvc_deps.py writes, but for the module deps (checked above)
    import runpy

    sync = runpy.run_path(str(ROOT / "scripts" / "sync_dvc_deps.py"))
    text = (ROOT / "dvc.yaml").read_text()

    def without_modules(t: str) -> list[str]:
        return [ln for ln in sync["_report_part"](t).split("\n") if "- aamrepro/" not in ln]

    assert without_modules(text) == without_modules(
        sync["with_report_stages"](text, ROOT / "params.yaml"))
    assert len(without_modules(text)) > 40 * len(REPORT_STAGES) // 2


def test_study_stages_are_declared_once() -> None:
    """Each per-study stage is declared once (foreach over studies:), writes only under its
    study's folders, and no study name is spelt out in dvc.yaml or in library code (a new
    study costs a params block, nothing else)."""
    assert set(STUDY_STAGES) >= {"world", "training_curve", "evaluate", "pareto", "stability",
                                 "actions_los", "encounter", "baselines", "degradation"}
    for name in STUDY_STAGES:
        for key in PARAMS["studies"]:
            st = STAGES[f"{name}@{key}"]
            outs = _paths(st.get("outs")) + _paths(st.get("metrics"))
            roots = (f"data/{key}/", f"figures/{key}/", f"notebooks/executed/{key}/")
            assert outs and all(o.startswith(roots) for o in outs), (name, key, outs)
            assert f"-p study {key}" in st["cmd"] and f"studies.{key}" in st["params"]
            # the keyed run store is no stage's output nor dependency (issue 31)
            assert not any(d.startswith("data/runs") for d in st.get("deps", [])), (name, key)
    text = (ROOT / "dvc.yaml").read_text()
    # the report stages (written by scripts/sync_dvc_deps.py) name their studies: a foreach
    # cannot give each report its own deps
    body = text[text.index("stages:"):text.index("  # --- report stages")]
    for key in PARAMS["studies"]:
        assert f"/{key}/" not in body and f"@{key}" not in body, key
    for py in (ROOT / "aamrepro").rglob("*.py"):
        assert '"primary"' not in py.read_text(), f"{py} names the study primary"


#: The DVC metrics file each per-study stage's notebook writes (StudyValues.metrics_file);
#: train@<study> writes the study's run manifest instead.
STAGE_METRICS = {"train": None, "world": "world", "training_curve": "train", "evaluate": "evaluate",
                 "pareto": "pareto", "stability": "stability", "actions_los": "actions_los",
                 "encounter": "encounter", "baselines": "baselines",
                 "degradation": "degradation"}


def test_stage_outputs_are_the_folders_open_notebook_derives() -> None:
    """dvc.yaml passes a study's notebooks only params_file, overrides and study (issue 17):
    the folders open_notebook derives through aamrepro.orchestration.layout are the stage's outs."""
    from aamrepro.orchestration.prologue import open_notebook

    assert set(STAGE_METRICS) == set(STUDY_STAGES)
    # every study's stages come from one foreach declaration: a study of each world and of
    # each report stands for all (open_notebook validates every study: 34 of them are slow)
    for key in ("primary", "literal", "spacing_50", "resolvable_progress_inflight"):
        _, p, label = open_notebook(key, params_file=ROOT / "params.yaml")
        assert label.startswith(f"study {key}: ")
        outs = {name: set(_paths(STAGES[f"{name}@{key}"].get("outs"))) for name in STUDY_STAGES}
        for name, metrics in STAGE_METRICS.items():
            if metrics is not None:
                assert p.metrics_file(metrics).as_posix() in outs[name], name
            cmd = STAGES[f"{name}@{key}"]["cmd"]
            assert "_dir " not in cmd and "_file " not in cmd.replace("params_file ", ""), cmd
        from aamrepro.orchestration.layout import manifest_file

        assert outs["train"] == {manifest_file(p.data_dir, key).as_posix(),
                                 f"notebooks/executed/{key}/02_train.ipynb"}
        for name in ("training_curve", "evaluate", "degradation"):
            assert manifest_file(p.data_dir, key).as_posix() in STAGES[f"{name}@{key}"]["deps"]
        assert p.eval_root.as_posix() in outs["evaluate"]
        assert p.world_dir.as_posix() in outs["world"]
        assert f"{p.figures_dir.as_posix()}/F3_pareto.png" in outs["pareto"]
        assert f"{p.analysis_dir.as_posix()}/encounter.csv" in outs["encounter"]
        assert p.plots_file("training_reward").as_posix() in outs["training_curve"]
        assert p.plots_file("test_rewards").as_posix() in outs["stability"]
        assert p.degradation_file.as_posix() in outs["degradation"]
        assert f"{p.figures_dir.as_posix()}/X2_degradation_curve.png" in outs["degradation"]
        assert p.eval_dir.parent == p.eval_root and p.eval_dir.name == f"dqn_s{p.seeds[0]}"
    # no study: the first study of the file, the primary one, for a notebook opened by hand
    _, first, _ = open_notebook("", params_file=ROOT / "params.yaml")
    assert first.study == next(iter(PARAMS["studies"]))
    cfg, none, label = open_notebook(None, params_file=ROOT / "params.yaml")
    assert (none.study, label, none.figures_dir.as_posix()) == ("", "", "figures")
    assert none["corridor_sample_seed"] == PARAMS["pipeline"]["corridor_sample_seed"]
    from aamrepro.config import ConfigError

    with pytest.raises(ConfigError, match="allowed: primary, literal"):
        open_notebook("nope", params_file=ROOT / "params.yaml")
    with pytest.raises(KeyError, match="pipeline.nope"):
        none["nope"]


def test_smoke_study_is_a_tiny_study_of_its_own() -> None:
    """tests/test_notebooks.py runs the notebooks on params-smoke.yaml: one study, one seed, a
    corner of the grid, a few episodes, no Ray."""
    from aamrepro.orchestration.prologue import open_notebook

    cfg, p, _ = open_notebook("", params_file=ROOT / "params-smoke.yaml")
    assert p.study == "smoke" and len(p.seeds) == 1 and not p.ray
    assert cfg.train.episodes <= 10 and cfg.evaluate.episodes <= 2
    assert len(cfg.evaluate.densities) * len(cfg.evaluate.separations_m) <= 4
    assert set(PARAMS["pipeline"]) <= set(p.values)


def test_notebook_config(tmp_path: Path) -> None:
    from aamrepro.config import ConfigError

    p = tmp_path / "params.yaml"
    p.write_text("train:\n  episodes: 9\npipeline:\n  encounter_margin_s: 4\n")
    cfg, pipe = notebook_config(p, {"dqn": {"batch_size": 8}})
    assert cfg.train.episodes == 9 and cfg.dqn.batch_size == 8
    assert pipe == {"encounter_margin_s": 4}
    with pytest.raises(ConfigError, match="pipeline.figures_dir is an unknown key"):
        notebook_config(p, {"pipeline": {"figures_dir": "figs"}})
    cfg2, _ = notebook_config("", "train: {episodes: 3}")
    assert cfg2.train.episodes == 3
    with pytest.raises(ConfigError, match="unknown key"):
        notebook_config("", {"train": {"nope": 1}})
    with pytest.raises(ConfigError, match="does not exist"):
        notebook_config(tmp_path / "missing.yaml")


def test_stage_params_exist_in_params_yaml() -> None:
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    for name, st in STAGES.items():
        for p in st.get("params", []):
            node: Any = params
            for part in str(p).split("."):
                assert isinstance(node, dict) and part in node, f"{name}: no param {p}"
                node = node[part]


def test_stage_dependencies_exist_or_are_produced() -> None:
    produced = set(declared_outputs())
    above = {str(q) for o in produced for q in Path(o).parents}  # e.g. data/primary
    for name, st in STAGES.items():
        for dep in st.get("deps", []):
            inside = dep.rstrip("/") in above
            assert (ROOT / dep).exists() or dep in produced or inside, \
                f"{name}: missing dependency {dep}"


def test_every_notebook_is_a_stage() -> None:
    used = {d for st in STAGES.values() for d in st.get("deps", []) if d.startswith("notebooks/")}
    for nb in sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.py")):
        assert f"notebooks/{nb.name}" in used, f"{nb.name} is not run by any stage"


def test_every_paper_figure_and_table_is_an_output() -> None:
    outs = declared_outputs()
    names = {Path(p).name for p in outs}
    for k in range(1, 11):
        assert any(n.startswith(f"F{k}_") and n.endswith(".png") for n in names), f"F{k} png"
        assert any(n.startswith(f"F{k}_") and n.endswith(".pdf") for n in names), f"F{k} pdf"
    for k in range(1, 6):
        for ext in (".csv", ".md"):
            assert any(n.startswith(f"T{k}_") and n.endswith(ext) for n in names), f"T{k}{ext}"


def test_png_size_reader(tmp_path: Path) -> None:
    fig = plots.new_figure((4.0, 3.0))
    fig.add_subplot().plot([0, 1], [0, 1])
    png, _ = plots.save_figure(fig, tmp_path / "f")
    assert png_size(png) == (800, 600)  # 200 dpi
    with pytest.raises(ValueError):
        png_size(tmp_path / "f.pdf")


# --------------------------------------------------------------------------------------------
# the fast profile, end to end
# --------------------------------------------------------------------------------------------
def _fast_targets(work: Path) -> list[str]:
    env = dict(os.environ, PYTHONPATH=str(work))
    out: list[str] = []
    for r in fast_runs.FAST_REPORTS:
        proc = subprocess.run(["python", "scripts/report_targets.py", r], cwd=work, env=env,
                              capture_output=True, text=True, check=True)
        out += [t for t in proc.stdout.split() if t not in out]
    return out


@pytest.fixture(scope="module")
def fast_profiles() -> list[tuple[Path, subprocess.Popen[bytes]]]:
    """Two runs of the same fast profile in two scratch folders (tests/fast_runs.py): started
    by tests/conftest.py as soon as a test that needs them is collected, so that they run
    beside the rest of the suite; the second run is what
    :func:`test_a_second_run_reproduces_the_lock_file` compares."""
    return fast_runs.ensure_started()


@pytest.fixture(scope="module")
def fast_run(fast_profiles: list[tuple[Path, subprocess.Popen[bytes]]]) -> Path:
    base, proc = fast_profiles[0]
    log = fast_runs.finish(proc, base)
    print([ln for ln in log.splitlines() if "dvc repro took" in ln])
    return base / "work"


def _locked_stages(work: Path) -> dict[str, Any]:
    return yaml.safe_load((work / "dvc.lock").read_text())["stages"]


@pytest.mark.pipeline
def test_fast_profile_produces_every_declared_output(fast_run: Path) -> None:
    """The two reports' targets ran every stage upstream of them, and only those: the
    replication's studies' stages, corridor, policies@ of both published studies and both
    report stages; every output those stages declare (in the scratch copy's dvc.yaml,
    rewritten for its reports: block) is present and sound."""
    params = yaml.safe_load((fast_run / "params.yaml").read_text())
    stages = expand_stages(params, yaml.safe_load((fast_run / "dvc.yaml").read_text()))
    ran = {n for n in _locked_stages(fast_run) if n in stages}
    expect = {f"{s}@{k}" for s in STUDY_STAGES for k in ("primary", "literal")} | {
        "corridor", "report", "learner_report", "policies@primary", "policies@literal"}
    assert ran == expect, sorted(ran ^ expect)
    for rel in (o for n in ran for o in _paths(stages[n].get("outs"))
                + _paths(stages[n].get("metrics"))):
        p = fast_run / rel
        assert p.exists(), f"declared output {rel} is missing"
        if p.is_dir():
            files = [f for f in p.rglob("*") if f.is_file()]
            assert files, f"declared output folder {rel} is empty"
            assert all(f.stat().st_size > 0 for f in files), f"empty file in {rel}"
        else:
            assert p.stat().st_size > 0, f"declared output {rel} is empty"
        if p.suffix == ".png":
            w, h = png_size(p)
            assert w >= 300 and h >= 300, f"{rel} is only {w} x {h} px"
        elif p.suffix == ".pdf":
            assert p.read_bytes()[:5] == b"%PDF-", f"{rel} is not a PDF"
        elif p.suffix == ".json":
            json.loads(p.read_text())
        elif p.suffix == ".ipynb":
            nb = json.loads(p.read_text())
            assert nb["cells"], f"{rel} has no cells"


@pytest.mark.pipeline
def test_fast_profile_is_up_to_date_and_reports(fast_run: Path) -> None:
    """After the profile, `dvc status --with-deps` on the two reports' targets is clean (one
    dvc.lock locks both graphs), and each report is its own: the learner report of the test's
    block has its own files, verdict matrix and metrics."""
    env = dict(os.environ, PATH=f"{ROOT / '.venv' / 'bin'}{os.pathsep}{os.environ['PATH']}")

    def dvc(*args: str) -> str:
        proc = subprocess.run(["dvc", *args], cwd=fast_run, env=env, capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        return proc.stdout

    assert "up to date" in dvc("status", "--with-deps", *_fast_targets(fast_run))
    shown = dvc("metrics", "show", "--json")
    metrics = json.loads(shown)
    assert metrics, "dvc metrics show found nothing"
    dvc("plots", "show", "-o", "plots_html")
    assert (fast_run / "plots_html" / "index.html").stat().st_size > 0
    learner = json.loads((fast_run / "docs/learner_report.json").read_text())
    assert learner["studies"] == ["primary", "literal"]
    assert (fast_run / "figures/learner_report/verdict_matrix.png").is_file()
    assert set(json.loads((fast_run / "docs/learner_metrics.json").read_text())) == {
        "primary", "literal"}
    assert json.loads((fast_run / "policies/literal/runs.json").read_text())["study"] == "literal"


@pytest.mark.pipeline
def test_fast_profile_runs_the_studies(fast_run: Path) -> None:
    """Both default studies run end to end: every seed's DQN and the baselines are evaluated,
    the literal world's policies land (the artefact it keeps), the report's verdict matrix has
    a column per study, and changing one study's seeds re-runs only that study's stages (its
    train@ included), its published policies and the reports over it, not the other study's
    evaluation (issue 31: the run store is no stage's output)."""
    import pandas as pd

    from aamrepro.orchestration.manifest import read_manifest

    fast = yaml.safe_load((ROOT / "params-fast.yaml").read_text())
    seeds = fast["studies"]["primary"]["seeds"]
    names = {d.name for d in (fast_run / "data/primary/eval").iterdir()}
    assert {f"dqn_s{s}" for s in seeds} | {f"dqn_s{s}_ideal" for s in seeds} | {
        f"dqn_shielded_s{s}" for s in seeds} | {"maintain", "random", "geometric"} <= names
    primary = read_manifest(fast_run / "data/primary/runs.json")
    literal = read_manifest(fast_run / "data/literal/runs.json")
    assert set(primary) == {str(s) for s in seeds}
    assert len({*primary.values(), *literal.values()}) == len(seeds) + 1
    assert all((fast_run / "data/runs" / k / "policy_uav.pt").is_file() for k in primary.values())
    sc = pd.read_parquet(fast_run / "data/literal/eval/maintain/scenarios.parquet")
    assert set(sc["policy"]) == {"maintain"}
    report = json.loads((fast_run / "docs/replication_report.json").read_text())
    assert set(report["studies"]) == {"primary", "literal"}
    md = (fast_run / "docs/replication_report.md").read_text()
    assert "primary" in md and "literal" in md
    assert "[deviations](deviations.md)" in md and "## Deviations" not in md
    details = {p.name for p in (fast_run / "docs/replication_report").iterdir()}
    assert details == {"primary.md", "literal.md", "learned.md", "methods.md"}
    assert report["sections"]["primary"]["shielded_rows"]  # every seed's shielded DQN
    for key in ("primary", "literal"):
        w, h = png_size(fast_run / "figures" / key / "X0_world_audit.png")
        assert w >= 300 and h >= 300, key

    env = dict(os.environ, PATH=f"{ROOT / '.venv' / 'bin'}{os.pathsep}{os.environ['PATH']}")
    params = fast_run / "params.yaml"
    text = params.read_text()
    try:
        data = yaml.safe_load(text)
        data["studies"]["literal"]["seeds"] = [7]
        params.write_text(yaml.safe_dump(data, sort_keys=False))
        proc = subprocess.run(["dvc", "status", "--json", "--with-deps",
                               *_fast_targets(fast_run)], cwd=fast_run, env=env,
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        changed = set(json.loads(proc.stdout))
    finally:
        params.write_text(text)
    assert changed == {f"{s}@literal" for s in STUDY_STAGES} | {
        "policies@literal", "report", "learner_report"}, changed


@pytest.mark.pipeline
def test_a_second_run_reproduces_the_lock_file(
        fast_run: Path, fast_profiles: list[tuple[Path, subprocess.Popen[bytes]]]) -> None:
    """Issue 30 item 4: the fast profile run again in another scratch folder writes a
    byte-identical dvc.lock (no PID, wall time or notebook timing inside a hashed output:
    lock files and timing.json are in .dvcignore, executed notebooks are normalised by
    scripts/run_notebook.sh; the run manifests hold no wall time), so `make reproduce` in a
    clone leaves `git status` clean."""
    base, proc = fast_profiles[1]  # started beside the first run
    fast_runs.finish(proc, base)
    first, second = ((d / "dvc.lock").read_text() for d in (fast_run, base / "work"))
    if first != second:  # name the outputs whose hashes differ
        a, b = (yaml.safe_load(t)["stages"] for t in (first, second))
        differ = sorted(f"{name}: {o['path']}" for name in a
                        for o, p in zip(a[name].get("outs", []), b[name].get("outs", []))
                        if o != p)
        pytest.fail(f"dvc.lock differs between two runs of the same inputs: {differ}")


def test_stage_deps_cover_the_modules_their_notebook_imports() -> None:
    """A stage re-runs when any aamrepro module its notebook loads (transitively) changes: every
    such module file is a dep of the stage or lies under a directory dep (``aamrepro/sim``,
    ``aamrepro/learn``) of it (fix with ``python scripts/sync_dvc_deps.py``)."""
    for name, st in STAGES.items():
        deps = _paths(st.get("deps"))
        nbs = [d for d in deps if d.startswith("notebooks/")]
        base = name.split("@")[0]  # a foreach stage's exceptions are its declaration's
        need = _closure(tuple(nbs)) - OPTIONAL_MODULES - STAGE_EXCEPTIONS.get(
            base, frozenset())
        missing = sorted(m for m in need if not any(dep_covers(d, m) for d in deps))
        assert not missing, (f"stage {name}: add {missing} to its deps in dvc.yaml "
                             "(python scripts/sync_dvc_deps.py)")
        # and what the script would write covers them too
        wanted = _wanted(base, tuple(nbs))
        assert all(any(dep_covers(d, m) for d in wanted) for m in need), name


@functools.cache
def _closure(notebooks: tuple[str, ...]) -> frozenset[str]:
    """module_closure, once per set of notebooks (every study's stages share their notebook)."""
    return frozenset(module_closure(list(notebooks), ROOT))


@functools.cache
def _wanted(stage: str, notebooks: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(stage_module_deps(stage, list(notebooks), ROOT))


def test_stage_module_deps_lists_subpackages_as_directories(tmp_path: Path) -> None:
    """sim and learn as directory deps, study and top-level modules one by one; a directory
    dep covers the files under it, and only those."""
    assert dep_covers("aamrepro/sim", "aamrepro/sim/core.py")
    assert dep_covers("aamrepro/sim/", "aamrepro/sim/core.py")
    assert dep_covers("aamrepro/config.py", "aamrepro/config.py")
    assert not dep_covers("aamrepro/sim", "aamrepro/simulator.py")
    assert not dep_covers("aamrepro/presentation/plots.py", "aamrepro/analysis/metrics.py")
    deps = stage_module_deps("evaluate", ["notebooks/03_evaluate_grid.py"], ROOT)
    assert {"aamrepro/sim", "aamrepro/learn", "aamrepro/config.py",
            "aamrepro/evaluation/evaluate.py"} <= set(deps)
    assert not [d for d in deps if d.startswith(("aamrepro/sim/", "aamrepro/learn/"))]
    train = stage_module_deps("train", ["notebooks/02_train.py"], ROOT)
    assert {"aamrepro/sim", "aamrepro/learn"} <= set(train)
    assert "aamrepro/presentation/plots.py" not in train  # restyling a figure does not retrain
    # a notebook that loads only the top level gets no directory dep
    nb = tmp_path / "nb.py"
    nb.write_text("from aamrepro.config import Config\n")
    # (and every stage depends on aamrepro.numerics, which scripts/run_notebook.sh applies)
    assert stage_module_deps("x", [str(nb)], ROOT) == sorted(
        set(module_closure([str(nb)], ROOT)) | {"aamrepro/numerics.py"})


def test_stage_deps_follow_the_registry_import_strings() -> None:
    """A stage that builds policies (the factory) depends on every registered policy's module,
    named only by the registry's import strings (issue 29); one that reads the names does
    not."""
    deps = set(stage_module_deps("evaluate", ["notebooks/03_evaluate_grid.py"], ROOT))
    assert {"aamrepro/evaluation/mvp.py", "aamrepro/evaluation/vo.py",
            "aamrepro/evaluation/detection.py", "aamrepro/evaluation/resolvers.py",
            "aamrepro/evaluation/trained.py"} <= deps
    report = set(stage_module_deps("report", ["notebooks/09_report.py"], ROOT))
    assert "aamrepro/evaluation/mvp.py" not in report


def test_module_closure_follows_imports() -> None:
    mods = module_closure(["notebooks/04_pareto.py"], ROOT)
    assert {"aamrepro/__init__.py", "aamrepro/analysis/metrics.py",
            "aamrepro/evaluation/tables.py", "aamrepro/orchestration/prologue.py",
            "aamrepro/config.py", "aamrepro/sim/core.py"} <= mods
    # a figure stage does not depend on the learner (issue 17)
    assert not any(m.startswith("aamrepro/learn/") for m in mods)


def test_dvcignored_modules_are_not_imported_by_any_stage() -> None:
    """.dvcignore leaves some aamrepro/sim modules out of the directory deps; no stage's
    notebook may load them (else a change to them would not re-run the stage)."""
    ignored = [ln.strip() for ln in (ROOT / ".dvcignore").read_text().splitlines()
               if ln.strip().startswith("aamrepro/")]
    assert ignored
    for name, st in STAGES.items():
        nbs = [d for d in _paths(st.get("deps")) if d.startswith("notebooks/")]
        loaded = _closure(tuple(nbs))
        assert not set(ignored) & loaded, (name, sorted(set(ignored) & loaded))


def test_notebook_opened_from_notebooks_runs_from_the_root(tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """JupyterLab starts a kernel in notebooks/: notebook_config moves to the repository root
    so that the layout's relative paths (data/<study>/..., params.yaml) are the root's; any
    other folder is left alone."""
    repo = tmp_path / "repo"
    (repo / "notebooks").mkdir(parents=True)
    (repo / "aamrepro").mkdir()
    (repo / "dvc.yaml").write_text("stages: {}\n")
    monkeypatch.chdir(repo / "notebooks")
    notebook_config()
    assert Path.cwd() == repo
    other = tmp_path / "elsewhere" / "notebooks"
    other.mkdir(parents=True)
    monkeypatch.chdir(other)
    notebook_config()
    assert Path.cwd() == other


def test_dvc_plots_page_declares_its_character_set() -> None:
    """Issue 14 item 2: `dvc plots show` uses a template with a UTF-8 charset and a note that
    the interactive plots need the Vega scripts (the static figures always show)."""
    import configparser

    cfg = configparser.ConfigParser()
    cfg.read(ROOT / ".dvc" / "config")
    template = (ROOT / ".dvc" / cfg["plots"]["html_template"]).resolve()
    text = template.read_text()
    assert '<meta charset="utf-8">' in text
    assert "{plot_divs}" in text and "{scripts}" in text and "{refresh_tag}" in text
    static = [p for p in DVC_YAML["plots"] if isinstance(p, str) and p.endswith(".png")]
    assert len(static) >= 10  # every primary figure as an image
    assert not any(isinstance(p, dict) and "test_rewards" in next(iter(p))
                   for p in DVC_YAML["plots"])  # no zig-zag F10 line across configurations


def test_dvc_lock_holds_only_stages_of_dvc_yaml() -> None:
    """Issue 21 item 8: dvc.lock kept the entries of removed stages (`*_no_landing`, the
    pre-study names; after issue 31 `train` and `policies`, now per study);
    `python scripts/prune_dvc_lock.py` removes them."""
    import runpy

    mod = runpy.run_path(str(ROOT / "scripts" / "prune_dvc_lock.py"))
    names = mod["stage_names"](ROOT / "dvc.yaml", ROOT / "params.yaml")
    assert {"train@primary", "report", "evaluate@primary", "policies@primary",
            "learner_report"} <= names
    assert names == set(STAGES)  # the script expands foreach as this module does
    stale = mod["stale_entries"]((ROOT / "dvc.lock").read_text(), names)
    assert stale == [], f"dvc.lock holds {stale}: run python scripts/prune_dvc_lock.py"
    # the check can fail: an entry of a stage dvc.yaml does not define is found
    lock = ("schema: '2.0'\nstages:\n  train@primary: {cmd: x}\n  train: {cmd: x}\n"
            "  train_no_landing: {cmd: y}\n")
    assert mod["stale_entries"](lock, names) == ["train", "train_no_landing"]


def test_sorted_lock_follows_dvc_yaml(tmp_path: Path) -> None:
    """`prune_dvc_lock.py --sort` orders the entries as dvc.yaml defines the stages (dvc
    repro <targets> appends them in a varying order) and drops the stale ones."""
    import runpy

    mod = runpy.run_path(str(ROOT / "scripts" / "prune_dvc_lock.py"))
    order = mod["stage_order"](ROOT / "dvc.yaml", ROOT / "params.yaml")
    assert order == list(STAGES)
    lock = tmp_path / "dvc.lock"
    lock.write_text("schema: '2.0'\nstages:\n  report:\n    cmd: r\n  gone:\n    cmd: g\n"
                    "  train@literal:\n    cmd: l\n  train@primary:\n    cmd: p\n")
    mod["sort_lock"](lock, order)
    assert lock.read_text() == ("schema: '2.0'\nstages:\n  train@primary:\n    cmd: p\n"
                                "  train@literal:\n    cmd: l\n  report:\n    cmd: r\n")
