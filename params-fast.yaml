# The fast profile: values laid over params.yaml (a deep merge; keys not named here keep their
# params.yaml value) so that the whole pipeline runs in a few minutes on a 2-core laptop.
# Used by scripts/fast_profile.sh (`make reproduce-fast`) and by tests/test_pipeline.py.
# The numbers it produces are for checking the machinery, not for comparing with the paper.
train:
  episodes: 150          # paper: 20,000 (the convergence check needs >= 100 + 10)
  checkpoint_every: 50
dqn:
  learning_starts: 500
  buffer_capacity: 20000
evaluate:
  densities: [4, 8, 16, 24]
  separations_m: [150.0, 250.0, 350.0]
  episodes: 10           # paper: 50
