"""Tests of aamrepro.sim.reward: every case of eq:expanded_reward by hand (model §10)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aamrepro.config import EnvConfig, ProcessNoiseConfig, RewardConfig
from aamrepro.sim.core import ACTIVE, UAV, VALID_EXIT, SimState, Simulator
from aamrepro.sim.corridor import Corridor
from aamrepro.sim.reward import alignment, max_step_reward, reward

RC = RewardConfig()
NO_NOISE = ProcessNoiseConfig(sigma_wind_mps=0.0, sigma_actuator=0.0, sigma_model_mps=0.0)


def r1(alpha, in_lane, los=0, col=0, rc=RC):
    return float(reward(np.array(alpha), np.array(in_lane), np.array(los), np.array(col), rc))


def test_alignment_by_hand():
    d = np.array([0.0, 1.0, 0.0])
    assert alignment(np.array([0.0, 26.0, 0.0]), d) == 1.0
    assert alignment(np.array([0.0, -7.0, 0.0]), d) == -1.0
    assert alignment(np.array([7.0, 0.0, 0.0]), d) == 0.0
    assert alignment(np.array([3.0, 4.0, 0.0]), d) == pytest.approx(0.8, abs=1e-15)
    assert alignment(np.array([0.0, 3.0, 4.0]), d) == pytest.approx(0.6, abs=1e-15)
    assert alignment(np.zeros(3), d) == 0.0
    out = alignment(np.array([[0.0, 2.0, 0.0], [2.0, 0.0, 0.0]]), np.array([[0.0, -1.0, 0.0],
                                                                            [1.0, 0.0, 0.0]]))
    np.testing.assert_array_equal(out, [-1.0, 1.0])


def test_every_reward_case_by_hand():
    # aligned, in lane: 1.5 * 1 + 0.2 = 1.7
    assert r1(1.0, True) == pytest.approx(1.7, abs=1e-12)
    # reversed, in lane: -1.5 + 0.2 = -1.3
    assert r1(-1.0, True) == pytest.approx(-1.5 + 0.2, abs=1e-12)
    # aligned, out of lane: 1.5 - 1.0 = 0.5
    assert r1(1.0, False) == pytest.approx(0.5, abs=1e-12)
    # perpendicular, out of lane: 0 - 1.0
    assert r1(0.0, False) == pytest.approx(-1.0, abs=1e-12)
    # partial alignment 0.8, in lane: 1.2 + 0.2 = 1.4
    assert r1(0.8, True) == pytest.approx(1.4, abs=1e-12)
    # two LOS partners: 1.7 - 2 * 10 = -18.3
    assert r1(1.0, True, los=2) == pytest.approx(-18.3, abs=1e-12)
    # a collision (with its LOS): 1.7 - 10 - 30 = -38.3
    assert r1(1.0, True, los=1, col=1) == pytest.approx(-38.3, abs=1e-12)
    # a collision term alone: 1.7 - 30 = -28.3
    assert r1(1.0, True, col=1) == pytest.approx(-28.3, abs=1e-12)
    # everything at once: reversed, out of lane, 3 LOS, 2 collisions: -1.5 - 1 - 30 - 60
    assert r1(-1.0, False, los=3, col=2) == pytest.approx(-92.5, abs=1e-12)


def test_reward_weights_come_from_the_config():
    rc = RewardConfig(w_alignment=2.0, in_lane=0.5, out_of_lane=-3.0, los_penalty=1.0,
                      collision_penalty=4.0)
    assert r1(1.0, True, rc=rc) == pytest.approx(2.5)
    assert r1(0.5, False, los=1, col=1, rc=rc) == pytest.approx(1.0 - 3.0 - 1.0 - 4.0)


def test_reward_is_vectorised():
    out = reward(np.array([[1.0, -1.0], [1.0, 0.0]]), np.array([[True, True], [False, False]]),
                 np.array([[0, 0], [2, 0]]), np.array([[0, 0], [0, 1]]), RC)
    np.testing.assert_allclose(out, [[1.7, -1.3], [0.5 - 20.0, -1.0 - 30.0]], atol=1e-12)


def test_max_step_reward():
    assert max_step_reward(RC) == pytest.approx(1.7, abs=1e-12)
    assert max_step_reward(RewardConfig(in_lane=-2.0)) == pytest.approx(1.5 - 1.0)


# ------------------------------------------------------------------------------------------
# the rewards the simulator hands out
# ------------------------------------------------------------------------------------------
CORRIDOR = Corridor.from_local()


def _sim(valid_exit_in_lane=True):
    cfg = EnvConfig().replace(process_noise=NO_NOISE,
                              reward=RewardConfig(valid_exit_in_lane=valid_exit_in_lane))
    return Simulator(cfg, CORRIDOR)


def _state(kind, lane, lwh, vel, dmin=200.0):
    kind = np.array([kind], dtype=np.int8)
    lane = np.array([lane], dtype=np.int8)
    pos = CORRIDOR.from_lane_coords(np.array([lwh], dtype=float), kind.astype(int),
                                    lane.astype(int))
    n = kind.shape[1]
    return SimState(pos=pos, vel=np.array([vel], dtype=float), energy=np.full((1, n), 1.0e6),
                    kind=kind, lane=lane, status=np.zeros((1, n), dtype=np.int8),
                    dmin=np.full((1, n), dmin))


def test_simulator_rewards_each_case():
    sim = _sim()
    rng = np.random.default_rng(0)
    # UAVs in cruise_A (d = +y): 0 aligned in lane, 1 flying backwards in lane,
    # 2 aligned 30 m off its centreline; far apart (> 350 m) so no LOS
    st = _state([UAV] * 3, [0, 0, 0], [[100.0, 0, 0], [800.0, 0, 0], [1500.0, 30.0, 0]],
                [[0, 7.0, 0], [0, -7.0, 0], [0, 7.0, 0]])
    _, res = sim.step(st, np.zeros((1, 3), int), rng)
    np.testing.assert_allclose(res.reward[0], [1.7, -1.3, 0.5], atol=1e-12)
    np.testing.assert_array_equal(res.in_lane[0], [True, True, False])
    np.testing.assert_array_equal(res.los_count[0], 0)
    # three aircraft 100 m and 90 m apart: each has two LOS partners (D_min 200 m)
    st = _state([UAV] * 3, [0, 0, 0], [[500.0, 0, 0], [600.0, 0, 0], [690.0, 0, 0]],
                [[0, 7.0, 0]] * 3)
    _, res = sim.step(st, np.zeros((1, 3), int), rng)
    np.testing.assert_array_equal(res.los_count[0], [2, 2, 2])
    np.testing.assert_allclose(res.reward[0], [-18.3] * 3, atol=1e-9)
    # a collision: 4 m apart -> 1 LOS partner and 1 collision partner each
    st = _state([UAV] * 2, [0, 0], [[500.0, 0, 0], [504.0, 0, 0]], [[0, 7.0, 0]] * 2)
    _, res = sim.step(st, np.zeros((1, 2), int), rng)
    np.testing.assert_array_equal(res.collision_count[0], [1, 1])
    np.testing.assert_allclose(res.reward[0], [-38.3, -38.3], atol=1e-9)


@pytest.mark.parametrize("flag,expected", [(True, 1.7), (False, 0.5)])
def test_valid_exit_step_counts_in_lane_per_config(flag, expected):
    sim = _sim(valid_exit_in_lane=flag)
    # l = 1995 + 0.99 * 7 = 2001.93 > L_c on the centreline: a valid exit this step
    st = _state([UAV], [0], [[1995.0, 0, 0]], [[0, 7.0, 0]])
    new, res = sim.step(st, np.zeros((1, 1), int), np.random.default_rng(0))
    assert new.status[0, 0] == VALID_EXIT
    assert res.in_lane[0, 0] == flag
    assert res.reward[0, 0] == pytest.approx(expected, abs=1e-12)
    # no reward after leaving
    _, res2 = sim.step(new, np.zeros((1, 1), int), np.random.default_rng(0))
    assert res2.reward[0, 0] == 0.0 and not res2.acted[0, 0]


def test_b_lane_alignment_uses_the_lane_direction():
    sim = _sim()
    # cruise_B flies -y: a south-bound UAV is aligned
    st = _state([UAV], [3], [[1000.0, 0, 0]], [[0, -7.0, 0]])
    new, res = sim.step(st, np.zeros((1, 1), int), np.random.default_rng(0))
    assert res.alignment[0, 0] == pytest.approx(1.0, abs=1e-12)
    assert res.reward[0, 0] == pytest.approx(1.7, abs=1e-12)
    assert new.status[0, 0] == ACTIVE


def test_progress_alignment_by_hand() -> None:
    """D80: alpha = (v . d) / max(|v|, V0). A UAV (V0 = 7 m/s) on the lane axis at 3.5 m/s
    earns 0.5 instead of the paper's 1; at 14 m/s, or turned 60 degrees at 7 m/s, the paper's
    value (1 and 0.5)."""
    d = np.array([0.0, 1.0, 0.0])
    slow, fast = np.array([0.0, 3.5, 0.0]), np.array([0.0, 14.0, 0.0])
    turned = 7.0 * np.array([np.sin(np.pi / 3), np.cos(np.pi / 3), 0.0])
    assert alignment(slow, d) == pytest.approx(1.0)
    assert alignment(slow, d, 7.0) == pytest.approx(0.5)
    assert alignment(fast, d, 7.0) == pytest.approx(1.0)
    assert alignment(turned, d, 7.0) == pytest.approx(0.5)
    assert alignment(np.zeros(3), d, 7.0) == 0.0


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-60, 60), min_size=3, max_size=3),
       st.floats(0.5, 40.0), st.floats(0.0, 2 * np.pi))
def test_progress_alignment_is_bounded_by_the_papers(v: list[float], v0: float, psi: float
                                                    ) -> None:
    """|alpha_progress| <= |alpha_paper| <= 1, equal at or above V0, and it scales with the speed
    below V0: slowing down never pays more progress."""
    vel, d = np.array(v), np.array([np.cos(psi), np.sin(psi), 0.0])
    paper, prog = float(alignment(vel, d)), float(alignment(vel, d, v0))
    assert np.isfinite(prog) and abs(prog) <= abs(paper) + 1e-12 <= 1 + 1e-12
    speed = float(np.linalg.norm(vel))
    if speed >= v0:
        assert prog == pytest.approx(paper, abs=1e-12)
    else:
        assert prog == pytest.approx(paper * speed / v0, abs=1e-12)


def test_simulator_progress_reward_pays_in_proportion_to_speed() -> None:
    """Two worlds that differ in reward.progress only: the same states and actions give the same
    dynamics, and per aircraft alpha_progress = alpha_paper * min(1, |v| / V0)."""
    from aamrepro.config import world_config

    env = world_config("v2").env
    prog = env.replace(reward=env.reward.replace(progress=True))
    out = []
    for e in (env, prog):
        sim = Simulator(e)
        rng = np.random.default_rng(3)
        state = sim.reset(rng, np.full(2, 5), np.full(2, 5))
        for _ in range(4):
            state, res = sim.step(state, np.full(state.shape, 7), rng)  # speed decreases
        out.append((state, res, sim))
    (s0, r0, sim), (s1, r1, _) = out
    np.testing.assert_array_equal(s0.vel, s1.vel)
    v0 = sim.kp.v0[s0.kind.astype(int)]
    ratio = np.minimum(1.0, np.linalg.norm(s0.vel, axis=-1) / v0)
    assert (ratio < 1).any()  # the decreases took some aircraft below V0
    np.testing.assert_allclose(r1.alignment, r0.alignment * ratio, atol=1e-12)
    np.testing.assert_allclose(r0.reward - r1.reward, 1.5 * (r0.alignment - r1.alignment),
                               atol=1e-12)
