"""Every notebook runs with its default (smoke-sized) parameters: ``pytest --nbval-lax``.

The jupytext ``.py`` sources are converted to ``.ipynb`` in a temporary folder and executed
there by nbval in file order (01 ... 09), in a separate pytest process; the kernel's working
directory is that folder, so the notebooks' default paths (``runs/smoke/...``) chain one
notebook's outputs into the next without touching the repository.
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


@pytest.mark.pipeline
def test_notebooks_run_with_default_parameters(tmp_path: Path) -> None:
    converted = [_convert(src, tmp_path) for src in NOTEBOOKS]
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"]
                                     if env.get("PYTHONPATH") else "")
    env["MPLBACKEND"] = "Agg"
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--nbval-lax",
           "--nbval-current-env", "--nbval-cell-timeout=600",
           *[p.name for p in converted]]
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=900)
    tail = (proc.stdout + proc.stderr)[-6000:]
    assert proc.returncode == 0, f"nbval failed:\n{tail}"
    print(proc.stdout.strip().splitlines()[-1])
    # the smoke chain wrote its figures
    figures = tmp_path / "runs" / "smoke" / "figures"
    assert figures.is_dir() and any(figures.glob("F*.png")), tail
