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
# # 02 — Two-policy DQN training (F9, T2, T3)
#
# The UAV and eVTOL policies trained together as the paper does (model §12): episodes of
# T = 50 steps with random traffic (N_eVTOL, N_UAV ~ U_Z(4, 18)) and thresholds
# (D_min ~ U(150, 350) m), ε-greedy actions, one gradient step per policy per environment step,
# target networks synced every 50 episodes. `aamrepro.learn.train.train` writes the policies, the
# per-episode log (`train_log.csv`), `metrics.json` (convergence check) and a checkpoint.
#
# The pipeline runs this notebook in two roles per study: stage `train@<study>` (`sweep=True`)
# trains the study's runs (model §18) as tasks on Ray into the keyed store
# `runs_dir/<run key>/` (a run is keyed by its config and seed, so a finished run is never
# recomputed, a run shared with another study trains once, and a killed sweep resumes from its
# checkpoints) and writes the study's manifest `data/<study>/runs.json` (seed -> key, status,
# SHA-256 of the run's files; issue 31), the stage's output; stage `training_curve@<study>`
# (`sweep=False`) draws that study's F9, T2, T3 from its runs, so that restyling F9 never
# retrains. `make learner` (and the other reports' targets) trains every run of a report first
# in one sweep (`python -m aamrepro sweep --report learner`), so `train@<study>` then finds its
# runs finished and only writes the manifest. Opened by hand (`sweep=False`, `study` empty) it
# draws the primary study's runs; the smoke test runs it twice on `params-smoke.yaml`, as the
# pipeline does (its `pipeline.ray: false` trains in this process, without Ray).

# %% tags=["parameters"]
params_file = "params.yaml"  # the pipeline's params file (smoke test: params-smoke.yaml)
study = ""  # a study of params_file's studies: block (draw its runs); empty: the first
overrides = {}  # nested config values laid over the study's config (not the sweep's runs)
sweep = False  # train the study's runs, write its manifest (train@); else draw its runs
ray_address = ""  # a running Ray cluster (empty: RAY_ADDRESS or an embedded local Ray)
progress = True  # tqdm progress bar

# %%
import json

import pandas as pd
from IPython.display import Image, display

from aamrepro.files import write_json
from aamrepro.orchestration.prologue import check_params, open_notebook, training_metrics

check_params(sweep=sweep, progress=progress)
cfg, p, label = open_notebook(study, params_file=params_file, overrides=overrides)
out = p.run_dir(p.seeds[0])
tc = cfg.train
print(f"{tc.episodes:,} episodes x {cfg.env.horizon} steps, seed {tc.seed}, "
      f"{tc.parallel_episodes} episode(s) at a time")
print("allowed actions:", list(cfg.dqn.allowed_actions), f"(study {p.study})")

# %% [markdown]
# ## Training

# %%
if sweep:
    from aamrepro.orchestration import layout
    from aamrepro.orchestration.manifest import build_manifest, write_manifest
    from aamrepro.orchestration.runner import train_runs
    from aamrepro.orchestration.studies import load_studies, study_runs

    studies = load_studies(params_file)
    specs = study_runs(params_file, {p.study: studies[p.study]})  # this study's runs only
    print(f"study {p.study}: {len(specs)} runs")
    done = train_runs(specs, p.runs_dir, address=ray_address or None, progress=progress,
                      local=not p.ray)
    for sp in specs:
        m = json.loads((done[sp.key] / "metrics.json").read_text())
        print(f"{sp.study:>16} seed {sp.seed}: run {sp.key}, MA {m.get('final_moving_average')}"
              f", converged {m.get('converged')}")  # wall times: timing.json (D98)
    manifest = write_manifest(layout.manifest_file(p.data_dir, p.study),
                              build_manifest(p.study, [(sp.seed, sp.key) for sp in specs],
                                             p.runs_dir))
    print("manifest:", manifest)

# %% [markdown]
# ## F9: training reward and its moving average

# %%
if not sweep:
    from aamrepro.convergence import moving_average
    from aamrepro.presentation import plots  # only the drawing stage depends on the plotting code

    if not (out / "train_log.csv").is_file():
        raise FileNotFoundError(f"{out} holds no train_log.csv: run the train stage first")
    log = pd.read_csv(out / "train_log.csv")
    fig = plots.plot_training_reward(log, reward="total_reward", window=tc.convergence_window)
    paths = plots.save_figure(fig, p.figures_dir / "F9_training_reward", label=label)
    display(Image(filename=str(paths[0]), width=700))
    curve = pd.DataFrame({
        "episode": log["episode"], "reward": log["total_reward"],
        "moving_average": moving_average(log["total_reward"].to_numpy(float),
                                         tc.convergence_window)})
    plots_file = p.plots_file("training_reward")
    plots_file.parent.mkdir(parents=True, exist_ok=True)
    curve.to_csv(plots_file, index=False)
    train_metrics = training_metrics(p)  # every seed's convergence check
    write_json(train_metrics, p.metrics_file("train"))
    print({k: train_metrics.get(k) for k in ("episodes", "final_moving_average", "ma_first",
                                             "relative_change", "converged")})

# %% [markdown]
# **What this shows.** Claim C10: the moving-average training reward should climb from large
# negative values to a stable positive range and flatten, with a final relative change below
# 3 % (`converged` in the metrics; with a study, every seed's check). A converged curve is not
# by itself a good policy: a policy that lands every aircraft at once also converges fast to a
# stable reward, so read the landing counts of notebook 03 and the world audit (00) beside it.
# In the smoke study the curve has a handful of episodes and shows only that the code runs.

# %% [markdown]
# ## T2: DQN architecture, T3: training hyper-parameters

# %%
if not sweep:
    t2 = plots.table_dqn_architecture(cfg)
    plots.write_table(t2, p.figures_dir / "T2_dqn_architecture",
                      title="T2 DQN architecture (each of the UAV and eVTOL policies)")
    t3 = plots.table_hyperparameters(cfg)
    plots.write_table(t3, p.figures_dir / "T3_hyperparameters",
                      title="T3 Training hyper-parameters (P: paper, A: assumed here)")
    display(t2)
    display(t3)

# %% [markdown]
# **What this shows.** The networks and the training hyper-parameters as run, beside the
# paper's. Rows marked A are values the paper leaves open and this replication assumes; a
# study's departures from the primary run show up here. The output layer has 14 neurons (one
# per action) although the paper's text says 6 (model X1/X5).
