"""The learner: the DQN of SPEC §12 built on the world (``aamrepro.sim``).

Modules: ``qnet`` (the network and the allowed-action rule), ``dqn`` (replay buffers and the
fused two-policy learner), ``reference`` (the plain textbook DQN update the fast learner is
tested against), ``convergence`` (the paper's convergence check), ``train``
(``train(config, seed)``: data collection, checkpoints, the per-episode log). Imports only
``aamrepro.sim`` and the top level.
"""
