"""aamrepro.learn.dqn: schedule, network, buffer, learner (model §12).

The learner is a stacked, hand-differentiated implementation; these tests pin it to the plain
definition (two nn.Module DQNs with torch.optim.Adam) and to problems with known answers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from aamrepro.config import DQNConfig
from aamrepro.learn.dqn import (
    OBS_DIM,
    DQNLearner,
    QNetwork,
    ReplayBuffer,
    atomic_torch_save,
    denormals_flushed,
    epsilon,
    greedy_actions,
    load_policy,
    numpy_forward,
    save_policy,
)

N_ACT = 14


pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py


def make_learner(k: int = 2, seed: int = 0, **cfg: object) -> DQNLearner:
    scales = np.linspace(0.5, 2.0, k * OBS_DIM, dtype=np.float32).reshape(k, OBS_DIM)
    return DQNLearner(scales, DQNConfig(**cfg), torch.Generator().manual_seed(seed))


def random_batch(rng: np.random.Generator, n: int = 64, p_term: float = 0.2
                 ) -> tuple[np.ndarray, ...]:
    return (rng.standard_normal((n, OBS_DIM)).astype(np.float32),
            rng.integers(0, N_ACT, n),
            rng.standard_normal(n).astype(np.float32),
            rng.standard_normal((n, OBS_DIM)).astype(np.float32),
            rng.random(n) < p_term)


# ------------------------------------------------------------------------ epsilon schedule
def test_epsilon_schedule_values() -> None:
    cfg = DQNConfig()  # eps0 = 1, eps_min = 0.05, beta = 0.9995 (model §12)
    assert epsilon(1, cfg) == pytest.approx(0.9995)
    assert epsilon(2, cfg) == pytest.approx(0.9995**2)
    assert epsilon(1000, cfg) == pytest.approx(0.9995**1000)  # ~0.6064
    assert epsilon(1000, cfg) == pytest.approx(0.60645, abs=1e-4)
    # eps0 beta^e reaches eps_min at e = ln(0.05) / ln(0.9995) ~ 5990
    e_star = math.log(0.05) / math.log(0.9995)
    assert epsilon(int(e_star) - 1, cfg) > 0.05
    assert epsilon(int(e_star) + 1, cfg) == 0.05
    assert epsilon(20_000, cfg) == 0.05
    np.testing.assert_allclose(epsilon(np.array([1, 10]), cfg), [0.9995, 0.9995**10])
    custom = DQNConfig(eps_start=0.5, eps_min=0.1, eps_decay=0.5)
    assert epsilon(1, custom) == 0.25 and epsilon(3, custom) == 0.1
    with pytest.raises(ValueError, match="starts at 1"):
        epsilon(0, cfg)


# ------------------------------------------------------------------------ network
def test_qnetwork_architecture_and_fixed_scaling() -> None:
    scale = np.arange(1, OBS_DIM + 1, dtype=np.float32)
    net = QNetwork(scale)
    sizes = [(m.in_features, m.out_features) for m in net.linears]
    assert sizes == [(28, 128), (128, 128), (128, 14)]
    # obs_scale is state (saved) but not a parameter (never trained)
    assert "obs_scale" in net.state_dict()
    assert all(p.shape != (OBS_DIM,) or p is not net.obs_scale for p in net.parameters())
    assert "obs_scale" not in dict(net.named_parameters())
    x = torch.randn(5, OBS_DIM, generator=torch.Generator().manual_seed(0))
    expected = net.net(x * torch.from_numpy(scale))
    torch.testing.assert_close(net(x), expected)
    with pytest.raises(ValueError, match="shape"):
        QNetwork(np.ones(5))
    # initialised like nn.Linear (U(+-1/sqrt(fan_in))) from an explicit generator only
    state = torch.random.get_rng_state()
    a = QNetwork(generator=torch.Generator().manual_seed(1))
    b = QNetwork(generator=torch.Generator().manual_seed(1))
    assert torch.equal(torch.random.get_rng_state(), state)  # global RNG untouched
    assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(),
                                                 b.state_dict().values()))
    assert a.linears[1].weight.abs().max() <= 1 / math.sqrt(128)


def test_numpy_inference_equals_torch_forward() -> None:
    lrn = make_learner()
    rng = np.random.default_rng(1)
    obs = (rng.standard_normal((37, OBS_DIM)) * 3).astype(np.float32)
    for k in range(2):
        net = lrn.policy(k)
        with torch.no_grad():
            ref = net(torch.from_numpy(obs)).numpy()
        np.testing.assert_allclose(lrn.q_values(k, obs), ref, rtol=1e-5, atol=1e-6)
        np.testing.assert_array_equal(lrn.greedy(k, obs), ref.argmax(1))
        ws = [m.weight.detach().numpy().T for m in net.linears]
        bs = [m.bias.detach().numpy() for m in net.linears]
        np.testing.assert_allclose(numpy_forward(ws, bs, net.obs_scale.numpy(), obs), ref,
                                   rtol=1e-5, atol=1e-6)
    assert lrn.greedy(0, np.zeros((0, OBS_DIM), np.float32)).shape == (0,)


def test_init_matches_pytorch_default_bounds_and_is_seeded() -> None:
    a, b, c = make_learner(seed=3), make_learner(seed=3), make_learner(seed=4)
    assert torch.equal(a.params, b.params) and not torch.equal(a.params, c.params)
    assert torch.equal(a.params, a.target)
    for i, (fan_in, _) in enumerate([(28, 128), (128, 128), (128, 14)]):
        bound = 1 / math.sqrt(fan_in)
        assert a.w[i][:2].abs().max() <= bound and a.b[i][:2].abs().max() <= bound
        assert a.w[i][:2].abs().max() > 0.9 * bound  # uniform over the whole range
    assert not torch.equal(a.params[0], a.params[1])  # the policies are initialised apart


def test_epsilon_greedy() -> None:
    lrn = make_learner()
    rng = np.random.default_rng(2)
    obs = rng.standard_normal((500, OBS_DIM)).astype(np.float32)
    np.testing.assert_array_equal(lrn.epsilon_greedy(0, obs, 0.0, rng), lrn.greedy(0, obs))
    rand = lrn.epsilon_greedy(0, obs, 1.0, rng)
    assert set(rand.tolist()) == set(range(N_ACT))
    mixed = lrn.epsilon_greedy(1, obs, 0.3, rng)
    frac_greedy = np.mean(mixed == lrn.greedy(1, obs))
    assert 0.6 < frac_greedy < 0.85  # 0.7 + 0.3 / 14
    # the random stream does not depend on the network output
    r1, r2 = np.random.default_rng(5), np.random.default_rng(5)
    lrn.epsilon_greedy(0, obs, 0.3, r1)
    lrn.epsilon_greedy(1, obs, 0.7, r2)
    assert r1.random() == r2.random()
    assert lrn.epsilon_greedy(0, obs[:0], 0.5, rng).shape == (0,)


# ------------------------------------------------------------------------ replay buffer
def test_buffer_wraparound_and_state_dict() -> None:
    buf = ReplayBuffer(5, obs_dim=2)
    def batch(start: int, n: int) -> tuple[np.ndarray, ...]:
        v = np.arange(start, start + n, dtype=np.float32)
        return (np.stack([v, v], 1), np.arange(start, start + n), v * 10,
                np.stack([-v, -v], 1), (np.arange(start, start + n) % 2) == 0)
    buf.add_batch(*batch(0, 3))
    assert len(buf) == 3 and buf.pos == 3
    buf.add_batch(*batch(3, 4))  # 3, 4 fill slots 3, 4; 5, 6 overwrite slots 0, 1
    assert len(buf) == 5 and buf.pos == 2
    np.testing.assert_array_equal(buf.action, [5, 6, 2, 3, 4])
    np.testing.assert_array_equal(buf.obs[:, 0], [5, 6, 2, 3, 4])
    np.testing.assert_array_equal(buf.next_obs[:, 1], [-5, -6, -2, -3, -4])
    np.testing.assert_array_equal(buf.reward, [50, 60, 20, 30, 40])
    np.testing.assert_array_equal(buf.terminal, [False, True, True, False, True])
    buf.add_batch(*batch(10, 12))  # more than the capacity: only the newest 5 (17..21) stay
    assert len(buf) == 5
    order = (buf.pos + np.arange(5)) % 5  # oldest first
    np.testing.assert_array_equal(buf.action[order], np.arange(17, 22))
    buf.add_batch(*batch(0, 0))  # empty batch is a no-op
    assert len(buf) == 5
    other = ReplayBuffer(5, obs_dim=2)
    other.load_state_dict(buf.state_dict())
    for name in ("obs", "next_obs", "action", "reward", "terminal"):
        np.testing.assert_array_equal(getattr(other, name), getattr(buf, name))
    assert (other.pos, other.size) == (buf.pos, buf.size)
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(4, obs_dim=2).load_state_dict(buf.state_dict())
    idx = buf.sample_indices(np.random.default_rng(0), 1000)
    assert idx.min() == 0 and idx.max() == 4
    with pytest.raises(ValueError, match="empty"):
        ReplayBuffer(3).sample_indices(np.random.default_rng(0), 2)


def test_buffer_samples_only_filled_part() -> None:
    buf = ReplayBuffer(100, obs_dim=OBS_DIM)
    rng = np.random.default_rng(0)
    buf.add_batch(*random_batch(rng, 7))
    assert buf.sample_indices(rng, 500).max() == 6


# ------------------------------------------------------------------------ targets
def step_with_constant_target(lrn: DQNLearner, c: torch.Tensor) -> None:
    """One step of both policies on the same 4-transition batch (rewards 1, -2, 0.5, 3; rows
    0 and 3 terminal) against target networks whose output is the constant vector ``c``."""
    lrn.target.zero_()
    for k in range(2):
        lrn.b[-1][2 + k, 0].copy_(c)
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((4, OBS_DIM)).astype(np.float32)
    reward = np.array([1.0, -2.0, 0.5, 3.0], np.float32)
    terminal = np.array([True, False, False, True])
    for k in range(2):
        lrn.set_batch(k, obs, np.array([0, 3, 13, 7]), reward, obs, terminal)
    lrn.step((0, 1))


def test_terminal_and_bootstrap_targets_hand_checked() -> None:
    """y = r + gamma max_a' Q(S', a'; theta^-) (eq:dqn_training_target), y = r when terminal
    (eq:terminal_target); a horizon-truncated transition is stored non-terminal, bootstraps."""
    lrn = make_learner(batch_size=4)
    # target network = constant output c: zero weights, last bias c -> max_a' Q' = 2.5;
    # rows 0 and 3 terminal, row 2 truncated at T -> stored non-terminal
    step_with_constant_target(lrn, torch.linspace(-1.0, 2.5, N_ACT))
    expected = np.array([1.0, -2.0 + 0.99 * 2.5, 0.5 + 0.99 * 2.5, 3.0], np.float32)
    np.testing.assert_allclose(lrn._y.numpy()[:, :, 0], [expected, expected], rtol=1e-6)


# ------------------------------------------------------------------------ equivalence
class PlainDQN:
    """The textbook definition: nn.Module, autograd, torch.optim.Adam (CleanRL's dqn.py)."""

    def __init__(self, net: QNetwork, lr: float, gamma: float) -> None:
        self.q = net
        self.target = QNetwork(net.obs_scale, hidden=(128, 128))
        self.target.load_state_dict(net.state_dict())
        self.opt = torch.optim.Adam(self.q.parameters(), lr=lr)
        self.gamma = gamma

    def step(self, obs, act, rew, nxt, term) -> float:  # noqa: ANN001
        with torch.no_grad():
            tmax = self.target(torch.from_numpy(nxt)).max(1).values
            y = torch.from_numpy(rew) + self.gamma * tmax * (1 - torch.from_numpy(
                term.astype(np.float32)))
        q = self.q(torch.from_numpy(obs)).gather(1, torch.from_numpy(act)[:, None]).squeeze(1)
        loss = torch.nn.functional.mse_loss(q, y)
        self.opt.zero_grad()
        loss.backward()
        self.opt.step()
        return float(loss.detach())

    def sync(self) -> None:
        self.target.load_state_dict(self.q.state_dict())


def test_stacked_learner_equals_two_independent_dqns() -> None:
    """Stacked bmm + manual backward + per-row fused Adam == two plain DQNs, batch by batch,
    including a policy that does not learn for a while (its weights and Adam state must not
    move) and a target sync in the middle."""
    lrn = make_learner(lr=1e-3)  # a larger lr makes any divergence visible sooner
    plain = [PlainDQN(lrn.policy(k), lr=1e-3, gamma=0.99) for k in range(2)]
    rng = np.random.default_rng(7)
    frozen_before = lrn.params[1].clone()
    for step in range(40):
        active = (0,) if step < 10 else (0, 1)  # eVTOL policy starts learning at step 10
        losses_ref = {}
        for k in active:
            b = random_batch(rng)
            lrn.set_batch(k, *b)
            losses_ref[k] = plain[k].step(*b)
        loss = lrn.step(active)
        for k in active:
            assert loss[k] == pytest.approx(losses_ref[k], rel=1e-4, abs=1e-6)
        if step < 10:
            assert np.isnan(loss[1])
            assert torch.equal(lrn.params[1], frozen_before)
            assert float(lrn.adam_steps[1]) == 0 and float(lrn.exp_avg[1].abs().sum()) == 0
        if step == 25:
            lrn.sync_target()
            for p in plain:
                p.sync()
    assert lrn.n_updates.tolist() == [40, 30]
    for k in range(2):
        got = lrn.policy(k).state_dict()
        for name, ref in plain[k].q.state_dict().items():
            torch.testing.assert_close(got[name], ref, rtol=1e-4, atol=2e-6)


def test_manual_gradient_equals_autograd() -> None:
    lrn = make_learner(k=1)
    net = lrn.policy(0)
    target = lrn.policy(0)
    rng = np.random.default_rng(3)
    obs, act, rew, nxt, term = random_batch(rng)
    lrn.set_batch(0, obs, act, rew, nxt, term)
    lrn.step((0,))
    with torch.no_grad():
        y = torch.from_numpy(rew) + 0.99 * target(torch.from_numpy(nxt)).max(1).values * (
            1 - torch.from_numpy(term.astype(np.float32)))
    q = net(torch.from_numpy(obs)).gather(1, torch.from_numpy(act)[:, None]).squeeze(1)
    torch.nn.functional.mse_loss(q, y).backward()
    for i, lin in enumerate(net.linears):
        torch.testing.assert_close(lrn.grad_w[i][0].t(), lin.weight.grad, rtol=1e-4, atol=1e-6)
        torch.testing.assert_close(lrn.grad_b[i][0, 0], lin.bias.grad, rtol=1e-4, atol=1e-6)


def test_grad_clip_matches_clip_grad_norm() -> None:
    lrn = make_learner(k=1, grad_clip=0.01)
    net = lrn.policy(0)
    b = random_batch(np.random.default_rng(4))
    lrn.set_batch(0, *b)
    lrn.step((0,))
    ref = PlainDQN(net, lr=1e-4, gamma=0.99)
    obs, act, rew, nxt, term = b
    with torch.no_grad():
        y = torch.from_numpy(rew) + 0.99 * ref.target(torch.from_numpy(nxt)).max(1).values * (
            1 - torch.from_numpy(term.astype(np.float32)))
    q = net(torch.from_numpy(obs)).gather(1, torch.from_numpy(act)[:, None]).squeeze(1)
    torch.nn.functional.mse_loss(q, y).backward()
    torch.nn.utils.clip_grad_norm_(net.parameters(), 0.01)
    torch.testing.assert_close(lrn.grad_w[0][0].t(), net.linears[0].weight.grad,
                               rtol=1e-4, atol=1e-7)


# ------------------------------------------------------------------------ learning
def test_update_reduces_td_error_on_fixed_batch() -> None:
    lrn = make_learner(k=2)
    b = random_batch(np.random.default_rng(5))
    losses = []
    for _ in range(100):
        for k in range(2):
            lrn.set_batch(k, *b)  # step() consumes the batch (scales it in place)
        losses.append(lrn.step((0, 1)))
    losses = np.array(losses)
    assert np.all(losses[-1] < 0.75 * losses[0])
    assert np.all(np.diff(losses[:, 0])[:20] < 0)  # monotone at first, with lr 1e-4


def chain_mdp_buffer(n_copies: int) -> ReplayBuffer:
    """3-state chain: action 0 moves right (from state 2 it ends the episode with r = 1);
    every other action stays with r = 0. Q*(s, 0) = gamma^(2-s), Q*(s, a>0) = gamma^(3-s)."""
    buf = ReplayBuffer(3 * N_ACT * n_copies)
    eye = np.zeros((3, OBS_DIM), np.float32)
    eye[np.arange(3), np.arange(3)] = 1.0
    for _ in range(n_copies):
        for s in range(3):
            acts = np.arange(N_ACT)
            nxt = np.where(acts == 0, min(s + 1, 2), s)
            term = (acts == 0) & (s == 2)
            rew = term.astype(np.float32)
            next_obs = eye[nxt] * (~term)[:, None]
            buf.add_batch(np.repeat(eye[s:s + 1], N_ACT, 0), acts, rew, next_obs, term)
    return buf


def test_learner_solves_chain_mdp() -> None:
    gamma = 0.9
    lrn = make_learner(k=1, lr=1e-3, gamma=gamma, learning_starts=64)
    lrn.obs_scales[:] = 1.0
    lrn._scale2[:] = 1.0
    buf = chain_mdp_buffer(4)
    rng = np.random.default_rng(0)
    with denormals_flushed():
        for i in range(1, 1201):
            lrn.update([buf], rng)
            if i % 100 == 0:
                lrn.sync_target()
    eye = np.eye(3, OBS_DIM, dtype=np.float32)
    q = lrn.q_values(0, eye)
    q_star = np.array([[gamma ** (2 - s)] + [gamma ** (3 - s)] * (N_ACT - 1) for s in range(3)])
    np.testing.assert_array_equal(q.argmax(1), [0, 0, 0])
    np.testing.assert_allclose(q, q_star, atol=0.02)


def test_learner_solves_contextual_bandit() -> None:
    """Terminal-only task: context c in {0, 1}; r = 1 if a == c else 0. Q*(c, a) = [a == c]."""
    lrn = make_learner(k=2, lr=1e-3, learning_starts=64)
    rng = np.random.default_rng(1)
    bufs = [ReplayBuffer(2000), ReplayBuffer(2000)]
    for k, buf in enumerate(bufs):
        ctx = rng.integers(0, 2, 2000)
        obs = np.zeros((2000, OBS_DIM), np.float32)
        obs[np.arange(2000), ctx] = 1.0
        acts = rng.integers(0, N_ACT, 2000)
        rew = ((acts == ctx) if k == 0 else (acts == 1 - ctx)).astype(np.float32)
        buf.add_batch(obs, acts, rew, np.zeros_like(obs), np.ones(2000, bool))
    with denormals_flushed():
        for _ in range(800):
            lrn.update(bufs, rng)
    ctx_obs = np.eye(2, OBS_DIM, dtype=np.float32)
    np.testing.assert_array_equal(lrn.greedy(0, ctx_obs), [0, 1])
    np.testing.assert_array_equal(lrn.greedy(1, ctx_obs), [1, 0])
    q0 = lrn.q_values(0, ctx_obs)
    np.testing.assert_allclose(q0[[0, 1], [0, 1]], [1.0, 1.0], atol=0.1)


def test_policies_below_learning_starts_are_not_updated() -> None:
    lrn = make_learner(learning_starts=50, batch_size=32)
    rng = np.random.default_rng(0)
    bufs = [ReplayBuffer(100), ReplayBuffer(100)]
    bufs[0].add_batch(*random_batch(rng, 60))
    bufs[1].add_batch(*random_batch(rng, 49))
    before = lrn.params.clone()
    loss = lrn.update(bufs, rng)
    assert not np.isnan(loss[0]) and np.isnan(loss[1])
    assert not torch.equal(lrn.params[0], before[0])
    assert torch.equal(lrn.params[1], before[1])
    assert torch.equal(lrn.target, before)  # targets move only at sync
    empty = [ReplayBuffer(100), ReplayBuffer(100)]
    assert np.isnan(lrn.update(empty, rng)).all()


# ------------------------------------------------------------------------ persistence
def test_learner_state_dict_roundtrip_continues_identically() -> None:
    a = make_learner(seed=1)
    rng = np.random.default_rng(0)
    bufs = [ReplayBuffer(200), ReplayBuffer(200)]
    for b in bufs:
        b.add_batch(*random_batch(rng, 200))
    a.cfg = DQNConfig(learning_starts=64)
    for _ in range(5):
        a.update(bufs, rng)
    b = make_learner(seed=99, learning_starts=64)
    b.load_state_dict(a.state_dict())
    ra, rb = np.random.default_rng(3), np.random.default_rng(3)
    for _ in range(5):
        np.testing.assert_array_equal(a.update(bufs, ra), b.update(bufs, rb))
    assert torch.equal(a.rows, b.rows) and torch.equal(a.exp_avg_sq, b.exp_avg_sq)
    with pytest.raises(ValueError, match="layer sizes"):
        make_learner(k=1).load_state_dict(a.state_dict())


def test_save_and_load_policy(tmp_path) -> None:  # noqa: ANN001
    lrn = make_learner()
    path = tmp_path / "policy.pt"
    save_policy(path, lrn.policy(1), config={"dqn": {"lr": 1e-4}}, kind="evtol")
    net = load_policy(path)
    obs = np.random.default_rng(0).standard_normal((9, OBS_DIM)).astype(np.float32)
    with torch.no_grad():
        np.testing.assert_allclose(net(torch.from_numpy(obs)).numpy(), lrn.q_values(1, obs),
                                   rtol=1e-5, atol=1e-6)
    payload = torch.load(path, weights_only=True)
    assert payload["kind"] == "evtol" and payload["config"]["dqn"]["lr"] == 1e-4
    torch.testing.assert_close(payload["obs_scale"], torch.from_numpy(lrn.obs_scales[1]))
    assert [p.name for p in tmp_path.iterdir()] == ["policy.pt"]  # no temp file left


# ------------------------------------------------------------------------ allowed actions (D13)
NO_LANDING = tuple(a for a in range(N_ACT) if a not in (4, 5))


def favour(lrn: DQNLearner, actions: tuple[int, ...], by: float = 1e3) -> None:
    """Raise the last-layer bias of ``actions`` in every row (online and target), so that
    they have the highest Q-value for every input."""
    with torch.no_grad():
        for a in actions:
            lrn.b[-1][:, 0, a] += by


@pytest.mark.parametrize(("value", "match"), [
    ([], "empty"),
    ([0, 3, 3], "repeats"),
    ([0, 14], r"allowed_actions\[1\] = 14 is out of range; allowed range \[0, 13\]"),
    ([0, -1], r"allowed_actions\[1\] = -1 is out of range"),
    ([1, 2, 3], r"must include 0 \(maintain\).*\[0, 13\]"),
    ([0, 2.5], "wrong type"),
    (7, "wrong type"),
])
def test_allowed_actions_validation(value: object, match: str) -> None:
    from aamrepro.config import Config, ConfigError

    with pytest.raises(ConfigError, match=r"DQNConfig\.allowed_actions") as err:
        DQNConfig(allowed_actions=value)
    assert err.match(match)
    with pytest.raises(ConfigError, match="allowed_actions"):  # from a params mapping too
        Config.from_dict({"dqn": {"allowed_actions": value}})


def test_allowed_actions_default_and_canonical_order() -> None:
    assert DQNConfig().allowed_actions == tuple(range(14))
    assert DQNConfig(allowed_actions=[5, 0, 13]).allowed_actions == (0, 5, 13)  # sorted
    assert DQNConfig(allowed_actions=[0]).allowed_actions == (0,)
    assert DQNConfig(allowed_actions=NO_LANDING).to_dict()["allowed_actions"] == list(NO_LANDING)


def test_epsilon_greedy_never_picks_a_disallowed_action() -> None:
    lrn = make_learner(allowed_actions=NO_LANDING)
    favour(lrn, (4, 5))  # the greedy choice would be a landing if it were allowed
    rng = np.random.default_rng(8)
    obs = rng.standard_normal((4000, OBS_DIM)).astype(np.float32)
    for k in range(2):
        for eps in (1.0, 0.5, 0.05, 0.0):
            a = lrn.epsilon_greedy(k, obs, eps, rng)
            assert not np.isin(a, (4, 5)).any()
        rand = lrn.epsilon_greedy(k, obs, 1.0, rng)
        counts = np.bincount(rand, minlength=N_ACT)
        assert set(np.flatnonzero(counts)) == set(NO_LANDING)  # every allowed one is drawn
        # uniform over the 12 allowed: 4000 / 12 = 333 each (binomial sd ~ 17.6)
        assert np.all(np.abs(counts[list(NO_LANDING)] - 4000 / 12) < 6 * 17.6)
    eps_vec = np.linspace(0.0, 1.0, len(obs))  # per-agent epsilons, as train passes them
    assert not np.isin(lrn.epsilon_greedy(0, obs, eps_vec, rng), (4, 5)).any()
    # the random stream consumed does not depend on the allowed set: n uniforms + n integers
    full = make_learner()
    r1, r2 = np.random.default_rng(5), np.random.default_rng(5)
    lrn.epsilon_greedy(0, obs, 0.3, r1)
    full.epsilon_greedy(0, obs, 0.3, r2)
    assert r1.random() == r2.random()


def test_greedy_is_the_best_allowed_action() -> None:
    masked, full = make_learner(allowed_actions=NO_LANDING), make_learner()
    favour(masked, (4,))
    favour(full, (4,))
    favour(masked, (9,), by=10.0)  # the best allowed action: 9 (second highest Q)
    favour(full, (9,), by=10.0)
    obs = np.random.default_rng(1).standard_normal((64, OBS_DIM)).astype(np.float32)
    for k in range(2):
        q = masked.q_values(k, obs)
        assert (q.argmax(1) == 4).all()  # a disallowed action has the highest Q ...
        assert (masked.greedy(k, obs) == 9).all()  # ... and is never chosen
        assert (full.greedy(k, obs) == 4).all()  # with all 14 allowed, it would be
        assert (masked.epsilon_greedy(k, obs, 0.0, np.random.default_rng(0)) == 9).all()
    # without the bias trick: the argmax of Q over the allowed columns, on random weights
    plain = make_learner(seed=5, allowed_actions=(0, 2, 7, 13))
    q = plain.q_values(0, obs)
    cols = np.array([0, 2, 7, 13])
    np.testing.assert_array_equal(plain.greedy(0, obs), cols[q[:, cols].argmax(1)])
    # the exported network and the numpy path choose the same way
    net = masked.policy(1)
    assert net.allowed_actions == NO_LANDING
    assert (net.greedy(obs) == 9).all()
    ws = [m.weight.detach().numpy().T for m in net.linears]
    bs = [m.bias.detach().numpy() for m in net.linears]
    qn = numpy_forward(ws, bs, net.obs_scale.numpy(), obs, allowed_actions=NO_LANDING)
    assert np.isneginf(qn[:, [4, 5]]).all() and np.isfinite(qn[:, list(NO_LANDING)]).all()
    assert (qn.argmax(1) == 9).all()
    q_full = numpy_forward(ws, bs, net.obs_scale.numpy(), obs)
    assert (greedy_actions(q_full, NO_LANDING) == 9).all()
    assert (greedy_actions(q_full) == 4).all()


def test_target_max_is_over_the_allowed_actions() -> None:
    """y = r + gamma max_{a' allowed} Q(S', a'; theta^-): the landings' larger target values
    must not enter the bootstrap."""
    lrn = make_learner(batch_size=4, allowed_actions=NO_LANDING)
    c = torch.linspace(-1.0, 2.5, N_ACT)
    c[4], c[5] = 10.0, 9.0  # the largest target values belong to disallowed actions
    step_with_constant_target(lrn, c)
    expected = np.array([1.0, -2.0 + 0.99 * 2.5, 0.5 + 0.99 * 2.5, 3.0], np.float32)
    np.testing.assert_allclose(lrn._y.numpy()[:, :, 0], [expected, expected], rtol=1e-6)


def test_masked_gradient_equals_autograd_with_masked_target() -> None:
    lrn = make_learner(k=1, allowed_actions=NO_LANDING)
    favour(lrn, (4, 5), by=5.0)
    net, target = lrn.policy(0), lrn.policy(0)
    rng = np.random.default_rng(3)
    obs, _, rew, nxt, term = random_batch(rng)
    act = rng.choice(NO_LANDING, size=len(rew))
    lrn.set_batch(0, obs, act, rew, nxt, term)
    loss = lrn.step((0,))
    cols = torch.tensor(NO_LANDING)
    with torch.no_grad():
        tq = target(torch.from_numpy(nxt))
        assert (tq.argmax(1) >= 4).all() and (tq.argmax(1) <= 5).all()
        y = torch.from_numpy(rew) + 0.99 * tq[:, cols].max(1).values * (
            1 - torch.from_numpy(term.astype(np.float32)))
    q = net(torch.from_numpy(obs)).gather(1, torch.from_numpy(act)[:, None]).squeeze(1)
    ref = torch.nn.functional.mse_loss(q, y)
    ref.backward()
    assert loss[0] == pytest.approx(float(ref.detach()), rel=1e-5)
    for i, lin in enumerate(net.linears):
        torch.testing.assert_close(lrn.grad_w[i][0].t(), lin.weight.grad, rtol=1e-4, atol=1e-6)
        torch.testing.assert_close(lrn.grad_b[i][0, 0], lin.bias.grad, rtol=1e-4, atol=1e-6)


def _reference_run(cfg: DQNConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, DQNLearner]:
    """A fixed sequence of epsilon-greedy choices, buffer writes, updates and syncs."""
    scales = np.linspace(0.5, 2.0, 2 * OBS_DIM, dtype=np.float32).reshape(2, OBS_DIM)
    lrn = DQNLearner(scales, cfg, torch.Generator().manual_seed(7))
    rng = np.random.default_rng(11)
    bufs = [ReplayBuffer(500), ReplayBuffer(500)]
    acts, losses = [], []
    for t in range(40):
        for k in range(2):
            obs = rng.standard_normal((9, OBS_DIM)).astype(np.float32)
            a = lrn.epsilon_greedy(k, obs, np.full(9, 0.5), rng)
            acts.append(a)
            bufs[k].add_batch(obs, a, rng.standard_normal(9).astype(np.float32),
                              rng.standard_normal((9, OBS_DIM)).astype(np.float32),
                              rng.random(9) < 0.2)
        losses.append(lrn.update(bufs, rng))
        if t % 10 == 9:
            lrn.sync_target()
    greedy = lrn.greedy(0, rng.standard_normal((50, OBS_DIM)).astype(np.float32))
    return np.concatenate(acts).astype(np.int64), greedy.astype(np.int64), np.array(losses), lrn


def test_default_allowed_actions_reproduce_the_unmasked_learner() -> None:
    """All 14 allowed (the default) is the unmasked DQN exactly: the pinned values were
    recorded with the code before ``allowed_actions`` existed (same seeds, same sequence)."""
    import hashlib

    cfg = DQNConfig(learning_starts=32, batch_size=16)
    acts, greedy, losses, lrn = _reference_run(cfg)
    assert lrn._masks()[1] is None and lrn._masks()[2] is None  # no mask on the default path
    digest = hashlib.sha256(acts.tobytes() + greedy.tobytes()).hexdigest()
    assert digest == "b7ecb3a78a102497aa9744db9e6bd275c057db3eee2ea064fee8d2e4da90ae10"
    assert acts[:20].tolist() == [6, 6, 4, 2, 5, 6, 6, 5, 6, 13, 5, 3, 9, 1, 13, 6, 10, 5, 6, 5]
    assert lrn.n_updates.tolist() == [37, 37]
    assert float(np.nansum(losses)) == pytest.approx(69.09324768185616, rel=1e-5)
    assert float(lrn.rows.double().abs().sum()) == pytest.approx(4653.861961254833, rel=1e-6)
    # the same set spelled out (in any order) is the same run, bit for bit
    acts2, greedy2, losses2, lrn2 = _reference_run(
        cfg.replace(allowed_actions=tuple(reversed(range(14)))))
    np.testing.assert_array_equal(acts2, acts)
    np.testing.assert_array_equal(losses2, losses)
    assert torch.equal(lrn2.rows, lrn.rows) and torch.equal(lrn2.exp_avg_sq, lrn.exp_avg_sq)
    # a restricted set gives a different run that never chose a landing
    acts3, greedy3, _, _ = _reference_run(cfg.replace(allowed_actions=NO_LANDING))
    assert not np.isin(acts3, (4, 5)).any() and not np.isin(greedy3, (4, 5)).any()


def test_allowed_actions_saved_and_loaded_with_the_policy(tmp_path) -> None:  # noqa: ANN001
    lrn = make_learner(allowed_actions=NO_LANDING)
    favour(lrn, (5,))
    cfg = {"dqn": DQNConfig(allowed_actions=NO_LANDING).to_dict()}
    save_policy(tmp_path / "p.pt", lrn.policy(0), config=cfg)
    payload = torch.load(tmp_path / "p.pt", weights_only=True)
    assert payload["allowed_actions"] == list(NO_LANDING)
    net = load_policy(tmp_path / "p.pt")
    assert net.allowed_actions == NO_LANDING
    obs = np.random.default_rng(0).standard_normal((30, OBS_DIM)).astype(np.float32)
    np.testing.assert_array_equal(net.greedy(obs), lrn.greedy(0, obs))
    assert not np.isin(net.greedy(obs), (4, 5)).any()
    # a network and a config that disagree are refused, on save and on load
    with pytest.raises(ValueError, match="allowed_actions"):
        save_policy(tmp_path / "bad.pt", lrn.policy(0), config={"dqn": DQNConfig().to_dict()})
    payload["config"] = {"dqn": DQNConfig().to_dict()}
    atomic_torch_save(payload, tmp_path / "bad.pt")  # sealed (D63)
    with pytest.raises(ValueError, match="disagrees"):
        load_policy(tmp_path / "bad.pt")
    # only the config carries it: taken from there; neither: all actions (older files)
    del payload["allowed_actions"]
    payload["config"] = cfg
    atomic_torch_save(payload, tmp_path / "cfg_only.pt")  # sealed (D63)
    assert load_policy(tmp_path / "cfg_only.pt").allowed_actions == NO_LANDING
    del payload["config"]
    atomic_torch_save(payload, tmp_path / "old.pt")  # sealed (D63)
    assert load_policy(tmp_path / "old.pt").allowed_actions == tuple(range(14))
    with pytest.raises(ValueError, match="distinct"):
        QNetwork(allowed_actions=(0, 14))
