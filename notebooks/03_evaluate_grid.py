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
# The pipeline runs it once per study (stage `evaluate@<study>`, SPEC §18): every seed's
# policies under the paper's degraded surveillance (`dqn_s<seed>`) and under ideal
# surveillance (`dqn_s<seed>_ideal`), the same DQNs behind the geometric shield
# (`dqn_shielded_s<seed>`, SPEC §19: no training) and the baselines (maintain, random,
# geometric; no training), each into `eval_root/<name>/`, all on the same test seeds. Where the
# study lets the DQN observe the separation threshold (`env.sensing.include_separation`), the
# geometric resolver and the shield's detector read the same observed threshold (the fair
# resolver, D59): every policy is built from this study's `cfg.env`. F2 shows the first
# seed's grid. With `study` empty it evaluates one policy into `eval_dir` (the smoke test).

# %% tags=["parameters"]
params_file = ""  # params.yaml of the pipeline; empty: package defaults
overrides = {"evaluate": {"densities": [4, 12], "separations_m": [150.0, 350.0], "episodes": 2, "workers": 1}}  # smoke size; the pipeline passes {}
study = ""  # a study of params.yaml studies: (its config, SPEC §18); empty: package defaults
train_dir = "runs/smoke/data/train"  # policy_uav.pt and policy_evtol.pt of 02_train
eval_dir = "runs/smoke/data/eval/dqn"  # where the result tables are written
figures_dir = "runs/smoke/figures"  # F2 and T4
metrics_file = "runs/smoke/data/metrics/evaluate.json"  # DVC metrics of the grid
eval_root = ""  # with a study: every policy's tables go to eval_root/<name>/
baselines = "maintain,random,geometric"  # with a study: the baselines evaluated beside the DQN
dqn_ideal = True  # with a study: also every seed's DQN under ideal surveillance
shielded = True  # with a study: also every seed's DQN behind the geometric shield (SPEC §19)
runs_dir = "data/runs"  # with a study: the keyed run store
ray_address = ""  # with a study: a running Ray cluster (empty: RAY_ADDRESS or a local Ray)
policy = "dqn"  # "dqn": the trained policies in train_dir; or a baseline name (maintain, random, geometric, dqn_random)
policy_name = ""  # the policy column of the tables, e.g. dqn (empty: the policy's name)
surveillance = "paper"  # observation preset: paper (degraded) or ideal
progress = False  # tqdm progress bar

# %%
from pathlib import Path

from IPython.display import Image, display

from aamrepro.study import analysis, layout, plots
from aamrepro.study.baselines import make_policy
from aamrepro.study.evaluate import evaluate
from aamrepro.study.pipeline import check_params, notebook_config, study_run_dir, study_seeds
from aamrepro.study.studies import load_studies
from aamrepro.study.tables import write_json

check_params(dqn_ideal=dqn_ideal, shielded=shielded, progress=progress)
seeds = study_seeds(params_file, study) if study else ()
cfg, pipeline = notebook_config(params_file, overrides, study=study or None,
                                seed=seeds[0] if seeds else None)
if study:
    plots.set_study(study, load_studies(params_file)[study].title)
train, figures = Path(train_dir), Path(figures_dir)
ev = cfg.evaluate
print(f"grid: {len(ev.densities)} densities x {len(ev.separations_m)} thresholds, "
      f"{ev.episodes} episodes each, {ev.workers} worker(s), seed {ev.seed}")

# %%
def dqn_policy(train: Path):
    uav_path, evtol_path = layout.policy_files(train)
    pol = make_policy("dqn", cfg.env, uav_path=uav_path, evtol_path=evtol_path)
    # the saved policies carry the actions they may choose; they must be this run's
    saved, want = tuple(pol.allowed_actions), tuple(cfg.dqn.allowed_actions)
    if saved != want:
        raise ValueError(f"the policies in {train} allow actions {list(saved)}, this run's "
                         f"config {list(want)}: train them with the same config first")
    return pol


if study:
    jobs = []  # (table name, policy, surveillance)
    for sd in seeds:
        pol = dqn_policy(study_run_dir(runs_dir, params_file, study, sd))
        for surv in ("paper", "ideal") if dqn_ideal else ("paper",):
            jobs.append((layout.dqn_eval_name(sd, surv), pol, surv))
        if shielded:  # the same files behind the shield; its resolver sees this study's env
            uav_path, evtol_path = layout.policy_files(study_run_dir(runs_dir, params_file,
                                                                     study, sd))
            jobs.append((layout.dqn_eval_name(sd, policy="dqn_shielded"),
                         make_policy("dqn_shielded", cfg.env, uav_path=uav_path,
                                     evtol_path=evtol_path), "paper"))
    for name in [b for b in baselines.split(",") if b]:
        jobs.append((name, make_policy(name, cfg.env), "paper"))
    # every grid is one task on Ray (SPEC §18), one process each; a grid's numbers do not
    # depend on how many run at once (each scenario has its own seeds, D25)
    from aamrepro.study.runner import evaluate_tasks

    calls = [(evaluate, (pol, cfg), dict(surveillance=surv, record_steps="pareto", workers=1,
                                         progress=False, policy_name=name,
                                         out_dir=str(Path(eval_root) / name)))
             for name, pol, surv in jobs]
    done = evaluate_tasks(calls, address=ray_address or None, max_parallel=ev.workers,
                          progress=progress, desc="grids")
    results = {name: r for (name, _, _), r in zip(jobs, done)}
    for name in results:
        rows = results[name].scenarios
        rows = rows[rows["type"] == "all"]
        print(f"{name:>18}: LOS events/episode {rows['los_events'].sum() / rows['episodes'].sum():.3f}, "
              f"collisions {int(rows['collisions'].sum())}, "
              f"landings {int(rows['n_emergency_landing'].sum() + rows['n_controlled_landing'].sum())}")
    result = results[layout.dqn_eval_name(seeds[0])]
elif policy == "dqn":
    pol = dqn_policy(train)
    print("allowed actions:", list(pol.allowed_actions))
    result = evaluate(pol, cfg, surveillance=surveillance, record_steps="pareto",
                      progress=progress, policy_name=policy_name or policy, out_dir=eval_dir)
else:
    pol = make_policy(policy, cfg.env)
    result = evaluate(pol, cfg, surveillance=surveillance, record_steps="pareto",
                      progress=progress, policy_name=policy_name or policy, out_dir=eval_dir)
print("Pareto set (steps recorded):", result.meta["pareto_set"])
result.scenarios[result.scenarios["type"] == "all"].head()

# %% [markdown]
# **What this shows.** The first rows of the tidy scenario table and, with a study, one line
# per evaluated policy: LOS events per episode, collisions and landings over the grid. The
# DQN's numbers mean little alone; read them against the baselines' lines (maintain: what the
# traffic does without resolution; geometric: a classical resolver) evaluated on the same
# seeds.

# %% [markdown]
# ## F2: LOS events over the grid

# %%
fig = plots.plot_los_heatmap(result.scenarios)
paths = plots.save_figure(fig, figures / "F2_los_grid")
display(Image(filename=str(paths[0]), width=700))

# %% [markdown]
# **What this shows.** Claim C3: LOS events per episode should rise with N (up the rows) and
# with the threshold s (to the right); the Spearman metrics below measure how consistently.
# Cells at large s also hold structural LOS of the layout (notebook 00), so a rise with s is
# partly expected of any policy. With a study this is the first seed's DQN under the paper's
# degraded surveillance.

# %% [markdown]
# ## T4: the scenario grid

# %%
t4 = plots.table_scenario_grid(cfg)
plots.write_table(t4, figures / "T4_scenario_grid",
                  title="T4 Testing scenario grid (N, s in m)")
t4

# %% [markdown]
# **What this shows.** The grid the paper tests: every density N with every threshold s. The
# smoke-sized defaults evaluate a corner of it; the pipeline evaluates it all.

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
write_json(metrics, metrics_file)
metrics

# %% [markdown]
# **What this shows.** The grid-level evidence for several claims at once: C1 (`collisions`:
# the paper reports one in the whole grid), C2 (`landing_actions` should be 0), C3 (both
# Spearman coefficients positive), C12 (`out_of_corridor_events`, to compare along N and s in
# the scenario table) and the Pareto set that notebooks 04-07 analyse. The numbers change with
# the study and the seed; the report (09) states each claim's verdict over all seeds.
