"""Analysis: pure functions over the evaluation tables (model §14), no torch, matplotlib or Ray.

Modules: ``metrics`` (rates, shares, Pareto selection, stability), ``stats`` (intervals over
seeds), ``reliable`` (interquartile mean, stratified bootstrap, probability of improvement,
paired per-scenario comparisons: Agarwal et al. 2021), ``outcomes`` (per-aircraft outcomes and
LOS events by origin, pair type and threshold, D89-D92), ``answer`` (the learned policies
against the best classical resolver per study and the answer per world, issue 31), ``claims``
(the paper's claims C1-C12 and their verdict rules), ``paper`` (the paper's numbers, in one
place), ``text`` (numbers as text: the formatters claims and reports share). Imports
``aamrepro.sim``'s constants and the top level.
"""
