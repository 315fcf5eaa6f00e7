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
# # 03 — The 90-scenario testing grid (F2, T4)
#
# The frozen, greedy UAV and eVTOL policies of `02_train` on every scenario of the grid
# N ∈ {4,…,20,24} × s ∈ {150,…,350} m (SPEC §13), 50 episodes each, with the seeds of
# `EvalConfig.seed` (disjoint from training). `aamrepro.study.evaluate.evaluate` writes the tidy
# tables (`scenarios`, `episodes`, `events`, `steps` for the Pareto set) to `eval_dir`.
# The pipeline runs it for the primary policies (stage `evaluate`) and for those of the
# `no_landing` ablation (stage `evaluate_no_landing`: `ablation=no_landing`, policy column
# `dqn_no_landing`, same seeds), each with the step records of its own Pareto set.

# %% tags=["parameters"]
params_file = ""  # params.yaml of the pipeline; empty: package defaults
overrides = {"evaluate": {"densities": [4, 8], "separations_m": [150.0, 300.0], "episodes": 2, "workers": 1}}  # smoke size; the pipeline passes {}
ablation = ""  # a block of params.yaml pipeline: laid over the config, e.g. no_landing (empty: the primary run)
train_dir = "runs/smoke/data/train"  # policy_uav.pt and policy_evtol.pt of 02_train
eval_dir = "runs/smoke/data/eval/dqn"  # where the result tables are written
figures_dir = "runs/smoke/figures"  # F2 and T4
metrics_file = "runs/smoke/data/metrics/evaluate.json"  # DVC metrics of the grid
policy = "dqn"  # "dqn": the trained policies in train_dir; or a baseline name (maintain, random, geometric, dqn_random)
policy_name = ""  # the policy column of the tables, e.g. dqn_no_landing (empty: policy)
surveillance = "paper"  # observation preset: paper (degraded) or ideal
progress = False  # tqdm progress bar

# %%
from pathlib import Path

from IPython.display import Image, display

from aamrepro.study import analysis, plots
from aamrepro.study.baselines import make_policy
from aamrepro.study.evaluate import evaluate
from aamrepro.study.pipeline import notebook_config

cfg, pipeline = notebook_config(params_file, overrides, ablation)
train, figures = Path(train_dir), Path(figures_dir)
ev = cfg.evaluate
print(f"grid: {len(ev.densities)} densities x {len(ev.separations_m)} thresholds, "
      f"{ev.episodes} episodes each, {ev.workers} worker(s), seed {ev.seed}")

# %%
if policy == "dqn":
    pol = make_policy("dqn", cfg.env, uav_path=train / "policy_uav.pt",
                      evtol_path=train / "policy_evtol.pt")
    # the saved policies carry the actions they may choose; they must be this run's
    saved, want = tuple(pol.allowed_actions), tuple(cfg.dqn.allowed_actions)
    if saved != want:
        raise ValueError(f"the policies in {train} allow actions {list(saved)}, this run's "
                         f"config {list(want)}: train them with the same config first")
    print("allowed actions:", list(saved))
else:
    pol = make_policy(policy, cfg.env)
result = evaluate(pol, cfg, surveillance=surveillance, record_steps="pareto",
                  progress=progress, policy_name=policy_name or policy, out_dir=eval_dir)
print("Pareto set (steps recorded):", result.meta["pareto_set"])
result.scenarios[result.scenarios["type"] == "all"].head()

# %% [markdown]
# ## F2: LOS events over the grid

# %%
fig = plots.plot_los_heatmap(result.scenarios)
paths = plots.save_figure(fig, figures / "F2_los_grid")
display(Image(filename=str(paths[0]), width=700))

# %% [markdown]
# ## T4: the scenario grid

# %%
t4 = plots.table_scenario_grid(cfg)
plots.write_table(t4, figures / "T4_scenario_grid",
                  title="T4 Testing scenario grid (N, s in m)")
t4

# %% [markdown]
# ## Grid metrics

# %%
all_rows = result.scenarios[result.scenarios["type"] == "all"]
episodes = int(all_rows["episodes"].sum())
metrics = {
    "scenarios": int(len(all_rows)),
    "episodes": episodes,
    "los_events": int(all_rows["los_events"].sum()),
    "los_events_per_episode": float(all_rows["los_events"].sum() / episodes),
    "collisions": int(all_rows["collisions"].sum()),
    "landing_actions": int(all_rows["n_emergency_landing"].sum()
                           + all_rows["n_controlled_landing"].sum()),
    "out_of_corridor_events": int(all_rows["out_of_corridor_events"].sum()),
    "reward_mean": float(result.episodes["reward"].mean()),
    # mean within-group Spearman rho of LOS events per episode, as the report's claim C3
    "spearman_los_vs_n": analysis.within_group_spearman(result.scenarios, "los_events",
                                                        along="n_agents", within="separation_m"),
    "spearman_los_vs_s": analysis.within_group_spearman(result.scenarios, "los_events",
                                                        along="separation_m", within="n_agents"),
    "pareto_set": [[int(n), float(s)] for n, s in result.meta["pareto_set"]],
}
plots.write_json(metrics, metrics_file)
metrics
