# The fast profile: values laid over params.yaml (a deep merge; keys not named here keep their
# params.yaml value) so that the whole pipeline runs in about three minutes on a 2-core laptop.
# Used by scripts/fast_profile.sh (`make reproduce-fast`) and by tests/test_pipeline.py.
# The numbers it produces check the machinery; they are not for comparing with the paper.
train:
  episodes: 80           # paper: 20,000
  checkpoint_every: 40
  convergence_window: 50 # paper: 100 (the check needs episodes >= window + lag)
dqn:
  learning_starts: 500
  buffer_capacity: 20000
evaluate:
  densities: [4, 12, 24]
  separations_m: [150.0, 250.0, 350.0]
  episodes: 6            # paper: 50
pipeline:
  degradation:           # the fast grid lacks N = 8, 16 (paper: [8, 16, 24], 50 episodes)
    densities: [12, 24]
    episodes: 6
studies:                 # two seeds of the primary study (paper scale: 3)
  primary:
    seeds: [42, 43]
