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
# the registry's `baseline` kind (`pipeline.baselines`): maintain-only, uniform random, the geometric
# resolver, MVP (BlueSky's, tuned and untuned) and velocity obstacles (issue 29);
# and the trained DQNs under the `ideal` surveillance preset, to measure what the degradation
# costs. Literature metrics (LOS severity, zero-LOS episode share, collisions per 1,000
# flight hours) from `aamrepro.analysis.metrics.literature_metrics`.

# %% tags=["parameters"]
params_file = "params.yaml"  # the pipeline's params file (smoke test: params-smoke.yaml)
study = ""  # a study of params_file's studies: block; empty: the first (the primary study)
overrides = {}  # nested config values laid over the study's config

# %%
import pandas as pd
from IPython.display import Image, display

from aamrepro.analysis import metrics as analysis
from aamrepro.evaluation.tables import load_tables
from aamrepro.files import write_json
from aamrepro.orchestration.prologue import open_notebook
from aamrepro.presentation import plots

cfg, p, label = open_notebook(study, params_file=params_file, overrides=overrides)
# every seed's DQN (paper, ideal) and the baselines, as 03 evaluated them
runs = {d.name: load_tables(d) for d in sorted(p.eval_root.iterdir()) if d.is_dir()}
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
plots.write_table(comparison, p.analysis_dir / "policy_comparison",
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
paths = plots.save_figure(fig, p.figures_dir / "X1_policy_comparison", label=label)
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
write_json(metrics, p.metrics_file("baselines"))
metrics
