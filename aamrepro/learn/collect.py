"""From simulator steps to replay transitions: n-step returns and exits that continue.

:func:`aamrepro.learn.train.train` flies B episodes x N slots a step at a time; after every
step each agent that flew has a one-step transition (S_t, a_t, r_t, S_{t+1}, d_t).
:class:`TransitionWriter` turns those into what the replay buffers of its type store:

* ``dqn.n_step = 1`` (the paper): each one-step transition as it comes, in the order the
  training loop has always written them (agents of a type in slot order, step after step).
* ``dqn.n_step = n > 1`` (model §19 A9): per agent, a window of its last n steps; once full, the
  oldest becomes (S_t, a_t, R, S_{t+n}, d, n) with R = sum_{i<n} gamma^i r_{t+i}
  (:func:`aamrepro.learn.td.n_step_returns`). When the agent's trajectory is cut -- its flight
  ends (terminal or not) or the horizon T is reached -- every step still in its window is
  written with the return up to the cut and k = the steps to it (d as at the cut; no transition
  reaches past the end of an agent's flight or of the episode). Windows never outlive an
  episode, so checkpoints (taken between episodes) need not store them.
* ``env.exit_continues`` (model §19 A8): an agent that exits validly has a non-terminal
  transition (``StepResult.terminal``); its S' is the observation of the state at the exit
  (:meth:`aamrepro.sim.core.Simulator.observe_at_exit`), not the zero row of a departed
  agent, so that its target bootstraps from where it left.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from aamrepro.learn import td
from aamrepro.learn.dqn import ReplayBuffer
from aamrepro.sim.core import StepResult

__all__ = ["TransitionWriter"]


class TransitionWriter:
    """Writes the transitions of one batch of episodes (shape (B, N)) into the replay buffers.

    ``buffers[k]`` receives the transitions of the agents of type k; ``n_step`` and ``gamma``
    are ``dqn.n_step`` and ``dqn.gamma``. Make one per :meth:`Simulator.reset` and call
    :meth:`add` after every step.
    """

    def __init__(self, buffers: Sequence[ReplayBuffer], shape: tuple[int, int], obs_dim: int,
                 n_step: int = 1, gamma: float = 0.99) -> None:
        if n_step < 1:
            raise ValueError(f"n_step = {n_step}; must be >= 1")
        self.buffers = list(buffers)
        self.n_step, self.gamma = int(n_step), float(gamma)
        if n_step > 1:
            b, n = shape
            self._obs = np.zeros((b, n, n_step, obs_dim), dtype=np.float32)
            self._act = np.zeros((b, n, n_step), dtype=np.int64)
            self._rew = np.zeros((b, n, n_step), dtype=np.float64)
            self._len = np.zeros((b, n), dtype=np.int64)  # steps in each agent's window

    def pending(self) -> int:
        """Steps still waiting in the windows (0 between episodes)."""
        return 0 if self.n_step == 1 else int(self._len.sum())

    def add(self, masks: Sequence[np.ndarray], obs: np.ndarray, actions: np.ndarray,
            res: StepResult, next_obs: np.ndarray,
            exit_obs: Callable[[np.ndarray], np.ndarray] | None = None) -> None:
        """Write the step's transitions: ``masks[k]`` (B, N) = the agents of type k that flew,
        ``obs`` / ``actions`` what they saw and did, ``res`` the step's result and ``next_obs``
        the observation of the new state. ``exit_obs(exited)`` gives the observation at the
        exit of the slots ``exited`` (needed only where ``res.exit_truncated`` has one)."""
        terminal = res.terminal
        if res.exit_continues:
            exited = res.exit_truncated
            if exited.any():
                if exit_obs is None:
                    raise ValueError("env.exit_continues: a valid exit needs exit_obs (the "
                                     "observation it bootstraps from)")
                next_obs = np.where(exited[..., None], exit_obs(exited), next_obs)
        if self.n_step == 1:
            for k, m in enumerate(masks):
                if m.any():
                    self.buffers[k].add_batch(obs[m], actions[m], res.reward[m], next_obs[m],
                                              terminal[m])
            return
        self._add_n_step(masks, obs, actions, res, next_obs, terminal)

    def _add_n_step(self, masks: Sequence[np.ndarray], obs: np.ndarray, actions: np.ndarray,
                    res: StepResult, next_obs: np.ndarray, terminal: np.ndarray) -> None:
        n = self.n_step
        flew = np.zeros(self._len.shape, dtype=bool)
        for m in masks:
            flew |= m
        # append the step to the windows of the agents that flew
        b_idx, s_idx = np.nonzero(flew)
        pos = self._len[b_idx, s_idx]
        self._obs[b_idx, s_idx, pos] = obs[b_idx, s_idx]
        self._act[b_idx, s_idx, pos] = actions[b_idx, s_idx]
        self._rew[b_idx, s_idx, pos] = res.reward[b_idx, s_idx]
        self._len[b_idx, s_idx] = pos + 1
        # the trajectory is cut where the flight ended or the horizon is reached
        cut = flew & (res.done | res.truncated)
        full = flew & (self._len == n)
        # entries written now: all of a cut window, else the oldest of a full one
        n_out = np.where(cut, self._len, np.where(full, 1, 0))
        for k, m in enumerate(masks):
            for j in range(n):  # j-th oldest entry of every window that writes one
                sel = m & (n_out > j)
                if not sel.any():
                    break
                # R_j covers the rewards j .. len-1 of the window (len - j >= 1 here)
                r_j = self._masked_return(sel, j)
                self.buffers[k].add_batch(self._obs[sel][:, j], self._act[sel][:, j], r_j,
                                          next_obs[sel], terminal[sel],
                                          steps=self._len[sel] - j)
        # shift full windows that were not cut by one; empty cut windows
        shift = full & ~cut
        if shift.any():
            self._obs[shift] = np.roll(self._obs[shift], -1, axis=1)
            self._act[shift] = np.roll(self._act[shift], -1, axis=1)
            self._rew[shift] = np.roll(self._rew[shift], -1, axis=1)
            self._len[shift] -= 1
        self._len[cut] = 0

    def _masked_return(self, sel: np.ndarray, j: int) -> np.ndarray:
        """R = sum_{i=j}^{len-1} gamma^(i-j) r_i of the windows ``sel`` (entries past a window's
        length are ignored)."""
        rew = self._rew[sel]  # (M, n)
        length = self._len[sel]
        valid = np.arange(self.n_step)[None, :] < length[:, None]
        return td.n_step_returns(np.where(valid, rew, 0.0)[:, j:], self.gamma)[:, 0]
