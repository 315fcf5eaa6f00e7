"""The learner: the DQN of model §12 built on the world (``aamrepro.sim``).

Modules: ``qnet`` (the network and the allowed-action rule), ``td`` (the TD target and loss,
written once for both learners: double-Q, n-step, Huber; model §19), ``dqn`` (replay buffers and
the fused two-policy learner), ``reference`` (the plain textbook DQN update the fast learner is
tested against, and ``ReferenceLearner``, which trains a run with it), ``seam`` (the
``Learner`` protocol ``train`` drives: act, update, sync, state), ``stack`` (seeds as an axis:
S seeds x 2 types as one stacked learner, D81), ``collect`` (step results to replay
transitions: n-step returns, exits that continue), ``train`` (``train(config, seed)`` and
``train_stack(config, seeds)``: data collection, checkpoints, the per-episode log). The paper's
convergence check is the top level's ``aamrepro.convergence``. Imports only ``aamrepro.sim``
and the top level.
"""
