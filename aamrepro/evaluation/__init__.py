"""Evaluation: rolling frozen policies over the testing grid (model §13) and the world audit.

Modules: ``grid`` (the scenarios and their seeds), ``scenario`` (one scenario as the four result
tables), ``pool`` (the process pool over scenarios), ``evaluate`` (a policy over the grid,
the Pareto re-run that records steps), ``tables`` (the tables' data contract on disk),
``provenance`` (what a policy file says of itself), ``baselines`` (the ``Policy`` protocol,
maintain, random), ``resolvers`` (the geometric resolver), ``detection`` (state-based conflict
detection, BlueSky's definition), ``mvp`` (Modified Voltage Potential resolution and its
resolver), ``vo`` (velocity obstacles over the discrete candidates), ``tuning`` (the MVP sweep on
training traffic), ``trained`` (the DQN policies and the shield), ``registry`` (every policy by
name and kind, standard library only), ``factory`` (``make_policy``: a registered policy built
by name, its provenance checked; ``load_policy``: a user's policy by import string), ``audit``
(the world audit, model §18), ``degradation`` (a policy's cost curve along the degradation
axis, D88). Imports ``aamrepro.analysis``, ``aamrepro.learn``, ``aamrepro.sim`` and the top
level; never Ray, the data layout or the report.
"""
