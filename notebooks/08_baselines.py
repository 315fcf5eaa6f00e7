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
# # 08 — Baselines the paper never ran
#
# The same grid, seeds and degraded observations as `03_evaluate_grid`, with the policies of
# `aamrepro.study.baselines`: maintain-only, uniform random and the geometric (MVP-style) resolver;
# and the trained DQNs under the `ideal` surveillance preset, to measure what the degradation
# costs. Literature metrics (LOS severity, zero-LOS episode share, collisions per 1,000
# flight hours) from `aamrepro.study.analysis.literature_metrics`.

# %% tags=["parameters"]
params_file = ""  # params.yaml of the pipeline; empty: package defaults
overrides = {"evaluate": {"densities": [6], "separations_m": [150.0, 300.0], "episodes": 2, "workers": 1}}  # smoke size; the pipeline passes {}
train_dir = "runs/smoke/data/train"  # policies of 02_train
eval_dir = "runs/smoke/data/eval/dqn"  # the DQN grid of 03_evaluate_grid
baselines_dir = "runs/smoke/data/baselines"  # one folder of tables per run
analysis_dir = "runs/smoke/data/analysis"  # policy_comparison.csv / .md
figures_dir = "runs/smoke/figures"  # comparison figure
metrics_file = "runs/smoke/data/metrics/baselines.json"  # DVC metrics
baselines = "maintain,random,geometric"  # comma-separated names of aamrepro.study.policies.BASELINES
dqn_ideal = True  # also evaluate the DQNs under ideal surveillance
progress = False  # tqdm progress bar
study = ""  # a study of params.yaml studies: read every policy's tables of eval_root (03 evaluated them)
eval_root = ""  # with a study: the folder of 03's per-policy tables

# %%
from pathlib import Path

import pandas as pd
from IPython.display import Image, display

from aamrepro.study import analysis, layout, plots
from aamrepro.study.baselines import make_policy
from aamrepro.study.evaluate import evaluate
from aamrepro.study.pipeline import check_params, notebook_config
from aamrepro.study.tables import load_tables, write_json

check_params(dqn_ideal=dqn_ideal, progress=progress)
cfg, pipeline = notebook_config(params_file, overrides, study=study or None)
root, train = Path(baselines_dir), Path(train_dir)
if study:  # every seed's DQN (paper, ideal) and the baselines, as 03 evaluated them
    from aamrepro.study.studies import load_studies

    plots.set_study(study, load_studies(params_file)[study].title)
    runs = {d.name: load_tables(d) for d in sorted(Path(eval_root).iterdir()) if d.is_dir()}
    baselines, dqn_ideal = "", False
else:
    runs = {"dqn": load_tables(eval_dir)}
for name in [b.strip() for b in baselines.split(",") if b.strip()]:
    runs[name] = evaluate(make_policy(name, cfg.env), cfg, record_steps=None, progress=progress,
                          policy_name=name, out_dir=root / name)
if dqn_ideal:
    uav_path, evtol_path = layout.policy_files(train)
    dqn = make_policy("dqn", cfg.env, uav_path=uav_path, evtol_path=evtol_path)
    runs["dqn_ideal"] = evaluate(dqn, cfg, surveillance="ideal", record_steps=None,
                                 progress=progress, policy_name="dqn", out_dir=root / "dqn_ideal")
list(runs)

# %% [markdown]
# ## Policy comparison over the whole grid

# %%
scenarios = pd.concat([r.scenarios for r in runs.values()], ignore_index=True)
comparison = analysis.policy_table(list(runs.values()), cfg.env.dynamics.dt_s, columns=None)
comparison = comparison.sort_values(list(analysis.RUN_KEYS)).reset_index(drop=True)[[
    *analysis.RUN_KEYS, "episodes", "los_events", "collisions", "out_of_corridor_events",
    "los_events_per_episode", "flight_hours", "collisions_per_1000_fh", "los_events_per_fh",
    "severity_mean", "severity_max", "zero_los_share", "reward_mean"]]
plots.write_table(comparison, Path(analysis_dir) / "policy_comparison",
                  title="DQN against baselines and ideal surveillance (whole grid)")
comparison

# %% [markdown]
# **What this shows.** The DQN against policies the paper did not run. What the DQN adds is
# its LOS reduction relative to maintain (no resolution at all) and geometric (a classical
# resolver); the DQN under ideal surveillance against the same policies under the paper's
# degraded surveillance is the cost of the degradation. Read `los_events_per_fh` beside
# `los_events_per_episode`: a policy that lands aircraft early flies fewer hours, looks safe
# per episode and can be the least safe per flight hour.

# %%
fig = plots.plot_policy_comparison(scenarios)
paths = plots.save_figure(fig, Path(figures_dir) / "X1_policy_comparison")
display(Image(filename=str(paths[0]), width=650))

# %% [markdown]
# **What this shows.** (a) LOS events per episode and (b) per flight hour, against N, one line
# per policy (dashed: ideal surveillance; points offset slightly along N so that equal values
# stay visible). Where the policies fly different amounts, trust panel (b): if the two panels
# order the policies differently, the per-episode order is an effect of exposure, not of
# safety.

# %%
metrics = {f"{p}_{s}": {"los_events_per_episode": float(r["los_events_per_episode"]),
                         "collisions": int(r["collisions"]), "reward_mean": float(r["reward_mean"])}
           for p, s, r in zip(comparison["policy"], comparison["surveillance"],
                              comparison.to_dict("records"))}
write_json(metrics, metrics_file)
metrics
