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
# N ∈ {4,…,20,24} × s ∈ {150,…,350} m (model §13), 50 episodes each, with the seeds of
# `EvalConfig.seed` (disjoint from training). `aamrepro.evaluation.evaluate.evaluate` writes the tidy
# tables (`scenarios`, `episodes`, `events`, `steps` for the Pareto set) to the study's folder.
# The pipeline runs it once per study (stage `evaluate@<study>`, model §18): every seed's
# policies under the paper's degraded surveillance (`dqn_s<seed>`) and under ideal
# surveillance (`dqn_s<seed>_ideal`), the same DQNs behind the shield (`pipeline.shield_detector`)
# (`dqn_shielded_s<seed>`, model §19: no training; where the study lets the DQN observe the
# separation threshold, the resolver and the shield's detector read the same one, D59) and
# the baselines of `pipeline.baselines` (maintain, random, geometric, mvp, mvp_untuned, vo; no training), each into `data/<study>/eval/<name>/`, all on the same test seeds
# (`aamrepro.orchestration.runner.evaluate_study`). F2 shows the first seed's grid. Opened by hand it
# reads the grids already in `data/<study>/eval/` that belong to the study's config and
# policies (`recompute=False`) and evaluates only the others.

# %% tags=["parameters"]
params_file = "params.yaml"  # the pipeline's params file (smoke test: params-smoke.yaml)
study = ""  # a study of params_file's studies: block; empty: the first (the primary study)
overrides = {}  # nested config values laid over the study's config
recompute = False  # evaluate every grid again, even one already on disk for this config
ray_address = ""  # a running Ray cluster (empty: RAY_ADDRESS or a local Ray)
progress = False  # tqdm progress bar

# %%
from IPython.display import Image, display

from aamrepro.analysis import metrics as analysis
from aamrepro.files import write_json
from aamrepro.orchestration import layout
from aamrepro.orchestration.prologue import check_params, open_notebook
from aamrepro.orchestration.study_eval import evaluate_study
from aamrepro.presentation import plots

check_params(recompute=recompute, progress=progress)
cfg, p, label = open_notebook(study, params_file=params_file, overrides=overrides)
figures = p.figures_dir
ev = cfg.evaluate
print(f"grid: {len(ev.densities)} densities x {len(ev.separations_m)} thresholds, "
      f"{ev.episodes} episodes each, {ev.workers} worker(s), seed {ev.seed}")

# %%
# every seed's DQN (pipeline.dqn_ideal: also under ideal surveillance; pipeline.shielded: also
# behind the shield) and the baselines of
# pipeline.baselines, one grid each
results = evaluate_study(cfg, {sd: p.run_dir(sd) for sd in p.seeds}, p.eval_root,
                         baselines=[b.strip() for b in str(p["baselines"]).split(",") if b.strip()],
                         dqn_ideal=bool(p["dqn_ideal"]), shielded=bool(p["shielded"]),
                         shield_detector=str(p.values.get("shield_detector", "geometric")),
                         recompute=recompute,
                         address=ray_address or None, local=not p.ray, progress=progress)
for name in results:
    rows = results[name].scenarios
    rows = rows[rows["type"] == "all"]
    print(f"{name:>18}: LOS events/episode {rows['los_events'].sum() / rows['episodes'].sum():.3f}, "
          f"collisions {int(rows['collisions'].sum())}, "
          f"landings {int(rows['n_emergency_landing'].sum() + rows['n_controlled_landing'].sum())}")
result = results[layout.dqn_eval_name(p.seeds[0])]
print("Pareto set (steps recorded):", result.meta["pareto_set"])
result.scenarios[result.scenarios["type"] == "all"].head()

# %% [markdown]
# **What this shows.** The first rows of the tidy scenario table and one line per evaluated
# policy: LOS events per episode, collisions and landings over the grid. The
# DQN's numbers mean little alone; read them against the baselines' lines (maintain: what the
# traffic does without resolution; geometric: a classical resolver) evaluated on the same
# seeds.

# %% [markdown]
# ## F2: LOS events over the grid

# %%
fig = plots.plot_los_heatmap(result.scenarios)
paths = plots.save_figure(fig, figures / "F2_los_grid", label=label)
display(Image(filename=str(paths[0]), width=700))

# %% [markdown]
# **What this shows.** Claim C3: LOS events per episode should rise with N (up the rows) and
# with the threshold s (to the right); the Spearman metrics below measure how consistently.
# Cells at large s also hold structural LOS of the layout (notebook 00), so a rise with s is
# partly expected of any policy. This is the first seed's DQN under the paper's degraded
# surveillance.

# %% [markdown]
# ## T4: the scenario grid

# %%
t4 = plots.table_scenario_grid(cfg)
plots.write_table(t4, figures / "T4_scenario_grid",
                  title="T4 Testing scenario grid (N, s in m)")
t4

# %% [markdown]
# **What this shows.** The grid the paper tests: every density N with every threshold s. The
# fast profile and the smoke study evaluate a corner of it; the paper-scale pipeline all of it.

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
write_json(metrics, p.metrics_file("evaluate"))
metrics

# %% [markdown]
# **What this shows.** The grid-level evidence for several claims at once: C1 (`collisions`:
# the paper reports one in the whole grid), C2 (`landing_actions` should be 0), C3 (both
# Spearman coefficients positive), C12 (`out_of_corridor_events`, to compare along N and s in
# the scenario table) and the Pareto set that notebooks 04-07 analyse. The numbers change with
# the study and the seed; the report (09) states each claim's verdict over all seeds.
