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
# # 05 — Testing stability of the Pareto configurations (F10, T5)
#
# For every Pareto-optimal configuration of `04_pareto`: the 50 test-episode rewards, their
# mean, sample std (ddof = 1) and coefficient of variation; stable if CV < 10 %
# (`aamrepro.analysis.metrics.stability_table`), beside the paper's Table tab:testing_reward_stability.
#
# dvc.yaml runs it once per study (stage `stability@<study>`) on the tables of that study's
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
from aamrepro.convergence import moving_average
from aamrepro.evaluation.tables import load_tables
from aamrepro.files import write_json
from aamrepro.orchestration.prologue import open_notebook
from aamrepro.presentation import plots

cfg, p, label = open_notebook(study, params_file=params_file, overrides=overrides)
res = load_tables(p.eval_dir, cfg=cfg)  # the first seed's DQN grid; refuses another world's (issue 20)
pareto = analysis.read_pareto(p.analysis_dir)
pset = analysis.pareto_set(pareto)
keys = pd.DataFrame(pset, columns=["n_agents", "separation_m"])
eps = res.episodes.merge(keys, on=["n_agents", "separation_m"], how="inner")
print("Pareto configurations:", pset)

# %% [markdown]
# ## T5: stability table

# %%
st = analysis.stability_table(eps, cv_threshold=cfg.analysis.cv_threshold)
plots.write_table(st, p.analysis_dir / "stability", title="Testing-reward stability")
t5 = plots.table_stability(st, cv_threshold=cfg.analysis.cv_threshold)
plots.write_table(t5, p.figures_dir / "T5_stability",
                  title="T5 Testing reward stability (CV = std / |mean|, ddof = 1)")
t5

# %% [markdown]
# **What this shows.** Claim C9: each Pareto configuration's test-reward CV should be below
# 10 % (the paper: 3.4-6.5 %); claim C11: the mean test rewards beside the paper's (X3
# bounds what rewards are possible). Rewards are sums over agents, so the mean grows with N;
# compare the CVs across configurations, not the means.

# %% [markdown]
# ## F10: testing reward per episode with a moving average

# %%
fig = plots.plot_test_rewards(eps, configs=pset, window=cfg.analysis.test_ma_window)
paths = plots.save_figure(fig, p.figures_dir / "F10_test_reward", label=label)
display(Image(filename=str(paths[0]), width=800))

# %% [markdown]
# **What this shows.** Whether the test rewards scatter around one level without drift: a
# flat moving average inside a narrow band is what C9's stability means; a trend would say
# that the test episodes are not alike. Every panel has its own y scale, so compare the
# spread within a panel, not heights across panels.

# %%
curve = eps[["n_agents", "separation_m", "episode", "reward"]].copy()
curve["config"] = [plots.scenario_label(n, s) for n, s in zip(curve["n_agents"],
                                                            curve["separation_m"])]
curve["moving_average"] = curve.groupby("config")["reward"].transform(
    lambda r: pd.Series(moving_average(r.to_numpy(float), cfg.analysis.test_ma_window),
                        index=r.index))
plots_file = p.plots_file("test_rewards")
plots_file.parent.mkdir(parents=True, exist_ok=True)
curve.to_csv(plots_file, index=False)
metrics = {
    "configs": len(st),
    "cv_min_pct": float(100 * st["cv_abs"].min()),
    "cv_max_pct": float(100 * st["cv_abs"].max()),
    "all_stable": bool(st["stable"].all()),
    "reward_mean_min": float(st["mean"].min()),
    "reward_mean_max": float(st["mean"].max()),
}
write_json(metrics, p.metrics_file("stability"))
metrics
