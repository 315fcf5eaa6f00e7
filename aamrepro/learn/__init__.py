"""The learner: the DQN of model §12 built on the world (``aamrepro.sim``).

Modules: ``qnet`` (the network and the allowed-action rule), ``td`` (the TD target and loss,
written once for both learners: double-Q, n-step, Huber; model §19), ``dqn`` (replay buffers and
the fused two-policy learner), ``reference`` (the plain textbook DQN update the fast learner is
tested against), ``collect`` (step results to replay transitions: n-step returns, exits that
continue), ``train`` (``train(config, seed)``: data collection, checkpoints, the per-episode
log). The paper's convergence check is the top level's ``aamrepro.convergence``. Imports only
``aamrepro.sim`` and the top level.
"""
