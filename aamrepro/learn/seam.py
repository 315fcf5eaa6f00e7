"""The learner seam: the small interface :func:`aamrepro.learn.train.train` drives a learner
through, so that a learner is an argument of training, not a constant of it.

A learner holds the two policies of one run (k = 0: UAV, k = 1: eVTOL; model §12) and their
target networks and optimisers. Training calls, per environment step, :meth:`Learner.act`
for the agents of each type (eq:epsilon_greedy), :meth:`Learner.update` for the gradient
steps (eq:dqn_training_loss), and every ``target_sync_episodes`` episodes :meth:`Learner.sync`
(theta^- <- theta); checkpoints store :meth:`Learner.state`. Three learners implement it:

* :class:`aamrepro.learn.dqn.DQNLearner` -- the fused learner (the default; what every
  recorded run used);
* :class:`aamrepro.learn.reference.ReferenceLearner` -- two textbook ``nn.Module`` DQNs with
  autograd and ``torch.optim.Adam``: a variant can be written and trained there before it is
  fused (docs/architecture.md, "how to add a learner");
* :class:`aamrepro.learn.stack.SeedLearner` -- one seed's rows of a stack of seeds (D81).

``train(config, seed, out_dir, learner=ReferenceLearner)`` takes a :data:`LearnerFactory`:
the learner is built inside training because its initial weights are drawn from the run's
own torch stream and its input scaling comes from the simulator.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch

from aamrepro.config import DQNConfig
from aamrepro.learn.dqn import QNetwork, ReplayBuffer

__all__ = ["Learner", "LearnerFactory", "ready_policies"]


@runtime_checkable
class Learner(Protocol):
    """What training needs of a learner of the two policies of one run."""

    #: gradient steps taken so far, per policy (int64, shape (2,))
    n_updates: np.ndarray

    def act(self, k: int, obs: np.ndarray, eps: float | np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
        """eq:epsilon_greedy for the agents of type ``k`` (rows of raw ``obs``): ``n`` uniforms
        then ``n`` random actions from ``rng`` whatever the network says, so the exploration
        stream never depends on the weights."""
        ...

    def update(self, buffers: Sequence[ReplayBuffer], rng: np.random.Generator) -> np.ndarray:
        """One gradient step for each policy whose buffer holds >= ``learning_starts``
        transitions, mini-batches drawn from ``rng`` policy by policy; the per-policy loss
        (NaN for a policy that did not learn)."""
        ...

    def sync(self) -> None:
        """theta^- <- theta for both policies."""
        ...

    def state(self) -> dict[str, Any]:
        """Everything :meth:`load_state` needs to continue bit-identically (tensors only)."""
        ...

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state` returned."""
        ...

    def policy(self, k: int) -> QNetwork:
        """Policy ``k`` as a plain :class:`~aamrepro.learn.dqn.QNetwork` (a copy), to save."""
        ...


#: ``make(obs_scales (2, obs_dim), dqn_config, torch_generator) -> Learner``; the classes
#: :class:`~aamrepro.learn.dqn.DQNLearner` and :class:`~aamrepro.learn.reference.
#: ReferenceLearner` are factories themselves.
LearnerFactory = Callable[[np.ndarray, DQNConfig, torch.Generator], Learner]


def ready_policies(buffers: Sequence[ReplayBuffer], cfg: DQNConfig) -> list[int]:
    """The policies whose buffer holds >= ``learning_starts`` transitions (model §12 [A])."""
    return [k for k, b in enumerate(buffers) if len(b) >= cfg.learning_starts]
