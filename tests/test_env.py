"""The PettingZoo wrapper (issue 2 item 7; model §7-11): API conformance, seeding, determinism,
spaces, names, errors, ideal-surveillance observations, landing terminations, horizon; and what
MARL libraries need (issue 14 item 4): numeric infos, action masks, SuperSuit's black_death,
normalised observations, rgb_array rendering (TorchRL itself: tests/test_torchrl.py)."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from gymnasium import spaces
from pettingzoo.test import parallel_api_test, parallel_seed_test

from aamrepro import make_env
from aamrepro.config import Config, ConfigError, EnvConfig, SensingConfig
from aamrepro.sim.actions import CONTROLLED_LANDING, EMERGENCY_LANDING, MAINTAIN, N_ACTIONS
from aamrepro.sim.core import EVTOL, UAV
from aamrepro.sim.env import (
    ENV_NAME,
    LANE_NAMES,
    OBS_BOUND,
    STATUS_NAMES,
    TYPE_NAMES,
    CorridorParallelEnv,
)

NO_LANDING = [a for a in range(N_ACTIONS) if a not in (EMERGENCY_LANDING, CONTROLLED_LANDING)]


def _random_actions(env: CorridorParallelEnv, rng: np.random.Generator,
                    allowed: np.ndarray | None = None) -> dict[str, int]:
    choices = np.arange(N_ACTIONS) if allowed is None else allowed
    return {a: int(rng.choice(choices)) for a in env.agents}


def _equal(a: object, b: object) -> bool:
    """Exact, recursive equality of nested dicts of arrays/scalars/strings."""
    if isinstance(a, dict):
        return (isinstance(b, dict) and a.keys() == b.keys()
                and all(_equal(a[k], b[k]) for k in a))
    if isinstance(a, (tuple, list)):
        return (isinstance(b, type(a)) and len(a) == len(b)
                and all(_equal(x, y) for x, y in zip(a, b)))
    return bool(np.array_equal(np.asarray(a), np.asarray(b)))


def test_parallel_api_test() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the API test reports soft failures as warnings
        parallel_api_test(make_env(3, 4, seed=0), num_cycles=60)
        parallel_api_test(make_env(2, 2, separation_m=200.0, surveillance="ideal", seed=1),
                          num_cycles=60)


def test_parallel_seed_test() -> None:
    parallel_seed_test(lambda: make_env(4, 4, seed=3), num_cycles=60)
    parallel_seed_test(lambda: make_env(3, 5, separation_m=250.0), num_cycles=60)


def test_multistep_determinism_all_fields() -> None:
    """Two envs, same seed, 50 steps of the same seeded-random actions: every returned field is
    identical (np.array_equal on each value, infos included)."""
    envs = [make_env(6, 6, seed=123), make_env(6, 6, seed=123)]
    outs = [e.reset() for e in envs]
    assert _equal(outs[0], outs[1])
    # landing actions are rare so that the episode lasts the horizon with most agents alive
    allowed = np.array([0, 1, 2, 3, 6, 7, 8, 9, 10, 11, 12, 13])
    rngs = [np.random.default_rng(7), np.random.default_rng(7)]
    steps = 0
    while envs[0].agents:
        acts = [_random_actions(e, r, allowed) for e, r in zip(envs, rngs)]
        assert acts[0] == acts[1]
        r0, r1 = envs[0].step(acts[0]), envs[1].step(acts[1])
        for d0, d1 in zip(r0, r1):
            assert d0.keys() == d1.keys()
            for agent in d0:
                assert _equal(d0[agent], d1[agent]), agent
        assert envs[0].agents == envs[1].agents
        assert np.array_equal(envs[0].state(), envs[1].state())
        steps += 1
    assert steps == 50
    # a different seed gives a different episode
    other = make_env(6, 6, seed=124)
    assert not _equal(other.reset()[0], make_env(6, 6, seed=123).reset()[0])


def test_reset_seeding_semantics() -> None:
    env = make_env(3, 3, seed=5)
    first, _ = env.reset()  # make_env's seed
    again, _ = env.reset(seed=5)
    assert _equal(first, again)
    nxt, _ = env.reset()  # keeps the stream going: a new episode
    assert not _equal(first, nxt)
    assert _equal(make_env(3, 3).reset(seed=5)[0], first)


def test_spaces_cached_and_shapes() -> None:
    env = make_env(2, 3, seed=0)
    for agent in env.possible_agents:
        obs_space, act_space = env.observation_space(agent), env.action_space(agent)
        assert obs_space is env.observation_space(agent)
        assert act_space is env.action_space(agent)
        assert isinstance(obs_space, spaces.Box) and obs_space.shape == (28,)
        assert obs_space.dtype == np.float32
        assert np.all(np.isneginf(obs_space.low)) and np.all(np.isposinf(obs_space.high))
        assert isinstance(act_space, spaces.Discrete) and act_space.n == 14
    obs, _ = env.reset()
    for agent, o in obs.items():
        assert o.dtype == np.float32 and o.shape == (28,)
        assert env.observation_space(agent).contains(o)
    assert env.metadata["name"] == ENV_NAME
    assert env.state().shape == env.state_space.shape == (30,)
    ablation = EnvConfig().replace(sensing=SensingConfig(include_separation=True))
    env29 = make_env(2, 2, separation_m=175.0, config=ablation, seed=0)
    assert env29.observation_space("uav_0").shape == (29,)
    obs29, _ = env29.reset()
    assert obs29["uav_0"].shape == (29,) and obs29["uav_0"][-1] == np.float32(175.0)


def test_names_and_order() -> None:
    env = make_env(3, 2, seed=0)
    assert env.possible_agents == ["evtol_0", "evtol_1", "evtol_2", "uav_0", "uav_1"]
    assert env.agents == []
    _, infos = env.reset()
    assert env.agents == env.possible_agents and env.agents is not env.possible_agents
    assert [infos[a]["type"] for a in env.agents] == [EVTOL] * 3 + [UAV] * 2
    assert [TYPE_NAMES[infos[a]["type"]] for a in env.agents] == ["evtol"] * 3 + ["uav"] * 2
    assert make_env(0, 2).possible_agents == ["uav_0", "uav_1"]
    assert make_env(1, 0).possible_agents == ["evtol_0"]


def test_infos_content() -> None:
    env = make_env(4, 4, separation_m=200.0, seed=2)
    _, infos = env.reset()
    keys = {"type", "lane", "position", "velocity", "energy", "in_lane", "out_of_corridor",
            "los_count", "collision_count", "status", "dmin_m", "alignment", "risk", "action"}
    for info in infos.values():
        assert keys <= info.keys()
        assert info["status"] == STATUS_NAMES.index("active") and info["action"] == -1
        assert info["in_lane"] and not info["out_of_corridor"]
        assert info["dmin_m"] == 200.0 and info["position"].shape == (3,)
    _, rewards, _, _, infos = env.step({a: 10 for a in env.agents})
    for agent, info in infos.items():
        assert info["action"] == 10 and info["t"] == 1
        assert np.isfinite(rewards[agent]) and isinstance(rewards[agent], float)


def test_reset_info_alignment_follows_reward_progress() -> None:
    """At reset the info's alignment is the reward's alpha: the paper's v_hat . d, or under
    reward.progress (D80) v . d / max(|v|, V0); the reset speeds V0 U(0.9, 1.1) put some
    aircraft below V0, where the two differ by |v| / V0."""
    from aamrepro.config import world_config

    cfg = world_config("v2").env
    prog = cfg.replace(reward=cfg.reward.replace(progress=True))
    infos = [make_env(5, 5, seed=4, config=c, info_strings=True).reset(seed=4)[1]
             for c in (cfg, prog)]
    v0 = {"uav": cfg.uav.nominal_speed_mps, "evtol": cfg.evtol.nominal_speed_mps}
    slow = 0
    for agent, paper in infos[0].items():
        got = infos[1][agent]["alignment"]
        ratio = min(1.0, float(np.linalg.norm(paper["velocity"])) / v0[paper["type"]])
        slow += ratio < 1
        assert got == pytest.approx(paper["alignment"] * ratio, abs=1e-12)
    assert slow > 0


def test_bad_actions() -> None:
    env = make_env(2, 2, seed=0)
    env.reset()
    good = {a: 0 for a in env.agents}
    with pytest.raises(ValueError, match="unknown agent.*'uav_9'"):
        env.step({**good, "uav_9": 0})
    with pytest.raises(ValueError, match=r"uav_1 = 14 is out of range; allowed 0\.\.13"):
        env.step({**good, "uav_1": 14})
    with pytest.raises(ValueError, match=r"evtol_0 = -1 is out of range; allowed 0\.\.13"):
        env.step({**good, "evtol_0": -1})
    for bad in (1.0, 2.5, "3", None, True, np.array([1, 2])):
        with pytest.raises(ValueError, match=r"action of uav_0 .* must be an integer in 0\.\.13"):
            env.step({**good, "uav_0": bad})
    missing = dict(good)
    del missing["evtol_1"]
    with pytest.raises(ValueError, match="no action for live agent.*evtol_1"):
        env.step(missing)
    # numpy integers (what Discrete.sample gives) and 0-d integer arrays are accepted
    _, _, _, _, infos = env.step({**good, "uav_0": np.int64(6), "uav_1": np.array(7)})
    assert infos["uav_0"]["action"] == 6 and infos["uav_1"]["action"] == 7
    with pytest.raises(RuntimeError, match="reset"):
        make_env(1, 1).step({"evtol_0": 0, "uav_0": 0})


def test_bad_construction() -> None:
    with pytest.raises(ConfigError, match="unknown surveillance preset 'foggy'"):
        make_env(2, 2, surveillance="foggy")
    with pytest.raises(ValueError, match="n_evtol = -1 must be a non-negative integer"):
        make_env(-1, 2)
    with pytest.raises(ValueError, match="n_uav = 2.5 must be a non-negative integer"):
        make_env(2, 2.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="at least one aircraft"):
        make_env(0, 0)
    with pytest.raises(ValueError, match="do not fit"):
        make_env(40, 2)
    with pytest.raises(ValueError, match="separation_m .* > D_col"):
        make_env(2, 2, separation_m=5.0)
    with pytest.raises(ValueError, match="separation_m"):
        make_env(2, 2, separation_m=float("nan"))
    with pytest.raises(ValueError, match="separation_m"):
        make_env(2, 2, separation_m="200")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="config"):
        make_env(2, 2, config={"horizon": 10})  # type: ignore[arg-type]


def test_config_forms() -> None:
    short = Config().replace(env=EnvConfig().replace(horizon=5))
    env = make_env(1, 1, config=short, seed=0)
    env.reset()
    for _ in range(5):
        _, _, term, trunc, _ = env.step({a: MAINTAIN for a in env.agents})
    assert all(trunc.values()) and env.agents == []
    assert make_env(1, 1, config=short.env).horizon == 5
    assert make_env(1, 1, surveillance="ideal").cfg.surveillance.p_dropout == 0.0


def test_ideal_observation_self_part_is_true_state() -> None:
    env = make_env(3, 3, surveillance="ideal", seed=9)
    obs, infos = env.reset()
    for _ in range(3):
        for agent in env.agents:
            info = infos[agent]
            np.testing.assert_allclose(obs[agent][0:3], info["position"], rtol=1e-6)
            np.testing.assert_allclose(obs[agent][3:6], info["velocity"], rtol=1e-5,
                                       atol=1e-5)
            np.testing.assert_allclose(obs[agent][6], info["energy"], rtol=1e-6)
        obs, _, _, _, infos = env.step({a: 1 for a in env.agents})


def test_landing_terminates_and_removes() -> None:
    env = make_env(2, 2, seed=4)
    env.reset()
    acts = {"evtol_0": EMERGENCY_LANDING, "uav_1": CONTROLLED_LANDING, "evtol_1": 0, "uav_0": 0}
    obs, rewards, term, trunc, infos = env.step(acts)
    assert set(obs) == set(term) == {"evtol_0", "evtol_1", "uav_0", "uav_1"}
    assert term["evtol_0"] and term["uav_1"]
    assert not trunc["evtol_0"] and not trunc["uav_1"]
    assert STATUS_NAMES[infos["evtol_0"]["status"]] == "emergency_landing"
    assert STATUS_NAMES[infos["uav_1"]["status"]] == "controlled_landing"
    assert not np.any(obs["evtol_0"]) and infos["evtol_0"]["risk"] == 0.0
    assert env.agents == ["evtol_1", "uav_0"]
    # actions for finished agents are ignored; live agents still need theirs
    obs, _, term, _, _ = env.step({"evtol_1": 0, "uav_0": 0, "evtol_0": 3})
    assert set(obs) == {"evtol_1", "uav_0"}
    env.step({a: EMERGENCY_LANDING for a in env.agents})
    assert env.agents == []
    # once everyone has finished, step is a no-op (SuperSuit's black_death steps once more)
    assert env.step({}) == ({}, {}, {}, {}, {})
    assert env.step({"evtol_0": 3, "uav_1": 99}) == ({}, {}, {}, {}, {})  # ignored, any value


def test_truncates_after_horizon() -> None:
    env = make_env(4, 4, separation_m=150.0, seed=11)
    env.reset()
    for t in range(1, 51):
        live = list(env.agents)
        assert live, f"all agents finished before the horizon at step {t}"
        _, _, term, trunc, infos = env.step({a: MAINTAIN for a in live})
        assert set(trunc) == set(live)
        if t < 50:
            assert not any(trunc.values())
    assert all(trunc[a] != term[a] for a in trunc)
    assert any(trunc.values())
    assert all(info["t"] == 50 for info in infos.values())
    assert env.agents == []
    # reset revives everyone
    env.reset()
    assert env.agents == env.possible_agents


def test_render_and_state() -> None:
    env = make_env(1, 2, seed=0, render_mode="ansi")
    env.reset()
    text = env.render()
    assert isinstance(text, str) and "evtol_0" in text and "uav_1" in text
    assert make_env(1, 1).render() is None
    env.step({a: 0 for a in env.agents})
    st = env.state()
    assert st.dtype == np.float32 and np.all(np.isfinite(st))
    with pytest.raises(ValueError, match="render_mode = 'human' is not supported.*rgb_array"):
        make_env(1, 1, render_mode="human")
    with pytest.raises(ValueError, match="render_mode"):
        make_env(1, 1, render_mode="video")


# ---------------------------------------------------------------------- issue 14 item 4
def _numeric(value: object) -> bool:
    """What TorchRL's wrapper can turn into a tensor: numbers, bools, numeric arrays."""
    if isinstance(value, np.ndarray):
        return value.dtype.kind in "biuf"
    return isinstance(value, (bool, int, float, np.bool_, np.integer, np.floating))


def test_infos_are_numeric_by_default_and_strings_on_request() -> None:
    env = make_env(2, 2, seed=3)
    _, infos = env.reset(seed=3)
    step_infos = env.step({a: EMERGENCY_LANDING if a == "uav_0" else 0 for a in env.agents})[4]
    for info in [*infos.values(), *step_infos.values()]:
        bad = {k: v for k, v in info.items() if not _numeric(v)}
        assert not bad, bad
    assert step_infos["uav_0"]["status"] == STATUS_NAMES.index("emergency_landing")
    # the same episode with readable names: only type, lane and status change
    named = make_env(2, 2, seed=3, info_strings=True)
    _, ninfos = named.reset(seed=3)
    nstep = named.step({a: EMERGENCY_LANDING if a == "uav_0" else 0 for a in named.agents})[4]
    for codes, names in ((infos, ninfos), (step_infos, nstep)):
        for agent in codes:
            c, n = codes[agent], names[agent]
            assert n["type"] == TYPE_NAMES[c["type"]] and n["lane"] == LANE_NAMES[c["lane"]]
            assert n["status"] == STATUS_NAMES[c["status"]]
            rest = {k for k in c if k not in ("type", "lane", "status")}
            assert all(_equal(c[k], n[k]) for k in rest)
    assert nstep["uav_0"]["status"] == "emergency_landing"
    assert ninfos["evtol_1"]["type"] == "evtol" and ninfos["evtol_1"]["lane"] in LANE_NAMES


def test_action_mask_reflects_allowed_actions() -> None:
    env = make_env(2, 2, seed=0)
    _, infos = env.reset()
    for info in infos.values():
        mask = info["action_mask"]
        assert mask.dtype == np.int8 and mask.shape == (N_ACTIONS,) and mask.all()
    assert env.allowed_actions == tuple(range(N_ACTIONS))
    # an explicit set (any order) and a Config's dqn.allowed_actions give the same mask
    expected = np.array([a in NO_LANDING for a in range(N_ACTIONS)], dtype=np.int8)
    cfg = Config()
    cfg = cfg.replace(dqn=cfg.dqn.replace(allowed_actions=tuple(NO_LANDING)))
    for e in (make_env(2, 2, seed=0, allowed_actions=NO_LANDING[::-1]),
              make_env(2, 2, seed=0, config=cfg)):
        assert e.allowed_actions == tuple(NO_LANDING)
        _, infos = e.reset()
        assert all(np.array_equal(i["action_mask"], expected) for i in infos.values())
        _, _, _, _, infos = e.step({a: 0 for a in e.agents})
        assert all(np.array_equal(i["action_mask"], expected) for i in infos.values())
        good = {a: 0 for a in e.agents}
        with pytest.raises(ValueError, match=r"action of uav_1 = 4 \(.*\) is masked out; "
                                             r"allowed actions \[0, 1, 2, 3, 6, .*13\]"):
            e.step({**good, "uav_1": EMERGENCY_LANDING})
    # the argument overrides the config; bad sets are refused with the config's message
    assert make_env(1, 1, config=cfg, allowed_actions=None).allowed_actions == tuple(NO_LANDING)
    assert make_env(1, 1, config=cfg, allowed_actions=range(14)).allowed_actions == tuple(
        range(14))
    with pytest.raises(ConfigError, match="must include 0"):
        make_env(1, 1, allowed_actions=[1, 2])
    with pytest.raises(ConfigError, match="out of range"):
        make_env(1, 1, allowed_actions=[0, 14])
    # a masked action of a finished agent is ignored like any of its actions
    e = make_env(1, 2, seed=0, allowed_actions=NO_LANDING)
    e.reset()
    e.step({"evtol_0": 0, "uav_0": 0, "uav_1": 0})
    e.agents.remove("uav_1")  # as if uav_1 had finished
    e.step({"evtol_0": 0, "uav_0": 0, "uav_1": CONTROLLED_LANDING})


def test_supersuit_black_death_runs_to_the_end() -> None:
    """black_death keeps every agent in ``agents`` and steps the env with the live ones' actions
    (zero observations for the dead), and steps once more after the last one finished."""
    ss = pytest.importorskip("supersuit", reason="SuperSuit not installed (extra 'marl')")
    for seed, n in ((0, 3), (1, 5)):
        env = ss.black_death_v3(make_env(n, n, seed=seed))
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        steps, landed = 0, False
        while env.agents:
            assert set(obs) == set(env.possible_agents)
            acts = {a: int(rng.integers(N_ACTIONS)) for a in env.agents}  # landings included
            obs, rewards, term, trunc, infos = env.step(acts)
            for agent in env.possible_agents:
                if infos[agent] == {}:  # finished before this step: black_death's stand-ins
                    assert not np.any(obs[agent]) and rewards[agent] == 0.0
                    landed = True
            steps += 1
            assert steps <= 51
        assert landed and env.unwrapped.agents == []
        env.reset(seed=seed)  # and the next episode starts normally
        assert env.agents == env.possible_agents


def test_normalized_observations() -> None:
    raw_env = make_env(3, 3, surveillance="ideal", seed=4)
    norm_env = make_env(3, 3, surveillance="ideal", seed=4, normalize_obs=True)
    space = norm_env.observation_space("uav_0")
    assert isinstance(space, spaces.Box) and space.shape == (28,) and space.dtype == np.float32
    assert np.all(space.low == -OBS_BOUND) and np.all(space.high == OBS_BOUND)
    assert np.all(np.isinf(raw_env.observation_space("uav_0").high))  # default: raw, unbounded
    raw, _ = raw_env.reset()
    norm, _ = norm_env.reset()
    for t in range(50):
        for agent in raw:
            kind = EVTOL if agent.startswith("evtol") else UAV
            want = np.clip(raw[agent] * raw_env.sim.obs_scale(kind), -OBS_BOUND, OBS_BOUND)
            np.testing.assert_allclose(norm[agent], want, rtol=1e-6, atol=1e-7)
            assert norm[agent].dtype == np.float32 and space.contains(norm[agent])
        if not raw_env.agents:
            break
        acts = {a: (t + i) % N_ACTIONS if (t + i) % N_ACTIONS not in (4, 5) else 0
                for i, a in enumerate(raw_env.agents)}
        raw = raw_env.step(acts)[0]
        norm = norm_env.step(acts)[0]
    # the scaling of model §7: own position / L_c, velocity / V0, energy / E_max in [0, 1]
    o = norm_env.reset(seed=0)[0]["evtol_0"]
    assert 0.0 < o[6] <= 1.0 and 0.0 <= o[1] <= 1.0
    assert 0.8 < np.linalg.norm(o[3:6]) < 1.2  # V(0) = V0 U(0.9, 1.1)
    # clipping holds for extreme values too
    env = make_env(1, 1, normalize_obs=True, seed=0)
    env.reset()
    assert env._obs is not None
    huge = dataclasses.replace(env._obs, obs=env._obs.obs * 1e6)
    assert np.abs(env._observation(huge, 0)).max() == np.float32(OBS_BOUND)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(make_env(2, 3, seed=0, normalize_obs=True,
                                   allowed_actions=NO_LANDING), num_cycles=60)


def test_rgb_array_render() -> None:
    import sys

    env = make_env(3, 3, seed=0, render_mode="rgb_array")
    assert env.render() is None  # before reset
    env.reset()
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.shape[0] > 100
    assert "matplotlib" in sys.modules
    # deterministic: the same state draws the same pixels; a later state draws others
    again = make_env(3, 3, seed=0, render_mode="rgb_array")
    again.reset()
    assert np.array_equal(again.render(), frame) and np.array_equal(env.render(), frame)
    env.step({a: 10 for a in env.agents})
    assert not np.array_equal(env.render(), frame)
    # LOS pairs in red: the literal world starts everyone in LOS with its neighbours; v2 not
    def red(img: np.ndarray) -> int:
        r, g, b = (img[..., k].astype(int) for k in range(3))
        return int(np.count_nonzero((r > 180) & (g < 80) & (b < 80)))

    lit = make_env(4, 4, seed=0, render_mode="rgb_array", world="literal", separation_m=300.0)
    lit.reset()
    v2 = make_env(4, 4, seed=0, render_mode="rgb_array", separation_m=300.0)
    v2.reset()
    assert red(lit.render()) > 10 * max(1, red(v2.render()))
    # finished aircraft are still drawn, then all of them after the episode
    env.step({a: EMERGENCY_LANDING for a in env.agents})
    assert env.render().shape == frame.shape


def test_pettingzoo_render_test() -> None:
    from pettingzoo.test import render_test
    from pettingzoo.utils.conversions import parallel_to_aec

    def env_fn(render_mode: str | None = None) -> object:
        # render_test builds a "human" env first only to read metadata["render_modes"]; this
        # env opens no window, so that one is built without a render mode
        mode = None if render_mode == "human" else render_mode
        return parallel_to_aec(make_env(2, 2, seed=0, render_mode=mode))

    assert make_env(1, 1).metadata["render_modes"] == ["ansi", "rgb_array"]
    render_test(env_fn)


@pytest.mark.parametrize("seed, exc", [(-1, ValueError), (2.5, TypeError), ("3", TypeError),
                                       (True, TypeError)])
def test_bad_seed_is_refused_naming_it(seed: object, exc: type) -> None:
    """Issue 11 item 7: a bad seed names the argument and the allowed values."""
    with pytest.raises(exc, match="seed = "):
        make_env(2, 2, seed=seed)
    env = make_env(2, 2, seed=0)
    with pytest.raises(exc, match="seed = "):
        env.reset(seed=seed)
