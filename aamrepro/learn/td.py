"""The TD target and loss of one DQN update, written once (model §12, §19 A9).

Both learners call these functions: the fused, hand-differentiated
:class:`aamrepro.learn.dqn.DQNLearner` (which trains) and the textbook
:class:`aamrepro.learn.reference.PlainDQN` (autograd; what the fused one is tested against).
A learner variant is therefore one change here, not two. Read top to bottom, in the style of
CleanRL's ``dqn.py``; the paper's learner is every option at its default:

1. :func:`discounts` -- gamma^k (1 - d) of each stored transition: k = 1 for the paper's
   one-step target, k <= ``dqn.n_step`` for an n-step return; d = 1 where the flight ended
   (eq:terminal_target: y = r).
2. :func:`n_step_returns` -- R = sum_{i<k} gamma^i r_{t+i}, the reward part of an n-step
   transition (the collector, :mod:`aamrepro.learn.collect`, builds them).
3. :func:`bootstrap` -- max_{a' allowed} Q(S', a'; theta^-) (eq:dqn_training_target), or with
   ``dqn.double_q`` Q(S', argmax_{a' allowed} Q(S', a'; theta); theta^-) (van Hasselt et al.
   2016).
4. :func:`td_target` -- y = R + gamma^k (1 - d) * bootstrap.
5. :func:`loss_sum` / :func:`loss_grad` -- the batch's loss, ``dqn.loss``: the squared TD
   error (eq:dqn_training_loss) or the Huber loss of width ``dqn.huber_delta`` (the error
   clipping of Mnih et al. 2015), and its derivative with respect to Q(S, a) for the batch
   mean (what the fused learner back-propagates by hand; the tests check it against autograd
   of :func:`loss_sum`).

Shapes: a mini-batch lies along axis -2 with a trailing axis of 1 (``(K, B, 1)`` in the fused
learner, ``(B, 1)`` in the reference); Q-values are ``(..., B, n_actions)``.
"""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["LOSSES", "discounts", "n_step_returns", "bootstrap", "td_target", "loss_sum",
           "loss_grad"]

#: The TD losses ``dqn.loss`` may name.
LOSSES: tuple[str, ...] = ("mse", "huber")


def discounts(terminal: np.ndarray, gamma: float, steps: np.ndarray | None = None
              ) -> np.ndarray:
    """gamma^k (1 - d) per transition, float32 (0 where ``terminal``).

    ``steps`` holds k (None: 1 everywhere, the paper's one-step target). gamma^k is computed in
    float64 and rounded once, so k = 1 gives exactly ``np.float32(gamma)``.
    """
    terminal = np.asarray(terminal, dtype=bool)
    if steps is None:
        disc: np.ndarray | np.float32 = np.float32(gamma)
    else:
        disc = np.power(np.float64(gamma), np.asarray(steps, dtype=np.float64)).astype(np.float32)
    return np.where(terminal, np.float32(0.0), disc).astype(np.float32, copy=False)


def n_step_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """R_j = sum_{i >= j} gamma^(i - j) r_i for every start j of the reward sequence(s)
    ``rewards (..., k)`` (last axis = time), in float64: the return of the n-step transition
    that starts at step j and ends after the last given reward."""
    r = np.asarray(rewards, dtype=np.float64)
    out = np.empty_like(r)
    acc = np.zeros(r.shape[:-1])
    for j in range(r.shape[-1] - 1, -1, -1):  # backwards: R_j = r_j + gamma R_{j+1}
        acc = r[..., j] + gamma * acc
        out[..., j] = acc
    return out


def bootstrap(q_next_target: torch.Tensor, q_next_online: torch.Tensor | None = None,
              mask: torch.Tensor | None = None) -> torch.Tensor:
    """The value of S' (..., B, 1) that the target bootstraps from, over the allowed actions.

    ``q_next_target`` = Q(S', .; theta^-). Without ``q_next_online``: max_a' Q(S', a'; theta^-)
    (the paper). With it (= Q(S', .; theta), ``dqn.double_q``): the online network chooses
    a* = argmax_a' Q(S', a'; theta) (ties -> the lowest index) and the target network values
    it, Q(S', a*; theta^-). ``mask`` is the additive mask of ``dqn.allowed_actions`` (0 allowed,
    -inf not; None: all allowed, no mask applied).
    """
    if mask is not None:
        q_next_target = q_next_target + mask
    if q_next_online is None:
        return q_next_target.amax(dim=-1, keepdim=True)
    if mask is not None:
        q_next_online = q_next_online + mask
    best = q_next_online.argmax(dim=-1, keepdim=True)
    return q_next_target.gather(-1, best)


def td_target(reward: torch.Tensor, discount: torch.Tensor, value: torch.Tensor,
              out: torch.Tensor | None = None) -> torch.Tensor:
    """y = R + gamma^k (1 - d) * value (eq:dqn_training_target, eq:terminal_target)."""
    return torch.addcmul(reward, discount, value, out=out)


def loss_sum(td_error: torch.Tensor, loss: str = "mse", delta: float = 1.0) -> torch.Tensor:
    """The sum over the batch (axis -2) of the per-transition loss of ``td_error`` = Q(S, a) - y,
    shape (..., 1, 1); divide by the batch size for the mean.

    ``mse``: sum delta_i^2 = delta^T delta (one matmul), eq:dqn_training_loss. ``huber``:
    sum of 0.5 delta_i^2 where |delta_i| <= ``delta``, else ``delta`` (|delta_i| - 0.5 ``delta``)
    (``torch.nn.functional.huber_loss``).
    """
    if loss == "mse":
        return torch.matmul(td_error.transpose(-1, -2), td_error)
    if loss == "huber":
        per = torch.nn.functional.huber_loss(td_error, torch.zeros_like(td_error),
                                             reduction="none", delta=delta)
        return per.sum(dim=-2, keepdim=True)
    raise ValueError(f"loss = {loss!r} is not allowed; allowed: {', '.join(LOSSES)}")


def loss_grad(td_error: torch.Tensor, batch_size: int, loss: str = "mse", delta: float = 1.0
              ) -> torch.Tensor:
    """d(loss_sum / batch_size) / dQ(S, a) per transition: 2 delta_i / B (``mse``) or
    clip(delta_i, -delta, delta) / B (``huber``); y is a constant (no gradient through the
    target network)."""
    if loss == "mse":
        return td_error.mul(2.0 / batch_size)
    if loss == "huber":
        return td_error.clamp(-delta, delta).mul_(1.0 / batch_size)
    raise ValueError(f"loss = {loss!r} is not allowed; allowed: {', '.join(LOSSES)}")
