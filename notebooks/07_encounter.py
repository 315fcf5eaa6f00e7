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
# Picked automatically (`aamrepro.study.analysis.select_encounter`): the longest LOS event that was
# resolved before the episode ended, with no collision of either aircraft, among the Pareto
# runs. Its two aircraft's trajectories (circles maintain, triangles speed control, stars
# turn), speeds and pairwise distance against D_min and D_col.
#
# dvc.yaml runs it once per study (stage `encounter@<study>`) on the tables of that study's
# first seed (`data/<study>/eval/dqn_s<seed>`; analysis under `data/<study>/analysis/`,
# figures under `figures/<study>/`).

# %% tags=["parameters"]
params_file = ""  # params.yaml of the pipeline; empty: package defaults
overrides = {}  # nested config values laid over params_file
study = ""  # a study of params.yaml studies: (its config, SPEC §18); empty: package defaults
eval_dir = "runs/smoke/data/eval/dqn"  # tables of 03_evaluate_grid
analysis_dir = "runs/smoke/data/analysis"  # reads pareto.csv; writes encounter.csv
figures_dir = "runs/smoke/figures"  # F5, F6, F7
metrics_file = "runs/smoke/data/metrics/encounter.json"  # DVC metrics
margin_s = 10  # steps shown before the LOS starts and after it ends

# %%
from pathlib import Path

import pandas as pd
from IPython.display import Image, display

from aamrepro.study import analysis, plots
from aamrepro.study.pipeline import notebook_config
from aamrepro.study.tables import load_tables, write_json

cfg, pipeline = notebook_config(params_file, overrides, study=study or None)
if study:  # every figure of a study's stage is labelled with the study (SPEC §18)
    from aamrepro.study.studies import load_studies

    plots.set_study(study, load_studies(params_file)[study].title)
res = load_tables(eval_dir, cfg=cfg)  # refuses another world's tables (issue 20)
out, figures = Path(analysis_dir), Path(figures_dir)
pset = analysis.pareto_set(analysis.read_pareto(out))
event = analysis.select_encounter(res.events, res.steps, scenarios=pset, dt=cfg.env.dynamics.dt_s)
how = "longest resolved LOS event without collision in the Pareto runs"
extra = res.meta.get("encounter_scenario")
if event is None and extra:  # the Pareto runs hold no LOS: the scenario recorded for it (D30)
    event = analysis.select_encounter(res.events, res.steps, scenarios=[tuple(extra)],
                                      dt=cfg.env.dynamics.dt_s)
    how = (f"longest resolved LOS event without collision in scenario (N={extra[0]}, "
           f"s={extra[1]:g} m), the grid's most LOS-laden, recorded because the Pareto runs "
           "hold no LOS event")
if event is None:  # no resolved LOS at all: fall back to any LOS event of the recorded runs
    los = res.events[res.events["kind"] == "los"].merge(
        res.steps[["n_agents", "separation_m", "episode"]].drop_duplicates(),
        on=["n_agents", "separation_m", "episode"])
    los = los.sort_values(["duration_s", "min_distance_m"], ascending=[False, False])
    # only an event whose step records show the pair inside D_min can be drawn as an LOS
    # encounter (an aircraft that left in the event's step has no record of the LOS position)
    for _, cand in los.head(200).iterrows():
        d = analysis.encounter_steps(res.steps, cand)["pair_distance_m"]
        if bool((d < float(cand["threshold_m"])).any()):
            event = cand
            how = "longest LOS event of the recorded runs (none was resolved without collision)"
            break
    else:  # an honest empty figure rather than a non-event
        how = "none: the recorded runs hold no LOS event whose step records show the LOS"
print(how)
event

# %%
if event is None:
    for stem in ("F5_encounter_trajectories", "F6_encounter_speeds", "F7_encounter_distance"):
        fig = plots.new_figure((7.0, 3.0))
        fig.text(0.5, 0.5, "No LOS event in this study's recorded (Pareto) runs:\n"
                 "no encounter to show", ha="center", va="center")
        plots.save_figure(fig, figures / stem)
    plots.write_table(pd.DataFrame(), out / "encounter", title="No LOS event recorded")
    write_json({"selection": how}, metrics_file)

# %%
if event is not None:
    enc = analysis.encounter_steps(res.steps, event)
    t0 = int(event["start"]) - margin_s
    t1 = int(event["start"]) + int(event["duration_s"] / cfg.env.dynamics.dt_s) + margin_s
    enc = enc[(enc["t"] >= t0) & (enc["t"] <= t1)]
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
    paths = plots.save_figure(fig, figures / "F5_encounter_trajectories")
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
    paths = plots.save_figure(fig, figures / "F6_encounter_speeds")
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
    paths = plots.save_figure(fig, figures / "F7_encounter_distance")
    display(Image(filename=str(paths[0]), width=650))

    # what F7 shows, computed rather than assumed: a real LOS (the distance goes below D_min in
    # the window) and whether it was resolved (the distance ends above D_min, no collision)
    dist = enc[["t", "pair_distance_m"]].dropna().drop_duplicates("t").sort_values("t")
    thr = float(event["threshold_m"])
    below = bool((dist["pair_distance_m"] < thr).any())
    resolved = bool(below and dist["pair_distance_m"].iloc[-1] > thr
                    and dist["pair_distance_m"].min() > cfg.env.safety.d_col_m)
    if not below:
        raise RuntimeError(f"the selected event never shows the pair below D_min = {thr:g} m in "
                           "its step records: not a LOS encounter")
    verdict = ("resolved: the distance climbs back above D_min without reaching D_col"
               if resolved else "not resolved within the window: the distance ends below D_min "
               "(or the pair collided, or one aircraft left)")
    print(f"min distance {dist['pair_distance_m'].min():.1f} m < D_min {thr:g} m; {verdict}")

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
    write_json(metrics, metrics_file)
    metrics
