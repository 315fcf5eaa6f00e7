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
# # 10 — Surveillance degraded until it matters (D88, D106)
#
# Every policy of the study flown along the degradation axis `aamrepro.config.DEGRADATION_LEVELS`
# (`paper`, then `degraded-1` .. `degraded-4`: neighbour position noise 25-100 m, delay up to
# 1-5 s, independent dropout 0.10-0.35 and burst dropout; model §5): each seed's trained DQNs
# (the paper-surveillance policies of `data/runs/<key>/`, as notebook 03 evaluates them) and
# every baseline of `pipeline.baselines`. Evaluation only: no policy is retrained. The
# sub-grid, the levels and the episodes per scenario are `pipeline.degradation`; every
# scenario keeps its grid seed, so every level and policy meets the same traffic and noise
# draws (common random numbers) and the paper level is notebook 03's grid on these scenarios.
# `aamrepro.orchestration.study_degradation.degradation_study` computes the tidy cost curve (level x
# policy x metric, mean per episode with its 95 % t-interval over episodes, and the paired
# difference to the paper level, `aamrepro.evaluation.degradation.cost_curve`); the report
# (09) reads it.

# %% tags=["parameters"]
params_file = "params.yaml"  # the pipeline's params file (smoke test: params-smoke.yaml)
study = ""  # a study of params_file's studies: block; empty: the first (the primary study)
overrides = {}  # nested config values laid over the study's config

# %%
from IPython.display import Image, display

from aamrepro.analysis.metrics import DEGRADATION_RISE_METRIC as RISE_METRIC
from aamrepro.analysis.metrics import first_rise
from aamrepro.files import write_json
from aamrepro.orchestration.prologue import open_notebook
from aamrepro.orchestration.study_degradation import degradation_study
from aamrepro.presentation import plots

cfg, p, label = open_notebook(study, params_file=params_file, overrides=overrides)
plan = p.degradation
baselines = [b.strip() for b in str(p["baselines"]).split(",") if b.strip()]
print(f"levels {list(plan.levels)}; N = {list(plan.densities)}, s = {list(plan.separations_m)} m, "
      f"{plan.episodes} episodes each; seeds {list(p.seeds)} and baselines {baselines}")
curve = degradation_study(cfg, {sd: p.run_dir(sd) for sd in p.seeds}, plan, baselines=baselines)
plots.write_table(curve, p.degradation_file,
                  title="Surveillance degradation: mean per episode [95 % t-interval over "
                        "episodes] and the paired difference to the paper level")
curve[curve["metric"] == RISE_METRIC][["level", "policy", "mean", "lo", "hi", "delta_mean",
                                       "delta_lo", "delta_hi"]]

# %% [markdown]
# **What this shows.** In-flight LOS events per episode at every level and policy, with the
# paired difference to the paper level (`delta_*`: the same episodes at both levels). Maintain
# does not read its observation, so its row is the same at every level; a policy whose
# in-flight LOS rises along the axis pays for the degraded surveillance.

# %% [markdown]
# ## X2: the cost curve

# %%
fig = plots.degradation_curve(curve, [RISE_METRIC, "los_agent_step_share"])
paths = plots.save_figure(fig, p.figures_dir / "X2_degradation_curve", label=label)
display(Image(filename=str(paths[0]), width=750))

# %% [markdown]
# **What this shows.** (a) In-flight LOS events per episode and (b) the LOS agent-step share
# against the degradation level, one line per policy, shaded: the 95 % interval over episodes.
# The intervals of neighbouring levels overlap more than the paired differences do: the
# levels share every draw, so read the rise from the table's `delta` columns, which the
# report does.

# %%
rise = first_rise(curve)
metrics = {"levels": list(plan.levels), "episodes_per_level": int(curve["episodes"].max()),
           "first_rise_in_flight_los": rise,
           "in_flight_los_delta_last_level": {
               str(r["policy"]): float(r["delta_mean"]) for r in curve[
                   (curve["metric"] == RISE_METRIC) & (curve["level"] == plan.levels[-1])
               ].to_dict("records")}}
write_json(metrics, p.metrics_file("degradation"))
metrics

# %% [markdown]
# **What this shows.** Per policy, the first level at which its in-flight LOS rises measurably
# (the 95 % interval of the paired difference lies above 0; null: at no level of the plan) and
# its paired difference at the last level, for `dvc metrics show`.
