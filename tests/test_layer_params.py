"""scripts/layer_params.py: the params layering of the fast profile and its -fast forms."""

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


def _fast() -> dict:
    return yaml.safe_load((ROOT / "params-fast.yaml").read_text())


def test_layering_merges_and_keeps_the_base() -> None:
    data = layer(_base(), [_fast()])
    assert list(data["studies"]) == list(_base()["studies"])  # every study stays
    assert data["studies"]["primary"]["seeds"] == _fast()["studies"]["primary"]["seeds"]
    assert data["studies"]["primary"]["world"] == "v2"  # a deep merge
    assert data["dqn"]["hidden"] == _base()["dqn"]["hidden"]
    assert data["train"]["episodes"] == _fast()["train"]["episodes"]
    assert data["reports"] == _base()["reports"]


def test_studies_filter_keeps_only_the_named_studies_in_order() -> None:
    data = layer(_base(), [], ["resolvable", "primary"])
    assert list(data["studies"]) == ["primary", "resolvable"]  # params order, not argument order
    assert data["studies"]["resolvable"] == _base()["studies"]["resolvable"]


def test_studies_filter_keeps_the_reports_valid() -> None:
    """Issue 31: the reports and publish: lose the studies left out; a report left without
    studies is dropped, so the filtered params still validate."""
    data = layer(_base(), [], ["resolvable", "literal"])
    assert data["reports"]["replication"]["studies"] == ["primary", "literal"]
    assert data["reports"]["learner"]["studies"] == ["primary", "resolvable"]
    assert data["reports"]["atlas"]["studies"] == ["primary", "literal"]
    assert "answer" not in data["reports"]  # none of its studies is kept
    assert data["publish"] == ["primary"]
    assert data["reports"]["learner"]["md"] == "docs/learner_report.md"


def test_primary_is_always_kept() -> None:
    """policies@primary reads studies.primary: a run without it failed at that stage
    ("Parameters 'studies.primary' are missing")."""
    data = layer(_base(), [], ["resolvable"])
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
                    str(ROOT / "params-fast.yaml"), "--studies", "primary", "resolvable"],
                   check=True, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    text = params.read_text()
    assert text.startswith("# params.yaml with params-fast.yaml (studies: primary, resolvable)")
    assert list(yaml.safe_load(text)["studies"]) == ["primary", "resolvable"]
