"""The world: the corridor simulator of model §1-11 and §18 (worlds).

Modules: ``corridor`` (§1-2), ``traffic`` (§3), ``dynamics`` (§4-5), ``sensing`` (§5, §7),
``power`` (§6), ``actions`` (§8), ``safety`` (§9), ``reward`` (§10), ``core`` (the vectorised
batch step, §4 step order, §11), ``env`` (the PettingZoo ``ParallelEnv``), ``reference`` (the
readable per-agent step that the fast one is tested against), ``draws`` (float32 normal draws),
``rollout`` (one rollout of a policy over a batch of episodes: evaluation, audit and training
all step through it), ``render`` (frames of an episode), ``aamrepro_corridor_v0`` (the
PettingZoo-style module entry point).
The worlds of §18 are config presets (``aamrepro.config.WORLDS``). Imports only the top
level (config, files, workspace).
"""
