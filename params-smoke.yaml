# The smoke study (issue 17): a tiny study in its own params file, on which
# tests/test_notebooks.py runs every notebook, in pipeline order, in a scratch folder
# (`-p params_file params-smoke.yaml`; study empty = its one study). Config sections not named
# here keep the package defaults (aamrepro.config.Config()). The numbers it produces check
# that the notebooks run; they mean nothing about the paper.
env: {}                          # the package defaults (world v2 comes from the study)
analysis: {}
train:
  episodes: 6
  checkpoint_every: 3
  convergence_window: 3
  convergence_lag: 1
dqn:
  learning_starts: 64
  batch_size: 16
  buffer_capacity: 4000
evaluate:
  densities: [4, 12]
  separations_m: [150.0, 350.0]
  episodes: 2
  workers: 1
studies:
  smoke:
    title: "Smoke test (world v2, a few episodes; checks that the notebooks run)"
    world: v2
    overrides: {}
    seeds: [42]
pipeline:
  ray: false                     # train and evaluate in the notebook's process, without Ray
  baselines: maintain,random,geometric
  dqn_ideal: true
  shielded: true                 # also every seed's DQN behind the geometric shield (03)
  shield_detector: geometric     # the shield's detector and fallback (03, D93): the geometric resolver's
  encounter_margin_s: 10
  corridor_sample_n_agents: 12
  corridor_sample_seed: 0
  degradation:
    levels: [paper, degraded-4]
    densities: [4]
    separations_m: [150, 350]
    episodes: 2
