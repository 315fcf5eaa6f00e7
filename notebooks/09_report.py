# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 09 — The replication report over studies
#
# `aamrepro.study.report.build_study_report` sets each claim C1–C12 of the paper (SPEC §16)
# beside ours in every study of `params.yaml`'s `studies:` block (SPEC §18: a world, policy
# options and training seeds), with the verdicts computed by `aamrepro.study.claims`. The
# report opens with the verdict matrix (claims × studies; "k/n" = reproduced in k of n seeds),
# then says which claims change verdict between studies, and gives per study each claim's
# metric per seed with its mean and 95 % interval over seeds (`aamrepro.study.stats`), the DQN
# and the shielded DQN against the maintain / random / geometric baselines (verdicts computed
# from the intervals), where the LOS events come from, the cost of degraded surveillance, T5
# and the reward bound X3. The main file fits on one screen; the detail is in the folder
# beside it (`docs/replication_report/<study>.md`, `learned.md`, `methods.md`).
#
# Data layout (`aamrepro.study.report.load_study_data`): `data_dir/<study>/eval/dqn_s<seed>/`
# (and `dqn_s<seed>_ideal/`, `maintain/`, `random/`, `geometric/`), training logs in
# `runs_dir/<key>/` with `runs_dir/index.json` = {study: {seed: key}}. `extra_studies` names
# further blocks of the params file (or further params files, e.g. the atlas's): their studies
# are added where their tables are on disk.
#
# With an empty `params_file` (the smoke run of the notebook tests) the report is one run:
# the DQN grid of `eval_dir`, the grids of `baselines_dir` and the training log of `train_dir`.

# %% tags=["parameters"]
params_file = ""  # params.yaml with a studies: block; empty: one run from eval_dir (smoke)
overrides = {}  # nested config values laid over every study's config (analysis thresholds)
data_dir = "data"  # data/<study>/eval/... of the studies
runs_dir = "data/runs"  # the keyed training runs and their index.json
extra_studies = []  # further blocks of params_file or further params files, e.g. ["atlas"]
train_dir = "runs/smoke/data/train"  # without params_file: train_log.csv of 02_train (C10)
eval_dir = "runs/smoke/data/eval/dqn"  # without params_file: the DQN grid of 03_evaluate_grid
baselines_dir = "runs/smoke/data/baselines"  # without params_file: runs of 08_baselines
deviations_file = "docs/deviations.md"  # linked from the report
report_md = "runs/smoke/replication_report.md"  # the report (pipeline: docs/replication_report.md)
report_json = "runs/smoke/replication_report.json"  # its machine-readable twin
metrics_file = "runs/smoke/data/metrics/report.json"  # DVC metrics (verdict matrix)

# %%
from pathlib import Path

from IPython.display import Markdown, display

from aamrepro.config import Config
from aamrepro.study import report as rp
from aamrepro.study.tables import write_json

deviations = deviations_file if Path(deviations_file).is_file() else None  # linked, not copied
if params_file:
    studies = rp.load_study_data(params_file, data_dir, runs_dir, extra=list(extra_studies))
    if overrides:
        for sd in studies.values():
            sd.cfg = Config.from_dict(overrides, base=sd.cfg)
    report = rp.build_study_report(studies)
    rp.write_report(report, report_md, report_json, deviations=deviations)
else:
    others = sorted(p for p in Path(baselines_dir).iterdir()
                    if (p / "scenarios.parquet").is_file()) if Path(baselines_dir).is_dir() else []
    cfg = Config.from_dict(overrides) if overrides else Config()
    report = rp.make_report(eval_dir, cfg, other_dirs=others, train_dir=train_dir,
                            deviations_path=deviations_file if deviations else None,
                            md_path=report_md, json_path=report_json)
print("studies:", report["studies"], "reference:", report["reference"])
{name: sec["verdict_counts"] for name, sec in report["sections"].items()}

# %% [markdown]
# **What this shows.** How many of the claims C1-C12 each study reproduces. The counts are a
# summary only; the matrix below says which claims.

# %%
# A few headline numbers per study for `dvc metrics show` / `dvc metrics diff` (the file is
# committed with git, so a fresh clone compares against main's values); everything else is in
# the report's JSON and the tables.
HEADLINE = ("landing_share", "los_agent_step_share", "los_events_per_episode", "collisions")


def _mean(values):
    values = [float(v) for v in values]
    return round(sum(values) / len(values), 6) if values else None


write_json({
    name: {
        "seeds": len(sec["seeds"]),
        **{f"dqn_{k}": _mean(r[k] for r in sec["dqn_rows"].values()) for k in HEADLINE},
        "claims_reproduced": sec["verdict_counts"].get("reproduced", 0),
    } for name, sec in report["sections"].items()
}, metrics_file)
display(Markdown(Path(report_md).read_text()[:20000]))

# %% [markdown]
# **What this shows.** The replication's answer. A claim that holds in every study is robust
# to the assumptions the paper did not state; one that changes verdict between studies depends
# on them (SPEC §18). "k/n" counts seeds: a claim reproduced in only some seeds is not
# established. Verdicts are computed by `aamrepro.study.claims` against the thresholds the
# report states, not judged by hand; with the smoke defaults the report covers one tiny run and
# its verdicts mean nothing.
