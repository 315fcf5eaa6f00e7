"""Issue 31: the reports: block and publish: list (aamrepro.orchestration.reports), a study's run
manifest (aamrepro.orchestration.manifest), the report stages scripts/sync_dvc_deps.py writes,
notebook 09's studies (load_study_data(..., studies=...)) and `sweep --report`."""

from __future__ import annotations

import hashlib
import json
import runpy
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from test_claims import synth, training_log

from aamrepro.config import ConfigError
from aamrepro.evaluation.tables import EvalResult, write_tables
from aamrepro.orchestration import layout
from aamrepro.orchestration.manifest import (
    HASHED_FILES,
    MANIFEST_FORMAT,
    build_manifest,
    read_manifest,
    write_manifest,
)
from aamrepro.orchestration.reports import (
    dvc_targets,
    executed_notebook,
    load_publish,
    load_reports,
    stage_name,
)
from aamrepro.orchestration.study_data import load_study_data

ROOT = Path(__file__).resolve().parents[1]
STUDIES = {"primary": {"world": "v2", "seeds": [42, 43]},
           "literal": {"world": "literal", "seeds": [42]},
           "wide": {"world": "v2", "overrides": {"env": {"corridor": {"lane_gap_m": 200.0}}},
                    "seeds": [42]}}


def _params(tmp_path: Path, reports: object = None, publish: object = None) -> Path:
    data: dict[str, object] = {"studies": STUDIES}
    if reports is not None:
        data["reports"] = reports
    if publish is not None:
        data["publish"] = publish
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_reports_read_with_their_defaults(tmp_path: Path) -> None:
    path = _params(tmp_path, {
        "replication": {"studies": ["primary", "literal"], "md": "docs/replication_report.md",
                        "metrics": "docs/replication_metrics.json", "figures": "figures",
                        "targets": ["corridor"]},
        "atlas": {"studies": ["primary", "wide"], "md": "docs/atlas_report.md"},
        "wide": {"studies": ["wide"], "md": "docs/w.md", "title": "Wide lanes"}},
        publish=["primary"])
    reports = load_reports(path)
    assert [r.title for r in reports.values()] == ["Replication report", "Atlas report",
                                                   "Wide lanes"]
    del reports["wide"]
    assert list(reports) == ["replication", "atlas"]
    atlas = reports["atlas"]
    assert atlas.studies == ("primary", "wide")
    assert (atlas.json, atlas.details) == (Path("docs/atlas_report.json"),
                                           Path("docs/atlas_report"))
    assert atlas.metrics == Path("docs/atlas_metrics.json")  # the defaults
    assert atlas.figures == Path("figures/atlas_report")
    assert reports["replication"].figures == Path("figures")
    assert [stage_name(n) for n in reports] == ["report", "atlas_report"]
    assert executed_notebook("replication") == Path("notebooks/executed/09_report.ipynb")
    assert executed_notebook("atlas") == Path("notebooks/executed/09_atlas_report.ipynb")
    assert dvc_targets(path, "replication") == ["corridor", "policies@primary", "report"]
    assert dvc_targets(path, "atlas") == ["policies@primary", "atlas_report"]
    assert load_publish(path) == ("primary",)
    assert load_reports(_params(tmp_path)) == {} and load_publish(path.parent / "params.yaml") \
        == ()  # a params file without the blocks (the smoke study)


@pytest.mark.parametrize(("reports", "publish", "match"), [
    ({"a": {"studies": ["primary", "nosuch"], "md": "a.md"}}, None,
     r"reports.a.studies: \['nosuch'\] are not studies.*allowed: primary, literal, wide"),
    ({"a": {"studies": [], "md": "a.md"}}, None, "non-empty list of study names"),
    ({"a": {"studies": ["primary", "primary"], "md": "a.md"}}, None, "names a study twice"),
    ({"a": {"studies": ["primary"], "md": "a.txt"}}, None, r"reports.a.md = 'a.txt'"),
    ({"a": {"studies": ["primary"], "md": "a.md", "colour": 1}}, None,
     r"unknown key\(s\) \['colour'\]"),
    ({}, None, "non-empty mapping"),
    ({"a": {"studies": ["primary"], "md": "a.md", "title": 3}}, None,
     r"reports.a.title = 3 must be a string"),
    ({"a": {"studies": ["primary"], "md": "a.md"}}, ["ghost"], r"publish: \['ghost'\]"),
])
def test_bad_reports_are_errors_naming_the_field(tmp_path: Path, reports: object,
                                                 publish: object, match: str) -> None:
    path = _params(tmp_path, reports, publish)
    with pytest.raises(ConfigError, match=match):
        load_reports(path)
        load_publish(path)


def test_unknown_report_target_lists_the_reports(tmp_path: Path) -> None:
    path = _params(tmp_path, {"a": {"studies": ["primary"], "md": "a.md"}})
    with pytest.raises(ConfigError, match="unknown report 'b'; allowed: a"):
        dvc_targets(path, "b")


def test_repository_reports_cover_declared_studies() -> None:
    """params.yaml: four reports, the replication over primary and literal with today's
    paths, and primary first (the reference) in every report but the answer's."""
    reports = load_reports(ROOT / "params.yaml")
    assert list(reports) == ["replication", "learner", "atlas", "answer"]
    assert reports["replication"].studies == ("primary", "literal")
    assert reports["replication"].metrics == Path("docs/replication_metrics.json")
    assert all(r.studies[0] == "primary" for n, r in reports.items() if n != "answer")
    assert reports["answer"].studies[0] == "primary_5"
    assert dvc_targets(ROOT / "params.yaml", "learner") == [
        "policies@primary", "policies@resolvable_progress", "learner_report"]


# --------------------------------------------------------------------------------------------
# the run manifest
# --------------------------------------------------------------------------------------------
def _fake_run(folder: Path, seed: int) -> None:
    folder.mkdir(parents=True)
    for name in HASHED_FILES:
        (folder / name).write_bytes(f"{name} of seed {seed}".encode())
    (folder / "metrics.json").write_text(json.dumps({"status": "completed", "seed": seed}))
    (folder / "timing.json").write_text(json.dumps({"wall_s": float(seed)}))  # not hashed


def test_manifest_names_each_seed_key_status_and_digests(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    _fake_run(runs / "k42", 42)
    _fake_run(runs / "k43", 43)
    m = build_manifest("primary", [(42, "k42"), (43, "k43")], runs)
    assert m["format"] == MANIFEST_FORMAT and m["study"] == "primary"
    run = m["runs"]["42"]
    assert run["key"] == "k42" and run["status"] == "completed"
    assert run["sha256"]["policy_uav.pt"] == hashlib.sha256(b"policy_uav.pt of seed 42"
                                                            ).hexdigest()
    assert set(run["sha256"]) == set(HASHED_FILES)
    path = write_manifest(tmp_path / "data" / "primary" / "runs.json", m)
    assert path == layout.manifest_file(tmp_path / "data", "primary")
    first = path.read_bytes()
    (runs / "k42" / "timing.json").write_text("{}")  # a session fact changes nothing
    write_manifest(path, build_manifest("primary", [(42, "k42"), (43, "k43")], runs))
    assert path.read_bytes() == first
    assert read_manifest(path) == {"42": "k42", "43": "k43"}
    (runs / "k43" / "train_log.csv").write_text("retrained")  # other numbers: another file
    assert build_manifest("primary", [(43, "k43")], runs)["runs"]["43"]["sha256"] != \
        m["runs"]["43"]["sha256"]


def test_manifest_of_an_unfinished_run_is_an_error(tmp_path: Path) -> None:
    _fake_run(tmp_path / "k1", 1)
    (tmp_path / "k1" / "policy_evtol.pt").unlink()
    with pytest.raises(FileNotFoundError, match=r"study 'x' seed 1: .*policy_evtol.pt"):
        build_manifest("x", [(1, "k1")], tmp_path)
    bad = tmp_path / "runs.json"
    bad.write_text(json.dumps({"primary": {"42": "k1"}}))  # an index, not a manifest
    with pytest.raises(ValueError, match="not a run manifest of format 1"):
        read_manifest(bad)


def test_hashed_files_are_what_training_writes() -> None:
    from aamrepro.learn.train import OUTPUT_FILES

    assert set(HASHED_FILES) == set(OUTPUT_FILES.values())


def test_report_reads_only_its_studies_and_their_manifests(tmp_path: Path) -> None:
    """load_study_data(..., studies=...) loads those studies in that order, the training
    logs' keys from each study's manifest (the runner's index is not needed)."""
    path = _params(tmp_path)
    data, runs = tmp_path / "data", tmp_path / "data" / "runs"
    for study, seeds in (("primary", (42, 43)), ("literal", (42,)), ("wide", (42,))):
        for s in seeds:
            t = synth()
            write_tables(EvalResult(t.scenarios, t.episodes, t.events, t.steps, t.meta),
                         data / study / "eval" / f"dqn_s{s}")
    (runs / "k1").mkdir(parents=True)
    pd.DataFrame({"episode": np.arange(2_000), "total_reward": training_log()}).to_csv(
        runs / "k1" / "train_log.csv", index=False)
    write_manifest(layout.manifest_file(data, "wide"),
                   {"format": MANIFEST_FORMAT, "study": "wide",
                    "runs": {"42": {"key": "k1", "status": "completed", "sha256": {}}}})
    got = load_study_data(path, data, runs, studies=["wide", "primary"])
    assert list(got) == ["wide", "primary"]
    assert got["wide"].training[42].size == 2_000 and got["primary"].training[42] is None
    with pytest.raises(ValueError, match=r"\['nosuch'\] are not studies"):
        load_study_data(path, data, runs, studies=["nosuch"])


# --------------------------------------------------------------------------------------------
# the report stages and the sweep of a report
# --------------------------------------------------------------------------------------------
def test_report_stage_lines_are_one_dvc_stage_per_report() -> None:
    sync = runpy.run_path(str(ROOT / "scripts" / "sync_dvc_deps.py"))
    text = "stages:\n" + sync["BEGIN"] + "\n" + sync["END"] + "\n"
    stages = yaml.safe_load(sync["with_report_stages"](text, ROOT / "params.yaml"))["stages"]
    assert list(stages) == ["report", "learner_report", "atlas_report", "answer_report"]
    atlas = stages["atlas_report"]
    studies = load_reports(ROOT / "params.yaml")["atlas"].studies
    assert [d for d in atlas["deps"] if d.startswith("data/")] == [f"data/{s}" for s in studies]
    assert "-p report atlas" in atlas["cmd"] and "notebooks/executed/09_atlas_report.ipynb" in \
        atlas["cmd"]
    assert list(atlas["metrics"][0]) == ["docs/atlas_metrics.json"]
    assert sync["with_report_stages"]("stages: {}\n", ROOT / "params.yaml") == "stages: {}\n"


def test_sweep_report_trains_the_report_studies(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    from aamrepro.orchestration import runner
    from aamrepro.orchestration.cli import main

    path = _params(tmp_path, {"a": {"studies": ["primary", "wide"], "md": "a.md"},
                              "b": {"studies": ["literal"], "md": "b.md"}})
    seen: list[tuple[str, int]] = []
    monkeypatch.setattr(runner, "train_runs",
                        lambda specs, runs_dir, **_: seen.extend((s.study, s.seed) for s in specs))
    argv = ["sweep", "--params", str(path), "--runs-dir", str(tmp_path / "runs"),
            "--no-progress"]
    assert main([*argv, "--report", "a"]) == 0
    assert seen == [("primary", 42), ("primary", 43), ("wide", 42)]
    seen.clear()
    assert main([*argv, "--report", "b", "--study", "wide"]) == 0
    assert seen == [("literal", 42), ("wide", 42)]  # params order
    assert main([*argv, "--report", "nosuch"]) == 2
    assert "--report ['nosuch']: not in the reports: block" in capsys.readouterr().err
    monkeypatch.chdir(tmp_path)  # a fresh clone: no data/ yet; the default store is made
    seen.clear()
    assert main(["sweep", "--params", str(path), "--report", "b", "--no-progress"]) == 0
    assert seen == [("literal", 42)] and "runs in data/runs" in capsys.readouterr().out
