"""Tests of aamrepro.evaluation.baselines: interface, vectorised candidates, the scripted head-on
encounter."""

from __future__ import annotations

import numpy as np
import pytest

from aamrepro.config import world_config
from aamrepro.evaluation.baselines import MaintainPolicy, Policy, RandomPolicy
from aamrepro.evaluation.factory import make_policy
from aamrepro.evaluation.resolvers import GeometricResolver
from aamrepro.sim.core import ACTIVE, EVTOL, UAV, SimState, Simulator
from aamrepro.sim.dynamics import KinematicParams, apply_actions, level_off


@pytest.fixture(scope="module")
def sim() -> Simulator:
    return Simulator()


def test_protocol_and_simple_baselines() -> None:
    kind = np.zeros((2, 3), dtype=np.int8)
    active = np.array([[True, True, False], [True, False, False]])
    obs = np.zeros((2, 3, 28), dtype=np.float32)
    for pol in (MaintainPolicy(), RandomPolicy(), GeometricResolver()):
        assert isinstance(pol, Policy)
        a = pol.act(obs, kind, active, np.random.default_rng(0))
        assert a.shape == (2, 3) and a.dtype.kind in "iu"
        assert a.min() >= 0 and a.max() <= 13
    assert not MaintainPolicy().act(obs, kind, active, np.random.default_rng(0)).any()
    r1 = RandomPolicy().act(obs, kind, active, np.random.default_rng(5))
    r2 = RandomPolicy().act(obs, kind, active, np.random.default_rng(5))
    assert np.array_equal(r1, r2)  # the explicit Generator fixes the draw
    sub = RandomPolicy(actions=[0, 1, 2]).act(np.zeros((50, 20, 28)), np.zeros((50, 20)),
                                               np.ones((50, 20), bool), np.random.default_rng(1))
    assert set(np.unique(sub)) == {0, 1, 2}
    with pytest.raises(ValueError):
        RandomPolicy(actions=[14])
    with pytest.raises(ValueError):
        make_policy("nope")
    with pytest.raises(ValueError):
        make_policy("dqn")


@pytest.mark.parametrize("world", ["v2", "literal"])
def test_candidate_velocities_match_simulator_dynamics(world: str) -> None:
    env = world_config(world).env
    res = GeometricResolver(env, recover=False)
    rng = np.random.default_rng(2)
    b, n = 3, 4
    kind = rng.integers(0, 2, (b, n))
    v0 = np.where(kind == EVTOL, 26.0, 7.0)
    v = rng.normal(0, 1, (b, n, 3)) * 0.3 * v0[..., None]
    v[..., 1] += v0
    cand = res.candidate_velocities(v, kind)
    kp = KinematicParams.from_config(env)
    for c, a in enumerate(res.candidates):
        acts = np.full((b, n), a)
        # world v2 levels the command off before any non-vertical action (model §4 pulse)
        base = level_off(v, acts) if env.dynamics.gamma_model == "pulse" else v
        ref = apply_actions(base, acts, kind, kp)
        np.testing.assert_allclose(cand[:, :, c], ref, rtol=1e-12, atol=1e-12)


def test_resolver_no_neighbour_no_conflict() -> None:
    res = GeometricResolver(recover=False)
    obs = np.zeros((1, 2, 28), dtype=np.float32)
    obs[0, :, 4] = 26.0  # flying north, nobody observed
    a = res.act(obs, np.ones((1, 2), np.int8), np.ones((1, 2), bool), np.random.default_rng())
    assert not a.any()
    # a neighbour 1 km ahead, head-on: a conflict within the 20 s lookahead (CPA at ~19 s)
    obs[0, 0, 7:14] = [0.0, 1000.0, 0.0, 0.0, -26.0, 0.0, 0.0]
    dv, conflict = res.resolution(obs, np.ones((1, 2), bool))
    assert conflict.tolist() == [[True, False]]
    assert dv[0, 0, 0] > 0  # exactly head-on: displace to the own right (+x when flying +y)
    a = res.act(obs, np.ones((1, 2), np.int8), np.ones((1, 2), bool), np.random.default_rng())
    assert a[0, 0] == 2 and a[0, 1] == 0  # turn right; the other agent has no conflict
    # beyond the lookahead (CPA at ~38 s): no conflict
    obs[0, 0, 8] = 2000.0
    assert not res.resolution(obs, np.ones((1, 2), bool))[1].any()


def _head_on_state(sim: Simulator, kind: int = EVTOL) -> SimState:
    """Two aircraft of one type on the same lane line (cruise-A centreline), 1 km apart,
    flying towards each other at the nominal speed."""
    c = sim.corridor
    d = c.d[kind, 0]
    v0 = (sim.cfg.evtol if kind == EVTOL else sim.cfg.uav).nominal_speed_mps
    e_max = (sim.cfg.evtol if kind == EVTOL else sim.cfg.uav).energy_max_j
    length = 1000.0 if kind == EVTOL else 300.0
    pos = np.array([[c.p1[kind, 0] + 400.0 * d, c.p1[kind, 0] + (400.0 + length) * d]])
    vel = np.array([[v0 * d, -v0 * d]])
    return SimState(pos=pos, vel=vel, energy=np.full((1, 2), e_max),
                    kind=np.full((1, 2), kind, np.int8), lane=np.array([[0, 3]], np.int8),
                    status=np.full((1, 2), ACTIVE, np.int8), dmin=np.full((1, 2), 150.0), t=0)


def _min_distance(sim: Simulator, policy: Policy, state: SimState, seed: int) -> float:
    rng = np.random.default_rng(seed)
    prng = np.random.default_rng(seed + 1000)
    best = np.inf
    for _ in range(sim.cfg.horizon):
        if not state.active.all():
            break
        obs = sim.observe(state, rng)
        a = policy.act(obs.obs, state.kind, state.active, prng)
        state, res = sim.step(state, a, rng)
        best = min(best, float(res.distance[0, 0, 1]))
    return best


@pytest.mark.parametrize("kind", [EVTOL, UAV])
def test_resolver_separates_scripted_head_on(sim: Simulator, kind: int) -> None:
    resolver = GeometricResolver(sim.cfg)
    for seed in range(3):
        d_maintain = _min_distance(sim, MaintainPolicy(), _head_on_state(sim, kind), seed)
        d_resolve = _min_distance(sim, resolver, _head_on_state(sim, kind), seed)
        assert d_resolve > d_maintain
        assert d_resolve > 100.0  # the MVP displacement opens most of the assumed 350 m
        assert d_maintain < 100.0  # maintain-only flies (nearly) through each other


def random_networks(tmp_path, prefix: str, sim: Simulator, seed: int,  # noqa: ANN001
                    allowed_actions: tuple[int, ...] | None = None,
                    bias_boost: dict[int, float] | None = None) -> dict:
    """UAV and eVTOL QNetworks with U(-0.5, 0.5) weights from ``seed`` (plus ``bias_boost``
    added to output biases), saved as ``{prefix}_0.pt`` / ``{prefix}_1.pt`` in tmp_path."""
    import torch

    from aamrepro.learn import dqn

    gen = torch.Generator().manual_seed(seed)
    nets = {}
    for k in (UAV, EVTOL):
        net = dqn.QNetwork(sim.obs_scale(k), allowed_actions=allowed_actions)
        with torch.no_grad():
            for p in net.parameters():
                p.copy_(torch.rand(p.shape, generator=gen) - 0.5)
            for a, by in (bias_boost or {}).items():
                net.linears[-1].bias[a] += by
        nets[k] = net.eval()
        dqn.save_policy(tmp_path / f"{prefix}_{k}.pt", net)
    return nets


def test_dqn_policy_matches_torch_network_and_files(tmp_path, sim: Simulator) -> None:  # noqa: ANN001
    import torch

    from aamrepro.evaluation.trained import DQNPolicy

    nets = random_networks(tmp_path, "policy", sim, seed=3)
    rng = np.random.default_rng(0)
    state = sim.reset(rng, np.full(4, 3), np.full(4, 3), 200.0)
    obs = sim.observe(state, rng).obs
    pol = DQNPolicy.from_files(tmp_path / "policy_0.pt", tmp_path / "policy_1.pt")
    a = pol.act(obs, state.kind, state.active, rng)
    with torch.no_grad():
        for k in (UAV, EVTOL):
            m = state.kind == k
            ref = nets[k](torch.from_numpy(obs[m])).argmax(-1).numpy()
            assert np.array_equal(a[m], ref)
    assert np.array_equal(a, DQNPolicy.from_networks(nets[UAV], nets[EVTOL]).act(
        obs, state.kind, state.active, rng))
    r1 = DQNPolicy.random_init(seed=1).act(obs, state.kind, state.active, rng)
    r2 = DQNPolicy.random_init(seed=1).act(obs, state.kind, state.active, rng)
    assert np.array_equal(r1, r2) and r1.max() <= 13
    with pytest.raises(FileNotFoundError):
        DQNPolicy.from_files(tmp_path / "missing.pt", tmp_path / "policy_1.pt")


def test_dqn_policy_respects_the_saved_allowed_actions(tmp_path, sim: Simulator) -> None:  # noqa: ANN001

    from aamrepro.evaluation.trained import DQNPolicy
    from aamrepro.learn import dqn

    no_landing = tuple(a for a in range(14) if a not in (4, 5))
    # a landing has the highest Q for every input, 11 the best allowed action
    nets = random_networks(tmp_path, "nl", sim, seed=4, allowed_actions=no_landing,
                           bias_boost={4: 1e6, 11: 1e5})
    rng = np.random.default_rng(0)
    state = sim.reset(rng, np.full(3, 3), np.full(3, 2), 200.0)
    obs = sim.observe(state, rng).obs
    pol = DQNPolicy.from_files(tmp_path / "nl_0.pt", tmp_path / "nl_1.pt")
    assert pol.allowed_actions == no_landing
    a = pol.act(obs, state.kind, state.active, rng)
    assert (a[state.active] == 11).all()
    for k in (UAV, EVTOL):  # the unmasked argmax would have landed everyone
        m = state.kind == k
        assert (pol.q_values(k, obs[m]).argmax(-1) == 4).all()
        np.testing.assert_array_equal(a[m], nets[k].greedy(obs[m]))
    # the same networks with every action allowed land; the constructor takes the set too
    for net in nets.values():
        net.allowed_actions = tuple(range(14))
    full = DQNPolicy.from_networks(nets[UAV], nets[EVTOL])
    assert (full.act(obs, state.kind, state.active, rng)[state.active] == 4).all()
    assert (DQNPolicy(full.params, allowed_actions=no_landing).act(
        obs, state.kind, state.active, rng)[state.active] == 11).all()
    # two files that disagree are refused
    dqn.save_policy(tmp_path / "all_1.pt", nets[EVTOL])
    with pytest.raises(ValueError, match="same dqn.allowed_actions"):
        DQNPolicy.from_files(tmp_path / "nl_0.pt", tmp_path / "all_1.pt")
    with pytest.raises(ValueError, match="distinct"):
        DQNPolicy(full.params, allowed_actions=(0, 0, 3))
    with pytest.raises(ValueError, match="distinct"):
        DQNPolicy(full.params, allowed_actions=(0, 14))


def test_policy_registry_feeds_make_policy_cli_and_report() -> None:
    """One registry (aamrepro.evaluation.registry): every name builds through make_policy, the CLI
    offers exactly its names, the report's baselines are its ``baseline`` kind (issue 17)."""
    from aamrepro.evaluation import registry
    from aamrepro.orchestration import study_data
    from aamrepro.orchestration.cli import build_parser

    assert registry.BASELINES == ("maintain", "random", "geometric", "mvp", "mvp_untuned", "vo")
    assert study_data.BASELINES is registry.BASELINES  # read, not redefined
    for name, spec in registry.POLICIES.items():
        assert spec.name == name and callable(spec.load())
        if spec.kind == "trained":
            with pytest.raises(ValueError, match="needs uav_path and evtol_path"):
                make_policy(name)
        else:
            assert isinstance(make_policy(name), Policy)
    ev = build_parser()._subparsers._group_actions[0].choices["evaluate"]  # type: ignore[union-attr]
    opt = next(a for a in ev._actions if a.dest == "policy")
    # every registered name is offered (the flag also takes a user's import string, issue 29;
    # an unknown name is refused by run_evaluate: tests/test_user_policy.py)
    assert opt.choices is None and all(f"{n}:" in opt.help for n in registry.NAMES)
    with pytest.raises(ValueError, match="allowed: maintain, random, geometric, mvp, "):
        registry.policy_spec("nope")


def test_policy_registry_is_torch_free() -> None:
    """The report and the CLI read the registry without importing torch or the simulator."""
    import subprocess
    import sys

    code = ("import sys, aamrepro.evaluation.registry as registry; registry.BASELINES; "
            "print([m for m in ('torch', 'aamrepro.learn', 'aamrepro.sim.core', "
            "'aamrepro.evaluation.baselines') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"
