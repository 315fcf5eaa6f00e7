"""scripts/layer_params.py: the params layering of the fast profile, atlas and learner runs."""

from __future__ import annotations

import runpy
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
layer = runpy.run_path(str(ROOT / "scripts" / "layer_params.py"))["layer"]


def _base() -> dict:
    return yaml.safe_load((ROOT / "params.yaml").read_text())


def test_layering_merges_studies_and_keeps_the_base() -> None:
    learner = yaml.safe_load((ROOT / "params-learner.yaml").read_text())
    data = layer(_base(), [learner])
    assert set(_base()["studies"]) < set(data["studies"])  # primary and literal stay
    assert set(learner["studies"]) <= set(data["studies"])
    assert data["dqn"] == _base()["dqn"]  # the block changes studies only


def test_studies_filter_keeps_only_the_named_studies_in_order() -> None:
    learner = yaml.safe_load((ROOT / "params-learner.yaml").read_text())
    data = layer(_base(), [learner], ["resolvable", "primary"])
    assert list(data["studies"]) == ["primary", "resolvable"]  # params order, not argument order
    assert data["studies"]["resolvable"] == learner["studies"]["resolvable"]


def test_primary_is_always_kept() -> None:
    """dvc.yaml's `policies` stage reads studies.primary: a run without it failed at that
    stage ("Parameters 'studies.primary' are missing")."""
    learner = yaml.safe_load((ROOT / "params-learner.yaml").read_text())
    data = layer(_base(), [learner], ["resolvable"])
    assert list(data["studies"]) == ["primary", "resolvable"]


def test_unknown_study_is_an_error_naming_the_known_ones(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"\['nosuch'\].*primary"):
        layer(_base(), [], ["primary", "nosuch"])
    params = tmp_path / "params.yaml"
    params.write_text((ROOT / "params.yaml").read_text())
    before = params.read_text()
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "layer_params.py"), str(params),
                           "--studies", "nosuch"], capture_output=True, text=True,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 2
    assert "nosuch" in proc.stderr and "literal" in proc.stderr
    assert params.read_text() == before  # a refusal changes no file


def test_cli_rewrites_the_file_with_a_header(tmp_path: Path) -> None:
    params = tmp_path / "params.yaml"
    params.write_text((ROOT / "params.yaml").read_text())
    subprocess.run([sys.executable, str(ROOT / "scripts" / "layer_params.py"), str(params),
                    str(ROOT / "params-learner.yaml"), "--studies", "primary", "resolvable"],
                   check=True, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    text = params.read_text()
    assert text.startswith("# params.yaml with params-learner.yaml (studies: primary, resolvable)")
    assert list(yaml.safe_load(text)["studies"]) == ["primary", "resolvable"]
