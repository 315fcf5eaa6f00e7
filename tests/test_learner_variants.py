"""The learner variants of model §19 (issue 19): exit_continues, maneuver_cost, double-Q, Huber,
n-step returns.

- The fast learner equals the textbook reference for every variant (same td.py functions,
  different forward/backward/Adam code), to the tolerance of tests/test_learn_reference.py.
- td.loss_grad is the autograd derivative of td.loss_sum; td.bootstrap is hand-checked.
- The n-step writer produces the hand-computed returns, lengths and bootstraps, cut where an
  agent's flight ends and at the horizon; with n = 1 it writes exactly the one-step stream.
- A valid exit under exit_continues is not terminal and bootstraps from the exit observation.
- The maneuver cost is subtracted exactly on non-maintain steps.
- Defaults leave run keys unchanged (later fields are left out at their defaults).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from aamrepro.config import (
    Config,
    ConfigError,
    DQNConfig,
    EnvConfig,
    RewardConfig,
    without_later_defaults,
    world_config,
)
from aamrepro.learn import td
from aamrepro.learn.collect import TransitionWriter
from aamrepro.learn.dqn import OBS_DIM, DQNLearner, ReplayBuffer
from aamrepro.learn.reference import PlainDQN
from aamrepro.orchestration.studies import run_key
from aamrepro.sim.core import VALID_EXIT, Simulator

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py

NO_LANDING = (0, 1, 2, 3, 6, 7, 8, 9, 10, 11, 12, 13)
VARIANTS = {
    "double_q": {"double_q": True},
    "huber": {"loss": "huber"},
    "huber_narrow": {"loss": "huber", "huber_delta": 0.3},
    "n_step": {"n_step": 4},
    "modern": {"double_q": True, "loss": "huber", "n_step": 3},
    "modern_no_landing": {"double_q": True, "loss": "huber", "n_step": 3,
                          "allowed_actions": NO_LANDING},
}


def learner(**cfg: object) -> DQNLearner:
    scales = np.linspace(0.5, 2.0, 2 * OBS_DIM, dtype=np.float32).reshape(2, OBS_DIM)
    return DQNLearner(scales, DQNConfig(**cfg), torch.Generator().manual_seed(3))


def batch(rng: np.random.Generator, allowed: tuple[int, ...], n_step: int, n: int = 64
          ) -> tuple[np.ndarray, ...]:
    # rewards of the size of this package's (LOS -10): Huber's linear part is exercised
    return (rng.standard_normal((n, OBS_DIM)).astype(np.float32), rng.choice(allowed, size=n),
            (3.0 * rng.standard_normal(n)).astype(np.float32),
            rng.standard_normal((n, OBS_DIM)).astype(np.float32), rng.random(n) < 0.2,
            rng.integers(1, n_step + 1, size=n) if n_step > 1 else None)


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_fast_learner_equals_plain_dqn_for_every_variant(name: str) -> None:
    """12 steps (a target sync in the middle) from the same weights and batches: same losses
    and weights, to rtol 1e-4 (float32 arithmetic in another order: baddbmm vs nn.Linear,
    hand-written vs autograd backward, packed fused Adam vs torch.optim.Adam)."""
    lrn = learner(lr=1e-3, **VARIANTS[name])
    plain = [PlainDQN(lrn.policy(k), lrn.cfg) for k in range(2)]
    allowed = tuple(lrn.cfg.allowed_actions)
    rng = np.random.default_rng(1)
    for step in range(12):
        want = []
        for k in range(2):
            b = batch(rng, allowed, lrn.cfg.n_step)
            lrn.set_batch(k, *b)
            want.append(plain[k].update(*b))
        loss = lrn.step((0, 1))
        np.testing.assert_allclose(loss, want, rtol=1e-4, atol=1e-6, err_msg=f"step {step}")
        if step == 6:
            lrn.sync_target()
            for p in plain:
                p.sync_target()
    # Weights: the same to rtol 1e-4 while no ReLU flips. A pre-activation within float32
    # rounding of zero can be on in one implementation and off in the other (measured under
    # portable numerics, MKL_CBWR=COMPATIBLE: n_step, policy 0, from step 3 on, while the
    # losses still agree to 1e-5); Adam then turns the small gradient difference into steps
    # of the order of lr and the two trajectories part. So: bit-close (rtol 1e-4) or, for a
    # tensor where they parted, every entry within 10 lr of the textbook update (12 steps of
    # lr in opposite directions would be 24 lr apart).
    for k, ref in enumerate(plain):
        got = lrn.policy(k).state_dict()
        for pname, w in ref.q.state_dict().items():
            d = (got[pname] - w).abs()
            if not bool((d <= 2e-6 + 1e-4 * w.abs()).all()):
                assert float(d.max()) <= 10 * lrn.cfg.lr, (name, k, pname, float(d.max()))


@pytest.mark.parametrize("loss,delta", [("mse", 1.0), ("huber", 1.0), ("huber", 0.25)])
def test_loss_grad_is_the_autograd_derivative_of_loss_sum(loss: str, delta: float) -> None:
    err = torch.tensor([[-3.0], [-0.5], [0.1], [0.24], [2.0], [40.0]], requires_grad=True)
    (td.loss_sum(err, loss, delta).squeeze() / 6).backward()
    torch.testing.assert_close(td.loss_grad(err.detach(), 6, loss, delta), err.grad)
    if loss == "huber":  # hand-checked: 0.5 e^2 inside the width, delta (|e| - delta/2) out
        e = err.detach().numpy().ravel()
        want = np.where(np.abs(e) <= delta, 0.5 * e * e, delta * (np.abs(e) - 0.5 * delta)).sum()
        assert float(td.loss_sum(err.detach(), loss, delta)) == pytest.approx(want, rel=1e-6)


def test_bootstrap_double_q_and_mask_hand_checked() -> None:
    q_target = torch.tensor([[[1.0, 5.0, 2.0, 9.0]]])
    q_online = torch.tensor([[[0.0, 3.0, 7.0, 8.0]]])
    mask = torch.tensor([0.0, 0.0, 0.0, -float("inf")])  # action 3 not allowed
    assert float(td.bootstrap(q_target)) == 9.0  # max over all
    assert float(td.bootstrap(q_target, mask=mask)) == 5.0  # max over allowed
    assert float(td.bootstrap(q_target, q_online)) == 9.0  # online picks 3, target values it
    assert float(td.bootstrap(q_target, q_online, mask)) == 2.0  # online picks 2 (3 masked)
    y = td.td_target(torch.tensor([1.0]), torch.tensor([0.5]), torch.tensor([4.0]))
    assert float(y) == 3.0


def test_discounts_are_gamma_to_the_k_and_zero_when_terminal() -> None:
    d = td.discounts(np.array([False, False, True, False]), 0.9, np.array([1, 3, 2, 2]))
    np.testing.assert_array_equal(d, np.float32([0.9, 0.9**3, 0.0, 0.81]))
    assert d.dtype == np.float32
    one = td.discounts(np.array([False, True]), 0.99)
    assert one[0] == np.float32(0.99) and one[1] == 0.0  # the paper's one-step target


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-50, 50), min_size=1, max_size=8), st.floats(0.0, 1.0))
def test_n_step_returns_are_discounted_sums(rewards: list[float], gamma: float) -> None:
    got = td.n_step_returns(np.array(rewards), gamma)
    for j in range(len(rewards)):
        want = sum(gamma ** (i - j) * rewards[i] for i in range(j, len(rewards)))
        assert got[j] == pytest.approx(want, rel=1e-9, abs=1e-9)


def _result(reward: list[float], done: list[bool], truncated: bool = False,
            terminal: list[bool] | None = None) -> SimpleNamespace:
    done_a = np.array([done])
    term = done_a if terminal is None else np.array([terminal])
    return SimpleNamespace(reward=np.array([reward]), done=done_a, truncated=truncated,
                           terminal=term, exit_continues=terminal is not None,
                           exit_truncated=done_a & ~term)


def test_n_step_writer_hand_computed() -> None:
    """B = 1, two UAV slots, n = 3, gamma = 0.5. Slot 0 flies 4 steps (rewards 1, 2, 3, 4) and
    the horizon cuts it; slot 1 flies 2 steps (10, 20) and its flight ends (terminal)."""
    buf = ReplayBuffer(100, obs_dim=1, n_step=3)
    w = TransitionWriter([buf, ReplayBuffer(100, obs_dim=1, n_step=3)], (1, 2), 1, 3, 0.5)
    uav = [np.array([[True, True]]), np.zeros((1, 2), dtype=bool)]
    rewards = [[1.0, 10.0], [2.0, 20.0], [3.0, 0.0], [4.0, 0.0]]
    for t in range(4):
        mask = [uav[0] & np.array([[True, t < 2]]), uav[1]]
        obs = np.array([[[t], [100 + t]]], dtype=np.float32)
        nxt = obs + 1
        res = _result(rewards[t], [False, t == 1], truncated=t == 3)
        w.add(mask, obs, np.array([[t, 7]]), res, nxt)
    assert w.pending() == 0
    n = len(buf)
    got = sorted(zip(buf.obs[:n, 0], buf.reward[:n], buf.next_obs[:n, 0], buf.terminal[:n],
                     buf.steps[:n]))
    want = sorted([
        # slot 1: cut by its terminal step 1 -> both steps, to S_2 = 102, terminal
        (100.0, 10 + 0.5 * 20, 102.0, True, 2), (101.0, 20.0, 102.0, True, 1),
        # slot 0: the window fills at step 2 -> (S_0, 1 + 0.5*2 + 0.25*3, S_3 = 3)
        (0.0, 1 + 0.5 * 2 + 0.25 * 3, 3.0, False, 3),
        # step 3 fills it again and the horizon cuts it: every entry, bootstrapping from S_4
        (1.0, 2 + 0.5 * 3 + 0.25 * 4, 4.0, False, 3), (2.0, 3 + 0.5 * 4, 4.0, False, 2),
        (3.0, 4.0, 4.0, False, 1),
    ])
    assert got == [pytest.approx(x) for x in want]


def test_one_step_writer_writes_the_training_loops_stream() -> None:
    """n = 1: exactly add_batch of the masked rows, type by type (the loop before the writer)."""
    rng = np.random.default_rng(0)
    a, b = [ReplayBuffer(50, 3) for _ in range(2)], [ReplayBuffer(50, 3) for _ in range(2)]
    w = TransitionWriter(a, (2, 4), 3)
    for _ in range(3):
        masks = [rng.random((2, 4)) < 0.5, rng.random((2, 4)) < 0.5]
        obs, nxt = rng.standard_normal((2, 2, 4, 3)).astype(np.float32)
        act = rng.integers(0, 14, (2, 4))
        res = SimpleNamespace(reward=rng.standard_normal((2, 4)), done=rng.random((2, 4)) < 0.3,
                              truncated=False, exit_continues=False)
        res.terminal = res.done
        w.add(masks, obs, act, res, nxt)
        for k, m in enumerate(masks):
            b[k].add_batch(obs[m], act[m], res.reward[m], nxt[m], res.terminal[m])
    for x, y in zip(a, b):
        for name in ("obs", "action", "reward", "next_obs", "terminal"):
            np.testing.assert_array_equal(getattr(x, name), getattr(y, name))
        assert x.steps is None


def _flight_to_an_exit(exit_continues: bool) -> tuple[Simulator, object, object, np.ndarray]:
    env = world_config("v2").env.replace(exit_continues=exit_continues)
    sim = Simulator(env)
    rng = np.random.default_rng(4)
    state = sim.reset(rng, np.array([6]), np.array([6]), separation_m=200.0)
    for _ in range(env.horizon):
        state, res = sim.step(state, np.zeros(state.shape, dtype=np.int64), rng)
        exited = res.done & (res.status == VALID_EXIT)
        if exited.any():
            return sim, state, res, exited
    raise AssertionError("no valid exit within the horizon")


def test_valid_exit_is_terminal_unless_exit_continues() -> None:
    _, _, res, exited = _flight_to_an_exit(False)
    assert res.terminal[exited].all() and not res.exit_truncated.any()
    sim, state, res, exited = _flight_to_an_exit(True)
    assert not res.terminal[exited].any()
    np.testing.assert_array_equal(res.exit_truncated, exited)
    # the target bootstraps from an observation at the exit, beyond L_c, not from zeros
    obs = sim.observe_at_exit(state, exited, np.random.default_rng(0))
    assert np.all(obs[exited].any(axis=-1)) and not obs[~exited].any()
    np.testing.assert_allclose(obs[exited][:, 0:3], state.pos[exited], atol=50.0)  # noisy pos


def test_exit_continues_writer_uses_the_exit_observation() -> None:
    buf = ReplayBuffer(10, obs_dim=2)
    w = TransitionWriter([buf, ReplayBuffer(10, obs_dim=2)], (1, 2), 2)
    res = _result([1.0, 2.0], [True, True], terminal=[False, True])  # slot 0 exits validly
    mask = [np.array([[True, True]]), np.zeros((1, 2), dtype=bool)]
    w.add(mask, np.ones((1, 2, 2), np.float32), np.zeros((1, 2), int), res,
          np.zeros((1, 2, 2), np.float32), lambda ex: np.where(ex[..., None], 5.0, 0.0))
    np.testing.assert_array_equal(buf.next_obs[:2], [[5.0, 5.0], [0.0, 0.0]])
    np.testing.assert_array_equal(buf.terminal[:2], [False, True])
    with pytest.raises(ValueError, match="exit_obs"):
        w.add(mask, np.ones((1, 2, 2), np.float32), np.zeros((1, 2), int), res,
              np.zeros((1, 2, 2), np.float32))


def test_maneuver_cost_is_charged_on_non_maintain_steps_only() -> None:
    env = world_config("v2").env
    costly = env.replace(reward=env.reward.replace(maneuver_cost=0.2))
    rewards = []
    actions = np.random.default_rng(1).integers(0, 14, (3, 8))
    for e in (env, costly):
        sim = Simulator(e)
        rng = np.random.default_rng(2)
        state = sim.reset(rng, np.full(3, 4), np.full(3, 4), separation_m=None)
        _, res = sim.step(state, actions, rng)
        rewards.append(res.reward)
    np.testing.assert_allclose(rewards[0] - rewards[1], 0.2 * (actions != 0), atol=1e-12)


def test_new_fields_validate_with_one_line_errors() -> None:
    with pytest.raises(ConfigError, match="maneuver_cost.*los_penalty"):
        RewardConfig(maneuver_cost=10.0)
    with pytest.raises(ConfigError, match="DQNConfig.loss = 'l1'.*'mse', 'huber'"):
        DQNConfig(loss="l1")
    with pytest.raises(ConfigError, match=r"DQNConfig.n_step = 0 .*\[1, 50\]"):
        DQNConfig(n_step=0)
    with pytest.raises(ConfigError, match="huber_delta"):
        DQNConfig(huber_delta=0.0)
    with pytest.raises(ConfigError, match="exit_continues"):
        EnvConfig(exit_continues=1)


def test_defaults_keep_the_run_keys_and_saved_configs_of_before() -> None:
    """The keys printed by the code before the model §19 fields existed (commit 4abcc04)."""
    assert run_key(world_config("v2")) == "a8c18891e1ea"
    assert run_key(world_config("literal")) == "8770211468ab"
    d = without_later_defaults(Config().to_dict())
    assert "exit_continues" not in d["env"] and "n_step" not in d["dqn"]
    used = Config().replace(dqn=DQNConfig(n_step=3))
    assert without_later_defaults(used.to_dict())["dqn"]["n_step"] == 3
    assert run_key(used) != run_key(Config())
    assert Config.from_dict(d) == Config()  # a saved config reads back with the defaults


@pytest.mark.parametrize("exit_continues", [False, True])
def test_training_stores_valid_exits_as_truncations_only_when_asked(
        tmp_path, exit_continues: bool) -> None:  # noqa: ANN001
    """Maintain-only training (allowed_actions = (0,)): the front aircraft exit validly. The
    checkpoint's buffers hold one terminal transition per valid exit under the paper's
    reading, none with exit_continues (their S' is the exit observation, not a zero row)."""
    from aamrepro.learn.train import load_checkpoint, train

    cfg = world_config("v2")
    cfg = cfg.replace(env=cfg.env.replace(exit_continues=exit_continues),
                      dqn=cfg.dqn.replace(allowed_actions=(0,), learning_starts=64,
                                          n_step=2),
                      train=cfg.train.replace(episodes=2, checkpoint_every=2))
    res = train(cfg, seed=3, out_dir=tmp_path / "run", progress=False)
    log = res.read_log()
    exits = int(log["valid_exits"].sum())
    assert exits > 0 and int(log["collisions"].sum()) == 0
    ck = load_checkpoint(res.paths["checkpoint"])
    n_terminal = sum(int(b["terminal"].sum()) for b in ck["buffers"])
    zero_next = sum(int((~b["next_obs"].any(dim=1)).sum()) for b in ck["buffers"])
    assert zero_next == n_terminal  # only a terminal transition has no state to bootstrap from
    # n = 2: an exit writes its last two steps, both ending in the exit (terminal or not);
    # maintaining in lane, nothing else ends a flight
    assert n_terminal == (0 if exit_continues else 2 * exits)
    assert all(b["steps"].max() == 2 for b in ck["buffers"])


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 5), st.lists(st.integers(1, 8), min_size=1, max_size=4),
       st.integers(0, 2**32 - 1))
def test_n_step_writer_invariants(n_step: int, lengths: list[int], seed: int) -> None:
    """Agents whose flights end (terminal) after ``lengths`` steps, horizon 8: one transition per
    agent-step; each is the discounted return of its next k <= n rewards (k = n unless the
    flight's end is nearer) and bootstraps from the state k steps later; the windows end empty."""
    rng = np.random.default_rng(seed)
    horizon, gamma, n = 8, 0.9, len(lengths)
    rewards = rng.standard_normal((horizon, n))
    buf = ReplayBuffer(500, obs_dim=2, n_step=n_step)
    w = TransitionWriter([buf, ReplayBuffer(10, obs_dim=2, n_step=n_step)], (1, n), 2, n_step,
                         gamma)
    for t in range(horizon):
        flying = np.array([[t < length for length in lengths]])
        done = np.array([[t == length - 1 for length in lengths]])
        obs = np.stack([np.full(n, t), np.arange(n)], -1)[None].astype(np.float32)
        res = SimpleNamespace(reward=rewards[t][None], done=done, truncated=t == horizon - 1,
                              exit_continues=False, terminal=done)
        w.add([flying, np.zeros_like(flying)], obs, np.zeros((1, n), int), res, obs + [1, 0])
    assert w.pending() == 0 and len(buf) == sum(lengths)
    for i in range(len(buf)):
        t, agent = int(buf.obs[i, 0]), int(buf.obs[i, 1])
        k = 1 if buf.steps is None else int(buf.steps[i])
        assert k == min(n_step, lengths[agent] - t)
        want = sum(gamma**j * rewards[t + j, agent] for j in range(k))
        assert buf.reward[i] == pytest.approx(want, rel=1e-5, abs=1e-5)
        assert buf.next_obs[i, 0] == t + k
        assert buf.terminal[i] == (t + k == lengths[agent])
