"""Every notebook runs on the smoke study (``params-smoke.yaml``, issue 17), as the pipeline runs
them: papermill with ``-p params_file params-smoke.yaml`` only (the study is the file's one),
in pipeline order (00, 01, 02 as the sweep then drawing, 03 ... 09).

The jupytext ``.py`` sources are converted to ``.ipynb`` in a temporary folder and executed
there, each in a fresh kernel whose working directory is that folder, so the layout's paths
(``data/smoke/...``, ``figures/smoke/...``) chain one notebook's outputs into the next without
touching the repository. A notebook has no smoke branch: the smoke study is a params file.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.py"))


def _convert(src: Path, dest_dir: Path) -> Path:
    import jupytext

    nb = jupytext.read(src)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3 (ipykernel)",
                                 "language": "python"}
    out = dest_dir / (src.stem + ".ipynb")
    jupytext.write(nb, out, fmt="ipynb")
    return out


def test_notebook_sources_have_a_parameters_cell() -> None:
    import jupytext

    assert NOTEBOOKS, "no notebooks found"
    for src in NOTEBOOKS:
        nb = jupytext.read(src)
        tagged = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
        assert len(tagged) == 1, f"{src.name}: expected exactly one cell tagged 'parameters'"
        assert "params_file" in tagged[0].source, f"{src.name}: no params_file parameter"
        # papermill cannot read a parameter line that holds a second '=' (e.g. in a comment)
        for line in tagged[0].source.splitlines():
            if line.strip() and not line.lstrip().startswith("#"):
                assert line.count("=") == 1, f"{src.name}: papermill cannot parse {line!r}"


#: The pipeline's order; 02 runs twice, as stages train (the sweep) and training_curve.
ORDER: tuple[tuple[str, dict[str, object]], ...] = (
    ("00_world", {}), ("01_corridor", {}), ("02_train", {"sweep": True, "progress": False}),
    ("02_train", {}), ("03_evaluate_grid", {}), ("04_pareto", {}), ("05_stability", {}),
    ("06_actions_los", {}), ("07_encounter", {}), ("08_baselines", {}), ("10_degradation", {}),
    ("09_report", {}))


def test_every_notebook_runs_in_the_pipeline_order() -> None:
    assert sorted({name for name, _ in ORDER}) == [src.stem for src in NOTEBOOKS]


@pytest.mark.pipeline
def test_notebooks_run_on_the_smoke_study(tmp_path: Path) -> None:
    import yaml

    converted = {src.stem: _convert(src, tmp_path) for src in NOTEBOOKS}
    params = tmp_path / "params-smoke.yaml"
    params.write_text((ROOT / "params-smoke.yaml").read_text())
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"]
                                     if env.get("PYTHONPATH") else "")
    env["MPLBACKEND"] = "Agg"
    for k, (name, extra) in enumerate(ORDER):
        out = tmp_path / "executed" / f"{k:02d}_{name}.ipynb"
        out.parent.mkdir(exist_ok=True)
        args = ["-y", yaml.safe_dump({"params_file": params.name, **extra})]
        cmd = [sys.executable, "-m", "papermill", str(converted[name]), str(out), "-k",
               "python3", "--cwd", str(tmp_path), "--no-progress-bar", *args]
        proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True,
                              timeout=900)
        tail = (proc.stdout + proc.stderr)[-6000:]
        assert proc.returncode == 0, f"{name} {extra} failed:\n{tail}"
    # the smoke chain wrote its figures and its report, where the layout puts them
    figures = tmp_path / "figures" / "smoke"
    assert figures.is_dir() and any(figures.glob("F*.png"))
    assert (tmp_path / "figures" / "F1_corridor.png").is_file()
    assert (tmp_path / "data" / "smoke" / "eval" / "dqn_s42_ideal" / "meta.json").is_file()
    assert "smoke" in (tmp_path / "docs" / "replication_report.md").read_text()
    # notebook 10 (D106): every policy of the smoke study along its levels, and the report's
    # section and sentence read from that table
    import pandas as pd

    curve = pd.read_csv(tmp_path / "data" / "smoke" / "analysis" / "degradation.csv")
    params_smoke = yaml.safe_load(params.read_text())["pipeline"]
    assert set(curve["policy"]) == {"dqn_s42", *params_smoke["baselines"].split(",")}
    assert list(dict.fromkeys(curve["level"])) == params_smoke["degradation"]["levels"]
    assert (figures / "X2_degradation_curve.png").is_file()
    detail = (tmp_path / "docs" / "replication_report" / "smoke.md").read_text()
    assert "## Surveillance degradation, `smoke`" in detail
    assert "`smoke`, surveillance degradation:" in (
        tmp_path / "docs" / "replication_report.md").read_text()
