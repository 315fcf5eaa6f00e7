"""World v2 and world ``literal`` (model §2, §4, §5, §18): the commanded velocity, the vertical
pulse, the 400 m lane spacing, and the behaviour each world produces under "maintain"."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from aamrepro.config import ProcessNoiseConfig, world_config
from aamrepro.sim import dynamics
from aamrepro.sim.core import EVTOL, UAV, SimState, Simulator
from aamrepro.sim.corridor import Corridor

DEG = math.pi / 180.0
V2 = world_config("v2").env
LITERAL = world_config("literal").env
G = 9.80665


def one_aircraft(sim: Simulator, kind: int, speed: float, lwh=(500.0, 0.0, 0.0)) -> SimState:
    """One aircraft in cruise_A (flying +y) of its layer, level, at ``speed``."""
    cor = sim.corridor
    k = np.array([[kind]], dtype=np.int8)
    lane = np.zeros((1, 1), dtype=np.int8)
    pos = cor.from_lane_coords(np.array([[lwh]], dtype=float), k.astype(int), lane.astype(int))
    vel = np.array([[[0.0, speed, 0.0]]])
    return SimState(pos=pos, vel=vel, energy=np.full((1, 1), 1e6), kind=k, lane=lane,
                    status=np.zeros((1, 1), np.int8), dmin=np.full((1, 1), 200.0),
                    vel_cmd=vel if sim.cfg.dynamics.velocity_model == "commanded" else None)


def expected_command(action: int, kind: int, v: np.ndarray) -> np.ndarray:
    """The command after ``action`` from the level command ``v`` (model §4), by hand."""
    speed = float(np.linalg.norm(v))
    if action in (1, 2):  # eq:speed_turn_rate, eq:turn_velocity (left +, right -)
        phi = 15 * DEG if kind == EVTOL else 20 * DEG
        th = G * math.tan(phi) / speed * (1 if action == 1 else -1)
        return np.array([-speed * math.sin(th), speed * math.cos(th), 0.0])
    if action == 3:  # eq:updated_gamma: +3 deg eVTOL, -3 deg UAV, from level flight
        g = 3 * DEG if kind == EVTOL else -3 * DEG
        return np.array([0.0, speed * math.cos(g), speed * math.sin(g)])
    if 6 <= action <= 13:  # eq:speed_control_velocity
        rate = [-0.05, -0.10, -0.15, -0.20, 0.05, 0.10, 0.15, 0.20][action - 6]
        return v * (1 + rate)
    return v.copy()  # maintain, landings


@pytest.mark.parametrize("kind", [UAV, EVTOL])
@pytest.mark.parametrize("action", list(range(14)))
def test_commanded_step_of_each_action(kind: int, action: int) -> None:
    """One step under the commanded reading: the action changes the command as model §4 says;
    the realised velocity is (1 - c_d)[(v^c + w)(1 + eta^a) + eta^m] with the step's own draws
    (eq:uncertain_velocity_update), moves the aircraft, and is not fed back."""
    sim = Simulator(V2)
    v0 = 26.0 if kind == EVTOL else 7.0
    st = one_aircraft(sim, kind, v0)
    rng = np.random.default_rng(11)
    z = dynamics.process_normals(copy.deepcopy(rng), 1).astype(np.float64)[:, :, 0]  # (3, 3)
    new, res = sim.step(st, np.array([[action]]), rng)
    vc = expected_command(action, kind, st.vel[0, 0])
    np.testing.assert_allclose(new.vel_cmd[0, 0], vc, rtol=0, atol=1e-12)
    pn = V2.process_noise
    w, ea, em = pn.sigma_wind_mps * z[0], pn.sigma_actuator * z[1], pn.sigma_model_mps * z[2]
    realised = (1 - pn.drag_coef) * ((vc + w) * (1 + ea) + em)
    np.testing.assert_allclose(new.vel[0, 0], realised, rtol=0, atol=1e-12)
    np.testing.assert_allclose(new.pos[0, 0], st.pos[0, 0] + realised, rtol=0, atol=1e-12)
    if action in (4, 5):
        return  # the aircraft has landed
    # "maintain" keeps the command whatever the noise did to the realised velocity
    # (a vertical command is levelled off by the pulse first, tested below)
    newer, _ = sim.step(new, np.zeros((1, 1), int), np.random.default_rng(3))
    keep = vc if action != 3 else np.array([0.0, np.hypot(vc[1], vc[2]), 0.0])
    np.testing.assert_allclose(newer.vel_cmd[0, 0], keep, rtol=0, atol=1e-12)
    assert not np.allclose(newer.vel[0, 0], keep)  # the noise acts on the realised velocity


def test_state_reading_feeds_the_realised_velocity_back() -> None:
    """World literal: the next step's v^a is the last realised velocity (no command)."""
    sim = Simulator(LITERAL)
    st = one_aircraft(sim, EVTOL, 26.0)
    assert st.vel_cmd is None
    new, _ = sim.step(st, np.zeros((1, 1), int), np.random.default_rng(0))
    assert new.vel_cmd is None
    rng = np.random.default_rng(5)
    z = dynamics.process_normals(copy.deepcopy(rng), 1).astype(np.float64)[:, :, 0]
    newer, _ = sim.step(new, np.zeros((1, 1), int), rng)
    pn = LITERAL.process_noise
    v = new.vel[0, 0]
    want = (1 - pn.drag_coef) * ((v + pn.sigma_wind_mps * z[0]) * (1 + pn.sigma_actuator * z[1])
                                 + pn.sigma_model_mps * z[2])
    np.testing.assert_allclose(newer.vel[0, 0], want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("gamma_model", ["pulse", "hold"])
def test_vertical_pulse_and_hold(gamma_model: str) -> None:
    """Two vertical actions, then maintain (noise and drag off, so realised = command): the
    pulse climbs 3 then 6 degrees and levels off at the new altitude; hold keeps climbing."""
    quiet = ProcessNoiseConfig(drag_coef=0.0, sigma_wind_mps=0.0, sigma_actuator=0.0,
                               sigma_model_mps=0.0)
    cfg = V2.replace(process_noise=quiet,
                     dynamics=V2.dynamics.replace(gamma_model=gamma_model))
    sim = Simulator(cfg)
    st = one_aircraft(sim, EVTOL, 26.0)
    z0 = st.pos[0, 0, 2]
    rng = np.random.default_rng(0)
    zs, gammas = [], []
    for a in (3, 3, 0, 0):
        st, _ = sim.step(st, np.array([[a]]), rng)
        v = st.vel[0, 0]
        gammas.append(math.degrees(math.atan2(v[2], math.hypot(v[0], v[1]))))
        zs.append(st.pos[0, 0, 2] - z0)
    climb = 26.0 * (math.sin(3 * DEG) + math.sin(6 * DEG))
    np.testing.assert_allclose(gammas[:2], [3.0, 6.0], atol=1e-9)
    np.testing.assert_allclose(zs[1], climb, atol=1e-9)
    for g in gammas[:2]:  # speed kept
        assert g > 0
    np.testing.assert_allclose(np.linalg.norm(st.vel[0, 0]), 26.0, atol=1e-9)
    if gamma_model == "pulse":
        np.testing.assert_allclose(gammas[2:], [0.0, 0.0], atol=1e-12)
        np.testing.assert_allclose(zs[2:], [climb, climb], atol=1e-9)  # level at the new altitude
    else:
        np.testing.assert_allclose(gammas[2:], [6.0, 6.0], atol=1e-9)
        assert zs[3] > zs[2] > climb


def test_level_off_keeps_speed_and_heading() -> None:
    v = np.array([[3.0, 4.0, 2.0], [1.0, 0.0, 0.0], [0.0, 5.0, -1.0]])
    out = dynamics.level_off(v, np.array([0, 0, 3]))
    np.testing.assert_allclose(np.linalg.norm(out, axis=1)[:2], np.linalg.norm(v, axis=1)[:2])
    np.testing.assert_allclose(out[0], [3.0, 4.0, 0.0] / np.float64(5.0) * math.sqrt(29.0))
    np.testing.assert_array_equal(out[1], v[1])  # already level
    np.testing.assert_array_equal(out[2], v[2])  # a vertical action keeps its gamma


def test_lane_offsets_of_the_two_worlds() -> None:
    """model §2: world v2 centrelines at -600/-200/+200/+600 m, literal at -75/-25/+25/+75 m."""
    np.testing.assert_allclose(Corridor.from_config(V2).lane_offsets, [-600, -200, 200, 600])
    np.testing.assert_allclose(Corridor.from_config(LITERAL).lane_offsets, [-75, -25, 25, 75])


def _maintain_in_lane(cfg, seed: int, n_evtol: int, n_uav: int, b: int = 8) -> float:
    sim = Simulator(cfg)
    rng = np.random.default_rng(seed)
    st = sim.reset(rng, np.full(b, n_evtol), np.full(b, n_uav), separation_m=250.0)
    flying = st.active.copy()
    inside = np.ones(st.shape, dtype=bool)
    for _ in range(50):
        sim.observe(st, rng)
        st, res = sim.step(st, np.zeros(st.shape, int), rng)
        # an aircraft that left through its exit has completed its lane; any other departure
        # from the lane while flying counts against it
        inside &= res.in_lane | ~res.acted
    return float(inside[flying].mean())


@settings(max_examples=12, deadline=None)
@given(seed=hs.integers(0, 2**31 - 1), n_evtol=hs.integers(1, 12), n_uav=hs.integers(1, 12))
def test_v2_keeps_aircraft_in_lane_and_literal_does_not(seed: int, n_evtol: int,
                                                         n_uav: int) -> None:
    """Property (issue 10): under "maintain" with the process noise on, >= 95 % of aircraft
    stay in their lane for 50 s in world v2; in world literal most leave (model §18)."""
    assert _maintain_in_lane(V2, seed, n_evtol, n_uav) >= 0.95
    assert _maintain_in_lane(LITERAL, seed, n_evtol, n_uav) < 0.5


@settings(max_examples=25, deadline=None)
@given(seed=hs.integers(0, 2**31 - 1), n_evtol=hs.integers(2, 18), n_uav=hs.integers(2, 18))
def test_v2_no_aircraft_starts_near_another_lane_of_its_layer(seed: int, n_evtol: int,
                                                               n_uav: int) -> None:
    """Property (issue 10): in world v2 no aircraft starts within 350 m (the largest test
    threshold) of an aircraft in another lane of the same layer."""
    st = Simulator(V2).reset(np.random.default_rng(seed), n_evtol, n_uav)
    d = st.dist[0]
    kind, lane = st.kind[0], st.lane[0]
    other_lane = (kind[:, None] == kind[None, :]) & (lane[:, None] != lane[None, :])
    assert not np.any(d[other_lane] < 350.0)
