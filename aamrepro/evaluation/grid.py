"""The testing grid of model §13: scenarios, their seeds and the simulator they run on.

Scenario k of the configured grid (row-major: densities outer, separations inner) draws from
``np.random.SeedSequence([EvalConfig.seed, k])``, spawned into a simulator stream and a policy
stream (:func:`scenario_rngs`), so every policy meets the same initial traffic.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from aamrepro.config import (
    Config,
    EnvConfig,
    EvalConfig,
    apply_surveillance,
)


@dataclass(frozen=True)
class Scenario:
    """One test scenario: its index in the configured grid (which fixes its seed), N and s."""

    index: int
    n_agents: int
    separation_m: float


def grid_scenarios(cfg: EvalConfig) -> list[Scenario]:
    """The grid of model §13, row-major (densities outer, separations inner)."""
    out = []
    for n in cfg.densities:
        for s in cfg.separations_m:
            out.append(Scenario(len(out), int(n), float(s)))
    return out


def select_scenarios(cfg: EvalConfig, pairs: Iterable[tuple[int, float]] | None
                     ) -> list[Scenario]:
    """The scenarios of the configured grid named by ``(n_agents, separation_m)`` ``pairs``
    (each keeps its grid index, hence its seed), in grid order; all of them for None. A pair
    outside the grid raises ``ValueError``."""
    grid = grid_scenarios(cfg)
    if pairs is None:
        return grid
    lookup = {(sc.n_agents, sc.separation_m): sc for sc in grid}
    out = []
    for n, s in pairs:
        key = (int(n), float(s))
        if key not in lookup:
            raise ValueError(f"scenario (N={n}, s={s}) is not in the configured grid "
                             f"densities={cfg.densities} x separations_m={cfg.separations_m}; "
                             "its seed is defined by its grid index")
        out.append(lookup[key])
    return sorted(set(out), key=lambda sc: sc.index)


def scenario_rngs(seed: int, index: int) -> tuple[np.random.Generator, np.random.Generator]:
    """``(simulator, policy)`` Generators of scenario ``index``: SeedSequence([seed, index])."""
    sim_ss, pol_ss = np.random.SeedSequence([int(seed), int(index)]).spawn(2)
    return np.random.default_rng(sim_ss), np.random.default_rng(pol_ss)


def simulator_for(cfg: Config | EnvConfig, surveillance: str = "paper") -> Any:
    """The simulator of ``cfg`` under the surveillance preset ``surveillance``.

    ``paper`` keeps ``cfg``'s configured ``env.surveillance``; ``ideal`` removes every
    observation degradation (:func:`aamrepro.config.apply_surveillance`, D33).
    """
    from aamrepro.sim.core import Simulator

    env = cfg.env if isinstance(cfg, Config) else cfg
    return Simulator(apply_surveillance(env, surveillance))

