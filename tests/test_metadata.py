"""Reusable as a package (README "Cite and reuse"): one version in one place, printed by
``python -m aamrepro --version``; a licence that pyproject.toml states; a CITATION.cff that
cites the paper and this package."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import yaml

import aamrepro

ROOT = Path(__file__).resolve().parents[1]


def test_version_has_one_home() -> None:
    """pyproject.toml declares the version dynamic and reads aamrepro.__version__."""
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in pyproject["project"]
    assert "version" in pyproject["project"]["dynamic"]
    dynamic = pyproject["tool"]["setuptools"]["dynamic"]["version"]
    assert dynamic == {"attr": "aamrepro.__version__"}
    parts = aamrepro.__version__.split(".")
    assert len(parts) == 3 and all(p.isdigit() for p in parts), aamrepro.__version__


def test_cli_prints_the_version() -> None:
    out = subprocess.run([sys.executable, "-m", "aamrepro", "--version"], capture_output=True,
                         text=True, cwd=ROOT, check=True)
    assert out.stdout.strip() == f"aamrepro {aamrepro.__version__}"


def test_changelog_and_citation_carry_the_version() -> None:
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert f"## [{aamrepro.__version__}]" in changelog
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["version"] == aamrepro.__version__


def test_licence_is_stated() -> None:
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert pyproject["license"] == "MIT"
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    assert pyproject["authors"] and pyproject["keywords"] and len(pyproject["classifiers"]) > 3


def test_citation_cites_the_paper() -> None:
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    assert cff["license"] == "MIT"
    paper = cff["preferred-citation"]
    assert paper["title"] == ("Conflict Resolution under Degraded Surveillance in Air Corridors "
                              "Using Multi-Agent Reinforcement Learning")
    assert [a["family-names"] for a in paper["authors"]] == [
        "Dulia", "Shihab", "Adams", "Del Rosario"]
    assert paper["institution"]["name"] == "Kent State University"
    assert all("Kent State University" in a["affiliation"] for a in paper["authors"])
