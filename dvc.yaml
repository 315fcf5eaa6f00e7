# The pipeline that regenerates every report of the package (issue 31) from one params.yaml:
# the paper's replication (stage `report`, docs/replication_report.md), the learner report
# (`learner_report`), the sensitivity atlas (`atlas_report`) and the answer (`answer_report`),
# each over the studies its entry of params.yaml's `reports:` block names (model §18). Each
# stage converts its notebook (jupytext percent .py) to .ipynb and executes it with papermill
# through scripts/run_notebook.sh; parameters come from params.yaml (config sections,
# `studies:`, `reports:`, `publish:`, `pipeline:`); executed notebooks are stage outputs in
# notebooks/executed/.
# A stage passes a notebook only params_file, overrides and (per study) `-p study <name>` (per
# report `-p report <name>`): the notebook derives every folder from the study
# (aamrepro.orchestration.prologue.open_notebook, names by aamrepro.orchestration.layout), and
# tests/test_pipeline.py checks that they are the outs below.
#   make reproduce / make learner / make atlas / make answer   # one report each (Makefile)
#   dvc repro report           # the replication and everything upstream of it
#   dvc repro -s pareto@primary   # one stage of one study
#   dvc metrics show / dvc plots show
# `train@<study>` trains (or finds finished) its study's runs in the keyed store
# data/runs/<run key>/ (keyed by config and seed, shared between studies; a git-ignored cache
# that no stage declares) and writes the study's manifest data/<study>/runs.json, what the
# stages that read the runs depend on. The stages with `foreach: ${studies}` run once per study
# (`<stage>@<study>`) into data/<study>/, figures/<study>/, notebooks/executed/<study>/: a new
# study is a params block; `policies@<study>` runs for the studies of `publish:`. The report
# stages are written out (a foreach cannot give each report its own studies' deps):
# scripts/sync_dvc_deps.py writes them from the `reports:` block, between the two marker lines.
# The analysis figures of a study use its first seed; the reports use every seed.
# Module deps: aamrepro/sim and aamrepro/learn as directories, the other modules one by one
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
    foreach: ${studies}
    do:
      desc: "the study's training runs (model §12, §18) as tasks on Ray, keyed by config and seed; its manifest"
      cmd: >-
        bash scripts/run_notebook.sh notebooks/02_train.py notebooks/executed/${key}/02_train.ipynb
        -p params_file params.yaml -y "overrides: {}"
        -p study ${key} -p sweep True -p progress True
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
        - aamrepro/orchestration/manifest.py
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
        - studies.${key}
      outs:
        - data/${key}/runs.json
        - notebooks/executed/${key}/02_train.ipynb
  policies:
    # the trained policies of the studies of `publish:` (primary, the best learner study) out
    # of the run store, committed with git so that a clone can load them without training
    # (make demo; docs/demo.md, docs/policies.md)
    foreach: ${publish}
    do:
      cmd: bash scripts/run_python.sh scripts/publish_policies.py --params params.yaml --study ${item} --dest policies/${item}
      deps:
        - scripts/publish_policies.py
        - scripts/run_python.sh
        - aamrepro/numerics.py
        - data/${item}/runs.json
      params:
        - studies.${item}
      outs:
        - policies/${item}:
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
        - aamrepro/orchestration/manifest.py
        - aamrepro/orchestration/prologue.py
        - aamrepro/orchestration/reaper.py
        - aamrepro/orchestration/runner.py
        - aamrepro/orchestration/studies.py
        - aamrepro/params.py
        - aamrepro/presentation/__init__.py
        - aamrepro/presentation/plots.py
        - aamrepro/sim
        - aamrepro/workspace.py
        - data/${key}/runs.json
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
        - data/${key}/runs.json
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
        - data/${key}/runs.json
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
  # --- report stages: written by scripts/sync_dvc_deps.py from params.yaml's reports: block ---
  report:
    desc: "docs/replication_report.md (+ .json): claims C1-C12 over the studies primary, literal (reference primary)"
    cmd: >-
      bash scripts/run_notebook.sh notebooks/09_report.py notebooks/executed/09_report.ipynb
      -p params_file params.yaml -y "overrides: {}" -p report replication
      -p deviations_file docs/deviations.md
    deps:
      - notebooks/09_report.py
      - scripts/run_notebook.sh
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
      - aamrepro/orchestration/manifest.py
      - aamrepro/orchestration/prologue.py
      - aamrepro/orchestration/reports.py
      - aamrepro/orchestration/studies.py
      - aamrepro/orchestration/study_data.py
      - aamrepro/params.py
      - aamrepro/presentation/__init__.py
      - aamrepro/presentation/answer.py
      - aamrepro/presentation/plots.py
      - aamrepro/presentation/report.py
      - aamrepro/sim
      - aamrepro/workspace.py
      - data/primary
      - data/literal
      - docs/deviations.md
    params:
      - analysis
      - env
      - train
      - reports.replication
      - studies.primary
      - studies.literal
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
  learner_report:
    desc: "docs/learner_report.md (+ .json): claims C1-C12 over the studies primary, exit_continues, maneuver_cost, threshold_observed, modern_dqn, resolvable, overtaking, overtaking_resolvable, resolvable_progress (reference primary)"
    cmd: >-
      bash scripts/run_notebook.sh notebooks/09_report.py notebooks/executed/09_learner_report.ipynb
      -p params_file params.yaml -y "overrides: {}" -p report learner
      -p deviations_file docs/deviations.md
    deps:
      - notebooks/09_report.py
      - scripts/run_notebook.sh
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
      - aamrepro/orchestration/manifest.py
      - aamrepro/orchestration/prologue.py
      - aamrepro/orchestration/reports.py
      - aamrepro/orchestration/studies.py
      - aamrepro/orchestration/study_data.py
      - aamrepro/params.py
      - aamrepro/presentation/__init__.py
      - aamrepro/presentation/answer.py
      - aamrepro/presentation/plots.py
      - aamrepro/presentation/report.py
      - aamrepro/sim
      - aamrepro/workspace.py
      - data/primary
      - data/exit_continues
      - data/maneuver_cost
      - data/threshold_observed
      - data/modern_dqn
      - data/resolvable
      - data/overtaking
      - data/overtaking_resolvable
      - data/resolvable_progress
      - docs/deviations.md
    params:
      - analysis
      - env
      - train
      - reports.learner
      - studies.primary
      - studies.exit_continues
      - studies.maneuver_cost
      - studies.threshold_observed
      - studies.modern_dqn
      - studies.resolvable
      - studies.overtaking
      - studies.overtaking_resolvable
      - studies.resolvable_progress
    outs:
      - docs/learner_report.md:
          cache: false
      - docs/learner_report.json:
          cache: false
      - docs/learner_report:
          cache: false
      - figures/learner_report/verdict_matrix.png:
          cache: false
      - figures/learner_report/verdict_matrix.pdf:
          cache: false
      - notebooks/executed/09_learner_report.ipynb
    metrics:
      - docs/learner_metrics.json:
          cache: false
  atlas_report:
    desc: "docs/atlas_report.md (+ .json): claims C1-C12 over the studies primary, literal, spacing_50, spacing_150, spacing_250, state_velocity, hold_gamma, no_landing (reference primary)"
    cmd: >-
      bash scripts/run_notebook.sh notebooks/09_report.py notebooks/executed/09_atlas_report.ipynb
      -p params_file params.yaml -y "overrides: {}" -p report atlas
      -p deviations_file docs/deviations.md
    deps:
      - notebooks/09_report.py
      - scripts/run_notebook.sh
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
      - aamrepro/orchestration/manifest.py
      - aamrepro/orchestration/prologue.py
      - aamrepro/orchestration/reports.py
      - aamrepro/orchestration/studies.py
      - aamrepro/orchestration/study_data.py
      - aamrepro/params.py
      - aamrepro/presentation/__init__.py
      - aamrepro/presentation/answer.py
      - aamrepro/presentation/plots.py
      - aamrepro/presentation/report.py
      - aamrepro/sim
      - aamrepro/workspace.py
      - data/primary
      - data/literal
      - data/spacing_50
      - data/spacing_150
      - data/spacing_250
      - data/state_velocity
      - data/hold_gamma
      - data/no_landing
      - docs/deviations.md
    params:
      - analysis
      - env
      - train
      - reports.atlas
      - studies.primary
      - studies.literal
      - studies.spacing_50
      - studies.spacing_150
      - studies.spacing_250
      - studies.state_velocity
      - studies.hold_gamma
      - studies.no_landing
    outs:
      - docs/atlas_report.md:
          cache: false
      - docs/atlas_report.json:
          cache: false
      - docs/atlas_report:
          cache: false
      - figures/atlas_report/verdict_matrix.png:
          cache: false
      - figures/atlas_report/verdict_matrix.pdf:
          cache: false
      - notebooks/executed/09_atlas_report.ipynb
    metrics:
      - docs/atlas_metrics.json:
          cache: false
  answer_report:
    desc: "docs/answer_report.md (+ .json): claims C1-C12 over the studies primary_5, threshold_observed_5, resolvable_progress_10, resolvable_progress_no_landing, primary_inflight, threshold_observed_inflight, resolvable_progress_inflight, resolvable_progress_no_landing_inflight, rp_without_exit_continues, rp_without_maneuver_cost, rp_without_include_separation, rp_without_double_q, rp_without_huber, rp_without_n_step, rp_without_progress, rp_maneuver_cost_0_05, rp_maneuver_cost_0_1, rp_maneuver_cost_0_5 (reference primary_5)"
    cmd: >-
      bash scripts/run_notebook.sh notebooks/09_report.py notebooks/executed/09_answer_report.ipynb
      -p params_file params.yaml -y "overrides: {}" -p report answer
      -p deviations_file docs/deviations.md
    deps:
      - notebooks/09_report.py
      - scripts/run_notebook.sh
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
      - aamrepro/orchestration/manifest.py
      - aamrepro/orchestration/prologue.py
      - aamrepro/orchestration/reports.py
      - aamrepro/orchestration/studies.py
      - aamrepro/orchestration/study_data.py
      - aamrepro/params.py
      - aamrepro/presentation/__init__.py
      - aamrepro/presentation/answer.py
      - aamrepro/presentation/plots.py
      - aamrepro/presentation/report.py
      - aamrepro/sim
      - aamrepro/workspace.py
      - data/primary_5
      - data/threshold_observed_5
      - data/resolvable_progress_10
      - data/resolvable_progress_no_landing
      - data/primary_inflight
      - data/threshold_observed_inflight
      - data/resolvable_progress_inflight
      - data/resolvable_progress_no_landing_inflight
      - data/rp_without_exit_continues
      - data/rp_without_maneuver_cost
      - data/rp_without_include_separation
      - data/rp_without_double_q
      - data/rp_without_huber
      - data/rp_without_n_step
      - data/rp_without_progress
      - data/rp_maneuver_cost_0_05
      - data/rp_maneuver_cost_0_1
      - data/rp_maneuver_cost_0_5
      - docs/deviations.md
    params:
      - analysis
      - env
      - train
      - reports.answer
      - studies.primary_5
      - studies.threshold_observed_5
      - studies.resolvable_progress_10
      - studies.resolvable_progress_no_landing
      - studies.primary_inflight
      - studies.threshold_observed_inflight
      - studies.resolvable_progress_inflight
      - studies.resolvable_progress_no_landing_inflight
      - studies.rp_without_exit_continues
      - studies.rp_without_maneuver_cost
      - studies.rp_without_include_separation
      - studies.rp_without_double_q
      - studies.rp_without_huber
      - studies.rp_without_n_step
      - studies.rp_without_progress
      - studies.rp_maneuver_cost_0_05
      - studies.rp_maneuver_cost_0_1
      - studies.rp_maneuver_cost_0_5
    outs:
      - docs/answer_report.md:
          cache: false
      - docs/answer_report.json:
          cache: false
      - docs/answer_report:
          cache: false
      - figures/answer_report/verdict_matrix.png:
          cache: false
      - figures/answer_report/verdict_matrix.pdf:
          cache: false
      - notebooks/executed/09_answer_report.ipynb
    metrics:
      - docs/answer_metrics.json:
          cache: false
  # --- end of the report stages ---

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
