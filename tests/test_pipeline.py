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

from aamrepro import plots
from aamrepro.pipeline import module_closure, notebook_config, stage_module_deps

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



def test_stage_deps_cover_the_modules_their_notebook_imports() -> None:
    """A stage re-runs when any aamrepro module its notebook loads (transitively) changes
    (fix with ``python scripts/sync_dvc_deps.py``)."""
    for name, st in STAGES.items():
        deps = st.get("deps", [])
        nbs = [d for d in deps if d.startswith("notebooks/")]
        missing = sorted(set(stage_module_deps(name, nbs, ROOT)) - set(deps))
        assert not missing, (f"stage {name}: add {missing} to its deps in dvc.yaml "
                             "(python scripts/sync_dvc_deps.py)")


def test_module_closure_follows_imports() -> None:
    mods = module_closure(["notebooks/04_pareto.py"], ROOT)
    assert {"aamrepro/__init__.py", "aamrepro/analysis.py", "aamrepro/evaluate.py",
            "aamrepro/pipeline.py", "aamrepro/config.py", "aamrepro/core.py"} <= mods
    assert "aamrepro/train.py" not in mods
