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
# The UAV and eVTOL policies trained together as the paper does (SPEC §12): episodes of
# T = 50 steps with random traffic (N_eVTOL, N_UAV ~ U_Z(4, 18)) and thresholds
# (D_min ~ U(150, 350) m), ε-greedy actions, one gradient step per policy per environment step,
# target networks synced every 50 episodes. `aamrepro.learn.train.train` writes the policies, the
# per-episode log (`train_log.csv`), `metrics.json` (convergence check) and a checkpoint.
#
# The pipeline runs this notebook in two roles: stage `train` (`sweep=True`) trains every
# run of every study of params.yaml's `studies:` block (SPEC §18) as tasks on Ray into
# `runs_dir/<run key>/` (a run is keyed by its config and seed, so a finished run is never
# recomputed and a killed sweep resumes from its checkpoints); stage `training_curve@<study>`
# (`run_training=False, draw=True, study=<name>`) draws that study's F9, T2, T3 from its runs,
# so that restyling F9 never retrains. With `study` empty the notebook trains one run with the
# package defaults into `out_dir` (the smoke test).

# %% tags=["parameters"]
params_file = ""  # params.yaml of the pipeline; empty: package defaults
overrides = {"train": {"episodes": 6, "checkpoint_every": 3, "convergence_window": 3, "convergence_lag": 1}, "dqn": {"learning_starts": 64, "batch_size": 16, "buffer_capacity": 4000}}  # smoke size; the pipeline passes {}
out_dir = "runs/smoke/data/train"  # policies, log, metrics, checkpoint (no study)
study = ""  # a study of params.yaml studies: (draw its runs); empty: one run into out_dir
runs_dir = "data/runs"  # the keyed run store of the sweep
sweep = False  # train every run of every study on Ray (stage train)
ray_address = ""  # a running Ray cluster (empty: RAY_ADDRESS or an embedded local Ray)
run_training = True  # train (else only read out_dir)
resume = True  # continue from out_dir/checkpoint.pt when it matches this config
progress = True  # tqdm progress bar
draw = True  # draw F9 and write T2, T3 and the metrics
figures_dir = "runs/smoke/figures"  # F9, T2, T3
metrics_file = "runs/smoke/data/metrics/train.json"  # DVC metrics (convergence check)
plots_file = "runs/smoke/data/plots/training_reward.csv"  # DVC plots data

# %%
import json
from pathlib import Path

import pandas as pd
from IPython.display import Image, display

from aamrepro.study.pipeline import check_params, notebook_config, study_run_dir, study_seeds
from aamrepro.study.tables import write_json

check_params(sweep=sweep, run_training=run_training, resume=resume, progress=progress, draw=draw)
seeds = study_seeds(params_file, study) if study else ()
cfg, pipeline = notebook_config(params_file, overrides, study=study or None,
                                seed=seeds[0] if seeds else None)
out = study_run_dir(runs_dir, params_file, study, seeds[0]) if study else Path(out_dir)
tc = cfg.train
print(f"{tc.episodes:,} episodes x {cfg.env.horizon} steps, seed {tc.seed}, "
      f"{tc.parallel_episodes} episode(s) at a time")
print("allowed actions:", list(cfg.dqn.allowed_actions), f"(study {study or '-'})")

# %% [markdown]
# ## Training

# %%
if sweep:
    from aamrepro.study.runner import train_runs
    from aamrepro.study.studies import load_studies, study_runs

    studies = load_studies(params_file)
    specs = study_runs(params_file, studies)
    print(f"{len(studies)} studies, {len(specs)} (study, seed) runs, "
          f"{len({s.key for s in specs})} distinct")
    done = train_runs(specs, runs_dir, address=ray_address or None, progress=progress)
    for sp in specs:
        m = json.loads((done[sp.key] / "metrics.json").read_text())
        print(f"{sp.study:>16} seed {sp.seed}: run {sp.key}, MA {m.get('final_moving_average')}"
              f", converged {m.get('converged')}, {m.get('wall_time_s', 0):.0f} s")
elif run_training:
    from aamrepro.learn.train import (  # torch is imported only when training
        CheckpointMismatch,
        train,
    )

    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        result = train(cfg, seed=tc.seed, out_dir=out, resume=resume, progress=progress)
    except CheckpointMismatch as err:  # a checkpoint of another config or seed: start afresh
        if not resume:
            raise
        print(f"not resuming ({err}); training afresh")
        result = train(cfg, seed=tc.seed, out_dir=out, resume=False, progress=progress)
    print(json.dumps(result.metrics, indent=1)[:1500])

# %% [markdown]
# ## F9: training reward and its moving average

# %%
if draw:
    from aamrepro.convergence import moving_average
    from aamrepro.study import plots  # only the drawing stage depends on the plotting code

    if not (out / "train_log.csv").is_file():
        raise FileNotFoundError(f"{out} holds no train_log.csv: run the train stage first")
    log = pd.read_csv(out / "train_log.csv")
    train_metrics = json.loads((out / "metrics.json").read_text())
    if study:  # every figure of a study's stage is labelled with the study (SPEC §18)
        from aamrepro.study.studies import load_studies

        plots.set_study(study, load_studies(params_file)[study].title)
    fig = plots.plot_training_reward(log, reward="total_reward", window=tc.convergence_window)
    paths = plots.save_figure(fig, Path(figures_dir) / "F9_training_reward")
    display(Image(filename=str(paths[0]), width=700))
    curve = pd.DataFrame({
        "episode": log["episode"], "reward": log["total_reward"],
        "moving_average": moving_average(log["total_reward"].to_numpy(float),
                                         tc.convergence_window)})
    Path(plots_file).parent.mkdir(parents=True, exist_ok=True)
    curve.to_csv(plots_file, index=False)
    if study:  # every seed's convergence check, the first seed's in full
        per_seed = {}
        for sd in seeds:
            per_seed[str(sd)] = json.loads(
                (study_run_dir(runs_dir, params_file, study, sd) / "metrics.json").read_text())
        keep = ("final_moving_average", "relative_change", "converged")
        train_metrics = {**{k: train_metrics.get(k) for k in keep},
                         "seeds": {sd: {k: m.get(k) for k in keep} for sd, m in per_seed.items()}}
    write_json(train_metrics, metrics_file)
    print({k: train_metrics.get(k) for k in ("episodes", "final_moving_average", "ma_first",
                                             "relative_change", "converged", "wall_time_s")})

# %% [markdown]
# **What this shows.** Claim C10: the moving-average training reward should climb from large
# negative values to a stable positive range and flatten, with a final relative change below
# 3 % (`converged` in the metrics; with a study, every seed's check). A converged curve is not
# by itself a good policy: a policy that lands every aircraft at once also converges fast to a
# stable reward, so read the landing counts of notebook 03 and the world audit (00) beside it.
# With the smoke-sized defaults the curve has a handful of episodes and shows only that the
# code runs.

# %% [markdown]
# ## T2: DQN architecture, T3: training hyper-parameters

# %%
if draw:
    t2 = plots.table_dqn_architecture(cfg)
    plots.write_table(t2, Path(figures_dir) / "T2_dqn_architecture",
                      title="T2 DQN architecture (each of the UAV and eVTOL policies)")
    t3 = plots.table_hyperparameters(cfg)
    plots.write_table(t3, Path(figures_dir) / "T3_hyperparameters",
                      title="T3 Training hyper-parameters (P: paper, A: assumed here)")
    display(t2)
    display(t3)

# %% [markdown]
# **What this shows.** The networks and the training hyper-parameters as run, beside the
# paper's. Rows marked A are values the paper leaves open and this replication assumes; a
# study's departures from the primary run show up here. The output layer has 14 neurons (one
# per action) although the paper's text says 6 (SPEC X1/X5).
