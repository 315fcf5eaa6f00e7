# The learner block (model §19, issue 19): studies laid over params.yaml's `studies:` block (a
# deep merge: `primary` and `literal` stay) by `make learner`, which runs the whole pipeline in a
# scratch copy (scripts/fast_profile.sh with FAST_PARAMS=params-learner.yaml) and copies the
# outputs to runs/learner/; `make learner-fast` does the same at the fast profile's size. The
# finished runs of data/runs are copied in first (a run is keyed by its config and seed), so
# `primary` and `literal` are not retrained. Each study varies one thing from `primary`:
# one reading of model §19 (A8, X7, the §7 opt-in, A9), all four together (`resolvable`), or
# the initial speed spread that makes conflicts arise in flight (`overtaking*`, an [A] beyond
# the paper's U(0.9, 1.1)); `resolvable_progress` adds to `resolvable` an alignment term that
# pays progress rather than direction (D80, an [A] beyond the paper, chosen after the
# paper-scale runs showed every learned variant flying its eVTOLs at 0.52-0.75 V0). 3 seeds
# each, as `primary`, so every study's DQN has an interval.
studies:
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
