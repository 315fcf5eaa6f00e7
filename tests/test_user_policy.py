"""Any policy on the grid (issue 29 item 7): a user's policy by import string, evaluated by the
CLI with the same tables and provenance, then a named row of the report."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from aamrepro.evaluation.factory import load_policy

ROOT = Path(__file__).resolve().parents[1]


def test_load_policy_by_import_string(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(ROOT))
    pol = load_policy("examples.user_policy:SlowDownNearby")
    assert pol.name == "slow_down_nearby"
    assert pol.policy_source["import"] == "examples.user_policy:SlowDownNearby"
    assert len(pol.policy_source["sha256"]) == 64
    assert load_policy("maintain").name == "maintain"  # a registered name still works
    with pytest.raises(ValueError, match="cannot be loaded"):
        load_policy("examples.user_policy:Nope")
    with pytest.raises(ValueError, match="cannot be built"):
        load_policy("json:dumps")  # a callable that needs arguments
    with pytest.raises(ValueError, match="Policy protocol"):
        load_policy("json:JSONDecoder")  # builds, but is no policy


def test_cli_evaluates_a_user_policy_and_reports_it(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    from aamrepro.orchestration.cli import main

    monkeypatch.syspath_prepend(str(ROOT))
    ev, user = tmp_path / "dqn", tmp_path / "user"
    common = ["--scenarios", "4:150", "--episodes", "2", "--workers", "1", "--no-progress",
              "--record-steps", "none"]
    assert main(["evaluate", "--policy", "maintain", "--policy-name", "dqn", "--out", str(ev),
                 *common]) == 0
    assert main(["evaluate", "--policy", "examples.user_policy:SlowDownNearby",
                 "--out", str(user), *common]) == 0
    meta = json.loads((user / "meta.json").read_text())
    assert meta["policy"] == "slow_down_nearby"
    assert meta["policy_source"]["import"] == "examples.user_policy:SlowDownNearby"
    md, js = tmp_path / "r.md", tmp_path / "r.json"
    assert main(["report", "--eval", str(ev), "--others", str(user), "--md", str(md),
                 "--json", str(js)]) == 0
    out = json.loads(js.read_text())
    assert "slow_down_nearby" in out["sections"]["run"]["baseline_rows"]
    assert main(["evaluate", "--policy", "nope", "--out", str(tmp_path / "x"), *common]) == 2
