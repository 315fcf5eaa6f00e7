"""Tests of aamrepro.sim.dynamics against hand-computed values (model §4-5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from aamrepro.config import EnvConfig, ProcessNoiseConfig
from aamrepro.sim.core import Simulator
from aamrepro.sim.corridor import Corridor
from aamrepro.sim.dynamics import (
    KinematicParams,
    apply_actions,
    change_speed,
    clip_speed,
    heading_and_gamma,
    process_update,
    turn,
    turn_rate,
)

UAV, EVTOL = 0, 1
G = 9.80665
CFG = EnvConfig()
KP = KinematicParams.from_config(CFG)
NO_NOISE = ProcessNoiseConfig(sigma_wind_mps=0.0, sigma_actuator=0.0, sigma_model_mps=0.0)
DEG = math.pi / 180.0


def act(vel, action, kind):
    """apply_actions on one aircraft."""
    v = np.asarray(vel, dtype=float)[None, :]
    return apply_actions(v, np.array([action]), np.array([kind]), KP)[0]


# ------------------------------------------------------------------------------------------
# turn: eq:speed_turn_rate, eq:bank_angle_type, eq:turn_velocity
# ------------------------------------------------------------------------------------------
def test_kinematic_constants_by_hand():
    np.testing.assert_allclose(KP.v0, [7.0, 26.0])
    np.testing.assert_allclose(KP.tan_bank, [math.tan(20 * DEG), math.tan(15 * DEG)])
    np.testing.assert_allclose(KP.gamma_max, [10 * DEG, 15 * DEG])
    np.testing.assert_allclose(KP.gamma_step, [-3 * DEG, 3 * DEG])
    np.testing.assert_allclose(KP.v_min, [3.5, 13.0])
    np.testing.assert_allclose(KP.v_max, [10.5, 39.0])
    np.testing.assert_allclose(KP.speed_factor,
                               [1, 1, 1, 1, 1, 1, 0.95, 0.90, 0.85, 0.80, 1.05, 1.10, 1.15, 1.20])
    np.testing.assert_array_equal(KP.g, [G, G])  # each airframe's own g
    assert KP.dt == 1.0


def test_each_type_turns_with_its_own_gravity():
    """KinematicParams.g is per type (as the power model's weight m g): an eVTOL with g' turns
    at g' tan(phi) / V, the UAV beside it at the UAV's g."""
    cfg = CFG.replace(evtol=CFG.evtol.replace(gravity=2 * G))
    kp = KinematicParams.from_config(cfg)
    np.testing.assert_array_equal(kp.g, [G, 2 * G])
    kind = np.array([UAV, EVTOL])
    np.testing.assert_array_equal(kp.gather(kind).g, [G, 2 * G])
    vel = np.array([[7.0, 0.0, 0.0], [26.0, 0.0, 0.0]])
    out = apply_actions(vel, np.array([1, 1]), kind, kp)  # turn left
    np.testing.assert_array_equal(out[UAV], act(vel[UAV], 1, UAV))
    theta = 2 * G * math.tan(15 * DEG) / 26.0
    np.testing.assert_allclose(out[EVTOL], [26 * math.cos(theta), 26 * math.sin(theta), 0.0],
                               rtol=1e-12)
    assert not np.allclose(out[EVTOL], act(vel[EVTOL], 1, EVTOL))


def test_turn_rate_by_hand():
    # eVTOL: omega = 9.80665 * tan(15 deg) / 26 = 0.1010648 rad/s
    w_e = G * 0.2679491924311227 / 26.0
    assert w_e == pytest.approx(0.1010648, abs=1e-7)
    assert turn_rate(np.array(26.0), np.array(math.tan(15 * DEG)), G) == pytest.approx(w_e,
                                                                                        rel=1e-12)
    # UAV: omega = 9.80665 * tan(20 deg) / 7 = 0.5099041 rad/s
    w_u = G * 0.36397023426620234 / 7.0
    assert w_u == pytest.approx(0.5099041, abs=1e-7)
    assert turn_rate(np.array(7.0), np.array(math.tan(20 * DEG)), G) == pytest.approx(w_u,
                                                                                       rel=1e-12)


@pytest.mark.parametrize("kind,v0,tan_phi", [(EVTOL, 26.0, 0.2679491924311227),
                                             (UAV, 7.0, 0.36397023426620234)])
def test_turn_left_and_right_by_hand(kind, v0, tan_phi):
    theta = G * tan_phi / v0 * 1.0  # theta = omega dt
    vel = [0.0, v0, 0.0]  # heading north (psi = 90 deg)
    left = act(vel, 1, kind)
    right = act(vel, 2, kind)
    # R(+theta) (0, V, 0) = (-V sin theta, V cos theta, 0): left turns towards west
    np.testing.assert_allclose(left, [-v0 * math.sin(theta), v0 * math.cos(theta), 0.0],
                               atol=1e-12)
    np.testing.assert_allclose(right, [v0 * math.sin(theta), v0 * math.cos(theta), 0.0],
                               atol=1e-12)
    psi0, _ = heading_and_gamma(np.array(vel))
    psi_l, _ = heading_and_gamma(left)
    psi_r, _ = heading_and_gamma(right)
    assert psi_l - psi0 == pytest.approx(theta, abs=1e-12)
    assert psi_r - psi0 == pytest.approx(-theta, abs=1e-12)
    assert np.linalg.norm(left) == pytest.approx(v0, rel=1e-12)


def test_turn_uses_the_full_speed_and_keeps_vz():
    # eVTOL climbing: V = |(0, 24, 10)| = 26, omega = g tan(15) / 26, v_z untouched
    vel = [0.0, 24.0, 10.0]
    theta = G * 0.2679491924311227 / 26.0
    out = act(vel, 1, EVTOL)
    np.testing.assert_allclose(out, [-24.0 * math.sin(theta), 24.0 * math.cos(theta), 10.0],
                               atol=1e-12)


def test_turn_rotation_matrix():
    out = turn(np.array([[1.0, 0.0, 2.0]]), np.array([math.pi / 2]))
    np.testing.assert_allclose(out, [[0.0, 1.0, 2.0]], atol=1e-15)


# ------------------------------------------------------------------------------------------
# vertical maneuver: eq:updated_gamma, eq:gamma_type, eq:vertical_maneuver_velocity
# ------------------------------------------------------------------------------------------
def test_evtol_climbs_3_degrees_up_to_15():
    v = np.array([0.0, 26.0, 0.0])
    expected_gamma = [3.0, 6.0, 9.0, 12.0, 15.0, 15.0, 15.0]
    for g_deg in expected_gamma:
        v = act(v, 3, EVTOL)
        g = g_deg * DEG
        np.testing.assert_allclose(v, [0.0, 26.0 * math.cos(g), 26.0 * math.sin(g)], atol=1e-12)
        assert np.linalg.norm(v) == pytest.approx(26.0, rel=1e-12)


def test_uav_descends_3_degrees_down_to_minus_10():
    v = np.array([0.0, 7.0, 0.0])
    for g_deg in [-3.0, -6.0, -9.0, -10.0, -10.0]:
        v = act(v, 3, UAV)
        g = g_deg * DEG
        np.testing.assert_allclose(v, [0.0, 7.0 * math.cos(g), 7.0 * math.sin(g)], atol=1e-12)


def test_vertical_keeps_speed_and_heading():
    # heading psi = 30 deg, gamma = +5 deg, V = 6 (UAV, inside [3.5, 10.5])
    psi, g = 30 * DEG, 5 * DEG
    vel = 6.0 * np.array([math.cos(g) * math.cos(psi), math.cos(g) * math.sin(psi), math.sin(g)])
    out = act(vel, 3, UAV)
    g_new = 2 * DEG  # 5 - 3
    np.testing.assert_allclose(out, 6.0 * np.array([math.cos(g_new) * math.cos(psi),
                                                    math.cos(g_new) * math.sin(psi),
                                                    math.sin(g_new)]), atol=1e-12)
    # heading in the third quadrant (atan2, not tan^-1)
    vel = np.array([-20.0, -10.0, 0.0])
    out = act(vel, 3, EVTOL)
    psi_o, g_o = heading_and_gamma(out)
    assert psi_o == pytest.approx(math.atan2(-10.0, -20.0), abs=1e-12)
    assert g_o == pytest.approx(3 * DEG, abs=1e-12)
    assert np.linalg.norm(out) == pytest.approx(math.hypot(20.0, 10.0), rel=1e-12)


def test_vertical_clips_an_out_of_range_gamma():
    # a UAV at gamma = +30 deg (e.g. after noise) is pulled to the bound: 30 - 3 = 27 -> 10
    g = 30 * DEG
    out = act([0.0, 7.0 * math.cos(g), 7.0 * math.sin(g)], 3, UAV)
    np.testing.assert_allclose(out, [0.0, 7.0 * math.cos(10 * DEG), 7.0 * math.sin(10 * DEG)],
                               atol=1e-12)


# ------------------------------------------------------------------------------------------
# speed control: eq:speed_control_rates, bounds [0.5, 1.5] V0 (model §4 [A])
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("action,factor", [(6, 0.95), (7, 0.90), (8, 0.85), (9, 0.80),
                                           (10, 1.05), (11, 1.10), (12, 1.15), (13, 1.20)])
def test_speed_control_by_hand(action, factor):
    vel = np.array([6.0, 24.0, -2.0])  # |v| = 24.82, eVTOL, inside [13, 39] after any factor
    np.testing.assert_allclose(act(vel, action, EVTOL), factor * vel, rtol=1e-12)
    vel = np.array([0.0, 7.0, 0.0])
    np.testing.assert_allclose(act(vel, action, UAV), [0.0, 7.0 * factor, 0.0], rtol=1e-12)


def test_change_speed_reference_by_hand_and_equal_to_the_fast_path():
    # eq:speed_control_velocity, V^a = V (1 + alpha) with the direction kept: the reference
    # function on a batch of two, then the fused apply_actions path on the same aircraft
    vel = np.array([[6.0, 24.0, -2.0], [0.0, 7.0, 0.0]])
    out = change_speed(vel, np.array([0.85, 1.20]))
    np.testing.assert_array_equal(out, [[5.1, 20.4, -1.7], [0.0, 8.4, 0.0]])
    ref = clip_speed(out, np.array([13.0, 3.5]), np.array([39.0, 10.5]))
    fast = apply_actions(vel, np.array([8, 13]), np.array([EVTOL, UAV]), KP)
    np.testing.assert_allclose(fast, ref, rtol=1e-15, atol=0)


def test_speed_bounds_clip_keep_direction():
    # eVTOL at 1.45 V0 = 37.7 m/s, +20% -> 45.24 -> clipped to 1.5 V0 = 39
    out = act([0.0, 37.7, 0.0], 13, EVTOL)
    np.testing.assert_allclose(out, [0.0, 39.0, 0.0], rtol=1e-12)
    # UAV at 0.55 V0 = 3.85 m/s heading (3,4,0)/5, -20% -> 3.08 -> 0.5 V0 = 3.5
    d = np.array([0.6, 0.8, 0.0])
    out = act(3.85 * d, 9, UAV)
    np.testing.assert_allclose(out, 3.5 * d, rtol=1e-12)
    # the bound applies after every action, maintain included
    np.testing.assert_allclose(act([0.0, 20.0, 0.0], 0, UAV), [0.0, 10.5, 0.0], rtol=1e-12)
    np.testing.assert_allclose(act([0.0, 1.0, 0.0], 0, EVTOL), [0.0, 13.0, 0.0], rtol=1e-12)
    # a turn at 1 m/s: theta = g tan(15 deg) / 1, then clipped up to 13 m/s
    theta = G * 0.2679491924311227
    np.testing.assert_allclose(act([0.0, 1.0, 0.0], 1, EVTOL),
                               [-13.0 * math.sin(theta), 13.0 * math.cos(theta), 0.0], atol=1e-12)


def test_maintain_and_landings_leave_velocity_unchanged():
    vel = np.array([1.0, 6.5, 0.3])
    for a in (0, 4, 5):
        np.testing.assert_array_equal(act(vel, a, UAV), vel)


def test_clip_speed_leaves_zero_velocity_alone():
    out = clip_speed(np.zeros((1, 3)), np.array([3.5]), np.array([10.5]))
    np.testing.assert_array_equal(out, np.zeros((1, 3)))


def test_apply_actions_vectorised_matches_per_aircraft():
    rng = np.random.default_rng(4)
    kind = rng.integers(0, 2, (3, 20))
    v0 = np.where(kind == EVTOL, 26.0, 7.0)
    vel = rng.normal(size=(3, 20, 3))
    vel *= (v0 * rng.uniform(0.6, 1.4, kind.shape) / np.linalg.norm(vel, axis=-1))[..., None]
    actions = rng.integers(0, 14, kind.shape)
    batched = apply_actions(vel, actions, kind, KP)
    gathered = apply_actions(vel, actions, None, KP.gather(kind))
    np.testing.assert_array_equal(batched, gathered)
    for b in range(3):
        for i in range(20):
            np.testing.assert_allclose(batched[b, i], act(vel[b, i], actions[b, i], kind[b, i]),
                                       rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------------------------------
# process noise and drag: eq:uncertain_velocity_update
# ------------------------------------------------------------------------------------------
def test_drag_with_noise_off_by_hand():
    vel_a = np.array([[[3.0, -4.0, 0.5], [0.0, 26.0, 0.0]]])
    out = process_update(vel_a, np.random.default_rng(0), NO_NOISE)
    np.testing.assert_allclose(out, [[[2.97, -3.96, 0.495], [0.0, 25.74, 0.0]]], rtol=1e-15)
    # c_d = 0.05
    out = process_update(vel_a, np.random.default_rng(0), NO_NOISE.replace(drag_coef=0.05))
    np.testing.assert_allclose(out[0, 1], [0.0, 24.7, 0.0], rtol=1e-15)


@pytest.mark.parametrize("sw,sa,sm", [(0.5, 0.0, 0.0), (0.0, 0.02, 0.0), (0.0, 0.0, 0.1),
                                      (0.5, 0.02, 0.1)])
def test_process_noise_statistics(sw, sa, sm):
    n = 40_000
    v = np.array([10.0, -3.0, 1.0])
    vel_a = np.broadcast_to(v, (n, 3)).copy()
    noise = ProcessNoiseConfig(sigma_wind_mps=sw, sigma_actuator=sa, sigma_model_mps=sm)
    out = process_update(vel_a, np.random.default_rng(2024), noise)
    # E[v'] = 0.99 v;  Var[v'] = 0.99^2 [ (v^2 + sw^2) sa^2 + sw^2 + sm^2 ] per component
    mean = 0.99 * v
    std = 0.99 * np.sqrt((v**2 + sw**2) * sa**2 + sw**2 + sm**2)
    se = std / math.sqrt(n)
    assert np.all(np.abs(out.mean(0) - mean) < 5 * se), (out.mean(0), mean)
    np.testing.assert_allclose(out.std(0), std, rtol=0.03)
    # components independent
    c = np.corrcoef(out.T)
    assert np.all(np.abs(c[np.triu_indices(3, 1)]) < 0.03)


def test_process_update_reproducible_and_stream_independent_of_sigmas():
    vel_a = np.ones((2, 5, 3))
    a = process_update(vel_a, np.random.default_rng(1), ProcessNoiseConfig())
    b = process_update(vel_a, np.random.default_rng(1), ProcessNoiseConfig())
    np.testing.assert_array_equal(a, b)
    # the same number of draws whatever the sigmas (model D10)
    r1, r2 = np.random.default_rng(1), np.random.default_rng(1)
    process_update(vel_a, r1, ProcessNoiseConfig())
    process_update(vel_a, r2, NO_NOISE)
    assert r1.random() == r2.random()


# ------------------------------------------------------------------------------------------
# properties: speeds stay within bounds under any action sequence
# ------------------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(kind=st.integers(0, 1),
       speed=st.floats(0.01, 100.0),
       direction=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(
           lambda t: math.hypot(*t) > 1e-3),
       actions=st.lists(st.integers(0, 13), min_size=1, max_size=60))
def test_post_action_speed_within_bounds(kind, speed, direction, actions):
    v0 = (7.0, 26.0)[kind]
    d = np.array(direction) / math.hypot(*direction)
    v = speed * d
    for a in actions:
        v = act(v, a, kind)
        s = float(np.linalg.norm(v))
        assert 0.5 * v0 * (1 - 1e-12) <= s <= 1.5 * v0 * (1 + 1e-12), (a, s)


_SIM_NO_NOISE = Simulator(CFG.replace(process_noise=NO_NOISE), Corridor.from_local())


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1),
       actions=arrays(np.int64, (50, 2, 6), elements=st.integers(0, 13)))
def test_state_speed_within_drag_bounds_under_any_actions(seed, actions):
    sim = _SIM_NO_NOISE
    rng = np.random.default_rng(seed)
    state = sim.reset(rng, np.array([3, 2]), np.array([3, 4]))
    v0 = np.where(state.kind == EVTOL, 26.0, 7.0)
    for t in range(actions.shape[0]):
        acted = state.active
        state, res = sim.step(state, actions[t], rng)
        speed = np.linalg.norm(state.vel, axis=-1)
        lo, hi = (1 - 0.01) * 0.5 * v0, 1.5 * v0
        ok = (speed >= lo * (1 - 1e-12)) & (speed <= hi * (1 + 1e-12))
        assert np.all(ok[acted]), speed[acted] / v0[acted]
        if not state.active.any():
            break
