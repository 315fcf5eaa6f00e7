"""The fast learner against the plain textbook DQN update (aamrepro.learn.reference, model §12).

From the same initial weights and the same mini-batches, a few gradient steps of the stacked,
hand-differentiated :class:`aamrepro.learn.dqn.DQNLearner` (one bmm per layer for both
policies, manual backward, fused Adam on packed rows) give the losses and weights of two
independent :class:`aamrepro.learn.reference.PlainDQN` (nn.Module, autograd, nn.MSELoss,
torch.optim.Adam), with all actions allowed, with a restricted action set, and with gradient
clipping.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from aamrepro.config import DQNConfig
from aamrepro.learn.dqn import OBS_DIM, DQNLearner, ReplayBuffer
from aamrepro.learn.reference import PlainDQN

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py

NO_LANDING = (0, 1, 2, 3, 6, 7, 8, 9, 10, 11, 12, 13)


def learner(**cfg: object) -> DQNLearner:
    scales = np.linspace(0.5, 2.0, 2 * OBS_DIM, dtype=np.float32).reshape(2, OBS_DIM)
    return DQNLearner(scales, DQNConfig(**cfg), torch.Generator().manual_seed(3))


def batch(rng: np.random.Generator, allowed: tuple[int, ...], n: int = 64
          ) -> tuple[np.ndarray, ...]:
    return (rng.standard_normal((n, OBS_DIM)).astype(np.float32),
            rng.choice(allowed, size=n),
            rng.standard_normal(n).astype(np.float32),
            rng.standard_normal((n, OBS_DIM)).astype(np.float32),
            rng.random(n) < 0.2)


def assert_same_weights(lrn: DQNLearner, plain: list[PlainDQN]) -> None:
    for k, ref in enumerate(plain):
        got = lrn.policy(k).state_dict()
        for name, want in ref.q.state_dict().items():
            torch.testing.assert_close(got[name], want, rtol=1e-4, atol=2e-6, msg=name)


@pytest.mark.parametrize("cfg", [{}, {"allowed_actions": NO_LANDING}, {"grad_clip": 0.05}],
                         ids=["all-actions", "no-landing", "grad-clip"])
def test_fast_learner_equals_plain_dqn_batch_by_batch(cfg: dict) -> None:
    lrn = learner(lr=1e-3, **cfg)  # a larger lr than the paper's makes divergence visible
    plain = [PlainDQN(lrn.policy(k), lrn.cfg) for k in range(2)]
    allowed = tuple(lrn.cfg.allowed_actions)
    rng = np.random.default_rng(1)
    for step in range(12):
        want = []
        for k in range(2):
            b = batch(rng, allowed)
            lrn.set_batch(k, *b)
            want.append(plain[k].update(*b))
        loss = lrn.step((0, 1))
        np.testing.assert_allclose(loss, want, rtol=1e-4, atol=1e-6, err_msg=f"step {step}")
        if step == 6:  # the target sync, in the middle
            lrn.sync_target()
            for p in plain:
                p.sync_target()
    assert_same_weights(lrn, plain)


def test_fast_learner_samples_and_updates_as_plain_dqn() -> None:
    """Through the replay buffers: :meth:`DQNLearner.update` samples one batch per ready
    policy in policy order from one Generator; two PlainDQNs drawing from a Generator in the
    same state, policy after policy, sample the same transitions and end with the same
    weights. A policy whose buffer is below ``learning_starts`` is left alone by both."""
    lrn = learner(learning_starts=300)
    plain = [PlainDQN(lrn.policy(k), lrn.cfg) for k in range(2)]
    data = np.random.default_rng(2)
    bufs = [ReplayBuffer(1000), ReplayBuffer(1000)]
    for buf, n in zip(bufs, (500, 100)):  # the eVTOL buffer is not ready yet
        buf.add_batch(*batch(data, tuple(range(14)), n))
    rng_fast, rng_plain = np.random.default_rng(9), np.random.default_rng(9)
    for _ in range(5):
        loss = lrn.update(bufs, rng_fast)
        want = plain[0].train_step(bufs[0], rng_plain)
        assert loss[0] == pytest.approx(want, rel=1e-4, abs=1e-6)
        assert np.isnan(loss[1])
    assert_same_weights(lrn, plain)  # policy 1: both untouched
    assert lrn.n_updates.tolist() == [5, 0]
