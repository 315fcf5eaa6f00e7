# The pipeline that regenerates every figure and table of the paper (model §15), per study
# (model §18). Each stage converts its notebook (jupytext percent .py) to .ipynb and executes it
# with papermill through scripts/run_notebook.sh; parameters come from params.yaml (config
# sections, `studies:`, `pipeline:`); executed notebooks are stage outputs in notebooks/executed/.
# A stage passes a notebook only params_file, overrides and (per study) `-p study <name>`: the
# notebook derives every folder from the study (aamrepro.orchestration.prologue.open_notebook, names by
# aamrepro.orchestration.layout), and tests/test_pipeline.py checks that they are the outs below.
#   dvc repro                  # everything that is out of date
#   dvc repro -s pareto@primary   # one stage of one study
#   dvc metrics show / dvc plots show
# `train` trains every run of every study on Ray into data/runs/<run key>/ (keyed by config and
# seed). The stages with `foreach: ${studies}` run once per study (`<stage>@<study>`) into
# data/<study>/, figures/<study>/, notebooks/executed/<study>/: a new study is a params block.
# The analysis figures of a study use its first seed; the report uses every seed.
# Module deps: aamrepro/sim and aamrepro/learn as directories, the study modules one by one
# (scripts/sync_dvc_deps.py keeps them in step with the notebooks' imports).

stages:
  corridor:
    desc: "F1 corridor architecture (3-D, world v2) and T1 action space"
    cmd: >-
      bash scripts/run_notebook.sh notebooks/01_corridor.py notebooks/executed/01_corridor.ipynb
      -p params_file params.yaml -y "overrides: {}"
    deps:
      - notebooks/01_corridor.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/analysis/__init__.py
      - aamrepro/analysis/metrics.py
      - aamrepro/analysis/paper.py
      - aamrepro/config.py
      - aamrepro/convergence.py
      - aamrepro/files.py
      - aamrepro/numerics.py
      - aamrepro/orchestration/__init__.py
      - aamrepro/orchestration/layout.py
      - aamrepro/orchestration/prologue.py
      - aamrepro/orchestration/studies.py
      - aamrepro/params.py
      - aamrepro/presentation/__init__.py
      - aamrepro/presentation/plots.py
      - aamrepro/sim
      - aamrepro/workspace.py
    params:
      - env
      - pipeline.corridor_sample_n_agents
      - pipeline.corridor_sample_seed
    outs:
      - figures/F1_corridor.png:
          cache: false
      - figures/F1_corridor.pdf:
          cache: false
      - figures/T1_action_space.csv:
          cache: false
      - figures/T1_action_space.md:
          cache: false
      - notebooks/executed/01_corridor.ipynb
  train:
    desc: "every training run of every study (model §12, §18) as tasks on Ray, keyed by config and seed"
    cmd: >-
      bash scripts/run_notebook.sh notebooks/02_train.py notebooks/executed/02_train.ipynb
      -p params_file params.yaml -y "overrides: {}"
      -p sweep True -p progress True
      --log-output
    deps:
      - notebooks/02_train.py
      - scripts/run_notebook.sh
      - aamrepro/__init__.py
      - aamrepro/analysis/__init__.py
      - aamrepro/analysis/metrics.py
      - aamrepro/analysis/paper.py
      - aamrepro/config.py
      - aamrepro/convergence.py
      - aamrepro/files.py
      - aamrepro/learn
      - aamrepro/numerics.py
      - aamrepro/orchestration/__init__.py
      - aamrepro/orchestration/layout.py
      - aamrepro/orchestration/prologue.py
      - aamrepro/orchestration/reaper.py
      - aamrepro/orchestration/runner.py
      - aamrepro/orchestration/studies.py
      - aamrepro/params.py
      - aamrepro/presentation/__init__.py
      - aamrepro/sim
      - aamrepro/workspace.py
    params:
      - env
      - dqn
      - train
      - studies
    outs:
      - data/runs:
          persist: true
      - notebooks/executed/02_train.ipynb
  policies:
    # the primary study's trained policies out of the run store, committed with git so that a
    # clone can load them without training (make demo; docs/demo.md)
    cmd: bash scripts/run_python.sh scripts/publish_policies.py --params params.yaml --study primary --dest policies/primary
    deps:
      - scripts/publish_policies.py
      - scripts/run_python.sh
      - aamrepro/numerics.py
      - data/runs
    params:
      - studies.primary
    outs:
      - policies/primary:
          cache: false
  world:
    foreach: ${studies}
    do:
      desc: "world audit without learning (maintain, geometric): why the policies do what they do"
      cmd: >-
        bash scripts/run_notebook.sh notebooks/00_world.py notebooks/executed/${key}/00_world.ipynb
        -p params_file params.yaml -y "overrides: {}"
        -p study ${key}
      deps:
        - notebooks/00_world.py
        - scripts/run_notebook.sh
        - aamrepro/__init__.py
        - aamrepro/analysis/__init__.py
        - aamrepro/analysis/metrics.py
        - aamrepro/analysis/paper.py
        - aamrepro/config.py
        - aamrepro/convergence.py
        - aamrepro/evaluation/__init__.py
        - aamrepro/evaluation/audit.py
        - aamrepro/evaluation/baselines.py
        - aamrepro/evaluation/detection.py
        - aamrepro/evaluation/factory.py
        - aamrepro/evaluation/grid.py
        - aamrepro/evaluation/mvp.py
        - aamrepro/evaluation/provenance.py
        - aamrepro/evaluation/registry.py
        - aamrepro/evaluation/resolvers.py
        - aamrepro/evaluation/tables.py
        - aamrepro/evaluation/trained.py
        - aamrepro/evaluation/vo.py
        - aamrepro/files.py
        - aamrepro/learn
        - aamrepro/numerics.py
        - aamrepro/orchestration/__init__.py
        - aamrepro/orchestration/layout.py
        - aamrepro/orchestration/prologue.py
        - aamrepro/orchestration/studies.py
        - aamrepro/params.py
        - aamrepro/presentation/__init__.py
        - aamrepro/presentation/plots.py
        - aamrepro/sim
        - aamrepro/workspace.py
      params:
        - env
        - evaluate
        - studies.${key}
      outs:
        - data/${key}/world
        - figures/${key}/X0_world_audit.png:
            cache: false
        - figures/${key}/X0_world_audit.pdf:
            cache: false
        - notebooks/executed/${key}/00_world.ipynb
        - data/${key}/metrics/world.json
  training_curve:
    foreach: ${studies}
    do:
      desc: "F9 training reward with its moving average, T2, T3"
      cmd: >-
        bash scripts/run_notebook.sh notebooks/02_train.py notebooks/executed/${key}/02_train_curve.ipynb
        -p params_file params.yaml -y "overrides: {}"
        -p study ${key}
      deps:
        - notebooks/02_train.py
        - scripts/run_notebook.sh
        - aamrepro/__init__.py
        - aamrepro/analysis/__init__.py
        - aamrepro/analysis/metrics.py
        - aamrepro/analysis/paper.py
        - aamrepro/config.py
        - aamrepro/convergence.py
        - aamrepro/files.py
        - aamrepro/learn
        - aamrepro/numerics.py
        - aamrepro/orchestration/__init__.py
        - aamrepro/orchestration/layout.py
        - aamrepro/orchestration/prologue.py
        - aamrepro/orchestration/reaper.py
        - aamrepro/orchestration/runner.py
        - aamrepro/orchestration/studies.py
        - aamrepro/params.py
        - aamrepro/presentation/__init__.py
        - aamrepro/presentation/plots.py
        - aamrepro/sim
        - aamrepro/workspace.py
        - data/runs
      params:
        - env
        - dqn
        - train
        - studies.${key}
      outs:
        - figures/${key}/F9_training_reward.png:
            cache: false
        - figures/${key}/F9_training_reward.pdf:
            cache: false
        - figures/${key}/T2_dqn_architecture.csv:
            cache: false
        - figures/${key}/T2_dqn_architecture.md:
            cache: false
        - figures/${key}/T3_hyperparameters.csv:
            cache: false
        - figures/${key}/T3_hyperparameters.md:
            cache: false
        - notebooks/executed/${key}/02_train_curve.ipynb
        - data/${key}/plots/training_reward.csv
        - data/${key}/metrics/train.json
  evaluate:
    foreach: ${studies}
    do:
      desc: "the 90-scenario grid (model §13): every seed's DQN (paper, ideal surveillance), shielded DQN and the baselines; F2, T4"
      cmd: >-
        bash scripts/run_notebook.sh notebooks/03_evaluate_grid.py notebooks/executed/${key}/03_evaluate_grid.ipynb
        -p params_file params.yaml -y "overrides: {}"
        -p study ${key}
      deps:
        - notebooks/03_evaluate_grid.py
        - scripts/run_notebook.sh
        - aamrepro/__init__.py
        - aamrepro/analysis/__init__.py
        - aamrepro/analysis/metrics.py
        - aamrepro/analysis/paper.py
        - aamrepro/config.py
        - aamrepro/convergence.py
        - aamrepro/evaluation/baselines.py
        - aamrepro/evaluation/detection.py
        - aamrepro/evaluation/evaluate.py
        - aamrepro/evaluation/factory.py
        - aamrepro/evaluation/grid.py
        - aamrepro/evaluation/mvp.py
        - aamrepro/evaluation/pool.py
        - aamrepro/evaluation/provenance.py
        - aamrepro/evaluation/registry.py
        - aamrepro/evaluation/resolvers.py
        - aamrepro/evaluation/scenario.py
        - aamrepro/evaluation/tables.py
        - aamrepro/evaluation/trained.py
        - aamrepro/evaluation/vo.py
        - aamrepro/files.py
        - aamrepro/learn
        - aamrepro/numerics.py
        - aamrepro/orchestration/__init__.py
        - aamrepro/orchestration/layout.py
        - aamrepro/orchestration/prologue.py
        - aamrepro/orchestration/reaper.py
        - aamrepro/orchestration/runner.py
        - aamrepro/orchestration/studies.py
        - aamrepro/orchestration/study_eval.py
        - aamrepro/params.py
        - aamrepro/presentation/__init__.py
        - aamrepro/presentation/plots.py
        - aamrepro/sim
        - aamrepro/workspace.py
        - data/runs
      params:
        - env
        - evaluate
        - analysis.collision_weight
        - pipeline.baselines
        - pipeline.dqn_ideal
        - pipeline.shielded
        - pipeline.shield_detector
        - studies.${key}
      outs:
        - data/${key}/eval
        - figures/${key}/F2_los_grid.png:
            cache: false
        - figures/${key}/F2_los_grid.pdf:
            cache: false
        - figures/${key}/T4_scenario_grid.csv:
            cache: false
        - figures/${key}/T4_scenario_grid.md:
            cache: false
        - notebooks/executed/${key}/03_evaluate_grid.ipynb
        - data/${key}/metrics/evaluate.json
  pareto:
    foreach: ${studies}
    do:
      desc: "F3 Pareto analysis (first seed)"
      cmd: >-
        bash scripts/run_notebook.sh notebooks/04_pareto.py notebooks/executed/${key}/04_pareto.ipynb
        -p params_file params.yaml -y "overrides: {}"
        -p study ${key}
      deps:
        - notebooks/04_pareto.py
        - scripts/run_notebook.sh
        - aamrepro/__init__.py
        - aamrepro/analysis/__init__.py
        - aamrepro/analysis/metrics.py
        - aamrepro/analysis/paper.py
        - aamrepro/config.py
        - aamrepro/convergence.py
        - aamrepro/evaluation/tables.py
        - aamrepro/files.py
        - aamrepro/numerics.py
        - aamrepro/orchestration/__init__.py
        - aamrepro/orchestration/layout.py
        - aamrepro/orchestration/prologue.py
        - aamrepro/orchestration/studies.py
        - aamrepro/params.py
        - aamrepro/presentation/__init__.py
        - aamrepro/presentation/plots.py
        - aamrepro/sim
        - aamrepro/workspace.py
        - data/${key}/eval
      params:
        - analysis.collision_weight
        - studies.${key}
      outs:
        - data/${key}/analysis/pareto.csv
        - data/${key}/analysis/pareto.md
        - figures/${key}/F3_pareto.png:
            cache: false
        - figures/${key}/F3_pareto.pdf:
            cache: false
        - notebooks/executed/${key}/04_pareto.ipynb
        - data/${key}/metrics/pareto.json
  stability:
    foreach: ${studies}
    do:
      desc: "T5 stability CVs and F10 testing reward (first seed)"
      cmd: >-
        bash scripts/run_notebook.sh notebooks/05_stability.py notebooks/executed/${key}/05_stability.ipynb
        -p params_file params.yaml -y "overrides: {}"
        -p study ${key}
      deps:
        - notebooks/05_stability.py
        - scripts/run_notebook.sh
        - aamrepro/__init__.py
        - aamrepro/analysis/__init__.py
        - aamrepro/analysis/metrics.py
        - aamrepro/analysis/paper.py
        - aamrepro/config.py
        - aamrepro/convergence.py
        - aamrepro/evaluation/tables.py
        - aamrepro/files.py
        - aamrepro/numerics.py
        - aamrepro/orchestration/__init__.py
        - aamrepro/orchestration/layout.py
        - aamrepro/orchestration/prologue.py
        - aamrepro/orchestration/studies.py
        - aamrepro/params.py
        - aamrepro/presentation/__init__.py
        - aamrepro/presentation/plots.py
        - aamrepro/sim
        - aamrepro/workspace.py
        - data/${key}/eval
        - data/${key}/analysis/pareto.csv
      params:
        - analysis.cv_threshold
        - analysis.test_ma_window
        - studies.${key}
      outs:
        - data/${key}/analysis/stability.csv
        - data/${key}/analysis/stability.md
        - figures/${key}/T5_stability.csv:
            cache: false
        - figures/${key}/T5_stability.md:
            cache: false
        - figures/${key}/F10_test_reward.png:
            cache: false
        - figures/${key}/F10_test_reward.pdf:
            cache: false
        - notebooks/executed/${key}/05_stability.ipynb
        - data/${key}/plots/test_rewards.csv
        - data/${key}/metrics/stability.json
  actions_los:
    foreach: ${studies}
    do:
      desc: "F4 action shares SAFE vs LOS, F8 LOS durations (first seed)"
      cmd: >-
        bash scripts/run_notebook.sh notebooks/06_actions_los.py notebooks/executed/${key}/06_actions_los.ipynb
        -p params_file params.yaml -y "overrides: {}"
        -p study ${key}
      deps:
        - notebooks/06_actions_los.py
        - scripts/run_notebook.sh
        - aamrepro/__init__.py
        - aamrepro/analysis/__init__.py
        - aamrepro/analysis/metrics.py
        - aamrepro/analysis/paper.py
        - aamrepro/config.py
        - aamrepro/convergence.py
        - aamrepro/evaluation/tables.py
        - aamrepro/files.py
        - aamrepro/numerics.py
        - aamrepro/orchestration/__init__.py
        - aamrepro/orchestration/layout.py
        - aamrepro/orchestration/prologue.py
        - aamrepro/orchestration/studies.py
        - aamrepro/params.py
        - aamrepro/presentation/__init__.py
        - aamrepro/presentation/plots.py
        - aamrepro/sim
        - aamrepro/workspace.py
        - data/${key}/eval
        - data/${key}/analysis/pareto.csv
      params:
        - analysis.duration_bins
        - studies.${key}
      outs:
        - data/${key}/analysis/action_shares.csv
        - data/${key}/analysis/action_shares.md
        - data/${key}/analysis/risk_reduction.csv
        - data/${key}/analysis/risk_reduction.md
        - data/${key}/analysis/duration_bins.csv
        - data/${key}/analysis/duration_bins.md
        - figures/${key}/F4_action_shares.png:
            cache: false
        - figures/${key}/F4_action_shares.pdf:
            cache: false
        - figures/${key}/F8_los_duration.png:
            cache: false
        - figures/${key}/F8_los_duration.pdf:
            cache: false
        - notebooks/executed/${key}/06_actions_los.ipynb
        - data/${key}/metrics/actions_los.json
  encounter:
    foreach: ${studies}
    do:
      desc: "F5-F7 a representative two-agent LOS encounter (first seed)"
      cmd: >-
        bash scripts/run_notebook.sh notebooks/07_encounter.py notebooks/executed/${key}/07_encounter.ipynb
        -p params_file params.yaml -y "overrides: {}"
        -p study ${key}
      deps:
        - notebooks/07_encounter.py
        - scripts/run_notebook.sh
        - aamrepro/__init__.py
        - aamrepro/analysis/__init__.py
        - aamrepro/analysis/metrics.py
        - aamrepro/analysis/paper.py
        - aamrepro/config.py
        - aamrepro/convergence.py
        - aamrepro/evaluation/tables.py
        - aamrepro/files.py
        - aamrepro/numerics.py
        - aamrepro/orchestration/__init__.py
        - aamrepro/orchestration/layout.py
        - aamrepro/orchestration/prologue.py
        - aamrepro/orchestration/studies.py
        - aamrepro/params.py
        - aamrepro/presentation/__init__.py
        - aamrepro/presentation/plots.py
        - aamrepro/sim
        - aamrepro/workspace.py
        - data/${key}/eval
        - data/${key}/analysis/pareto.csv
      params:
        - env.safety.d_col_m
        - env.dynamics.dt_s
        - pipeline.encounter_margin_s
        - studies.${key}
      outs:
        - data/${key}/analysis/encounter.csv
        - data/${key}/analysis/encounter.md
        - figures/${key}/F5_encounter_trajectories.png:
            cache: false
        - figures/${key}/F5_encounter_trajectories.pdf:
            cache: false
        - figures/${key}/F6_encounter_speeds.png:
            cache: false
        - figures/${key}/F6_encounter_speeds.pdf:
            cache: false
        - figures/${key}/F7_encounter_distance.png:
            cache: false
        - figures/${key}/F7_encounter_distance.pdf:
            cache: false
        - notebooks/executed/${key}/07_encounter.ipynb
        - data/${key}/metrics/encounter.json
  baselines:
    foreach: ${studies}
    do:
      desc: "every seed's DQN against maintain, random and geometric, and under ideal surveillance"
      cmd: >-
        bash scripts/run_notebook.sh notebooks/08_baselines.py notebooks/executed/${key}/08_baselines.ipynb
        -p params_file params.yaml -y "overrides: {}"
        -p study ${key}
      deps:
        - notebooks/08_baselines.py
        - scripts/run_notebook.sh
        - aamrepro/__init__.py
        - aamrepro/analysis/__init__.py
        - aamrepro/analysis/metrics.py
        - aamrepro/analysis/paper.py
        - aamrepro/config.py
        - aamrepro/convergence.py
        - aamrepro/evaluation/tables.py
        - aamrepro/files.py
        - aamrepro/numerics.py
        - aamrepro/orchestration/__init__.py
        - aamrepro/orchestration/layout.py
        - aamrepro/orchestration/prologue.py
        - aamrepro/orchestration/studies.py
        - aamrepro/params.py
        - aamrepro/presentation/__init__.py
        - aamrepro/presentation/plots.py
        - aamrepro/sim
        - aamrepro/workspace.py
        - data/${key}/eval
      params:
        - studies.${key}
      outs:
        - data/${key}/analysis/policy_comparison.csv
        - data/${key}/analysis/policy_comparison.md
        - figures/${key}/X1_policy_comparison.png:
            cache: false
        - figures/${key}/X1_policy_comparison.pdf:
            cache: false
        - notebooks/executed/${key}/08_baselines.ipynb
        - data/${key}/metrics/baselines.json
  degradation:
    foreach: ${studies}
    do:
      desc: "X2 every seed's DQN and every baseline along the surveillance-degradation axis (D88, D106; evaluation only)"
      cmd: >-
        bash scripts/run_notebook.sh notebooks/10_degradation.py notebooks/executed/${key}/10_degradation.ipynb
        -p params_file params.yaml -y "overrides: {}"
        -p study ${key}
      deps:
        - notebooks/10_degradation.py
        - scripts/run_notebook.sh
        - aamrepro/__init__.py
        - aamrepro/analysis/__init__.py
        - aamrepro/analysis/metrics.py
        - aamrepro/analysis/paper.py
        - aamrepro/analysis/stats.py
        - aamrepro/config.py
        - aamrepro/convergence.py
        - aamrepro/evaluation/baselines.py
        - aamrepro/evaluation/degradation.py
        - aamrepro/evaluation/detection.py
        - aamrepro/evaluation/evaluate.py
        - aamrepro/evaluation/factory.py
        - aamrepro/evaluation/grid.py
        - aamrepro/evaluation/mvp.py
        - aamrepro/evaluation/pool.py
        - aamrepro/evaluation/provenance.py
        - aamrepro/evaluation/registry.py
        - aamrepro/evaluation/resolvers.py
        - aamrepro/evaluation/scenario.py
        - aamrepro/evaluation/tables.py
        - aamrepro/evaluation/trained.py
        - aamrepro/evaluation/vo.py
        - aamrepro/files.py
        - aamrepro/learn
        - aamrepro/numerics.py
        - aamrepro/orchestration/__init__.py
        - aamrepro/orchestration/layout.py
        - aamrepro/orchestration/prologue.py
        - aamrepro/orchestration/reaper.py
        - aamrepro/orchestration/runner.py
        - aamrepro/orchestration/studies.py
        - aamrepro/orchestration/study_degradation.py
        - aamrepro/orchestration/study_eval.py
        - aamrepro/params.py
        - aamrepro/presentation/__init__.py
        - aamrepro/presentation/plots.py
        - aamrepro/sim
        - aamrepro/workspace.py
        - data/runs
      params:
        - env
        - evaluate
        - pipeline.baselines
        - pipeline.degradation
        - studies.${key}
      outs:
        - data/${key}/analysis/degradation.csv
        - data/${key}/analysis/degradation.md
        - figures/${key}/X2_degradation_curve.png:
            cache: false
        - figures/${key}/X2_degradation_curve.pdf:
            cache: false
        - notebooks/executed/${key}/10_degradation.ipynb
        - data/${key}/metrics/degradation.json
  report:
    desc: "docs/replication_report.md (+ .json): claims C1-C12 over studies and seeds"
    cmd: >-
      bash scripts/run_notebook.sh notebooks/09_report.py notebooks/executed/09_report.ipynb
      -p params_file params.yaml -y "overrides: {}"
      -p report_md docs/replication_report.md -p report_json docs/replication_report.json
      -p metrics_file docs/replication_metrics.json -p deviations_file docs/deviations.md
    deps:
      - notebooks/09_report.py
      - scripts/run_notebook.sh
      - data
      - aamrepro/__init__.py
      - aamrepro/analysis/__init__.py
      - aamrepro/analysis/answer.py
      - aamrepro/analysis/claims.py
      - aamrepro/analysis/metrics.py
      - aamrepro/analysis/outcomes.py
      - aamrepro/analysis/paper.py
      - aamrepro/analysis/reliable.py
      - aamrepro/analysis/stats.py
      - aamrepro/analysis/text.py
      - aamrepro/config.py
      - aamrepro/convergence.py
      - aamrepro/evaluation/registry.py
      - aamrepro/evaluation/tables.py
      - aamrepro/files.py
      - aamrepro/numerics.py
      - aamrepro/orchestration/__init__.py
      - aamrepro/orchestration/layout.py
      - aamrepro/orchestration/prologue.py
      - aamrepro/orchestration/studies.py
      - aamrepro/orchestration/study_data.py
      - aamrepro/params.py
      - aamrepro/presentation/__init__.py
      - aamrepro/presentation/answer.py
      - aamrepro/presentation/plots.py
      - aamrepro/presentation/report.py
      - aamrepro/sim
      - aamrepro/workspace.py
      - docs/deviations.md
    params:
      - analysis
      - env
      - train
      - studies
    outs:
      - docs/replication_report.md:
          cache: false
      - docs/replication_report.json:
          cache: false
      - docs/replication_report:
          cache: false
      - figures/verdict_matrix.png:
          cache: false
      - figures/verdict_matrix.pdf:
          cache: false
      - notebooks/executed/09_report.ipynb
    metrics:
      - docs/replication_metrics.json:
          cache: false

# `dvc plots show` renders these (data series of the primary study, and the figures themselves).
plots:
  - data/primary/plots/training_reward.csv:
      x: episode
      y: [reward, moving_average]
      title: F9 Training reward, study primary (first seed; sum over agents and steps)
      x_label: episode
      y_label: reward
  - data/primary/analysis/pareto.csv:
      x: safety
      y: capacity
      template: scatter
      title: F3 Pareto analysis, study primary (first seed)
      x_label: safety score
      y_label: capacity score
  - figures/F1_corridor.png
  - figures/primary/X0_world_audit.png
  - figures/primary/F2_los_grid.png
  - figures/primary/F3_pareto.png
  - figures/primary/F4_action_shares.png
  - figures/primary/F5_encounter_trajectories.png
  - figures/primary/F6_encounter_speeds.png
  - figures/primary/F7_encounter_distance.png
  - figures/primary/F8_los_duration.png
  - figures/primary/F9_training_reward.png
  - figures/primary/F10_test_reward.png
  - figures/primary/X1_policy_comparison.png
  - figures/primary/X2_degradation_curve.png
