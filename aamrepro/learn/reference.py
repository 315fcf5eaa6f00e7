"""The plain textbook DQN update: the readable reference the fast learner is tested against.

:class:`aamrepro.learn.dqn.DQNLearner` trains both policies (UAV, eVTOL) with one stacked bmm
per layer, a hand-written backward pass and the fused Adam kernel on packed parameter rows.
This module is the same update written the usual way, in the style of CleanRL's ``dqn.py``:
an ``nn.Module`` Q-network and its target copy, autograd, ``nn.MSELoss`` on the TD target and
``torch.optim.Adam``, one policy per object. It exists to be read, to test the fast learner
against (``tests/test_learn_reference.py``; ``benchmarks/bench_learner.py`` also times it) and,
as :class:`ReferenceLearner` behind the learner seam, to train a real run (a variant first).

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

__all__ = ["PlainDQN", "ReferenceLearner"]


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


class ReferenceLearner:
    """Both policies of a run as two :class:`PlainDQN` -- the textbook learner behind the seam
    (:class:`aamrepro.learn.seam.Learner`), so it can train a real run:
    ``train(config, seed, out_dir, learner=ReferenceLearner)``.

    Initial weights are drawn from ``generator`` policy by policy, layer by layer, as
    :class:`~aamrepro.learn.dqn.DQNLearner` draws them, so both learners start from the same
    networks; exploration and mini-batch draws take the same random numbers in the same order.
    What differs is float rounding (``nn.Linear`` on (out, in) weights vs a batched matmul on
    (in, out) rows, autograd vs the hand-written backward): tests/test_learn_reference.py
    measures how far two trainings drift apart.
    """

    def __init__(self, obs_scales: np.ndarray, cfg: DQNConfig | None = None,
                 generator: torch.Generator | None = None) -> None:
        self.cfg = cfg if cfg is not None else DQNConfig()
        scales = np.asarray(obs_scales, dtype=np.float32)
        if generator is None:
            generator = torch.Generator().manual_seed(0)
        self.dqns = [PlainDQN(QNetwork(s, obs_dim=scales.shape[1], hidden=self.cfg.hidden,
                                       n_actions=self.cfg.n_actions, generator=generator,
                                       allowed_actions=self.cfg.allowed_actions), self.cfg)
                     for s in scales]
        self.allowed = np.asarray(self.dqns[0].q.allowed_actions, dtype=np.int64)
        self.n_updates = np.zeros(len(self.dqns), dtype=np.int64)

    def act(self, k: int, obs: np.ndarray, eps: float | np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
        """eq:epsilon_greedy with the draws of ``DQNLearner.epsilon_greedy``."""
        n = len(obs)
        explore = rng.random(n) < eps
        random_a = self.allowed[rng.integers(0, len(self.allowed), size=n)]
        if n == 0 or explore.all():
            return random_a
        return np.where(explore, random_a, self.dqns[k].q.greedy(obs))

    def update(self, buffers: list[ReplayBuffer], rng: np.random.Generator) -> np.ndarray:
        """One :meth:`PlainDQN.train_step` per policy whose buffer is ready, UAV first."""
        loss = np.full(len(self.dqns), np.nan)
        for k, (dqn, buf) in enumerate(zip(self.dqns, buffers)):
            if len(buf) >= self.cfg.learning_starts:
                loss[k] = dqn.train_step(buf, rng)
                self.n_updates[k] += 1
        return loss

    def sync(self) -> None:
        for dqn in self.dqns:
            dqn.sync_target()

    def state(self) -> dict[str, object]:
        return {"q": [d.q.state_dict() for d in self.dqns],
                "target": [d.target.state_dict() for d in self.dqns],
                "optimizer": [d.optimizer.state_dict() for d in self.dqns],
                "n_updates": torch.from_numpy(self.n_updates.copy())}

    def load_state(self, state: dict[str, object]) -> None:
        for k, d in enumerate(self.dqns):
            d.q.load_state_dict(state["q"][k])  # type: ignore[index]
            d.target.load_state_dict(state["target"][k])  # type: ignore[index]
            d.optimizer.load_state_dict(state["optimizer"][k])  # type: ignore[index]
        self.n_updates[:] = state["n_updates"].numpy()  # type: ignore[union-attr]

    def policy(self, k: int) -> QNetwork:
        return copy.deepcopy(self.dqns[k].q).eval()
