"""The DVC pipeline: its declaration is consistent (fast checks), and its fast profile runs end
to end in a scratch copy of the repository with every declared output present and sound
(marker ``pipeline``)."""

from __future__ import annotations

import json
import os
import struct
import subprocess
from pathlib import Path
from typing import Any

import pytest
import yaml

from aamrepro.study import plots
from aamrepro.study.pipeline import (
    OPTIONAL_MODULES,
    STAGE_EXCEPTIONS,
    dep_covers,
    module_closure,
    notebook_config,
    stage_module_deps,
)

ROOT = Path(__file__).resolve().parents[1]
DVC_YAML = yaml.safe_load((ROOT / "dvc.yaml").read_text())
STAGES: dict[str, Any] = DVC_YAML["stages"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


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
    cfg, pipe = notebook_config(ROOT / "params.yaml")
    from aamrepro.config import Config

    assert cfg == Config(), "params.yaml should hold the paper-scale package defaults"
    for key in ("baselines", "dqn_ideal", "surveillance", "encounter_margin_s"):
        assert key in pipe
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


#: The ablation `no_landing`: each of its stages and the primary stage it repeats.
ABLATION = "no_landing"
ABLATION_STAGES: dict[str, str] = {
    f"{primary}_{ABLATION}": primary
    for primary in ("train", "training_curve", "evaluate", "pareto", "stability",
                    "actions_los", "encounter")
}
ABLATION_DIRS = ("data/train_no_landing", "data/eval_no_landing", "data/analysis/no_landing/",
                 "data/metrics/no_landing/", "data/plots/no_landing/", "figures/no_landing/",
                 "notebooks/executed/no_landing/")


def ablation_path(path: str) -> str:
    """Where the ablation's stage writes what the primary stage writes at ``path``."""
    for src, dst in (("data/train", "data/train_no_landing"),
                     ("data/eval/dqn", "data/eval_no_landing")):
        if path == src:
            return dst
    for folder in ("data/analysis/", "data/metrics/", "data/plots/", "figures/",
                   "notebooks/executed/"):
        if path.startswith(folder):
            return folder + ABLATION + "/" + path[len(folder):]
    raise AssertionError(f"no ablation folder for {path}")


def test_ablation_params() -> None:
    """pipeline.no_landing of params.yaml: the landing actions 4, 5 left out, parallel
    training; nothing else differs from the primary (SPEC) run."""
    from aamrepro.config import Config, ConfigError

    cfg, _ = notebook_config(ROOT / "params.yaml")
    abl, _ = notebook_config(ROOT / "params.yaml", None, ABLATION)
    assert abl.dqn.allowed_actions == (0, 1, 2, 3, 6, 7, 8, 9, 10, 11, 12, 13)
    assert cfg.dqn.allowed_actions == tuple(range(14))
    assert abl.train.parallel_episodes == 8
    back = abl.replace(dqn=abl.dqn.replace(allowed_actions=cfg.dqn.allowed_actions),
                       train=abl.train.replace(parallel_episodes=cfg.train.parallel_episodes))
    assert back == cfg == Config()
    # the notebook's own overrides still win over the ablation's
    abl2, _ = notebook_config(ROOT / "params.yaml", {"train": {"parallel_episodes": 2}},
                              ABLATION)
    assert abl2.train.parallel_episodes == 2 and abl2.dqn.allowed_actions == abl.dqn.allowed_actions
    with pytest.raises(ConfigError, match="no ablation block pipeline.nope"):
        notebook_config(ROOT / "params.yaml", None, "nope")
    # the fast profile's ablation is tiny and still long enough for the convergence check
    fast = yaml.safe_load((ROOT / "params-fast.yaml").read_text())
    from aamrepro.config import merge_params

    merged = merge_params(yaml.safe_load((ROOT / "params.yaml").read_text()), fast)
    blk = merged["pipeline"][ABLATION]
    assert blk["dqn"]["allowed_actions"] == list(abl.dqn.allowed_actions)
    fast_cfg, _ = notebook_config(ROOT / "params.yaml", fast)
    fast_abl, _ = notebook_config(ROOT / "params.yaml", merge_params(fast, blk))
    assert fast_abl.train.episodes <= fast_cfg.train.episodes
    assert fast_abl.train.episodes >= fast_abl.train.convergence_window + \
        fast_abl.train.convergence_lag


def test_ablation_stages_repeat_the_primary_ones() -> None:
    """Every *_no_landing stage runs its primary stage's notebook with `-p ablation
    no_landing`, writes only under the ablation's folders, and is the only kind of stage
    (with the report) that depends on pipeline.no_landing."""
    for name, primary in ABLATION_STAGES.items():
        st, pst = STAGES[name], STAGES[primary]
        nb = [d for d in st["deps"] if d.startswith("notebooks/")]
        assert nb == [d for d in pst["deps"] if d.startswith("notebooks/")], name
        assert f"-p ablation {ABLATION}" in st["cmd"], name
        assert f"pipeline.{ABLATION}" in st["params"], name
        assert set(pst.get("params", [])) <= set(st["params"]), name
        # the primary stage's outputs, in the ablation's folders
        outs = _paths(st.get("outs")) + _paths(st.get("metrics"))
        assert sorted(outs) == sorted(ablation_path(o) for o in
                                      _paths(pst.get("outs")) + _paths(pst.get("metrics"))), name
        assert all(o.startswith(ABLATION_DIRS) for o in outs), (name, outs)
        data_deps = [d for d in st["deps"] if d.startswith("data/")]
        assert data_deps == [ablation_path(d) for d in pst["deps"] if d.startswith("data/")]
    for name, st in STAGES.items():
        if name not in ABLATION_STAGES and name != "report":
            assert not any(str(p).startswith(f"pipeline.{ABLATION}") for p in
                           st.get("params", [])), name
    rep = STAGES["report"]
    assert {"data/train_no_landing", "data/eval_no_landing"} <= set(rep["deps"])
    assert f"pipeline.{ABLATION}" in rep["params"] and "ablations:" in rep["cmd"]
    names = {Path(p).name for p in declared_outputs() if p.startswith("figures/no_landing/")}
    for k in range(2, 11):
        assert any(n.startswith(f"F{k}_") and n.endswith(".png") for n in names), f"F{k}"
    assert {"T5_stability.csv", "T5_stability.md"} <= names


def test_notebook_config(tmp_path: Path) -> None:
    from aamrepro.config import ConfigError

    p = tmp_path / "params.yaml"
    p.write_text("train:\n  episodes: 9\npipeline:\n  figures_dir: figs\n")
    cfg, pipe = notebook_config(p, {"dqn": {"batch_size": 8}})
    assert cfg.train.episodes == 9 and cfg.dqn.batch_size == 8
    assert pipe == {"figures_dir": "figs"}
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
    for name, st in STAGES.items():
        for dep in st.get("deps", []):
            assert (ROOT / dep).exists() or dep in produced, f"{name}: missing dependency {dep}"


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
@pytest.fixture(scope="module")
def fast_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    base = tmp_path_factory.mktemp("fast")
    work, dest = base / "work", base / "dest"
    env = dict(os.environ, FAST_WORKDIR=str(work))
    proc = subprocess.run(["bash", str(ROOT / "scripts" / "fast_profile.sh"), str(dest)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=1200)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"fast profile failed:\n{log[-8000:]}"
    print([ln for ln in log.splitlines() if "dvc repro took" in ln])
    return work


@pytest.mark.pipeline
def test_fast_profile_produces_every_declared_output(fast_run: Path) -> None:
    for rel in declared_outputs():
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
    env = dict(os.environ, PATH=f"{ROOT / '.venv' / 'bin'}{os.pathsep}{os.environ['PATH']}")

    def dvc(*args: str) -> str:
        proc = subprocess.run(["dvc", *args], cwd=fast_run, env=env, capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        return proc.stdout

    assert "up to date" in dvc("status")
    shown = dvc("metrics", "show", "--json")
    metrics = json.loads(shown)
    assert metrics, "dvc metrics show found nothing"
    dvc("plots", "show", "-o", "plots_html")
    assert (fast_run / "plots_html" / "index.html").stat().st_size > 0



@pytest.mark.pipeline
def test_fast_profile_runs_the_ablation(fast_run: Path) -> None:
    """The no_landing ablation: its policies never land, its report section has computed
    verdicts, and changing its parameters re-runs only its stages (and the report)."""
    ev = json.loads((fast_run / "data/metrics/no_landing/evaluate.json").read_text())
    assert ev["landing_actions"] == 0 and ev["episodes"] > 0
    sc = __import__("pandas").read_parquet(fast_run / "data/eval_no_landing/scenarios.parquet")
    assert set(sc["policy"]) == {"dqn_no_landing"}
    assert int(sc["n_emergency_landing"].sum() + sc["n_controlled_landing"].sum()) == 0
    t3 = (fast_run / "figures/no_landing/T3_hyperparameters.md").read_text()
    assert "0-3, 6-13 (not 4, 5)" in t3
    for name in ("F2_los_grid", "F3_pareto", "F4_action_shares", "F8_los_duration",
                 "F5_encounter_trajectories", "F9_training_reward", "F10_test_reward"):
        w, h = png_size(fast_run / "figures" / ABLATION / f"{name}.png")
        assert w >= 300 and h >= 300, name
    report = json.loads((fast_run / "docs/replication_report.json").read_text())
    sec = report["ablations"][ABLATION]
    assert [c["id"] for c in sec["claims"]] == [f"C{i}" for i in range(1, 13)]
    assert sum(sec["verdict_counts"].values()) == 12
    c2 = {c["id"]: c for c in sec["claims"]}["C2"]
    assert c2["ours"]["landing_actions"] == 0 and c2["verdict"] == "reproduced"
    assert sec["run"]["training_episodes"] > 0
    md = (fast_run / "docs/replication_report.md").read_text()
    assert "\n## Ablation: landing actions not allowed\n" in md
    assert md.index("**Primary result**") < md.index(f"**Ablation `{ABLATION}`")
    rep_metrics = json.loads((fast_run / "data/metrics/report.json").read_text())
    assert rep_metrics["ablations"][ABLATION]["verdict_counts"] == sec["verdict_counts"]

    env = dict(os.environ, PATH=f"{ROOT / '.venv' / 'bin'}{os.pathsep}{os.environ['PATH']}")
    params = fast_run / "params.yaml"
    text = params.read_text()
    try:
        data = yaml.safe_load(text)
        data["pipeline"][ABLATION]["train"]["episodes"] += 1
        params.write_text(yaml.safe_dump(data, sort_keys=False))
        proc = subprocess.run(["dvc", "status", "--json"], cwd=fast_run, env=env,
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        changed = {k.split(":")[-1] for k in json.loads(proc.stdout)}
    finally:
        params.write_text(text)
    assert changed == set(ABLATION_STAGES) | {"report"}, changed


def test_stage_deps_cover_the_modules_their_notebook_imports() -> None:
    """A stage re-runs when any aamrepro module its notebook loads (transitively) changes: every
    such module file is a dep of the stage or lies under a directory dep (``aamrepro/sim``,
    ``aamrepro/learn``) of it (fix with ``python scripts/sync_dvc_deps.py``)."""
    for name, st in STAGES.items():
        deps = _paths(st.get("deps"))
        nbs = [d for d in deps if d.startswith("notebooks/")]
        need = module_closure(nbs, ROOT) - OPTIONAL_MODULES - STAGE_EXCEPTIONS.get(
            name, frozenset())
        missing = sorted(m for m in need if not any(dep_covers(d, m) for d in deps))
        assert not missing, (f"stage {name}: add {missing} to its deps in dvc.yaml "
                             "(python scripts/sync_dvc_deps.py)")
        # and what the script would write covers them too
        wanted = stage_module_deps(name, nbs, ROOT)
        assert all(any(dep_covers(d, m) for d in wanted) for m in need), name


def test_stage_module_deps_lists_subpackages_as_directories(tmp_path: Path) -> None:
    """sim and learn as directory deps, study and top-level modules one by one; a directory
    dep covers the files under it, and only those."""
    assert dep_covers("aamrepro/sim", "aamrepro/sim/core.py")
    assert dep_covers("aamrepro/sim/", "aamrepro/sim/core.py")
    assert dep_covers("aamrepro/config.py", "aamrepro/config.py")
    assert not dep_covers("aamrepro/sim", "aamrepro/simulator.py")
    assert not dep_covers("aamrepro/study/plots.py", "aamrepro/study/analysis.py")
    deps = stage_module_deps("evaluate", ["notebooks/03_evaluate_grid.py"], ROOT)
    assert {"aamrepro/sim", "aamrepro/learn", "aamrepro/config.py",
            "aamrepro/study/evaluate.py"} <= set(deps)
    assert not [d for d in deps if d.startswith(("aamrepro/sim/", "aamrepro/learn/"))]
    train = stage_module_deps("train", ["notebooks/02_train.py"], ROOT)
    assert {"aamrepro/sim", "aamrepro/learn"} <= set(train)
    assert "aamrepro/study/plots.py" not in train  # restyling a figure does not retrain
    # a notebook that loads only the top level gets no directory dep
    nb = tmp_path / "nb.py"
    nb.write_text("from aamrepro.config import Config\n")
    assert stage_module_deps("x", [str(nb)], ROOT) == sorted(module_closure([str(nb)], ROOT))


def test_module_closure_follows_imports() -> None:
    mods = module_closure(["notebooks/04_pareto.py"], ROOT)
    assert {"aamrepro/__init__.py", "aamrepro/study/analysis.py", "aamrepro/study/evaluate.py",
            "aamrepro/study/pipeline.py", "aamrepro/config.py", "aamrepro/sim/core.py"} <= mods
    assert "aamrepro/learn/train.py" not in mods
