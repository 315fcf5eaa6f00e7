"""Seeds as an axis (D81): S seeds x 2 aircraft types as one stacked learner of 2S policies.

:class:`~aamrepro.learn.dqn.DQNLearner` already keeps K independent DQNs as rows of one
parameter tensor, every layer one batched matmul over the rows. :class:`StackedLearner` takes
K = 2S: rows 2s and 2s + 1 are seed s's UAV and eVTOL policies (their targets the rows 2S + 2s,
2S + 2s + 1), each row with its own Adam moments and step count. Each seed keeps everything
else of its own: simulator batch, replay buffers, epsilon schedule, RNG streams, checkpoint
and output folder; it trains in its own thread through a :class:`SeedLearner`, the seed's view
of the stack behind the learner seam (:class:`aamrepro.learn.seam.Learner`).

The one thing the seeds share is the gradient step. A seed that needs one samples its
mini-batches from its own buffers and replay stream into its own rows and waits at the
rendezvous; once every seed still training waits, one :meth:`DQNLearner.step` steps the rows
of all of them (the rows of a seed whose buffers are not ready, or that waits for no step,
are computed and left untouched, as a policy that is not learning yet). A seed's sequence of
environment steps, draws and gradient steps is therefore exactly what it is alone; the seeds
need not even be at the same episode (a stack resumes from checkpoints at different episodes).

Why a seed is bit-identical to training alone: rows never interact (each row's loss depends
only on its own parameters), and the kernels give a row the same bits whatever the number of
rows beside it -- measured for this torch build (MKL batched GEMM, fused Adam per tensor), at
1 and 2 intra-op threads, by tests/test_stack.py (S = 1, 2, 3, every position).

Threads: the seeds' Python runs one at a time (the GIL), but numpy and torch release it inside
their kernels, so one seed's simulator can run beside another's; the stacked update runs in
the thread of the last seed to arrive, with ``train.torch_threads`` intra-op threads.
Subnormal flushing (:func:`~aamrepro.learn.dqn.denormals_flushed`) is a per-thread CPU flag:
every seed thread sets it, as the single-seed run sets it in its one thread.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from aamrepro.config import DQNConfig
from aamrepro.learn.dqn import DQNLearner, QNetwork, ReplayBuffer
from aamrepro.learn.seam import ready_policies

__all__ = ["StackedLearner", "SeedLearner"]

#: policies per seed (UAV, eVTOL)
TYPES = 2


class StackedLearner:
    """The learners of S seeds as one :class:`DQNLearner` of 2S rows, and their rendezvous.

    ``learners`` are the seeds' own freshly built (or restored) two-policy learners: their
    states are copied into the stack's rows, so the initial weights are each seed's own draws.
    :meth:`seed` gives seed i's :class:`SeedLearner`. ``step_seconds`` accumulates the CPU time
    of the process during the stacked gradient steps (every other seed thread waits then), the
    benchmark's "update" share.
    """

    def __init__(self, learners: Sequence[DQNLearner], cfg: DQNConfig) -> None:
        if not learners:
            raise ValueError("a stack needs at least one seed")
        scales = np.concatenate([lr.obs_scales for lr in learners])
        self.learner = DQNLearner(scales, cfg, generator=torch.Generator().manual_seed(0))
        self.cfg = cfg
        self._cond = threading.Condition()
        self._live = len(learners)
        self._waiting: dict[int, list[int]] = {}
        self._results: dict[int, np.ndarray | BaseException] = {}
        self.step_seconds = 0.0
        self.steps = 0
        self.seeds = [SeedLearner(self, i) for i in range(len(learners))]
        for view, lr in zip(self.seeds, learners):
            view.load_state(lr.state_dict())

    def seed(self, i: int) -> SeedLearner:
        return self.seeds[i]

    def request(self, i: int, rows: list[int]) -> np.ndarray:
        """Seed ``i`` waits for one gradient step of ``rows`` (its batches are loaded); the
        last seed to arrive runs the step for every waiting seed. Returns the K losses."""
        with self._cond:
            self._waiting[i] = rows
            if len(self._waiting) == self._live:
                self._fire()
            while i not in self._results:
                self._cond.wait()
            out = self._results.pop(i)
        if isinstance(out, BaseException):
            raise out
        return out

    def leave(self, i: int) -> None:
        """Seed ``i`` has finished (or failed): the others no longer wait for it."""
        with self._cond:
            self._live -= 1
            if self._waiting and len(self._waiting) == self._live:
                self._fire()

    def _fire(self) -> None:
        """One stacked step over the rows of every waiting seed (the lock is held)."""
        rows = sorted(r for rs in self._waiting.values() for r in rs)
        t0 = time.process_time()
        try:
            result: np.ndarray | BaseException = self.learner.step(rows)
        except Exception as err:  # noqa: BLE001 - handed to every waiting seed
            result = err
        self.step_seconds += time.process_time() - t0
        self.steps += 1
        for i in self._waiting:
            self._results[i] = result
        self._waiting.clear()
        self._cond.notify_all()


class SeedLearner:
    """Seed ``index``'s two policies in a :class:`StackedLearner`: rows ``2 index`` (UAV) and
    ``2 index + 1`` (eVTOL). Implements :class:`aamrepro.learn.seam.Learner`; its
    :meth:`state` is a two-policy :meth:`DQNLearner.state_dict`, so a stacked run's checkpoint
    is the one the seed would write alone (and either resumes the other)."""

    def __init__(self, stack: StackedLearner, index: int) -> None:
        self.stack, self.index = stack, index
        self.rows = slice(TYPES * index, TYPES * index + TYPES)
        self._k = stack.learner.k

    @property
    def n_updates(self) -> np.ndarray:
        return self.stack.learner.n_updates[self.rows]

    def act(self, k: int, obs: np.ndarray, eps: float | np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
        return self.stack.learner.epsilon_greedy(self.rows.start + k, obs, eps, rng)

    def q_values(self, k: int, obs: np.ndarray) -> np.ndarray:
        return self.stack.learner.q_values(self.rows.start + k, obs)

    def update(self, buffers: Sequence[ReplayBuffer], rng: np.random.Generator) -> np.ndarray:
        """Sample this seed's ready policies from its buffers and ``rng`` (UAV first, as
        :meth:`DQNLearner.sample`), then wait for the stacked step."""
        ready = ready_policies(buffers, self.stack.cfg)
        if not ready:
            return np.full(TYPES, np.nan)
        rows = [self.rows.start + k for k in ready]
        for k, row in zip(ready, rows):
            self.stack.learner.sample_row(row, buffers[k], rng)
        loss = self.stack.request(self.index, rows)
        return loss[self.rows].copy()

    def leave(self) -> None:
        self.stack.leave(self.index)

    def sync(self) -> None:
        lr = self.stack.learner
        lr.target[self.rows].copy_(lr.params[self.rows])

    def state(self) -> dict[str, Any]:
        lr, r = self.stack.learner, self.rows
        return {"params": lr.params[r].clone(), "target": lr.target[r].clone(),
                "exp_avg": lr.exp_avg[r].clone(), "exp_avg_sq": lr.exp_avg_sq[r].clone(),
                "adam_steps": torch.stack(lr.adam_steps[r]).clone(),
                "n_updates": torch.from_numpy(lr.n_updates[r].copy()),
                "obs_scales": torch.from_numpy(lr.obs_scales[r].copy()),
                "sizes": list(lr.sizes)}

    def load_state(self, state: dict[str, Any]) -> None:
        lr, r = self.stack.learner, self.rows
        if list(state["sizes"]) != lr.sizes or tuple(state["params"].shape) != (
                TYPES, lr.n_params):
            raise ValueError(f"learner state has layer sizes {state['sizes']} for "
                             f"{tuple(state['params'].shape)[0]} policies; a seed of this "
                             f"stack has {lr.sizes} for {TYPES}")
        lr.params[r].copy_(state["params"])
        lr.target[r].copy_(state["target"])
        lr.exp_avg[r].copy_(state["exp_avg"])
        lr.exp_avg_sq[r].copy_(state["exp_avg_sq"])
        for j, row in enumerate(range(r.start, r.stop)):
            lr.adam_steps[row].copy_(state["adam_steps"][j])
        lr.n_updates[r] = state["n_updates"].numpy()
        lr.obs_scales[r] = state["obs_scales"].numpy()
        lr._scale2[:, 0, :] = np.concatenate([lr.obs_scales, lr.obs_scales])

    def policy(self, k: int) -> QNetwork:
        return self.stack.learner.policy(self.rows.start + k)
