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
# # 07 — A representative two-agent LOS encounter (F5, F6, F7)
#
# Picked automatically (`aamrepro.analysis.metrics.select_encounter`): the longest LOS event that was
# resolved before the episode ended, with no collision of either aircraft, among the Pareto
# runs. Its two aircraft's trajectories (circles maintain, triangles speed control, stars
# turn), speeds and pairwise distance against D_min and D_col.
#
# dvc.yaml runs it once per study (stage `encounter@<study>`) on the tables of that study's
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
# three tiers (the Pareto runs, the scenario recorded for the encounter, any drawable LOS
# event of the recorded runs; D30), computed by the library
event, how = analysis.representative_encounter(res, pset, dt=cfg.env.dynamics.dt_s)
print(how)
event

# %%
if event is None:
    for stem in ("F5_encounter_trajectories", "F6_encounter_speeds", "F7_encounter_distance"):
        fig = plots.new_figure((7.0, 3.0))
        fig.text(0.5, 0.5, "No LOS event in this study's recorded (Pareto) runs:\n"
                 "no encounter to show", ha="center", va="center")
        plots.save_figure(fig, figures / stem, label=label)
    plots.write_table(pd.DataFrame(), out / "encounter", title="No LOS event recorded")
    write_json({"selection": how}, p.metrics_file("encounter"))

# %%
if event is not None:
    # pipeline.encounter_margin_s steps before the LOS starts and after it ends
    enc = analysis.encounter_window(res.steps, event, cfg.env.dynamics.dt_s,
                                    margin=int(p["encounter_margin_s"]))
    plots.write_table(enc, out / "encounter", title="Two-agent encounter: step records")
    labels = [f"Agent A (#{int(event['i'])}, {event['type_i']})",
              f"Agent B (#{int(event['j'])}, {event['type_j']})"]
    scenario = plots.scenario_label(event["n_agents"], event["separation_m"])
    print(scenario, "episode", int(event["episode"]))

# %% [markdown]
# ## F5: trajectories

# %%
if event is not None:
    fig = plots.plot_encounter_trajectories(enc, labels=labels,
                                            title=f"Two-agent LOS encounter ({scenario}): trajectories")
    paths = plots.save_figure(fig, figures / "F5_encounter_trajectories", label=label)
    display(Image(filename=str(paths[0]), width=500))

# %% [markdown]
# **What this shows.** How the two aircraft move around one LOS event, with the action class
# each chose at every step. A resolution looks like turns or speed changes near the closest
# approach followed by diverging tracks. The event is picked by a rule (the longest resolved
# one): an illustration of what the policy does, not a statistic.

# %% [markdown]
# ## F6: speeds and actions

# %%
if event is not None:
    fig = plots.plot_encounter_speeds(enc, labels=labels,
                                      title=f"Two-agent LOS encounter ({scenario}): speeds and actions")
    paths = plots.save_figure(fig, figures / "F6_encounter_speeds", label=label)
    display(Image(filename=str(paths[0]), width=650))

# %% [markdown]
# **What this shows.** Speed-control actions show as steps in |v|; under maintain the speed
# stays near the commanded one (small wiggles are noise and drag). Read it with F5: which
# aircraft gave way, and by which means.

# %% [markdown]
# ## F7: pairwise distance

# %%
if event is not None:
    fig = plots.plot_encounter_distance(enc, threshold_m=float(event["threshold_m"]),
                                        collision_m=cfg.env.safety.d_col_m,
                                        title=f"Two-agent LOS encounter ({scenario}): pairwise distance")
    paths = plots.save_figure(fig, figures / "F7_encounter_distance", label=label)
    display(Image(filename=str(paths[0]), width=650))

    # what F7 shows, computed rather than assumed: a real LOS (the distance goes below D_min in
    # the window) and whether it was resolved (the distance ends above D_min, no collision)
    resolved, verdict = analysis.encounter_verdict(enc, float(event["threshold_m"]),
                                                   cfg.env.safety.d_col_m)
    print(verdict)

# %% [markdown]
# **What this shows.** The pairwise distance dips below D_min (the shaded LOS interval); the
# line printed above says, from the numbers, whether it climbed back above D_min without
# reaching D_col (resolved) or not. The width of the shaded interval is the event's duration;
# F8 shows how typical such a duration is.

# %%
if event is not None:
    metrics = {
        "selection": how,
        "n_agents": int(event["n_agents"]), "separation_m": float(event["separation_m"]),
        "episode": int(event["episode"]), "i": int(event["i"]), "j": int(event["j"]),
        "start": int(event["start"]), "duration_s": float(event["duration_s"]),
        "min_distance_m": float(event["min_distance_m"]), "threshold_m": float(event["threshold_m"]),
        "resolved": resolved,
    }
    write_json(metrics, p.metrics_file("encounter"))
    metrics
