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
# # 01 — The structured air corridor (F1) and the action space (T1)
#
# The corridor of model §1–2: two layers (UAV at 150 m, eVTOL at 450 m), four lanes each
# (cruise-A, passing-A, passing-B, cruise-B), every lane a 2,000 m × 50 m × 50 m prism,
# projected from geodetic waypoints with pyproj. One sampled test episode's initial traffic is
# drawn on top. Everything is computed by `aamrepro.sim.corridor` / `aamrepro.sim.core`; this notebook
# only draws and writes.

# %% tags=["parameters"]
params_file = "params.yaml"  # the pipeline's params file (smoke test: params-smoke.yaml)
overrides = {}  # nested config values laid over params_file, e.g. {"env": {"corridor": {"lane_gap_m": 10}}}

# %%
import numpy as np
from IPython.display import Image, display

from aamrepro.orchestration.prologue import open_notebook
from aamrepro.presentation import plots
from aamrepro.sim.core import TYPE_NAMES, Simulator

cfg, p, label = open_notebook(None, params_file=params_file, overrides=overrides)  # no study
figures = p.figures_dir
sim = Simulator(cfg.env)
corridor = sim.corridor
print("corridor entry (lat, lon):", corridor.geodetic)
print("lane length (m):", corridor.axis_length, " half span (m):", corridor.half_span)

# %% [markdown]
# ## Lanes and their frames

# %%
import pandas as pd

from aamrepro.sim.corridor import LANE_NAMES

lanes = pd.DataFrame([
    {"layer": TYPE_NAMES[t], "lane": LANE_NAMES[k],
     "P1 (m)": np.round(corridor.p1[t, k], 1).tolist(),
     "P2 (m)": np.round(corridor.p2[t, k], 1).tolist(),
     "d": np.round(corridor.d[t, k], 3).tolist(), "s": np.round(corridor.s[t, k], 3).tolist(),
     "L_c (m)": round(float(corridor.length[t, k]), 2)}
    for t in range(2) for k in range(4)])
lanes

# %% [markdown]
# **What this shows.** The geometry that every later result depends on: each layer's four
# lanes are parallel prisms, two per direction of travel. The lateral distance between lane
# centrelines (the P1 / P2 columns) and the layer gap decide which thresholds s put aircraft
# of neighbouring lanes in LOS without any conflict between them (model §18); check them
# against the study's world before reading the LOS counts of notebooks 03 and 06.

# %% [markdown]
# ## F1: corridor architecture with a sampled initial traffic

# %%
# the sampled traffic: pipeline.corridor_sample_n_agents aircraft (N // 2 eVTOL, the rest
# UAV), drawn with the seed pipeline.corridor_sample_seed
sample_n_agents = int(p["corridor_sample_n_agents"])
rng = np.random.default_rng(int(p["corridor_sample_seed"]))
n_evtol = sample_n_agents // 2
state = sim.reset(rng, n_evtol=n_evtol, n_uav=sample_n_agents - n_evtol, separation_m=250.0)
present = state.present[0]
aircraft = pd.DataFrame({"x": state.pos[0, present, 0], "y": state.pos[0, present, 1],
                         "z": state.pos[0, present, 2],
                         "type": [TYPE_NAMES[k] for k in state.kind[0, present]]})
fig = plots.plot_corridor(corridor, aircraft=aircraft)
paths = plots.save_figure(fig, figures / "F1_corridor", label=label)
display(Image(filename=str(paths[0]), width=700))

# %% [markdown]
# **What this shows.** The corridor as the aircraft see it (vertical axis exaggerated, not to
# scale), with one sampled initial traffic of `sample_n_agents` aircraft. Aircraft closer than
# s to one another at t = 0 are in LOS before any action is taken: the denser the start, the
# more of a scenario's LOS no policy can avoid (measured in notebook 00).

# %% [markdown]
# ## T1: action space (code 0–13 beside the paper's numbering 1–14, model X2)

# %%
t1 = plots.table_action_space(cfg)
plots.write_table(t1, figures / "T1_action_space",
                  title="T1 Discrete action space (code 0-13; paper numbering 1-14)")
t1

# %% [markdown]
# **What this shows.** The 14 actions each policy chooses from, with the paper's numbering
# beside the code's (model X2). The two landing actions end an aircraft's flight: a policy that
# uses them flies fewer hours, so compare policies by rates per flight hour as well as per
# episode (notebook 08). A study that does not allow them makes claim C2 ("no landing action
# ever chosen") true by construction, so in that study C2 is no evidence.
