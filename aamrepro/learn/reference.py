"""The plain textbook DQN update: the readable reference the fast learner is tested against.

:class:`aamrepro.learn.dqn.DQNLearner` trains both policies (UAV, eVTOL) with one stacked bmm
per layer, a hand-written backward pass and the fused Adam kernel on packed parameter rows.
This module is the same update written the usual way, in the style of CleanRL's ``dqn.py``:
an ``nn.Module`` Q-network and its target copy, autograd, ``nn.MSELoss`` on the TD target and
``torch.optim.Adam``, one policy per object. It exists to be read and to test the fast learner
against (``tests/test_learn_reference.py``; ``benchmarks/bench_learner.py`` also times it);
training never runs it.

One update of :meth:`PlainDQN.update` on a mini-batch (S, a, r, S', d) (paper §DQN
Architecture, §Training Procedure; SPEC §12):

    y = r + gamma * max_{a' allowed} Q(S', a'; theta^-)   (eq:dqn_training_target)
    y = r                               if S' is terminal   (eq:terminal_target)
    L = mean_batch [y - Q(S, a; theta)]^2                   (eq:dqn_training_loss)
    theta <- Adam(theta, dL/dtheta)

with ``dqn.allowed_actions`` restricting the max as the fast learner does (docs/deviations.md
D13; all 14 actions by default), and the gradient norm clipped when ``dqn.grad_clip > 0``.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
from torch import nn

from aamrepro.config import DQNConfig
from aamrepro.learn.dqn import QNetwork, ReplayBuffer
from aamrepro.learn.qnet import allowed_tuple

__all__ = ["PlainDQN"]


class PlainDQN:
    """One DQN policy: online network ``q``, target network ``target``, Adam, MSE TD loss.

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
        self.loss_fn = nn.MSELoss()
        self.allowed = torch.tensor(allowed_tuple(self.cfg.allowed_actions, self.cfg.n_actions))

    def update(self, obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
               next_obs: np.ndarray, terminal: np.ndarray) -> float:
        """One gradient step on the mini-batch (raw observations); returns the loss."""
        obs = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        next_obs = torch.as_tensor(np.asarray(next_obs, dtype=np.float32))
        action = torch.as_tensor(np.asarray(action, dtype=np.int64))
        reward = torch.as_tensor(np.asarray(reward, dtype=np.float32))
        done = torch.as_tensor(np.asarray(terminal, dtype=np.float32))

        # TD target from the target network, max over the allowed actions only
        with torch.no_grad():
            target_max = self.target(next_obs)[:, self.allowed].max(dim=1).values
            td_target = reward + self.cfg.gamma * target_max * (1.0 - done)
        # Q of the actions taken
        q_taken = self.q(obs).gather(1, action[:, None]).squeeze(1)
        loss = self.loss_fn(q_taken, td_target)

        self.optimizer.zero_grad()
        loss.backward()
        if self.cfg.grad_clip > 0:
            nn.utils.clip_grad_norm_(self.q.parameters(), self.cfg.grad_clip)
        self.optimizer.step()
        return float(loss.item())

    def train_step(self, buffer: ReplayBuffer, rng: np.random.Generator) -> float:
        """Sample a uniform mini-batch of ``cfg.batch_size`` from ``buffer`` (with
        replacement, the draw of :meth:`ReplayBuffer.sample_indices`) and update on it."""
        idx = buffer.sample_indices(rng, self.cfg.batch_size)
        return self.update(buffer.obs[idx], buffer.action[idx], buffer.reward[idx],
                           buffer.next_obs[idx], buffer.terminal[idx])

    def sync_target(self) -> None:
        """theta^- <- theta (every ``target_sync_episodes`` episodes)."""
        self.target.load_state_dict(self.q.state_dict())
