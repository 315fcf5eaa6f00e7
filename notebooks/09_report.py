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
# `aamrepro.presentation.report.build_study_report` sets each claim C1–C12 of the paper (model §16)
# beside ours in every study of `params.yaml`'s `studies:` block (model §18: a world, policy
# options and training seeds), with the verdicts computed by `aamrepro.analysis.claims`. The
# report opens with the verdict matrix (claims × studies; "k/n" = reproduced in k of n seeds),
# then says which claims change verdict between studies, and gives per study each claim's
# metric per seed with its mean and 95 % interval over seeds (`aamrepro.analysis.stats`), the DQN
# and the shielded DQN against the maintain / random / geometric baselines (verdicts computed
# from the intervals), where the LOS events come from, the cost of degraded surveillance, T5
# and the reward bound X3. The main file fits on one screen; the detail is in the folder
# beside it (`docs/replication_report/<study>.md`, `learned.md`, `methods.md`).
#
# Data layout (`aamrepro.orchestration.study_data.load_study_data`): `data_dir/<study>/eval/dqn_s<seed>/`
# (and `dqn_s<seed>_ideal/`, `maintain/`, `random/`, `geometric/`), training logs in
# `runs_dir/<key>/`, the keys from each study's manifest `data_dir/<study>/runs.json`
# (`aamrepro.orchestration.layout`).
#
# The pipeline runs it once per report of params.yaml's `reports:` block (issue 31): stage
# `report` with `-p report replication` (docs/replication_report.md), `learner_report`,
# `atlas_report`, `answer_report`; each loads only its report's studies (the first is the
# reference) and writes where its entry says (`aamrepro.orchestration.reports`). Without a
# `reports:` block (the smoke study) it reports every study of the params file.

# %% tags=["parameters"]
params_file = "params.yaml"  # the pipeline's params file (smoke test: params-smoke.yaml)
report = ""  # a report of params_file's reports: block; empty: its first (none: every study)
overrides = {}  # nested config values laid over every study's config (analysis thresholds)
deviations_file = "docs/deviations.md"  # linked from the report
report_md = ""  # the report (empty: the entry's md; docs/replication_report.md)
report_json = ""  # its machine-readable twin (empty: beside report_md)
metrics_file = ""  # DVC metrics (empty: the entry's; docs/replication_metrics.json)

# %%
from pathlib import Path

from IPython.display import Markdown, display

from aamrepro.config import Config
from aamrepro.files import write_json
from aamrepro.orchestration import layout
from aamrepro.orchestration.prologue import open_notebook
from aamrepro.orchestration.reports import load_reports
from aamrepro.orchestration.study_data import load_study_data
from aamrepro.presentation import report as rp

_, p, _ = open_notebook(None, params_file=params_file)  # the report covers several studies
reports = load_reports(params_file)
if report and report not in reports:
    raise ValueError(f"report = {report!r} is not a report of {params_file}; allowed: "
                     f"{', '.join(reports) or 'none (no reports: block)'}")
entry = reports[report or next(iter(reports))] if reports else None
report_md = report_md or str(entry.md if entry else "docs/replication_report.md")
report_json = report_json or str(Path(report_md).with_suffix(".json"))
metrics_file = metrics_file or str(entry.metrics if entry else "docs/replication_metrics.json")
figures_dir = entry.figures if entry else layout.FIGURES_DIR  # the verdict matrix
deviations = deviations_file if Path(deviations_file).is_file() else None  # linked, not copied
studies = load_study_data(params_file, p.data_dir, p.runs_dir,
                          studies=entry.studies if entry else None)
if overrides:
    for sd in studies.values():
        sd.cfg = Config.from_dict(overrides, base=sd.cfg)
built = rp.build_study_report(studies, title=entry.title if entry else "Replication report")
rp.write_report(built, report_md, report_json, deviations=deviations)
print("report:", report or "(first)", "studies:", built["studies"], "reference:",
      built["reference"])
{name: sec["verdict_counts"] for name, sec in built["sections"].items()}

# %%
# The claims x studies matrix as a picture (the README shows the replication's:
# figures/verdict_matrix.png; another report's: figures/<name>_report/verdict_matrix.png)
from aamrepro.presentation import plots

plots.save_figure(plots.plot_verdict_matrix(built["matrix"], built["studies"]),
                  figures_dir / "verdict_matrix", label="studies: " + ", ".join(built["studies"]))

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
    } for name, sec in built["sections"].items()
}, metrics_file)
display(Markdown(Path(report_md).read_text()[:20000]))

# %% [markdown]
# **What this shows.** The replication's answer. A claim that holds in every study is robust
# to the assumptions the paper did not state; one that changes verdict between studies depends
# on them (model §18). "k/n" counts seeds: a claim reproduced in only some seeds is not
# established. Verdicts are computed by `aamrepro.analysis.claims` against the thresholds the
# report states, not judged by hand; in the smoke study the report covers one tiny run and its
# verdicts mean nothing.
