# The sensitivity atlas (model §18): studies laid over params.yaml's `studies:` block (a deep
# merge: `primary` and `literal` stay) by `make atlas`, which runs the whole pipeline in a
# scratch copy (scripts/fast_profile.sh with FAST_PARAMS=params-atlas.yaml) and copies the
# outputs to runs/atlas/. The finished runs of data/runs are copied in first: a run is keyed by
# its config and seed, so `primary` and `literal` are not retrained.
# The sensitivity atlas: one assumption varied at a time from `primary` (model §18), 1 seed each.
studies:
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

