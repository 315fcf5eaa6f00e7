"""The policy protocol and the baselines that need no model of the world: maintain and random.

Every policy has the interface of :class:`Policy`: ``act(obs, kind, active, rng) -> actions``
on the raw observation of model §7, vectorised over B episodes x N agents, so that
:mod:`aamrepro.evaluation.evaluate` steps any of them through the same grid with the same seeds
and the same degraded observations. The classical resolvers are in
:mod:`aamrepro.evaluation.resolvers`, the trained networks in :mod:`aamrepro.evaluation.trained`,
every policy's name in :mod:`aamrepro.evaluation.registry`.

- :class:`MaintainPolicy` - action 0 always (no conflict resolution at all).
- :class:`RandomPolicy` - uniform over the 14 actions, from the explicit Generator.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from aamrepro.sim.actions import N_ACTIONS


@runtime_checkable
class Policy(Protocol):
    """What :mod:`aamrepro.evaluation.evaluate` needs of a policy.

    ``act`` gets the raw observations ``obs (B, N, d_s)`` (float32, SI units, model §7),
    ``kind (B, N)`` int8 type index (0 UAV, 1 eVTOL) and ``active (B, N)`` bool, plus an explicit
    Generator (only stochastic policies draw from it), and returns ``(B, N)`` integer actions in
    0..13 (entries of inactive slots are ignored by the simulator). ``name`` labels the result
    tables' ``policy`` column.

    Stateful policies (issue 29: MVP's latch holds a resolution until past the closest point
    of approach) may also define ``reset() -> None``; it is optional (not part of the runtime
    check) and :func:`aamrepro.evaluation.scenario.run_scenario` calls it before every episode
    batch, so that no state crosses from one scenario to the next. Within a batch, ``act`` is
    called once per step, in step order, with the same (B, N) slots.
    """

    name: str

    def act(self, obs: np.ndarray, kind: np.ndarray, active: np.ndarray,
            rng: np.random.Generator) -> np.ndarray: ...


class MaintainPolicy:
    """Maintain-only baseline: action 0 (maintain) for every agent, every step."""

    name = "maintain"

    def act(self, obs: np.ndarray, kind: np.ndarray, active: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
        return np.zeros(np.shape(active), dtype=np.intp)


class RandomPolicy:
    """Uniform random baseline over ``actions`` (default all 14, landings included).

    Draws one integer per slot and step from the explicit Generator, active or not, so the
    stream does not depend on which agents are still flying.
    """

    name = "random"

    def __init__(self, actions: Sequence[int] | None = None) -> None:
        self.actions = np.arange(N_ACTIONS) if actions is None else np.asarray(actions, np.intp)
        if self.actions.size == 0 or self.actions.min() < 0 or self.actions.max() >= N_ACTIONS:
            raise ValueError(f"actions must be a non-empty subset of 0..{N_ACTIONS - 1}")

    def act(self, obs: np.ndarray, kind: np.ndarray, active: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
        idx = rng.integers(0, self.actions.size, size=np.shape(active))
        return self.actions[idx]
