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
# # 00 — The world audit: what the world does before anything is learnt (X0)
#
# A trained policy is a best response to its world. Before reading any figure of the trained
# DQNs, this notebook measures the world itself (model §18, issue 10): no learning, two fixed
# policies of `aamrepro.evaluation.baselines` — **maintain** (action 0 for everyone: what the
# corridor does on its own) and the **geometric** resolver (a classical conflict-resolution
# baseline) — over a subgrid of the test grid (smallest, middle and largest N and s of
# `evaluate`, a few episodes each, T = `env.horizon`, the test grid's seeds). It audits the
# chosen world and, for comparison, the first version's world `literal` (adjacent lanes,
# velocity as state, persistent γ) and the world `inflight` (world v2 with a speed spread and
# traffic that starts separated, so that every LOS arises in flight: docs/deviations.md D87). Everything is computed by `aamrepro.evaluation.audit`; this
# notebook only calls it, writes and explains.
#
# How to open, run and read these notebooks (JupyterLab, working directory, parameters):
# `docs/notebooks.md`.

# %% tags=["parameters"]
params_file = "params.yaml"  # the pipeline's params file (smoke test: params-smoke.yaml)
study = ""  # a study of params_file's studies: block; empty: the first (the primary study)
overrides = {}  # nested config values laid over the study's config

# %%
import time

import pandas as pd
from IPython.display import Image, display

from aamrepro.evaluation import audit
from aamrepro.files import write_json
from aamrepro.orchestration.prologue import open_notebook
from aamrepro.presentation import plots

cfg, p, label = open_notebook(study, params_file=params_file, overrides=overrides)
worlds = audit.audited_worlds(cfg, p.study)  # the study's world; literal, inflight beside it
densities, separations, episodes = audit.default_subgrid(cfg)
print("audited worlds:", list(worlds), "| N:", densities, "| s (m):", separations,
      "| episodes per scenario:", episodes, "| T:", cfg.env.horizon)

start = time.perf_counter()
result = audit.concat_results([audit.audit_world(c, world=name) for name, c in worlds.items()])
print(f"audit time: {time.perf_counter() - start:.1f} s")
summary = audit.audit_summary(result)

# %% [markdown]
# ## Headline numbers, pooled over the subgrid
#
# One row per world × policy (ratios of sums over all audited scenarios):
#
# - **start_los_share** — share of aircraft that are already in LOS at t = 0 (true distance
#   below the threshold to some other aircraft). Nothing a policy does can avoid those; if it
#   is high, every reward signal is dominated by LOS penalties the policy did not cause.
# - **los_agent_step_share** — share of flown agent-steps with L_i ≥ 1.
# - **los_events_per_episode** and **event_share_*** — pair events (maximal runs per pair,
#   model §9) and their duration bins 1 s / 2–3 s / 4–5 s / > 5 s (claim C4 is about these);
#   **in_flight_los_events_per_episode** — those not present at t = 0 (they arose in flight,
#   docs/deviations.md D75): the conflicts a policy can act on.
# - **source_share_*** — where the LOS pair-steps come from: the same lane, the adjacent lane
#   of the same direction, a lane of the opposite direction, or across layers (UAV–eVTOL).
#   Structural LOS (from the traffic layout itself) shows here.
# - **in_lane_share_t10/25/50** — share of aircraft inside their own lane at t, among those
#   still in the airspace (an invalid exit counts as out of lane). Under maintain this is what
#   the dynamics do to lane keeping; the lane term of the reward (+0.2 / −1.0) follows it.
# - **speed_ratio_*_t50** — mean |v| / V0 per type at t = 50 s (realised velocity).
# - **return_fly** — mean per-aircraft sum of rewards over the episode under the policy;
#   **return_continuation** the same from step 1 on; **return_land0** the reward of an
#   aircraft that takes controlled landing at step 0 (its landing step earns that step's
#   reward, nothing after; same state and draws). Landing at once beats flying whenever
#   return_continuation < 0: that is the incentive a DQN trained in the world faces.

# %%
headline = summary[["world", "policy", "aircraft", *[c for c in audit.HEADLINE
                                                     if c in summary.columns]]]
headline

# %% [markdown]
# **What this shows.** Each row is the world's own behaviour before anything is learnt, and
# the yardstick every trained policy of the study is read against. In a world fit for
# conflict resolution few aircraft start in LOS, few agent-steps are in LOS, aircraft stay in
# their lane and `return_continuation` is above `return_land0`. Where instead many aircraft
# start in LOS and flying on earns less than landing at once, a trained DQN's best response is
# to land: claims C2 (no landing chosen), C5 and C6 (action shares) then fail because of the
# world, not because of the learner. The geometric row shows how much of the LOS a classical
# resolver can remove: that part is conflict that resolution can act on.

# %% [markdown]
# ## Duration bins and sources of LOS

# %%
summary[["world", "policy", *[c for c in summary.columns
                              if c.startswith(("event_share_", "source_share_"))]]]

# %% [markdown]
# **What this shows.** The duration bins are those of policies that do not learn: if the 1 s
# bin already dominates here, claim C4 ("most LOS events last 1 s") describes the world and
# the threshold rather than the DQN. The `same_lane` and `across_layers` sources are structural
# (the minimum initial spacing and the layer gap, model §18): no policy that keeps its lane can
# remove them, so read a trained policy's LOS counts against these shares.

# %% [markdown]
# ## Per scenario
#
# The start-in-LOS share and the LOS sources per (N, s) show which structural conflicts a
# threshold creates: in world v2 (lanes 400 m apart), same-lane LOS can only come from the
# 300 m minimum initial spacing when s > 300 m, and UAV–eVTOL LOS from the 300 m layer gap
# when s > 300 m; in `literal` the adjacent lanes put nearly every aircraft in LOS at once; in
# `inflight` no aircraft starts in LOS and every LOS event arises in flight, at every s.

# %%
per_scenario = result.scenarios[[*audit.AUDIT_KEYS, "start_los_share", "los_agent_step_share",
                                 "los_events_per_episode", "in_flight_los_events_per_episode",
                                 "source_share_same_lane",
                                 "source_share_across_layers", "in_lane_share_t50",
                                 "return_fly", "return_continuation"]]
pd.set_option("display.max_rows", 80)
per_scenario

# %% [markdown]
# **What this shows.** Read along N and along s. Structural LOS appears only at thresholds
# above the layout's spacings, so part of the growth of LOS with s (claim C3) is built into the
# world; a scenario in which nearly every aircraft starts in LOS says nothing about
# resolution, whatever policy flies it.

# %% [markdown]
# ## X0: the audit figure

# %%
fig = plots.world_audit(summary, result.scenarios)
paths = plots.save_figure(fig, p.figures_dir / "X0_world_audit", label=label)
display(Image(filename=str(paths[0]), width=900))

# %% [markdown]
# ## What this tells a reader about the trained policies
#
# - If a large share of aircraft start in LOS and flying on has a negative continuation
#   return, the reward-maximising response is to land at the first step: a trained DQN that
#   does so has learnt the world, not conflict resolution (the first version's `literal`
#   world; docs/deviations.md D12/D13).
# - If maintain keeps (almost) every aircraft in its lane at about V0 and LOS comes only from
#   the layout's known structural sources, then the LOS a trained policy meets beyond those is
#   conflict that resolution can act on, and its action shares (F4) and LOS counts (F2, F8)
#   measure resolution.
# - The geometric resolver's numbers are a yardstick: a trained policy should cut LOS at least
#   as much without leaving its lane more (the resolver's lane share shows what blind
#   resolution costs in lane keeping).

# %%
paths_tables = audit.write_audit(result, p.world_dir)
metrics = {"worlds": audit.headline_metrics(summary),
           "subgrid": {"densities": list(densities), "separations_m": list(separations),
                       "episodes": episodes, "horizon": cfg.env.horizon}}
write_json(metrics, p.metrics_file("world"))
[str(p) for p in paths_tables]
