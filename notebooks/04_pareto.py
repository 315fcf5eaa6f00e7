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
# # 04 — Pareto analysis of the grid (F3)
#
# Capacity score N / max N against safety score 1 − (weighted LOS events per episode) / max,
# collisions weighted as `analysis.collision_weight` LOS events (model §14 [A]); the front keeps
# ties. Computed by `aamrepro.analysis.metrics.pareto_scores`; the paper's set (claim C8) is shown
# beside ours.
#
# dvc.yaml runs it once per study (stage `pareto@<study>`) on the tables of that study's
# first seed (`data/<study>/eval/dqn_s<seed>`; analysis under `data/<study>/analysis/`,
# figures under `figures/<study>/`).

# %% tags=["parameters"]
params_file = "params.yaml"  # the pipeline's params file (smoke test: params-smoke.yaml)
study = ""  # a study of params_file's studies: block; empty: the first (the primary study)
overrides = {}  # nested config values laid over the study's config

# %%
from IPython.display import Image, display

from aamrepro.analysis import metrics as analysis
from aamrepro.analysis.paper import PAPER
from aamrepro.evaluation.tables import load_tables
from aamrepro.files import write_json
from aamrepro.orchestration.prologue import open_notebook
from aamrepro.presentation import plots

cfg, p, label = open_notebook(study, params_file=params_file, overrides=overrides)
res = load_tables(p.eval_dir, cfg=cfg)  # the first seed's DQN grid; refuses another world's (issue 20)
scores = analysis.pareto_scores(res.scenarios, cfg.analysis.collision_weight)
plots.write_table(scores, p.analysis_dir / "pareto",
                  title="Pareto scores of every scenario (model §14)")
scores.sort_values(["pareto", "capacity"], ascending=False).head(12)

# %% [markdown]
# **What this shows.** Every scenario's two scores: capacity grows with N only, safety falls
# with the scenario's weighted LOS events per episode. A scenario is Pareto-optimal when no
# other has both more capacity and more safety; the rows on top are the front.

# %% [markdown]
# ## F3: Pareto plot

# %%
fig = plots.plot_pareto(scores)
paths = plots.save_figure(fig, p.figures_dir / "F3_pareto", label=label)
display(Image(filename=str(paths[0]), width=650))

# %% [markdown]
# **What this shows.** Claim C8, the Pareto set. Within one density only the scenario with the
# fewest weighted LOS events can be on the front, so where LOS rises with s (C3) the front is
# made of each N's smallest threshold, as most of the paper's six are. Compare the set with
# the paper's in the metrics below (`shared_with_paper`): a different set follows from a
# different shape of the LOS counts, and it moves with the collision weight (model §14 [A]).
# Notebooks 05-07 analyse this set, so it decides what they show.

# %%
PAPER_PARETO = list(PAPER["C8"])  # the paper's table of six (model X4), as claim C8
ours = analysis.pareto_set(scores)
metrics = {
    "pareto_set": [[n, s] for n, s in ours],
    "n_pareto": len(ours),
    "paper_pareto_set": [[n, s] for n, s in PAPER_PARETO],
    "shared_with_paper": len(set(ours) & set(PAPER_PARETO)),
    "collision_weight": cfg.analysis.collision_weight,
}
write_json(metrics, p.metrics_file("pareto"))
metrics
