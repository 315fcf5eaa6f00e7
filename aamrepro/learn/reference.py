"""The plain textbook DQN update: the readable reference the fast learner is tested against.

:class:`aamrepro.learn.dqn.DQNLearner` trains both policies (UAV, eVTOL) with one stacked bmm
per layer, a hand-written backward pass and the fused Adam kernel on packed parameter rows.
This module is the same update written the usual way, in the style of CleanRL's ``dqn.py``:
an ``nn.Module`` Q-network and its target copy, autograd, ``nn.MSELoss`` on the TD target and
``torch.optim.Adam``, one policy per object. It exists to be read and to test the fast learner
against (``tests/test_learn_reference.py``; ``benchmarks/bench_learner.py`` also times it);
training never runs it.

One update of :meth:`PlainDQN.update` on a mini-batch (S, a, R, S', d, k) (paper §DQN
Architecture, §Training Procedure; model §12, §19 A9):

    y = R + gamma^k * max_{a' allowed} Q(S', a'; theta^-)   (eq:dqn_training_target)
    y = R                                 if S' is terminal   (eq:terminal_target)
    L = mean_batch [y - Q(S, a; theta)]^2                     (eq:dqn_training_loss)
    theta <- Adam(theta, dL/dtheta)

with k = 1, R = r in the paper; ``dqn.double_q`` (a* chosen by the online network),
``dqn.loss: huber`` and ``dqn.n_step`` are the variants. The target and the loss are the
functions of :mod:`aamrepro.learn.td`, the ones the fast learner calls: what this module adds
is the textbook rest (nn.Module forward, autograd, torch.optim.Adam), so that the equality test
checks the fast learner's batched forward, hand-written backward and packed Adam. The max is
restricted by ``dqn.allowed_actions`` as the fast learner does (docs/deviations.md D13; all 14
actions by default), and the gradient norm clipped when ``dqn.grad_clip > 0``.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
from torch import nn

from aamrepro.config import DQNConfig
from aamrepro.learn import td
from aamrepro.learn.dqn import QNetwork, ReplayBuffer
from aamrepro.learn.qnet import additive_mask

__all__ = ["PlainDQN"]


class PlainDQN:
    """One DQN policy: online network ``q``, target network ``target``, Adam, the TD loss of
    ``cfg.loss``.

    ``q`` is trained in place (pass a copy, e.g. :meth:`DQNLearner.policy`, to start from the
    same weights as the fast learner); the target starts as a copy of it. ``fused`` is passed
    to ``torch.optim.Adam`` (``None``: PyTorch's default implementation).
    """

    def __init__(self, q: QNetwork, cfg: DQNConfig | None = None,
                 fused: bool | None = None) -> None:
        self.cfg = cfg if cfg is not None else DQNConfig()
        self.q = q
        self.target = copy.deepcopy(q)
        self.optimizer = torch.optim.Adam(self.q.parameters(), lr=self.cfg.lr, fused=fused)
        mask = additive_mask(self.cfg.allowed_actions, self.cfg.n_actions)
        self.mask = None if mask is None else torch.from_numpy(mask.copy())

    def update(self, obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
               next_obs: np.ndarray, terminal: np.ndarray,
               steps: np.ndarray | None = None) -> float:
        """One gradient step on the mini-batch (raw observations); returns the loss.
        ``steps`` = k of n-step transitions (None: one-step)."""
        cfg = self.cfg
        obs = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        next_obs = torch.as_tensor(np.asarray(next_obs, dtype=np.float32))
        action = torch.as_tensor(np.asarray(action, dtype=np.int64))[:, None]
        reward = torch.as_tensor(np.asarray(reward, dtype=np.float32))[:, None]
        discount = torch.as_tensor(td.discounts(terminal, cfg.gamma, steps))[:, None]

        # TD target from the target network (the online one picks a* under double-Q)
        with torch.no_grad():
            q_next_online = self.q(next_obs) if cfg.double_q else None
            value = td.bootstrap(self.target(next_obs), q_next_online, self.mask)
            y = td.td_target(reward, discount, value)
        # Q of the actions taken, and the mean loss over the batch
        q_taken = self.q(obs).gather(1, action)
        loss = td.loss_sum(q_taken - y, cfg.loss, cfg.huber_delta).squeeze() / len(action)

        self.optimizer.zero_grad()
        loss.backward()
        if cfg.grad_clip > 0:
            nn.utils.clip_grad_norm_(self.q.parameters(), cfg.grad_clip)
        self.optimizer.step()
        return float(loss.item())

    def train_step(self, buffer: ReplayBuffer, rng: np.random.Generator) -> float:
        """Sample a uniform mini-batch of ``cfg.batch_size`` from ``buffer`` (with
        replacement, the draw of :meth:`ReplayBuffer.sample_indices`) and update on it."""
        idx = buffer.sample_indices(rng, self.cfg.batch_size)
        return self.update(buffer.obs[idx], buffer.action[idx], buffer.reward[idx],
                           buffer.next_obs[idx], buffer.terminal[idx],
                           None if buffer.steps is None else buffer.steps[idx])

    def sync_target(self) -> None:
        """theta^- <- theta (every ``target_sync_episodes`` episodes)."""
        self.target.load_state_dict(self.q.state_dict())
