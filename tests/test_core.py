"""Tests of aamrepro.sim.core: the vectorised simulator (model §3-11)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from aamrepro.config import (
    EnvConfig,
    ProcessNoiseConfig,
    SafetyConfig,
    SensingConfig,
    SurveillanceConfig,
)
from aamrepro.sim import power
from aamrepro.sim.core import (
    ABSENT,
    ACTIVE,
    COLLIDED,
    CONTROLLED_LANDED,
    EMERGENCY_LANDED,
    ENERGY_DEPLETED,
    EVTOL,
    INVALID_EXIT,
    STATUS_NAMES,
    UAV,
    VALID_EXIT,
    SimState,
    Simulator,
)
from aamrepro.sim.corridor import Corridor

NO_NOISE = ProcessNoiseConfig(sigma_wind_mps=0.0, sigma_actuator=0.0, sigma_model_mps=0.0)
CORRIDOR = Corridor.from_local()
CFG = EnvConfig()
CFG0 = CFG.replace(process_noise=NO_NOISE)
DEG = math.pi / 180.0


def sim0(**changes) -> Simulator:
    """A simulator in local metres with process noise off."""
    return Simulator(CFG0.replace(**changes), CORRIDOR)


def state_of(kind, lane, lwh, vel, energy=None, dmin=200.0, status=None):
    """One episode of hand-placed aircraft; ``lwh`` in each aircraft's own lane coordinates."""
    kind = np.array([kind], dtype=np.int8)
    lane = np.array([lane], dtype=np.int8)
    n = kind.shape[1]
    pos = CORRIDOR.from_lane_coords(np.array([lwh], dtype=float), kind.astype(int),
                                    lane.astype(int))
    energy = np.full((1, n), 1.0e6) if energy is None else np.array([energy], dtype=float)
    status = np.zeros((1, n), np.int8) if status is None else np.array([status], np.int8)
    return SimState(pos=pos, vel=np.array([vel], dtype=float), energy=energy, kind=kind,
                    lane=lane, status=status, dmin=np.full((1, n), float(dmin)))


def zeros(state) -> np.ndarray:
    return np.zeros(state.shape, dtype=np.int64)


# ------------------------------------------------------------------------------------------
# reset
# ------------------------------------------------------------------------------------------
def test_status_codes():
    assert STATUS_NAMES[ACTIVE] == "active" and STATUS_NAMES[ABSENT] == "absent"
    assert (ACTIVE, VALID_EXIT, INVALID_EXIT, EMERGENCY_LANDED, CONTROLLED_LANDED, COLLIDED,
            ENERGY_DEPLETED, ABSENT) == tuple(range(8))


def test_reset_shapes_and_padding():
    sim = Simulator(CFG, CORRIDOR)
    ne, nu = np.array([2, 4, 3]), np.array([1, 3, 5])
    st = sim.reset(np.random.default_rng(0), ne, nu)
    b, n = 3, 8
    assert st.shape == (b, n) and st.t == 0
    assert st.pos.shape == st.vel.shape == (b, n, 3)
    for name in ("energy", "kind", "lane", "status", "dmin"):
        assert getattr(st, name).shape == (b, n), name
    assert st.dist.shape == (b, n, n)
    np.testing.assert_allclose(st.dist, np.linalg.norm(st.pos[:, :, None] - st.pos[:, None],
                                                       axis=-1), atol=1e-9)
    np.testing.assert_array_equal(st.present.sum(1), ne + nu)
    np.testing.assert_array_equal(st.active, st.present)
    for e in range(b):
        m = ne[e] + nu[e]
        np.testing.assert_array_equal(st.kind[e, :m], [EVTOL] * ne[e] + [UAV] * nu[e])
        np.testing.assert_array_equal(st.status[e, m:], ABSENT)
        np.testing.assert_array_equal(st.status[e, :m], ACTIVE)
    assert st.kind.dtype == st.lane.dtype == st.status.dtype == np.int8
    # a single episode from ints
    one = sim.reset(np.random.default_rng(0), 3, 2)
    assert one.shape == (1, 5) and one.active.all()


def test_reset_rejects_bad_counts():
    sim = Simulator(CFG, CORRIDOR)
    with pytest.raises(ValueError, match="at least one aircraft"):
        sim.reset(np.random.default_rng(0), 0, 0)
    with pytest.raises(ValueError, match="equal-length"):
        sim.reset(np.random.default_rng(0), np.array([1, 2]), np.array([1, 2, 3]))


def test_training_thresholds_per_episode_per_type():
    sim = Simulator(CFG, CORRIDOR)
    st = sim.reset(np.random.default_rng(1), np.full(300, 2), np.full(300, 2))
    uav = st.dmin[:, 2:]
    ev = st.dmin[:, :2]
    # one value per (episode, type)
    np.testing.assert_array_equal(uav[:, 0], uav[:, 1])
    np.testing.assert_array_equal(ev[:, 0], ev[:, 1])
    for d in (uav[:, 0], ev[:, 0]):
        assert d.min() >= 150.0 and d.max() <= 350.0
        assert d.min() < 155.0 and d.max() > 345.0
        assert abs(d.mean() - 250.0) < 10.0
    assert np.all(uav[:, 0] != ev[:, 0])  # independent draws
    assert abs(np.corrcoef(uav[:, 0], ev[:, 0])[0, 1]) < 0.2


def test_testing_threshold_applies_to_both_types():
    sim = Simulator(CFG, CORRIDOR)
    st = sim.reset(np.random.default_rng(0), np.array([3, 2]), np.array([2, 4]),
                   separation_m=225.0)
    np.testing.assert_array_equal(st.dmin, 225.0)
    st = sim.reset(np.random.default_rng(0), np.array([3, 2]), np.array([2, 4]),
                   separation_m=np.array([150.0, 350.0]))
    np.testing.assert_array_equal(st.dmin[0], 150.0)
    np.testing.assert_array_equal(st.dmin[1], 350.0)
    for bad in (10.0, 5.0, float("nan")):
        with pytest.raises(ValueError, match="separation_m"):
            sim.reset(np.random.default_rng(0), 2, 2, separation_m=bad)


# ------------------------------------------------------------------------------------------
# step order and the physics of one step
# ------------------------------------------------------------------------------------------
def test_position_update_uses_the_new_velocity():
    sim = sim0()
    # eVTOL in cruise_A at l = 500 heading north at 26 m/s, turning left
    st = state_of([EVTOL], [0], [[500.0, 0.0, 0.0]], [[0.0, 26.0, 0.0]])
    new, res = sim.step(st, np.array([[1]]), np.random.default_rng(0))
    theta = 9.80665 * math.tan(15 * DEG) / 26.0
    v_new = 0.99 * np.array([-26.0 * math.sin(theta), 26.0 * math.cos(theta), 0.0])
    np.testing.assert_allclose(new.vel[0, 0], v_new, atol=1e-12)
    # eq:position_update: p_{t+1} = p_t + v_{t+1} dt (not the old velocity)
    np.testing.assert_allclose(new.pos[0, 0], st.pos[0, 0] + v_new, atol=1e-12)
    assert new.t == 1 and st.t == 0
    # the input state is not modified
    np.testing.assert_array_equal(st.vel[0, 0], [0.0, 26.0, 0.0])


def test_position_update_with_dt():
    sim = sim0(dynamics=CFG.dynamics.replace(dt_s=0.5))
    st = state_of([UAV], [0], [[500.0, 0.0, 0.0]], [[0.0, 7.0, 0.0]])
    new, res = sim.step(st, zeros(st), np.random.default_rng(0))
    np.testing.assert_allclose(new.pos[0, 0] - st.pos[0, 0], [0.0, 0.5 * 0.99 * 7.0, 0.0],
                               atol=1e-12)
    np.testing.assert_allclose(new.energy, st.energy - res.power * 0.5, rtol=1e-15)


def test_energy_decreases_by_power_dt_for_each_action_kind():
    sim = sim0()
    rng = np.random.default_rng(0)
    uav, ev = CFG.uav, CFG.evtol
    # one aircraft per action, far apart; UAVs north-bound at 7 m/s, eVTOLs at 26 m/s
    cases = [
        (UAV, 0, power.forward_power(uav, 7.0)),
        (UAV, 1, power.turn_power(uav, 7.0)),
        (UAV, 3, power.descent_power(uav, 7.0 * math.sin(3 * DEG))),
        (UAV, 4, power.descent_power(uav, 0.0)),
        (UAV, 11, power.forward_power(uav, 7.7)),
        (EVTOL, 0, power.forward_power(ev, 26.0)),
        (EVTOL, 2, power.turn_power(ev, 26.0)),
        (EVTOL, 3, power.climb_power(ev, 26.0 * math.sin(3 * DEG))),
        (EVTOL, 5, power.descent_power(ev, 0.0)),
        (EVTOL, 9, power.forward_power(ev, 26.0 * 0.8)),
    ]
    kind = [c[0] for c in cases]
    lanes = [0] * len(cases)
    lwh = [[100.0 + 180.0 * i, 0.0, 0.0] for i in range(len(cases))]
    vel = [[0.0, 7.0 if k == UAV else 26.0, 0.0] for k in kind]
    energy = [1.0e6 if k == UAV else 5.0e7 for k in kind]
    st = state_of(kind, lanes, lwh, vel, energy=energy)
    new, res = sim.step(st, np.array([[c[1] for c in cases]]), rng)
    expected = np.array([c[2] for c in cases])
    np.testing.assert_allclose(res.power[0], expected, rtol=1e-9)
    assert np.all(res.power > 0)
    np.testing.assert_allclose(new.energy[0], np.array(energy) - expected, rtol=1e-12)


def test_inactive_and_absent_slots_do_not_move_or_pay():
    sim = sim0()
    st = state_of([UAV, UAV, UAV], [0, 1, 2], [[100.0, 0, 0], [900.0, 0, 0], [1500.0, 0, 0]],
                  [[0, 7.0, 0], [0, 7.0, 0], [0, -7.0, 0]], status=[ACTIVE, VALID_EXIT, ABSENT])
    new, res = sim.step(st, np.array([[0, 13, 3]]), np.random.default_rng(0))
    for i in (1, 2):
        np.testing.assert_array_equal(new.pos[0, i], st.pos[0, i])
        np.testing.assert_array_equal(new.vel[0, i], st.vel[0, i])
        assert new.energy[0, i] == st.energy[0, i]
        assert res.power[0, i] == 0.0 and res.reward[0, i] == 0.0
        assert not res.acted[0, i] and not res.done[0, i]
    np.testing.assert_array_equal(new.status[0], [ACTIVE, VALID_EXIT, ABSENT])
    np.testing.assert_array_equal(res.acted[0], [True, False, False])
    # their actions are ignored: any valid action gives the same step
    new2, res2 = sim.step(st, np.array([[0, 4, 9]]), np.random.default_rng(0))
    np.testing.assert_array_equal(new2.pos, new.pos)
    np.testing.assert_array_equal(res2.reward, res.reward)


# ------------------------------------------------------------------------------------------
# terminations
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("action,code", [(4, EMERGENCY_LANDED), (5, CONTROLLED_LANDED)])
def test_landing_ends_flight_reward_this_step_only(action, code):
    sim = sim0()
    st = state_of([UAV, EVTOL], [0, 1], [[100.0, 0, 0], [1500.0, 0, 0]],
                  [[0, 7.0, 0], [0, 26.0, 0]])
    new, res = sim.step(st, np.array([[action, 0]]), np.random.default_rng(0))
    assert new.status[0, 0] == code and new.status[0, 1] == ACTIVE
    assert res.done[0, 0] and res.terminal[0, 0] and not res.done[0, 1]
    assert res.acted[0, 0]
    assert res.reward[0, 0] == pytest.approx(1.7, abs=1e-12)  # aligned, in lane, no LOS
    assert res.power[0, 0] == pytest.approx(power.descent_power(CFG.uav, 0.0), rel=1e-12)
    # no reward, motion or energy use afterwards
    new2, res2 = sim.step(new, np.array([[0, 0]]), np.random.default_rng(1))
    assert not res2.acted[0, 0] and res2.reward[0, 0] == 0.0 and res2.power[0, 0] == 0.0
    np.testing.assert_array_equal(new2.pos[0, 0], new.pos[0, 0])
    assert new2.status[0, 0] == code
    assert not sim.observe(new2, np.random.default_rng(0)).obs[0, 0].any()


def test_collision_ends_flight():
    sim = sim0()
    st = state_of([UAV, UAV, UAV], [0, 0, 0], [[500.0, 0, 0], [504.0, 0, 0], [1500.0, 0, 0]],
                  [[0, 7.0, 0]] * 3)
    new, res = sim.step(st, zeros(st), np.random.default_rng(0))
    np.testing.assert_array_equal(new.status[0], [COLLIDED, COLLIDED, ACTIVE])
    np.testing.assert_array_equal(res.collision_count[0], [1, 1, 0])
    assert res.collision_pair[0, 0, 1] and res.collision_pair[0, 1, 0]
    np.testing.assert_array_equal(res.done[0], [True, True, False])
    # the configurable alternative keeps them flying
    sim_keep = sim0(safety=SafetyConfig(collision_ends_flight=False))
    new, res = sim_keep.step(st, zeros(st), np.random.default_rng(0))
    np.testing.assert_array_equal(new.status[0], ACTIVE)
    np.testing.assert_array_equal(res.collision_count[0], [1, 1, 0])


def test_collision_has_priority_over_landing():
    sim = sim0()
    st = state_of([UAV, UAV], [0, 0], [[500.0, 0, 0], [504.0, 0, 0]], [[0, 7.0, 0]] * 2)
    new, _ = sim.step(st, np.array([[4, 5]]), np.random.default_rng(0))
    np.testing.assert_array_equal(new.status[0], [COLLIDED, COLLIDED])


def test_exit_statuses():
    sim = sim0()
    st = state_of(
        [UAV, UAV, UAV, EVTOL, UAV],
        [0, 0, 0, 3, 1],
        [[1995.0, 0, 0],  # through the exit face -> valid
         [1997.0, 30.0, 0],  # beyond L_c but 30 m off the centreline -> invalid (spaced from 0)
         [3.0, 0, 0],  # flying backwards through the entry -> invalid
         [1990.0, 0, 0],  # eVTOL cruise_B, valid exit at the south end
         [1000.0, 0, 0]],  # stays
        [[0, 7.0, 0], [0, 7.0, 0], [0, -7.0, 0], [0, -26.0, 0], [0, 7.0, 0]],
        energy=[1e6, 1e6, 1e6, 5e7, 1e6], dmin=150.0,
    )
    new, res = sim.step(st, zeros(st), np.random.default_rng(0))
    np.testing.assert_array_equal(new.status[0], [VALID_EXIT, INVALID_EXIT, INVALID_EXIT,
                                                  VALID_EXIT, ACTIVE])
    np.testing.assert_array_equal(res.done[0], [True, True, True, True, False])
    np.testing.assert_array_equal(res.in_lane[0], [True, False, False, True, True])


def test_out_of_corridor_does_not_end_the_flight():
    sim = sim0()
    st = state_of([UAV], [0], [[500.0, -60.0, 0.0]], [[0, 7.0, 0]])  # x = -135: outside
    new, res = sim.step(st, zeros(st), np.random.default_rng(0))
    assert res.out_of_corridor[0, 0] and not res.in_lane[0, 0]
    assert new.status[0, 0] == ACTIVE
    assert res.reward[0, 0] == pytest.approx(0.5, abs=1e-12)


def test_energy_depletion():
    sim = sim0()
    p = float(power.forward_power(CFG.uav, 7.0))
    st = state_of([UAV, UAV], [0, 1], [[500.0, 0, 0], [1500.0, 0, 0]], [[0, 7.0, 0]] * 2,
                  energy=[0.5 * p, 2.0 * p])
    new, res = sim.step(st, zeros(st), np.random.default_rng(0))
    np.testing.assert_array_equal(new.status[0], [ENERGY_DEPLETED, ACTIVE])
    assert new.energy[0, 0] == 0.0  # the battery floors at zero (issue 20, D69)
    assert res.done[0, 0]


def test_truncation_at_the_horizon():
    sim = sim0()
    assert sim.cfg.horizon == 50
    st = state_of([UAV], [0], [[10.0, 0, 0]], [[0, 7.0, 0]])
    rng = np.random.default_rng(0)
    for t in range(1, 51):
        assert not sim.all_done(st)[0]
        st, res = sim.step(st, zeros(st), rng)
        assert st.t == t
        assert res.truncated == (t == 50)
        assert st.status[0, 0] == ACTIVE  # 50 steps at 6.93 m/s stay inside the lane
    assert sim.all_done(st)[0]
    short = sim0(horizon=3)
    st = state_of([UAV], [0], [[10.0, 0, 0]], [[0, 7.0, 0]])
    flags = []
    for _ in range(3):
        st, res = short.step(st, zeros(st), rng)
        flags.append(res.truncated)
    assert flags == [False, False, True]
    assert not np.any(res.terminal)  # truncation is not terminal


def test_all_done_when_no_agent_is_active():
    sim = sim0()
    st = state_of([UAV], [0], [[500.0, 0, 0]], [[0, 7.0, 0]])
    st, _ = sim.step(st, np.array([[5]]), np.random.default_rng(0))
    assert sim.all_done(st)[0] and st.t == 1


# ------------------------------------------------------------------------------------------
# bad actions
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("actions,needle", [
    (np.zeros((1, 3), int), "shape"),
    (np.zeros((2, 2), int), "shape"),
    (np.zeros(2, int), "shape"),
    (np.array([[0, 14]]), "out of range"),
    (np.array([[-1, 0]]), "out of range"),
    (np.array([[0.0, 1.5]]), "integers"),
    (np.array([[0.0, np.nan]]), "integers"),
    (np.array([["a", "b"]]), "integers"),
])
def test_bad_actions_raise_value_error_naming_the_problem(actions, needle):
    sim = sim0()
    st = state_of([UAV, UAV], [0, 1], [[100.0, 0, 0], [900.0, 0, 0]], [[0, 7.0, 0]] * 2)
    with pytest.raises(ValueError, match=needle):
        sim.step(st, actions, np.random.default_rng(0))


def test_list_actions_are_accepted_and_float_actions_refused():
    sim = sim0()
    st = state_of([UAV, UAV], [0, 1], [[100.0, 0, 0], [900.0, 0, 0]], [[0, 7.0, 0]] * 2)
    a, _ = sim.step(st, np.array([[0, 11]]), np.random.default_rng(0))
    b, _ = sim.step(st, [[0, 11]], np.random.default_rng(0))
    np.testing.assert_array_equal(a.vel, b.vel)
    with pytest.raises(ValueError, match="integers"):  # issue 20: no silent cast (D68)
        sim.step(st, np.array([[0.0, 11.0]]), np.random.default_rng(0))


# ------------------------------------------------------------------------------------------
# determinism and long runs
# ------------------------------------------------------------------------------------------
def _rollout(seed: int, steps: int = 50):
    sim = Simulator(CFG)
    rng = np.random.default_rng(seed)
    act_rng = np.random.default_rng(seed + 1)
    st = sim.reset(rng, np.array([5, 9, 3, 7]), np.array([6, 4, 8, 2]))
    trace = []
    for _ in range(steps):
        o = sim.observe(st, rng)
        a = act_rng.integers(0, 14, st.shape)
        # mostly keep flying, so that most agents live through the 50 steps
        a = np.where(((a == 4) | (a == 5)) & (act_rng.random(st.shape) < 0.9), 0, a)
        st, res = sim.step(st, a, rng)
        trace.append((o, st, res))
    return trace


def test_determinism_same_seed_identical_trajectories():
    t1, t2 = _rollout(7), _rollout(7)
    for (o1, s1, r1), (o2, s2, r2) in zip(t1, t2):
        for f in ("obs", "risk", "neighbors"):
            assert np.array_equal(getattr(o1, f), getattr(o2, f)), f
        for f in ("pos", "vel", "energy", "kind", "lane", "status", "dmin"):
            assert np.array_equal(getattr(s1, f), getattr(s2, f)), f
        assert s1.t == s2.t
        for f in ("reward", "los_count", "collision_count", "los_pair", "collision_pair",
                  "distance", "in_lane", "out_of_corridor", "alignment", "acted", "done",
                  "terminal", "power", "status"):
            assert np.array_equal(getattr(r1, f), getattr(r2, f)), f
        assert r1.truncated == r2.truncated
    t3 = _rollout(8, steps=2)
    assert not np.array_equal(t3[1][1].pos, t1[1][1].pos)


def _assert_observation_finite(o, state: SimState) -> None:
    assert np.all(np.isfinite(o.obs)) and np.all(np.isfinite(o.risk))
    assert np.all(o.risk >= 0)
    assert not o.obs[~state.active].any()  # slots not flying observe nothing


def _assert_step_finite(res, state: SimState) -> None:
    for f in (res.reward, res.power, res.alignment, res.distance, state.pos, state.vel,
              state.energy):
        assert np.all(np.isfinite(f))
    assert np.all(res.power[res.acted] > 0)


_SIGMA = hs.floats(0.0, 50.0)


@settings(max_examples=30, deadline=None)
@given(seed=hs.integers(0, 2**32 - 1),
       n_evtol=hs.lists(hs.integers(0, 18), min_size=1, max_size=6),
       n_uav_extra=hs.integers(1, 18),
       surv=hs.builds(SurveillanceConfig, sigma_pos_self_m=_SIGMA,
                      sigma_pos_neighbor_m=_SIGMA, sigma_speed_mps=hs.floats(0.0, 5.0),
                      sigma_heading_deg=hs.floats(0.0, 180.0),
                      sigma_gamma_deg=hs.floats(0.0, 90.0), sigma_energy_rel=hs.floats(0.0, 0.5),
                      tau_max_s=hs.floats(0.0, 5.0), p_dropout=hs.floats(0.0, 1.0)),
       noise=hs.builds(ProcessNoiseConfig, sigma_wind_mps=hs.floats(0.0, 5.0),
                       sigma_actuator=hs.floats(0.0, 0.5), sigma_model_mps=hs.floats(0.0, 2.0)),
       k=hs.integers(1, 6), with_sep=hs.booleans(),
       separation=hs.none() | hs.floats(10.5, 1000.0),
       mode=hs.sampled_from(["uniform", "no_landing", "one_action"]))
def test_observations_finite_under_any_traffic_surveillance_and_actions(
        seed, n_evtol, n_uav_extra, surv, noise, k, with_sep, separation, mode):
    """Property: whatever the traffic, surveillance and process-noise settings (inside their
    allowed ranges), neighbour count and actions, a whole batch run to its end (up to 50 steps
    of up to 6 x 36 slots: thousands of agent-steps) yields finite observations, risks, rewards,
    powers and states, and all-zero observation rows for slots not flying."""
    cfg = CFG.replace(surveillance=surv, process_noise=noise,
                      sensing=SensingConfig(k_neighbors=k, include_separation=with_sep))
    sim = Simulator(cfg, CORRIDOR)
    rng = np.random.default_rng(seed)
    ne = np.array(n_evtol)
    nu = np.full(ne.size, n_uav_extra)
    state = sim.reset(rng, ne, nu, separation_m=separation)
    fixed = int(rng.integers(0, 14))
    agent_steps = 0
    while not sim.all_done(state).all():
        o = sim.observe(state, rng)
        assert o.obs.shape == (*state.shape, 7 + 7 * k + with_sep)
        _assert_observation_finite(o, state)
        if mode == "one_action":
            a = np.full(state.shape, fixed)
        else:
            a = rng.integers(0, 14, state.shape)
            if mode == "no_landing":
                a = np.where((a == 4) | (a == 5), 0, a)
        state, res = sim.step(state, a, rng)
        agent_steps += int(res.acted.sum())
        _assert_step_finite(res, state)
    assert agent_steps >= int((ne + nu).sum())  # every aircraft flew at least one step


@pytest.mark.parametrize("landings", [True, False])
def test_long_random_run_stays_finite(landings):
    """20 episodes x 50 steps at B = 8 with random actions: nothing NaN or inf."""
    sim = Simulator(CFG)
    rng = np.random.default_rng(2026 + landings)
    steps = 0
    for _ in range(20):
        ne = rng.integers(4, 19, 8)
        nu = rng.integers(4, 19, 8)
        st = sim.reset(rng, ne, nu)
        while not sim.all_done(st).all():
            _assert_observation_finite(sim.observe(st, rng), st)
            a = rng.integers(0, 14, st.shape)
            if not landings:
                a = np.where((a == 4) | (a == 5), 0, a)
            st, res = sim.step(st, a, rng)
            steps += int(res.acted.sum())
            _assert_step_finite(res, st)
            assert np.all(np.abs(res.alignment) <= 1 + 1e-12)
            assert np.all(res.reward <= 1.7 + 1e-9)
            assert np.all(st.status[~st.present] == ABSENT)
    assert steps > (20_000 if not landings else 5_000)


def test_simulator_observe_layout_and_presets():
    from aamrepro.config import IDEAL_SURVEILLANCE, SensingConfig

    sim = Simulator(CFG, CORRIDOR)
    st = sim.reset(np.random.default_rng(0), np.array([4, 2]), np.array([5, 1]))
    o = sim.observe(st, np.random.default_rng(1))
    assert o.obs.shape == (2, 9, 28) and o.obs.dtype == np.float32
    assert not o.obs[1, 3:].any()  # padding rows are zero
    assert not np.isin(np.arange(3, 9), o.neighbors[1]).any()
    ideal = sim.with_surveillance(IDEAL_SURVEILLANCE)
    assert ideal.corridor is sim.corridor
    oi = ideal.observe(st, np.random.default_rng(1))
    np.testing.assert_array_equal(oi.obs[st.active][:, :3], st.pos[st.active].astype(np.float32))
    np.testing.assert_array_equal(oi.obs[st.active][:, 6],
                                  st.energy[st.active].astype(np.float32))
    # the paper preset is noisy
    assert not np.array_equal(o.obs[st.active][:, :3], oi.obs[st.active][:, :3])
    sep = Simulator(CFG.replace(sensing=SensingConfig(include_separation=True)), CORRIDOR)
    assert sep.obs_dim == 29
    st = sep.reset(np.random.default_rng(0), 2, 2, separation_m=175.0)
    np.testing.assert_array_equal(sep.observe(st, np.random.default_rng(0)).obs[0, :, -1], 175.0)
    assert sep.obs_scale(UAV).shape == (29,)


def test_obs_scale():
    sim = Simulator(CFG)
    s = sim.obs_scale(UAV)
    assert s.shape == (28,) and s.dtype == np.float32
    lc = sim.corridor.axis_length
    np.testing.assert_allclose(s[:7], [1 / lc] * 3 + [1 / 7.0] * 3 + [1 / 1.26e6], rtol=1e-6)
    np.testing.assert_allclose(s[7:14], [1 / lc] * 3 + [1 / 7.0] * 3 + [1 / 0.5], rtol=1e-6)
    np.testing.assert_allclose(sim.obs_scale(EVTOL)[3:7], [1 / 26.0] * 3 + [1 / 61.2e6],
                               rtol=1e-6)
    with pytest.raises(ValueError):
        sim.obs_scale(2)
