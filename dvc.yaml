# The pipeline that regenerates every figure and table of the paper (SPEC §15).
# Each stage converts its notebook (jupytext percent .py) to .ipynb and executes it with
# papermill through scripts/run_notebook.sh; parameters come from params.yaml (config
# sections + `pipeline:`), the executed notebook is a stage output in notebooks/executed/.
#   dvc repro                  # everything that is out of date
#   dvc repro -s pareto        # one stage
#   dvc metrics show / dvc plots show
# Outputs: data/ (tables, metrics, plot data), figures/ (F1-F10 PNG+PDF, T1-T5 CSV+Markdown),
# docs/replication_report.md/.json. The *_no_landing stages repeat train ... encounter for the
# ablation `no_landing` (landing actions not allowed, params.yaml pipeline.no_landing) into
# data/train_no_landing, data/eval_no_landing, data/analysis/no_landing, figures/no_landing.
# See README.md "Where each figure and table comes from".

stages:
  corridor:
    desc: F1 corridor architecture (3-D) and T1 action space
    cmd: >-
      bash scripts/run_notebook.sh notebooks/01_corridor.py notebooks/executed/01_corridor.ipynb
      -p params_file params.yaml -y "overrides: {}"
      -p figures_dir figures
      -p sample_n_agents ${pipeline.corridor_sample_n_agents} -p sample_seed ${pipeline.corridor_sample_seed}
    deps:
      - notebooks/01_corridor.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/config.py
      - aamrepro/files.py
      - aamrepro/sim/__init__.py
      - aamrepro/sim/actions.py
      - aamrepro/sim/core.py
      - aamrepro/sim/corridor.py
      - aamrepro/sim/draws.py
      - aamrepro/sim/dynamics.py
      - aamrepro/sim/power.py
      - aamrepro/sim/reward.py
      - aamrepro/sim/safety.py
      - aamrepro/sim/sensing.py
      - aamrepro/sim/traffic.py
      - aamrepro/study/__init__.py
      - aamrepro/study/analysis.py
      - aamrepro/study/paper.py
      - aamrepro/study/pipeline.py
      - aamrepro/study/plots.py
      - aamrepro/workspace.py
    params:
      - env
      - pipeline.corridor_sample_n_agents
      - pipeline.corridor_sample_seed
    outs:
      - figures/F1_corridor.png
      - figures/F1_corridor.pdf
      - figures/T1_action_space.csv
      - figures/T1_action_space.md
      - notebooks/executed/01_corridor.ipynb
  train:
    desc: "two-policy DQN training (SPEC §12): policies, per-episode log, convergence"
    cmd: >-
      bash scripts/run_notebook.sh notebooks/02_train.py notebooks/executed/02_train.ipynb
      -p params_file params.yaml -y "overrides: {}"
      -p out_dir data/train -p run_training True -p draw False -p resume True -p progress True
      --log-output
    deps:
      - notebooks/02_train.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/config.py
      - aamrepro/files.py
      - aamrepro/learn/dqn.py
      - aamrepro/learn/qnet.py
      - aamrepro/learn/train.py
      - aamrepro/sim/__init__.py
      - aamrepro/sim/actions.py
      - aamrepro/sim/core.py
      - aamrepro/sim/corridor.py
      - aamrepro/sim/draws.py
      - aamrepro/sim/dynamics.py
      - aamrepro/sim/power.py
      - aamrepro/sim/reward.py
      - aamrepro/sim/safety.py
      - aamrepro/sim/sensing.py
      - aamrepro/sim/traffic.py
      - aamrepro/study/__init__.py
      - aamrepro/study/analysis.py
      - aamrepro/study/paper.py
      - aamrepro/study/pipeline.py
      - aamrepro/workspace.py
    params:
      - env
      - dqn
      - train
    outs:
      # persist: a killed `dvc repro` resumes from data/train/checkpoint.pt (bit-identical to an
      # uninterrupted run); a checkpoint of another config is discarded (02_train).
      - data/train:
          persist: true
      - notebooks/executed/02_train.ipynb
  training_curve:
    desc: F9 training reward with its moving average, T2 DQN architecture, T3 hyper-parameters
    cmd: >-
      bash scripts/run_notebook.sh notebooks/02_train.py notebooks/executed/02_train_curve.ipynb
      -p params_file params.yaml -y "overrides: {}"
      -p out_dir data/train -p run_training False -p draw True
      -p figures_dir figures -p metrics_file data/metrics/train.json
      -p plots_file data/plots/training_reward.csv
    deps:
      - notebooks/02_train.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/config.py
      - aamrepro/files.py
      - aamrepro/learn/dqn.py
      - aamrepro/learn/qnet.py
      - aamrepro/learn/train.py
      - aamrepro/sim/__init__.py
      - aamrepro/sim/actions.py
      - aamrepro/sim/core.py
      - aamrepro/sim/corridor.py
      - aamrepro/sim/draws.py
      - aamrepro/sim/dynamics.py
      - aamrepro/sim/power.py
      - aamrepro/sim/reward.py
      - aamrepro/sim/safety.py
      - aamrepro/sim/sensing.py
      - aamrepro/sim/traffic.py
      - aamrepro/study/__init__.py
      - aamrepro/study/analysis.py
      - aamrepro/study/paper.py
      - aamrepro/study/pipeline.py
      - aamrepro/study/plots.py
      - aamrepro/workspace.py
      - data/train
    params:
      - dqn
      - train
      - env.horizon
      - env.sensing
    outs:
      - figures/F9_training_reward.png
      - figures/F9_training_reward.pdf
      - figures/T2_dqn_architecture.csv
      - figures/T2_dqn_architecture.md
      - figures/T3_hyperparameters.csv
      - figures/T3_hyperparameters.md
      - notebooks/executed/02_train_curve.ipynb
      - data/plots/training_reward.csv
    metrics:
      - data/metrics/train.json
  evaluate:
    desc: the 90-scenario testing grid with the frozen greedy policies (SPEC §13); F2, T4
    cmd: >-
      bash scripts/run_notebook.sh notebooks/03_evaluate_grid.py notebooks/executed/03_evaluate_grid.ipynb
      -p params_file params.yaml -y "overrides: {}"
      -p train_dir data/train -p eval_dir data/eval/dqn -p figures_dir figures
      -p metrics_file data/metrics/evaluate.json -p policy dqn -p surveillance ${pipeline.surveillance}
    deps:
      - notebooks/03_evaluate_grid.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/config.py
      - aamrepro/files.py
      - aamrepro/learn/__init__.py
      - aamrepro/learn/dqn.py
      - aamrepro/learn/qnet.py
      - aamrepro/sim/__init__.py
      - aamrepro/sim/actions.py
      - aamrepro/sim/core.py
      - aamrepro/sim/corridor.py
      - aamrepro/sim/draws.py
      - aamrepro/sim/dynamics.py
      - aamrepro/sim/power.py
      - aamrepro/sim/reward.py
      - aamrepro/sim/safety.py
      - aamrepro/sim/sensing.py
      - aamrepro/sim/traffic.py
      - aamrepro/study/__init__.py
      - aamrepro/study/analysis.py
      - aamrepro/study/baselines.py
      - aamrepro/study/evaluate.py
      - aamrepro/study/paper.py
      - aamrepro/study/pipeline.py
      - aamrepro/study/plots.py
      - aamrepro/workspace.py
      - data/train
    params:
      - env
      - evaluate
      - analysis.collision_weight
      - pipeline.surveillance
    outs:
      - data/eval/dqn
      - figures/F2_los_grid.png
      - figures/F2_los_grid.pdf
      - figures/T4_scenario_grid.csv
      - figures/T4_scenario_grid.md
      - notebooks/executed/03_evaluate_grid.ipynb
    metrics:
      - data/metrics/evaluate.json
  pareto:
    desc: Pareto scores and front of the grid (SPEC §14); F3
    cmd: >-
      bash scripts/run_notebook.sh notebooks/04_pareto.py notebooks/executed/04_pareto.ipynb
      -p params_file params.yaml -y "overrides: {}"
      -p eval_dir data/eval/dqn -p analysis_dir data/analysis -p figures_dir figures
      -p metrics_file data/metrics/pareto.json
    deps:
      - notebooks/04_pareto.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/config.py
      - aamrepro/files.py
      - aamrepro/sim/__init__.py
      - aamrepro/sim/actions.py
      - aamrepro/sim/core.py
      - aamrepro/sim/corridor.py
      - aamrepro/sim/draws.py
      - aamrepro/sim/dynamics.py
      - aamrepro/sim/power.py
      - aamrepro/sim/reward.py
      - aamrepro/sim/safety.py
      - aamrepro/sim/sensing.py
      - aamrepro/sim/traffic.py
      - aamrepro/study/__init__.py
      - aamrepro/study/analysis.py
      - aamrepro/study/evaluate.py
      - aamrepro/study/paper.py
      - aamrepro/study/pipeline.py
      - aamrepro/study/plots.py
      - aamrepro/workspace.py
      - data/eval/dqn
    params:
      - analysis.collision_weight
    outs:
      - data/analysis/pareto.csv
      - data/analysis/pareto.md
      - figures/F3_pareto.png
      - figures/F3_pareto.pdf
      - notebooks/executed/04_pareto.ipynb
    metrics:
      - data/metrics/pareto.json
  stability:
    desc: testing-reward stability of the Pareto configurations; F10, T5
    cmd: >-
      bash scripts/run_notebook.sh notebooks/05_stability.py notebooks/executed/05_stability.ipynb
      -p params_file params.yaml -y "overrides: {}"
      -p eval_dir data/eval/dqn -p analysis_dir data/analysis -p figures_dir figures
      -p metrics_file data/metrics/stability.json -p plots_file data/plots/test_rewards.csv
    deps:
      - notebooks/05_stability.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/config.py
      - aamrepro/files.py
      - aamrepro/sim/__init__.py
      - aamrepro/sim/actions.py
      - aamrepro/sim/core.py
      - aamrepro/sim/corridor.py
      - aamrepro/sim/draws.py
      - aamrepro/sim/dynamics.py
      - aamrepro/sim/power.py
      - aamrepro/sim/reward.py
      - aamrepro/sim/safety.py
      - aamrepro/sim/sensing.py
      - aamrepro/sim/traffic.py
      - aamrepro/study/__init__.py
      - aamrepro/study/analysis.py
      - aamrepro/study/evaluate.py
      - aamrepro/study/paper.py
      - aamrepro/study/pipeline.py
      - aamrepro/study/plots.py
      - aamrepro/workspace.py
      - data/eval/dqn
      - data/analysis/pareto.csv
    params:
      - analysis.cv_threshold
      - analysis.test_ma_window
    outs:
      - data/analysis/stability.csv
      - data/analysis/stability.md
      - figures/T5_stability.csv
      - figures/T5_stability.md
      - figures/F10_test_reward.png
      - figures/F10_test_reward.pdf
      - notebooks/executed/05_stability.ipynb
      - data/plots/test_rewards.csv
    metrics:
      - data/metrics/stability.json
  actions_los:
    desc: action shares SAFE vs LOS, risk reduction, LOS duration bins; F4, F8
    cmd: >-
      bash scripts/run_notebook.sh notebooks/06_actions_los.py notebooks/executed/06_actions_los.ipynb
      -p params_file params.yaml -y "overrides: {}"
      -p eval_dir data/eval/dqn -p analysis_dir data/analysis -p figures_dir figures
      -p metrics_file data/metrics/actions_los.json
    deps:
      - notebooks/06_actions_los.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/config.py
      - aamrepro/files.py
      - aamrepro/sim/__init__.py
      - aamrepro/sim/actions.py
      - aamrepro/sim/core.py
      - aamrepro/sim/corridor.py
      - aamrepro/sim/draws.py
      - aamrepro/sim/dynamics.py
      - aamrepro/sim/power.py
      - aamrepro/sim/reward.py
      - aamrepro/sim/safety.py
      - aamrepro/sim/sensing.py
      - aamrepro/sim/traffic.py
      - aamrepro/study/__init__.py
      - aamrepro/study/analysis.py
      - aamrepro/study/evaluate.py
      - aamrepro/study/paper.py
      - aamrepro/study/pipeline.py
      - aamrepro/study/plots.py
      - aamrepro/workspace.py
      - data/eval/dqn
      - data/analysis/pareto.csv
    params:
      - analysis.duration_bins
    outs:
      - data/analysis/action_shares.csv
      - data/analysis/action_shares.md
      - data/analysis/risk_reduction.csv
      - data/analysis/risk_reduction.md
      - data/analysis/duration_bins.csv
      - data/analysis/duration_bins.md
      - figures/F4_action_shares.png
      - figures/F4_action_shares.pdf
      - figures/F8_los_duration.png
      - figures/F8_los_duration.pdf
      - notebooks/executed/06_actions_los.ipynb
    metrics:
      - data/metrics/actions_los.json
  encounter:
    desc: representative two-agent LOS encounter; F5, F6, F7
    cmd: >-
      bash scripts/run_notebook.sh notebooks/07_encounter.py notebooks/executed/07_encounter.ipynb
      -p params_file params.yaml -y "overrides: {}"
      -p eval_dir data/eval/dqn -p analysis_dir data/analysis -p figures_dir figures
      -p metrics_file data/metrics/encounter.json -p margin_s ${pipeline.encounter_margin_s}
    deps:
      - notebooks/07_encounter.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/config.py
      - aamrepro/files.py
      - aamrepro/sim/__init__.py
      - aamrepro/sim/actions.py
      - aamrepro/sim/core.py
      - aamrepro/sim/corridor.py
      - aamrepro/sim/draws.py
      - aamrepro/sim/dynamics.py
      - aamrepro/sim/power.py
      - aamrepro/sim/reward.py
      - aamrepro/sim/safety.py
      - aamrepro/sim/sensing.py
      - aamrepro/sim/traffic.py
      - aamrepro/study/__init__.py
      - aamrepro/study/analysis.py
      - aamrepro/study/evaluate.py
      - aamrepro/study/paper.py
      - aamrepro/study/pipeline.py
      - aamrepro/study/plots.py
      - aamrepro/workspace.py
      - data/eval/dqn
      - data/analysis/pareto.csv
    params:
      - env.safety.d_col_m
      - env.dynamics.dt_s
      - pipeline.encounter_margin_s
    outs:
      - data/analysis/encounter.csv
      - data/analysis/encounter.md
      - figures/F5_encounter_trajectories.png
      - figures/F5_encounter_trajectories.pdf
      - figures/F6_encounter_speeds.png
      - figures/F6_encounter_speeds.pdf
      - figures/F7_encounter_distance.png
      - figures/F7_encounter_distance.pdf
      - notebooks/executed/07_encounter.ipynb
    metrics:
      - data/metrics/encounter.json
  baselines:
    desc: maintain-only, random and geometric baselines, and the DQNs under ideal surveillance
    cmd: >-
      bash scripts/run_notebook.sh notebooks/08_baselines.py notebooks/executed/08_baselines.ipynb
      -p params_file params.yaml -y "overrides: {}"
      -p train_dir data/train -p eval_dir data/eval/dqn -p baselines_dir data/baselines
      -p analysis_dir data/analysis -p figures_dir figures -p metrics_file data/metrics/baselines.json
      -p baselines ${pipeline.baselines} -y "dqn_ideal: ${pipeline.dqn_ideal}"
    deps:
      - notebooks/08_baselines.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/config.py
      - aamrepro/files.py
      - aamrepro/learn/__init__.py
      - aamrepro/learn/dqn.py
      - aamrepro/learn/qnet.py
      - aamrepro/sim/__init__.py
      - aamrepro/sim/actions.py
      - aamrepro/sim/core.py
      - aamrepro/sim/corridor.py
      - aamrepro/sim/draws.py
      - aamrepro/sim/dynamics.py
      - aamrepro/sim/power.py
      - aamrepro/sim/reward.py
      - aamrepro/sim/safety.py
      - aamrepro/sim/sensing.py
      - aamrepro/sim/traffic.py
      - aamrepro/study/__init__.py
      - aamrepro/study/analysis.py
      - aamrepro/study/baselines.py
      - aamrepro/study/evaluate.py
      - aamrepro/study/paper.py
      - aamrepro/study/pipeline.py
      - aamrepro/study/plots.py
      - aamrepro/study/report.py
      - aamrepro/workspace.py
      - data/train
      - data/eval/dqn
    params:
      - env
      - evaluate
      - pipeline.baselines
      - pipeline.dqn_ideal
    outs:
      - data/baselines
      - data/analysis/policy_comparison.csv
      - data/analysis/policy_comparison.md
      - figures/X1_policy_comparison.png
      - figures/X1_policy_comparison.pdf
      - notebooks/executed/08_baselines.ipynb
    metrics:
      - data/metrics/baselines.json
  # ---- Ablation `no_landing` (docs/deviations.md D13): the landing actions 4, 5 are not allowed.
  # The same notebooks with `-p ablation no_landing` (the block pipeline.no_landing of
  # params.yaml laid over the config) and their own folders: data/train_no_landing,
  # data/eval_no_landing, data/analysis/no_landing, data/metrics/no_landing, figures/no_landing.
  # Only these stages (and the report) depend on pipeline.no_landing.
  train_no_landing:
    desc: "ablation no_landing: two-policy DQN training without the landing actions"
    cmd: >-
      bash scripts/run_notebook.sh notebooks/02_train.py notebooks/executed/no_landing/02_train.ipynb
      -p params_file params.yaml -y "overrides: {}" -p ablation no_landing
      -p out_dir data/train_no_landing -p run_training True -p draw False -p resume True
      -p progress True --log-output
    deps:
      - notebooks/02_train.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/config.py
      - aamrepro/files.py
      - aamrepro/learn/dqn.py
      - aamrepro/learn/qnet.py
      - aamrepro/learn/train.py
      - aamrepro/sim/__init__.py
      - aamrepro/sim/actions.py
      - aamrepro/sim/core.py
      - aamrepro/sim/corridor.py
      - aamrepro/sim/draws.py
      - aamrepro/sim/dynamics.py
      - aamrepro/sim/power.py
      - aamrepro/sim/reward.py
      - aamrepro/sim/safety.py
      - aamrepro/sim/sensing.py
      - aamrepro/sim/traffic.py
      - aamrepro/study/__init__.py
      - aamrepro/study/analysis.py
      - aamrepro/study/paper.py
      - aamrepro/study/pipeline.py
      - aamrepro/workspace.py
    params:
      - env
      - dqn
      - train
      - pipeline.no_landing
    outs:
      - data/train_no_landing:
          persist: true
      - notebooks/executed/no_landing/02_train.ipynb
  training_curve_no_landing:
    desc: "ablation no_landing: F9 training reward, T2, T3"
    cmd: >-
      bash scripts/run_notebook.sh notebooks/02_train.py notebooks/executed/no_landing/02_train_curve.ipynb
      -p params_file params.yaml -y "overrides: {}" -p ablation no_landing
      -p out_dir data/train_no_landing -p run_training False -p draw True
      -p figures_dir figures/no_landing -p metrics_file data/metrics/no_landing/train.json
      -p plots_file data/plots/no_landing/training_reward.csv
    deps:
      - notebooks/02_train.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/config.py
      - aamrepro/files.py
      - aamrepro/learn/dqn.py
      - aamrepro/learn/qnet.py
      - aamrepro/learn/train.py
      - aamrepro/sim/__init__.py
      - aamrepro/sim/actions.py
      - aamrepro/sim/core.py
      - aamrepro/sim/corridor.py
      - aamrepro/sim/draws.py
      - aamrepro/sim/dynamics.py
      - aamrepro/sim/power.py
      - aamrepro/sim/reward.py
      - aamrepro/sim/safety.py
      - aamrepro/sim/sensing.py
      - aamrepro/sim/traffic.py
      - aamrepro/study/__init__.py
      - aamrepro/study/analysis.py
      - aamrepro/study/paper.py
      - aamrepro/study/pipeline.py
      - aamrepro/study/plots.py
      - aamrepro/workspace.py
      - data/train_no_landing
    params:
      - dqn
      - train
      - env.horizon
      - env.sensing
      - pipeline.no_landing
    outs:
      - figures/no_landing/F9_training_reward.png
      - figures/no_landing/F9_training_reward.pdf
      - figures/no_landing/T2_dqn_architecture.csv
      - figures/no_landing/T2_dqn_architecture.md
      - figures/no_landing/T3_hyperparameters.csv
      - figures/no_landing/T3_hyperparameters.md
      - notebooks/executed/no_landing/02_train_curve.ipynb
      - data/plots/no_landing/training_reward.csv
    metrics:
      - data/metrics/no_landing/train.json
  evaluate_no_landing:
    desc: "ablation no_landing: the testing grid with its frozen greedy policies; F2, T4"
    cmd: >-
      bash scripts/run_notebook.sh notebooks/03_evaluate_grid.py notebooks/executed/no_landing/03_evaluate_grid.ipynb
      -p params_file params.yaml -y "overrides: {}" -p ablation no_landing
      -p train_dir data/train_no_landing -p eval_dir data/eval_no_landing
      -p figures_dir figures/no_landing -p metrics_file data/metrics/no_landing/evaluate.json
      -p policy dqn -p policy_name dqn_no_landing -p surveillance ${pipeline.surveillance}
    deps:
      - notebooks/03_evaluate_grid.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/config.py
      - aamrepro/files.py
      - aamrepro/learn/__init__.py
      - aamrepro/learn/dqn.py
      - aamrepro/learn/qnet.py
      - aamrepro/sim/__init__.py
      - aamrepro/sim/actions.py
      - aamrepro/sim/core.py
      - aamrepro/sim/corridor.py
      - aamrepro/sim/draws.py
      - aamrepro/sim/dynamics.py
      - aamrepro/sim/power.py
      - aamrepro/sim/reward.py
      - aamrepro/sim/safety.py
      - aamrepro/sim/sensing.py
      - aamrepro/sim/traffic.py
      - aamrepro/study/__init__.py
      - aamrepro/study/analysis.py
      - aamrepro/study/baselines.py
      - aamrepro/study/evaluate.py
      - aamrepro/study/paper.py
      - aamrepro/study/pipeline.py
      - aamrepro/study/plots.py
      - aamrepro/workspace.py
      - data/train_no_landing
    params:
      - env
      - evaluate
      - analysis.collision_weight
      - pipeline.surveillance
      - pipeline.no_landing
    outs:
      - data/eval_no_landing
      - figures/no_landing/F2_los_grid.png
      - figures/no_landing/F2_los_grid.pdf
      - figures/no_landing/T4_scenario_grid.csv
      - figures/no_landing/T4_scenario_grid.md
      - notebooks/executed/no_landing/03_evaluate_grid.ipynb
    metrics:
      - data/metrics/no_landing/evaluate.json
  pareto_no_landing:
    desc: "ablation no_landing: Pareto scores and front; F3"
    cmd: >-
      bash scripts/run_notebook.sh notebooks/04_pareto.py notebooks/executed/no_landing/04_pareto.ipynb
      -p params_file params.yaml -y "overrides: {}" -p ablation no_landing
      -p eval_dir data/eval_no_landing -p analysis_dir data/analysis/no_landing
      -p figures_dir figures/no_landing -p metrics_file data/metrics/no_landing/pareto.json
    deps:
      - notebooks/04_pareto.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/config.py
      - aamrepro/files.py
      - aamrepro/sim/__init__.py
      - aamrepro/sim/actions.py
      - aamrepro/sim/core.py
      - aamrepro/sim/corridor.py
      - aamrepro/sim/draws.py
      - aamrepro/sim/dynamics.py
      - aamrepro/sim/power.py
      - aamrepro/sim/reward.py
      - aamrepro/sim/safety.py
      - aamrepro/sim/sensing.py
      - aamrepro/sim/traffic.py
      - aamrepro/study/__init__.py
      - aamrepro/study/analysis.py
      - aamrepro/study/evaluate.py
      - aamrepro/study/paper.py
      - aamrepro/study/pipeline.py
      - aamrepro/study/plots.py
      - aamrepro/workspace.py
      - data/eval_no_landing
    params:
      - analysis.collision_weight
      - pipeline.no_landing
    outs:
      - data/analysis/no_landing/pareto.csv
      - data/analysis/no_landing/pareto.md
      - figures/no_landing/F3_pareto.png
      - figures/no_landing/F3_pareto.pdf
      - notebooks/executed/no_landing/04_pareto.ipynb
    metrics:
      - data/metrics/no_landing/pareto.json
  stability_no_landing:
    desc: "ablation no_landing: testing-reward stability of its Pareto configurations; F10, T5"
    cmd: >-
      bash scripts/run_notebook.sh notebooks/05_stability.py notebooks/executed/no_landing/05_stability.ipynb
      -p params_file params.yaml -y "overrides: {}" -p ablation no_landing
      -p eval_dir data/eval_no_landing -p analysis_dir data/analysis/no_landing
      -p figures_dir figures/no_landing -p metrics_file data/metrics/no_landing/stability.json
      -p plots_file data/plots/no_landing/test_rewards.csv
    deps:
      - notebooks/05_stability.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/config.py
      - aamrepro/files.py
      - aamrepro/sim/__init__.py
      - aamrepro/sim/actions.py
      - aamrepro/sim/core.py
      - aamrepro/sim/corridor.py
      - aamrepro/sim/draws.py
      - aamrepro/sim/dynamics.py
      - aamrepro/sim/power.py
      - aamrepro/sim/reward.py
      - aamrepro/sim/safety.py
      - aamrepro/sim/sensing.py
      - aamrepro/sim/traffic.py
      - aamrepro/study/__init__.py
      - aamrepro/study/analysis.py
      - aamrepro/study/evaluate.py
      - aamrepro/study/paper.py
      - aamrepro/study/pipeline.py
      - aamrepro/study/plots.py
      - aamrepro/workspace.py
      - data/eval_no_landing
      - data/analysis/no_landing/pareto.csv
    params:
      - analysis.cv_threshold
      - analysis.test_ma_window
      - pipeline.no_landing
    outs:
      - data/analysis/no_landing/stability.csv
      - data/analysis/no_landing/stability.md
      - figures/no_landing/T5_stability.csv
      - figures/no_landing/T5_stability.md
      - figures/no_landing/F10_test_reward.png
      - figures/no_landing/F10_test_reward.pdf
      - notebooks/executed/no_landing/05_stability.ipynb
      - data/plots/no_landing/test_rewards.csv
    metrics:
      - data/metrics/no_landing/stability.json
  actions_los_no_landing:
    desc: "ablation no_landing: action shares SAFE vs LOS, risk reduction, LOS durations; F4, F8"
    cmd: >-
      bash scripts/run_notebook.sh notebooks/06_actions_los.py notebooks/executed/no_landing/06_actions_los.ipynb
      -p params_file params.yaml -y "overrides: {}" -p ablation no_landing
      -p eval_dir data/eval_no_landing -p analysis_dir data/analysis/no_landing
      -p figures_dir figures/no_landing -p metrics_file data/metrics/no_landing/actions_los.json
    deps:
      - notebooks/06_actions_los.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/config.py
      - aamrepro/files.py
      - aamrepro/sim/__init__.py
      - aamrepro/sim/actions.py
      - aamrepro/sim/core.py
      - aamrepro/sim/corridor.py
      - aamrepro/sim/draws.py
      - aamrepro/sim/dynamics.py
      - aamrepro/sim/power.py
      - aamrepro/sim/reward.py
      - aamrepro/sim/safety.py
      - aamrepro/sim/sensing.py
      - aamrepro/sim/traffic.py
      - aamrepro/study/__init__.py
      - aamrepro/study/analysis.py
      - aamrepro/study/evaluate.py
      - aamrepro/study/paper.py
      - aamrepro/study/pipeline.py
      - aamrepro/study/plots.py
      - aamrepro/workspace.py
      - data/eval_no_landing
      - data/analysis/no_landing/pareto.csv
    params:
      - analysis.duration_bins
      - pipeline.no_landing
    outs:
      - data/analysis/no_landing/action_shares.csv
      - data/analysis/no_landing/action_shares.md
      - data/analysis/no_landing/risk_reduction.csv
      - data/analysis/no_landing/risk_reduction.md
      - data/analysis/no_landing/duration_bins.csv
      - data/analysis/no_landing/duration_bins.md
      - figures/no_landing/F4_action_shares.png
      - figures/no_landing/F4_action_shares.pdf
      - figures/no_landing/F8_los_duration.png
      - figures/no_landing/F8_los_duration.pdf
      - notebooks/executed/no_landing/06_actions_los.ipynb
    metrics:
      - data/metrics/no_landing/actions_los.json
  encounter_no_landing:
    desc: "ablation no_landing: representative two-agent LOS encounter; F5, F6, F7"
    cmd: >-
      bash scripts/run_notebook.sh notebooks/07_encounter.py notebooks/executed/no_landing/07_encounter.ipynb
      -p params_file params.yaml -y "overrides: {}" -p ablation no_landing
      -p eval_dir data/eval_no_landing -p analysis_dir data/analysis/no_landing
      -p figures_dir figures/no_landing -p metrics_file data/metrics/no_landing/encounter.json
      -p margin_s ${pipeline.encounter_margin_s}
    deps:
      - notebooks/07_encounter.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/config.py
      - aamrepro/files.py
      - aamrepro/sim/__init__.py
      - aamrepro/sim/actions.py
      - aamrepro/sim/core.py
      - aamrepro/sim/corridor.py
      - aamrepro/sim/draws.py
      - aamrepro/sim/dynamics.py
      - aamrepro/sim/power.py
      - aamrepro/sim/reward.py
      - aamrepro/sim/safety.py
      - aamrepro/sim/sensing.py
      - aamrepro/sim/traffic.py
      - aamrepro/study/__init__.py
      - aamrepro/study/analysis.py
      - aamrepro/study/evaluate.py
      - aamrepro/study/paper.py
      - aamrepro/study/pipeline.py
      - aamrepro/study/plots.py
      - aamrepro/workspace.py
      - data/eval_no_landing
      - data/analysis/no_landing/pareto.csv
    params:
      - env.safety.d_col_m
      - env.dynamics.dt_s
      - pipeline.encounter_margin_s
      - pipeline.no_landing
    outs:
      - data/analysis/no_landing/encounter.csv
      - data/analysis/no_landing/encounter.md
      - figures/no_landing/F5_encounter_trajectories.png
      - figures/no_landing/F5_encounter_trajectories.pdf
      - figures/no_landing/F6_encounter_speeds.png
      - figures/no_landing/F6_encounter_speeds.pdf
      - figures/no_landing/F7_encounter_distance.png
      - figures/no_landing/F7_encounter_distance.pdf
      - notebooks/executed/no_landing/07_encounter.ipynb
    metrics:
      - data/metrics/no_landing/encounter.json
  report:
    desc: "docs/replication_report.md (+ .json): claims C1-C12 with computed verdicts, primary run and no_landing ablation"
    cmd: >-
      bash scripts/run_notebook.sh notebooks/09_report.py notebooks/executed/09_report.ipynb
      -p params_file params.yaml -y "overrides: {}"
      -p train_dir data/train -p eval_dir data/eval/dqn -p baselines_dir data/baselines
      -p report_md docs/replication_report.md
      -p report_json docs/replication_report.json -p metrics_file data/metrics/report.json
      -p deviations_file docs/deviations.md
      -y "ablations: {no_landing: {train_dir: data/train_no_landing, eval_dir: data/eval_no_landing}}"
    deps:
      - notebooks/09_report.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/config.py
      - aamrepro/files.py
      - aamrepro/sim/__init__.py
      - aamrepro/sim/actions.py
      - aamrepro/sim/core.py
      - aamrepro/sim/corridor.py
      - aamrepro/sim/draws.py
      - aamrepro/sim/dynamics.py
      - aamrepro/sim/power.py
      - aamrepro/sim/reward.py
      - aamrepro/sim/safety.py
      - aamrepro/sim/sensing.py
      - aamrepro/sim/traffic.py
      - aamrepro/study/__init__.py
      - aamrepro/study/analysis.py
      - aamrepro/study/evaluate.py
      - aamrepro/study/paper.py
      - aamrepro/study/pipeline.py
      - aamrepro/study/plots.py
      - aamrepro/study/report.py
      - aamrepro/workspace.py
      - docs/deviations.md
      - data/train
      - data/eval/dqn
      - data/baselines
      - data/train_no_landing
      - data/eval_no_landing
    params:
      - analysis
      - env
      - train
      - pipeline.no_landing
    outs:
      - docs/replication_report.md:
          cache: false
      - docs/replication_report.json:
          cache: false
      - notebooks/executed/09_report.ipynb
    metrics:
      - data/metrics/report.json

# `dvc plots show` renders these (data series and the figures themselves).
plots:
  - data/plots/training_reward.csv:
      x: episode
      y: [reward, moving_average]
      title: F9 Training reward (sum over agents and steps)
      x_label: episode
      y_label: reward
  - data/plots/test_rewards.csv:
      x: episode
      y: reward
      template: linear
      title: F10 Testing reward of the Pareto configurations
      x_label: test episode
      y_label: episode reward
  - data/analysis/pareto.csv:
      x: safety
      y: capacity
      template: scatter
      title: F3 Pareto, safety vs capacity score
      x_label: safety score
      y_label: capacity score
  - figures/F1_corridor.png
  - figures/F2_los_grid.png
  - figures/F3_pareto.png
  - figures/F4_action_shares.png
  - figures/F5_encounter_trajectories.png
  - figures/F6_encounter_speeds.png
  - figures/F7_encounter_distance.png
  - figures/F8_los_duration.png
  - figures/F9_training_reward.png
  - figures/F10_test_reward.png
  - figures/X1_policy_comparison.png
  # the no_landing ablation
  - data/plots/no_landing/training_reward.csv:
      x: episode
      y: [reward, moving_average]
      title: F9 Training reward, ablation no_landing
      x_label: episode
      y_label: reward
  - data/plots/no_landing/test_rewards.csv:
      x: episode
      y: reward
      template: linear
      title: F10 Testing reward of the Pareto configurations, ablation no_landing
      x_label: test episode
      y_label: episode reward
  - figures/no_landing/F2_los_grid.png
  - figures/no_landing/F3_pareto.png
  - figures/no_landing/F4_action_shares.png
  - figures/no_landing/F5_encounter_trajectories.png
  - figures/no_landing/F6_encounter_speeds.png
  - figures/no_landing/F7_encounter_distance.png
  - figures/no_landing/F8_los_duration.png
  - figures/no_landing/F9_training_reward.png
  - figures/no_landing/F10_test_reward.png
