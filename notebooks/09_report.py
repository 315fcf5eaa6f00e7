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
# # 09 — The replication report
#
# `aamrepro.study.report.make_report` sets each claim C1–C12 of the paper (SPEC §16) beside our
# number and computes the verdict from the result tables (reproduced, partly, not reproduced,
# not comparable), with the stability table T5 beside the paper's, the DQN-vs-baselines
# table and the deviations of `docs/deviations.md`. The primary run is SPEC's replication (every
# action allowed); each ablation of `ablations` (the pipeline passes `no_landing`: landing
# actions 4, 5 not allowed, its config the block `pipeline.no_landing` of params.yaml laid
# over the primary one) gets the same claims computed from its own tables, its T5 beside the
# paper's and a computed comparison with the primary run (report section "Ablation: ...",
# JSON key `ablations`).

# %% tags=["parameters"]
params_file = ""  # params.yaml of the pipeline; empty: package defaults
overrides = {}  # nested config values laid over params_file
train_dir = "runs/smoke/data/train"  # train_log.csv of 02_train (claim C10)
eval_dir = "runs/smoke/data/eval/dqn"  # the main grid of 03_evaluate_grid
baselines_dir = "runs/smoke/data/baselines"  # runs of 08_baselines (every sub-folder)
deviations_file = "docs/deviations.md"  # listed in the report
report_md = "runs/smoke/replication_report.md"  # the report (pipeline: docs/replication_report.md)
report_json = "runs/smoke/replication_report.json"  # its machine-readable twin
metrics_file = "runs/smoke/data/metrics/report.json"  # DVC metrics (verdicts)
ablations = {}  # name -> {train_dir: ..., eval_dir: ...} per ablation, e.g. no_landing (empty: none)

# %%
from pathlib import Path

from IPython.display import Markdown, display

from aamrepro.study import plots
from aamrepro.study.pipeline import notebook_config
from aamrepro.study.report import make_report

cfg, pipeline = notebook_config(params_file, overrides)
others = sorted(p for p in Path(baselines_dir).iterdir() if (p / "scenarios.parquet").is_file()) \
    if Path(baselines_dir).is_dir() else []
deviations = deviations_file if Path(deviations_file).is_file() else None
runs = [{"name": name, "cfg": notebook_config(params_file, overrides, name)[0], **dict(dirs)}
        for name, dirs in (ablations or {}).items()]
report = make_report(eval_dir, cfg, other_dirs=others, train_dir=train_dir,
                     deviations_path=deviations, md_path=report_md, json_path=report_json,
                     ablations=runs)
print("other runs:", [p.name for p in others], "ablations:", list(report["ablations"]))
{"primary": report["verdict_counts"],
 **{k: a["verdict_counts"] for k, a in report["ablations"].items()}}

# %%
claims = {c["id"]: c for c in report["claims"]}
plots.write_json({"verdict_counts": report["verdict_counts"],
                  "verdicts": {k: c.get("verdict") for k, c in claims.items()},
                  "ablations": {name: {"verdict_counts": a["verdict_counts"],
                                       "verdicts": {c["id"]: c["verdict"] for c in a["claims"]}}
                                for name, a in report["ablations"].items()}}, metrics_file)
display(Markdown(Path(report_md).read_text()[:20000]))
