"""The Q-network's numpy side: forward pass, allowed-action sets and the greedy argmax.

Torch-free on purpose: evaluation workers (:class:`aamrepro.evaluation.trained.DQNPolicy`) evaluate
the trained networks with :func:`numpy_forward` and never import torch, while
:mod:`aamrepro.learn.dqn` (which trains them) re-exports these same functions. One forward pass,
one allowed-set rule.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["allowed_tuple", "allowed_action_mask", "additive_mask", "greedy_actions",
           "numpy_forward"]


def allowed_tuple(allowed: Sequence[int] | np.ndarray | Any | None,
                  n_actions: int) -> tuple[int, ...]:
    """The allowed set as a sorted tuple of distinct ints in [0, n_actions); None = all.

    Raises ``ValueError`` naming the set and the allowed range for an empty set, a repeated
    action or an action outside [0, n_actions - 1] (docs/deviations.md D13).
    """
    if allowed is None:
        return tuple(range(n_actions))
    vals = [int(a) for a in np.asarray(allowed).reshape(-1)]
    out = tuple(sorted(set(vals)))
    if not out or len(out) != len(vals) or out[0] < 0 or out[-1] >= n_actions:
        raise ValueError(f"allowed actions {vals} must be a non-empty set of distinct actions "
                         f"in [0, {n_actions - 1}]")
    return out


def allowed_action_mask(allowed: Sequence[int] | None, n_actions: int = 14) -> np.ndarray:
    """Boolean (n_actions,) mask of the allowed actions (``None`` = all allowed)."""
    mask = np.zeros(n_actions, dtype=bool)
    mask[list(allowed_tuple(allowed, n_actions))] = True
    return mask


def additive_mask(allowed: Sequence[int] | None, n_actions: int = 14) -> np.ndarray | None:
    """float32 (n_actions,) mask to add to Q-values: 0 where allowed, -inf elsewhere, so that an
    argmax never picks a disallowed action; ``None`` when every action is allowed (no mask, the
    unmasked code path of D13)."""
    mask = allowed_action_mask(allowed, n_actions)
    if mask.all():
        return None
    return np.where(mask, np.float32(0.0), np.float32(-np.inf)).astype(np.float32)


def greedy_actions(q: np.ndarray, allowed: Sequence[int] | None = None) -> np.ndarray:
    """argmax over the last axis of ``q`` among the ``allowed`` actions (eq:greedy_action;
    ``None`` = all; ties -> the lowest index, as np/torch argmax). Disallowed actions are never
    returned, whatever their Q-value."""
    q = np.asarray(q)
    n = q.shape[-1]
    allowed_t = allowed_tuple(allowed, n)
    if len(allowed_t) == n:
        return np.argmax(q, axis=-1)
    return np.argmax(np.where(allowed_action_mask(allowed_t, n), q, -np.inf), axis=-1)


def numpy_forward(weights: Sequence[np.ndarray], biases: Sequence[np.ndarray],
                  obs_scale: np.ndarray, obs: np.ndarray,
                  allowed_actions: Sequence[int] | None = None) -> np.ndarray:
    """Q(S, .) of the MLP of tab:dqn_architecture: ``x = obs * obs_scale`` (model §7 [A]), then
    ``x @ W + b`` per layer (``weights[l]`` is (in, out)) with ReLU between layers.

    Equals :class:`aamrepro.learn.dqn.QNetwork` to float tolerance (tests compare them). With
    ``allowed_actions`` (e.g. a loaded network's ``allowed_actions``), the Q-values of the
    other actions are set to -inf, so an argmax never picks them; ``None`` (or all actions)
    returns the plain Q-values. (The entry points set OPENBLAS_NUM_THREADS=1 unless it is set,
    :mod:`aamrepro.numerics`: OpenBLAS would otherwise thread even ~100 x 128 matmuls, much
    slower on a busy CPU.)
    """
    h = np.asarray(obs, dtype=np.float32) * obs_scale
    last = len(weights) - 1
    for i, (w, b) in enumerate(zip(weights, biases)):
        h = h @ w
        h += b
        if i < last:
            np.maximum(h, 0.0, out=h)
    mask = None if allowed_actions is None else additive_mask(allowed_actions, h.shape[-1])
    if mask is not None:
        h += mask
    return h
