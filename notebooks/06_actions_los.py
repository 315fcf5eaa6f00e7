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
# # 06 — Action use in SAFE vs LOS states and LOS durations (F4, F8)
#
# Over the per-step records of the Pareto configurations (`steps` of `03_evaluate_grid`):
# the share of each action class among agent-steps in which the agent was SAFE or in LOS
# when it chose the action (claims C5, C6), the mean observed-risk reduction by class (C7),
# and the LOS pair events of each Pareto configuration by duration bin (C4). All numbers come
# from `aamrepro.analysis.metrics`.
#
# dvc.yaml runs it once per study (stage `actions_los@<study>`) on the tables of that study's
# first seed (`data/<study>/eval/dqn_s<seed>`; analysis under `data/<study>/analysis/`,
# figures under `figures/<study>/`).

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
res = load_tables(p.eval_dir, cfg=cfg)  # the first seed's DQN grid; refuses another world's (issue 20)
out, figures = p.analysis_dir, p.figures_dir
pset = analysis.pareto_set(analysis.read_pareto(out))
keys = pd.DataFrame(pset, columns=["n_agents", "separation_m"])
steps = res.steps.merge(keys, on=["n_agents", "separation_m"], how="inner")
events = res.events.merge(keys, on=["n_agents", "separation_m"], how="inner")
print(f"{len(steps):,} agent-steps and {len(events):,} pair events in {len(pset)} Pareto configurations")

# %% [markdown]
# ## F4: action shares, SAFE vs LOS

# %%
shares = analysis.action_shares(steps)
plots.write_table(shares, out / "action_shares", title="Action-class shares in SAFE and LOS agent-steps")
fig = plots.plot_action_shares(shares)
paths = plots.save_figure(fig, figures / "F4_action_shares", label=label)
display(Image(filename=str(paths[0]), width=650))
shares.pivot(index="action_class", columns="state", values="share")

# %% [markdown]
# **What this shows.** Claims C5 and C6: the paper's policies mostly maintain when SAFE
# (79 %) and mix turns, maintain, speed changes and vertical manoeuvres when in LOS. A policy
# that resolves conflicts changes its action mix between the two states; equal bars mean it
# does not react to LOS. Any landing share contradicts C2 (and in a study without landing
# actions it cannot occur).

# %% [markdown]
# ## Observed-risk reduction by action class (claim C7)

# %%
risk = analysis.risk_reduction(steps)
plots.write_table(risk, out / "risk_reduction", title="Mean observed-risk reduction by action class")
risk

# %% [markdown]
# **What this shows.** Claim C7: turning should reduce the observed risk slightly more than a
# vertical manoeuvre; compare the turn and vertical rows. These are associations: each class is
# chosen in different situations, so a small or negative mean reduction need not mean the
# action does harm.

# %% [markdown]
# ## F8: LOS-event frequency and duration

# %%
hist = analysis.duration_histogram(events, edges=cfg.analysis.duration_bins,
                                   by=("n_agents", "separation_m"), index=keys)
labels = analysis.duration_bin_labels(cfg.analysis.duration_bins)
plots.write_table(hist, out / "duration_bins", title="LOS events by duration bin")
fig = plots.plot_los_duration(hist, labels=labels)
paths = plots.save_figure(fig, figures / "F8_los_duration", label=label)
display(Image(filename=str(paths[0]), width=650))
hist

# %% [markdown]
# **What this shows.** Claim C4: the 1 s bin should be the largest in every Pareto
# configuration (`first_bin_largest_in_every_config` below). Many 1 s events can come from
# distance estimates flickering around the threshold rather than from brief real conflicts
# (model §18 counts LOS on the noisy estimates beside the true distances); the > 5 s bin holds
# the conflicts that were not resolved quickly. Bar heights are counts, so they also grow with
# the number of aircraft.

# %%
share = {f"{st.lower()}_{c}": float(v) for st, c, v in
         zip(shares["state"], shares["action_class"], shares["share"].fillna(0.0))}
red = dict(zip(risk["action_class"], risk["mean_reduction"]))
first_bin_largest = analysis.first_bin_largest(hist, labels)  # strict, as claim C4
metrics = {
    "shares": share,
    "landing_actions": int((steps["action_class"] == "landing").sum()),
    "risk_reduction_turn": red.get("turn"),
    "risk_reduction_vertical": red.get("vertical"),
    "first_bin_largest_in_every_config": bool(first_bin_largest.all()) if len(first_bin_largest) else None,
    "los_events_pareto": int(hist["total"].sum()),
}
write_json(metrics, p.metrics_file("actions_los"))
metrics
