# Parameters of the DVC pipeline (dvc.yaml) at paper scale.
#
# The sections env / dqn / train / evaluate / analysis are aamrepro.config.Config, field by
# field (unknown keys are errors; `python -c "import aamrepro.config as c; [print(r) for r in
# c.describe()]"` documents every field with its unit, source and allowed range). The values
# below are the package defaults, i.e. the paper's values and the model's documented
# assumptions [A] (docs/deviations.md). `pipeline:` holds notebook-only values that are not
# part of Config.
#
# Change a value here (or `dvc exp run -S train.episodes=5000`) and `dvc repro` re-runs only
# the stages that depend on it. The fast profile (params-fast.yaml, scripts/fast_profile.sh)
# lays a few smaller values over this file.
env:
  corridor:
    entry_lat_deg: 41.15
    entry_lon_deg: -81.36
    bearing_deg: 0.0
    length_m: 2000.0
    lane_width_m: 50.0
    lane_height_m: 50.0
    lane_gap_m: 350.0          # world v2 (model §18): lane centrelines 400 m apart
    uav_layer_z_m: 150.0
    evtol_layer_z_m: 450.0
  traffic:
    train_count_min: 4
    train_count_max: 18
    buffer_m: 300.0
    min_spacing_m: 300.0
    start_offset_m: 100.0
    jitter_m: 20.0
    speed_factor_min: 0.9
    speed_factor_max: 1.1
    energy_ratio_min: 0.6
    energy_ratio_max: 1.0
    lane_assignment: round_robin
    start_separated: false   # true: no pair in LOS at reset (ATM scenario practice) (D85)
  dynamics:
    dt_s: 1.0
    speed_rates: [-0.05, -0.1, -0.15, -0.2, 0.05, 0.1, 0.15, 0.2]
    speed_min_factor: 0.5
    speed_max_factor: 1.5
    velocity_model: commanded  # world v2: a commanded velocity held by the flight controller
    gamma_model: pulse         # world v2: the vertical maneuver as a pulse
  process_noise:
    drag_coef: 0.01
    sigma_wind_mps: 0.5
    sigma_actuator: 0.02
    sigma_model_mps: 0.1
  surveillance:
    sigma_pos_self_m: 5.0
    sigma_pos_neighbor_m: 10.0
    sigma_speed_mps: 0.2
    sigma_heading_deg: 1.0
    sigma_gamma_deg: 0.5
    sigma_energy_rel: 0.01
    tau_max_s: 0.5
    p_dropout: 0.05
    burst_dropout_rate: 0.0  # Gilbert-Elliott burst dropout, off in the paper's preset (D88)
    burst_length_steps: 4.0
  sensing:
    k_neighbors: 3
    r_local_m: 1500.0
    include_separation: false
  safety:
    d_col_m: 10.0
    train_dmin_min_m: 150.0
    train_dmin_max_m: 350.0
    collision_ends_flight: true
    volume: sphere           # the paper's spherical LOS zone; cylinder: ATM's (D86)
    vertical_band_m: 150.0   # the cylinder's half-height (read only with volume: cylinder)
  reward:
    w_alignment: 1.5
    in_lane: 0.2
    out_of_lane: -1.0
    los_penalty: 10.0
    collision_penalty: 30.0
    valid_exit_in_lane: true
    maneuver_cost: 0.0       # model §19 X7: no cost per non-maintain action (paper) (D57)
    progress: false          # model §19 X7: alpha counts direction only (paper); true pays progress (D80)
  uav:
    name: uav
    nominal_speed_mps: 7.0
    bank_angle_deg: 20.0
    gamma_max_deg: 10.0
    gamma_step_deg: -3.0
    mass_kg: 4.9
    n_rotors: 4
    rotor_radius_m: 0.2675
    energy_max_j: 1260000.0
    air_density: 1.225
    profile_drag_coef: 0.012
    solidity: 0.05
    thrust_coef: 0.005
    induced_k: 0.1
    s_fp_par_m2: 0.0038
    s_fp_perp_m2: 0.0056
    gravity: 9.80665
  evtol:
    name: evtol
    nominal_speed_mps: 26.0
    bank_angle_deg: 15.0
    gamma_max_deg: 15.0
    gamma_step_deg: 3.0
    mass_kg: 600.0
    n_rotors: 16
    rotor_radius_m: 0.8
    energy_max_j: 61200000.0
    air_density: 1.225
    profile_drag_coef: 0.012
    solidity: 0.05
    thrust_coef: 0.005
    induced_k: 0.1
    s_fp_par_m2: 0.0625
    s_fp_perp_m2: 0.125
    gravity: 9.80665
  horizon: 50
  exit_continues: false      # model §19 A8: a valid exit is terminal (paper); true = truncation (D56)
dqn:
  hidden: [128, 128]
  n_actions: 14
  lr: 0.0001
  gamma: 0.99
  batch_size: 64
  buffer_capacity: 50000
  learning_starts: 1000
  train_every: 1
  target_sync_episodes: 50
  eps_start: 1.0
  eps_min: 0.05
  eps_decay: 0.9995
  grad_clip: 0.0
  double_q: false            # model §19 A9: the paper's single-Q target (D58)
  loss: mse                  # mse (paper) or huber (D58)
  huber_delta: 1.0
  n_step: 1                  # one-step targets (paper); n > 1: n-step returns (D58)
  allowed_actions: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13]  # no_landing ablation: drop 4, 5 (D13)
train:
  episodes: 20000
  seed: 42
  checkpoint_every: 1000
  parallel_episodes: 8         # opt-in departure for time (docs/deviations.md D13, D40)
  parallel_grad_steps: per_episode
  surveillance: paper
  torch_threads: 1
  convergence_window: 100
  convergence_lag: 10
  convergence_tol: 0.03
evaluate:
  densities: [4, 6, 8, 10, 12, 14, 16, 18, 20, 24]
  separations_m: [150.0, 175.0, 200.0, 225.0, 250.0, 275.0, 300.0, 325.0, 350.0]
  episodes: 50
  seed: 20260000
  workers: 2
analysis:
  collision_weight: 10.0
  cv_threshold: 0.1
  duration_bins: [1, 3, 5]
  test_ma_window: 5

# Studies (model §18): a study is a world (config.WORLDS: v2, literal, inflight) + config
# overrides + a list of training seeds. Its config is the sections above, then the world's
# values, then its overrides, then train.seed = each seed. Runs are keyed by their config and
# seed (aamrepro.orchestration.studies.run_key), so two studies that share a config and a seed
# share a run (e.g. primary_5's seeds 42-44 are primary's runs). Every study of every report is
# here (issue 31); `reports:` below says which studies each report covers, and a report's
# make target trains and evaluates only those (docs/pipeline.md).
studies:
  # --- the replication (make reproduce) ---------------------------------------------------
  primary:
    title: "World v2, all 14 actions (the primary study)"
    world: v2
    overrides: {}
    seeds: [42, 43, 44]
  literal:
    title: "World literal (the first version's readings: adjacent lanes, velocity as state, persistent gamma)"
    world: literal
    # the first version's protocol too (one episode at a time), so that this study reproduces
    # the first version's primary run bit for bit (its policies land at once: 56-80 s)
    overrides: {train: {parallel_episodes: 1}}
    seeds: [42]
  # --- the learner studies (model §19, issue 19; make learner) ----------------------------
  # Each varies one thing from `primary`: one reading of model §19 (A8, X7, the §7 opt-in, A9),
  # all four together (`resolvable`), or the initial speed spread that makes conflicts arise in
  # flight (`overtaking*`, an [A] beyond the paper's U(0.9, 1.1)); `resolvable_progress` adds to
  # `resolvable` an alignment term that pays progress rather than direction (D80, an [A] beyond
  # the paper, chosen after the paper-scale runs showed every learned variant flying its eVTOLs
  # at 0.52-0.75 V0). 3 seeds each, as `primary`, so every study's DQN has an interval.
  exit_continues:
    title: "World v2, a valid exit bootstraps like a truncation (model §19 A8, D56)"
    world: v2
    overrides: {env: {exit_continues: true}}
    seeds: [42, 43, 44]
  maneuver_cost:
    title: "World v2, a cost of 0.2 per non-maintain action (model §19 X7, D57)"
    world: v2
    overrides: {env: {reward: {maneuver_cost: 0.2}}}
    seeds: [42, 43, 44]
  threshold_observed:
    title: "World v2, the separation threshold in the observation (model §7 opt-in, D59)"
    world: v2
    overrides: {env: {sensing: {include_separation: true}}}
    seeds: [42, 43, 44]
  modern_dqn:
    title: "World v2, double-Q targets, Huber loss, 3-step returns (model §19 A9, D58)"
    world: v2
    overrides: {dqn: {double_q: true, loss: huber, n_step: 3}}
    seeds: [42, 43, 44]
  resolvable:
    title: "World v2 with all four: exits continue, maneuver cost, threshold observed, modern DQN"
    world: v2
    overrides:
      env: {exit_continues: true, reward: {maneuver_cost: 0.2}, sensing: {include_separation: true}}
      dqn: {double_q: true, loss: huber, n_step: 3}
    seeds: [42, 43, 44]
  overtaking:
    title: "World v2, initial speeds V0 U(0.7, 1.3): conflicts arise in flight (D60)"
    world: v2
    overrides: {env: {traffic: {speed_factor_min: 0.7, speed_factor_max: 1.3}}}
    seeds: [42, 43, 44]
  overtaking_resolvable:
    title: "World v2, initial speeds V0 U(0.7, 1.3), with resolvable's learner and incentives"
    world: v2
    overrides:
      env: {exit_continues: true, reward: {maneuver_cost: 0.2}, sensing: {include_separation: true},
            traffic: {speed_factor_min: 0.7, speed_factor_max: 1.3}}
      dqn: {double_q: true, loss: huber, n_step: 3}
    seeds: [42, 43, 44]
  resolvable_progress:
    title: "World v2, resolvable with an alignment term that pays progress: v.d / max(|v|, V0) (D80)"
    world: v2
    overrides:
      env: {exit_continues: true, reward: {maneuver_cost: 0.2, progress: true},
            sensing: {include_separation: true}}
      dqn: {double_q: true, loss: huber, n_step: 3}
    seeds: [42, 43, 44]
  # --- the sensitivity atlas (model §18; make atlas) ---------------------------------------
  # One assumption varied at a time from `primary`, 1 seed each.
  spacing_50:
    title: "World v2 with lane centrelines 50 m apart (adjacent lanes)"
    world: v2
    overrides: {env: {corridor: {lane_gap_m: 0.0}}}
    seeds: [42]
  spacing_150:
    title: "World v2 with lane centrelines 150 m apart"
    world: v2
    overrides: {env: {corridor: {lane_gap_m: 100.0}}}
    seeds: [42]
  spacing_250:
    title: "World v2 with lane centrelines 250 m apart"
    world: v2
    overrides: {env: {corridor: {lane_gap_m: 200.0}}}
    seeds: [42]
  state_velocity:
    title: "World v2 with the noisy velocity fed back as the state (velocity_model: state)"
    world: v2
    overrides: {env: {dynamics: {velocity_model: state}}}
    seeds: [42]
  hold_gamma:
    title: "World v2 with a persistent flight-path angle (gamma_model: hold)"
    world: v2
    overrides: {env: {dynamics: {gamma_model: hold}}}
    seeds: [42]
  no_landing:
    title: "World v2 without the landing actions 4 and 5 (docs/deviations.md D13)"
    world: v2
    overrides: {dqn: {allowed_actions: [0, 1, 2, 3, 6, 7, 8, 9, 10, 11, 12, 13]}}
    seeds: [42]
  # --- the answer (issue 31 item 2; make answer): declared, not yet run -------------------
  # The best learner study and its references with more seeds, in world v2 and in world
  # `inflight` (conflicts that arise in flight, start separated); the same configs as the
  # studies above, so their first seeds are those studies' runs (shared by key). The 5- and
  # 10-seed studies are studies of their own so that `primary` keeps its 3 seeds (its runs and
  # report are the replication's).
  primary_5:
    title: "World v2, all 14 actions (primary's config), 5 seeds"
    world: v2
    overrides: {}
    seeds: [42, 43, 44, 45, 46]
  threshold_observed_5:
    title: "World v2, the separation threshold in the observation (threshold_observed's config), 5 seeds"
    world: v2
    overrides: {env: {sensing: {include_separation: true}}}
    seeds: [42, 43, 44, 45, 46]
  resolvable_progress_10:
    title: "World v2, resolvable_progress's config, 10 seeds"
    world: v2
    overrides:
      env: {exit_continues: true, reward: {maneuver_cost: 0.2, progress: true},
            sensing: {include_separation: true}}
      dqn: {double_q: true, loss: huber, n_step: 3}
    seeds: [42, 43, 44, 45, 46, 47, 48, 49, 50, 51]
  resolvable_progress_no_landing:
    title: "World v2, resolvable_progress without the landing actions 4 and 5 (D13), 5 seeds"
    world: v2
    overrides:
      env: {exit_continues: true, reward: {maneuver_cost: 0.2, progress: true},
            sensing: {include_separation: true}}
      dqn: {double_q: true, loss: huber, n_step: 3,
            allowed_actions: [0, 1, 2, 3, 6, 7, 8, 9, 10, 11, 12, 13]}
    seeds: [42, 43, 44, 45, 46]
  primary_inflight:
    title: "World inflight, all 14 actions (primary's overrides), 5 seeds"
    world: inflight
    overrides: {}
    seeds: [42, 43, 44, 45, 46]
  threshold_observed_inflight:
    title: "World inflight, the separation threshold in the observation, 5 seeds"
    world: inflight
    overrides: {env: {sensing: {include_separation: true}}}
    seeds: [42, 43, 44, 45, 46]
  resolvable_progress_inflight:
    title: "World inflight, resolvable_progress's overrides, 10 seeds"
    world: inflight
    overrides:
      env: {exit_continues: true, reward: {maneuver_cost: 0.2, progress: true},
            sensing: {include_separation: true}}
      dqn: {double_q: true, loss: huber, n_step: 3}
    seeds: [42, 43, 44, 45, 46, 47, 48, 49, 50, 51]
  resolvable_progress_no_landing_inflight:
    title: "World inflight, resolvable_progress without the landing actions 4 and 5 (D13), 5 seeds"
    world: inflight
    overrides:
      env: {exit_continues: true, reward: {maneuver_cost: 0.2, progress: true},
            sensing: {include_separation: true}}
      dqn: {double_q: true, loss: huber, n_step: 3,
            allowed_actions: [0, 1, 2, 3, 6, 7, 8, 9, 10, 11, 12, 13]}
    seeds: [42, 43, 44, 45, 46]
  # Leave one out: resolvable_progress without one of its seven changes from primary, 3 seeds
  # each, world v2 (rp_without_progress is resolvable's config: it shares resolvable's runs).
  rp_without_exit_continues:
    title: "World v2, resolvable_progress with a terminal valid exit (A8 as the paper)"
    world: v2
    overrides:
      env: {reward: {maneuver_cost: 0.2, progress: true}, sensing: {include_separation: true}}
      dqn: {double_q: true, loss: huber, n_step: 3}
    seeds: [42, 43, 44]
  rp_without_maneuver_cost:
    title: "World v2, resolvable_progress without the maneuver cost (X7 cost 0, as the paper)"
    world: v2
    overrides:
      env: {exit_continues: true, reward: {progress: true}, sensing: {include_separation: true}}
      dqn: {double_q: true, loss: huber, n_step: 3}
    seeds: [42, 43, 44]
  rp_without_include_separation:
    title: "World v2, resolvable_progress without the threshold in the observation"
    world: v2
    overrides:
      env: {exit_continues: true, reward: {maneuver_cost: 0.2, progress: true}}
      dqn: {double_q: true, loss: huber, n_step: 3}
    seeds: [42, 43, 44]
  rp_without_double_q:
    title: "World v2, resolvable_progress with single-Q targets (A9 as the paper)"
    world: v2
    overrides:
      env: {exit_continues: true, reward: {maneuver_cost: 0.2, progress: true},
            sensing: {include_separation: true}}
      dqn: {loss: huber, n_step: 3}
    seeds: [42, 43, 44]
  rp_without_huber:
    title: "World v2, resolvable_progress with the MSE loss (A9 as the paper)"
    world: v2
    overrides:
      env: {exit_continues: true, reward: {maneuver_cost: 0.2, progress: true},
            sensing: {include_separation: true}}
      dqn: {double_q: true, n_step: 3}
    seeds: [42, 43, 44]
  rp_without_n_step:
    title: "World v2, resolvable_progress with one-step targets (A9 as the paper)"
    world: v2
    overrides:
      env: {exit_continues: true, reward: {maneuver_cost: 0.2, progress: true},
            sensing: {include_separation: true}}
      dqn: {double_q: true, loss: huber}
    seeds: [42, 43, 44]
  rp_without_progress:
    title: "World v2, resolvable_progress with the direction-only alignment term (= resolvable)"
    world: v2
    overrides:
      env: {exit_continues: true, reward: {maneuver_cost: 0.2}, sensing: {include_separation: true}}
      dqn: {double_q: true, loss: huber, n_step: 3}
    seeds: [42, 43, 44]
  # The maneuver cost around resolvable_progress's 0.2 (0: rp_without_maneuver_cost), 3 seeds.
  rp_maneuver_cost_0_05:
    title: "World v2, resolvable_progress with a maneuver cost of 0.05"
    world: v2
    overrides:
      env: {exit_continues: true, reward: {maneuver_cost: 0.05, progress: true},
            sensing: {include_separation: true}}
      dqn: {double_q: true, loss: huber, n_step: 3}
    seeds: [42, 43, 44]
  rp_maneuver_cost_0_1:
    title: "World v2, resolvable_progress with a maneuver cost of 0.1"
    world: v2
    overrides:
      env: {exit_continues: true, reward: {maneuver_cost: 0.1, progress: true},
            sensing: {include_separation: true}}
      dqn: {double_q: true, loss: huber, n_step: 3}
    seeds: [42, 43, 44]
  rp_maneuver_cost_0_5:
    title: "World v2, resolvable_progress with a maneuver cost of 0.5"
    world: v2
    overrides:
      env: {exit_continues: true, reward: {maneuver_cost: 0.5, progress: true},
            sensing: {include_separation: true}}
      dqn: {double_q: true, loss: huber, n_step: 3}
    seeds: [42, 43, 44]
# The reports (issue 31): each covers the studies it names (the first is its reference) and is
# the output of one dvc.yaml stage (`report` for the replication, `<name>_report` otherwise),
# whose deps and params scripts/sync_dvc_deps.py writes from this block. md: the report (its
# JSON twin beside it, its detail files in the folder of the same name); metrics: its DVC
# metrics file (default docs/<name>_metrics.json); figures: the folder of its verdict matrix
# (default figures/<name>_report); targets: further dvc.yaml stages its make target reproduces.
reports:
  replication:
    studies: [primary, literal]
    md: docs/replication_report.md
    metrics: docs/replication_metrics.json
    figures: figures
    targets: [corridor]
  learner:
    studies: [primary, exit_continues, maneuver_cost, threshold_observed, modern_dqn, resolvable,
              overtaking, overtaking_resolvable, resolvable_progress]
    md: docs/learner_report.md
    title: "Learner report: the readings of model §19 and the incentives, beside the primary study"
  atlas:
    studies: [primary, literal, spacing_50, spacing_150, spacing_250, state_velocity, hold_gamma,
              no_landing]
    md: docs/atlas_report.md
    title: "Sensitivity atlas: one assumption of the model varied at a time (model §18)"
  answer:
    studies: [primary_5, threshold_observed_5, resolvable_progress_10,
              resolvable_progress_no_landing, primary_inflight, threshold_observed_inflight,
              resolvable_progress_inflight, resolvable_progress_no_landing_inflight,
              rp_without_exit_continues, rp_without_maneuver_cost, rp_without_include_separation,
              rp_without_double_q, rp_without_huber, rp_without_n_step, rp_without_progress,
              rp_maneuver_cost_0_05, rp_maneuver_cost_0_1, rp_maneuver_cost_0_5]
    md: docs/answer_report.md
    title: "The answer at strength: more seeds, world inflight, leave one out (issue 31)"
# The studies whose trained policies are committed under policies/<study>/ (stage
# policies@<study>): primary (make demo, docs/demo.md) and the best learner study, today
# resolvable_progress (docs/learner_report.md). A report's make target publishes those of its
# studies.
publish: [primary, resolvable_progress]
# Notebook-only values (not aamrepro.config fields); dvc.yaml passes them to papermill.
pipeline:
  baselines: maintain,random,geometric,mvp,mvp_untuned,vo   # baseline policies evaluated on the grid (08)
  dqn_ideal: true                # also evaluate the trained DQNs under ideal surveillance (08)
  shielded: true                 # also evaluate every seed's DQN behind the shield (03)
  shield_detector: mvp           # the shield's detector and fallback: mvp (the field's, D93) or geometric
  encounter_margin_s: 10         # steps shown before / after the representative LOS event (07)
  corridor_sample_n_agents: 12   # aircraft of the sampled traffic drawn in F1 (01)
  corridor_sample_seed: 0        # seed of that sample (01)
  degradation:                   # every policy along config.DEGRADATION_LEVELS (10, D106)
    levels: [paper, degraded-1, degraded-2, degraded-3, degraded-4]   # paper first
    densities: [8, 16, 24]       # a sub-grid of evaluate: (N, s) keep their grid seeds
    separations_m: [150, 250, 350]
    episodes: 50                 # per scenario and level (the grid's)
