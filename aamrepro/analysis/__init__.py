"""Analysis: pure functions over the evaluation tables (model §14), no torch, matplotlib or Ray.

Modules: ``metrics`` (rates, shares, Pareto selection, stability), ``stats`` (intervals over
seeds), ``claims`` (the paper's claims C1-C12 and their verdict rules), ``paper`` (the paper's
numbers, in one place), ``outcomes`` (per-aircraft outcomes and LOS events by origin, pair
type and threshold, D89-D92). Imports ``aamrepro.sim``'s constants and the top level.
"""
