"""The fast step against its readable per-agent reference (aamrepro.sim.reference, model §4-11).

:class:`aamrepro.sim.core.Simulator` steps B episodes x N aircraft at once on flat arrays;
:class:`aamrepro.sim.reference.LoopSim` steps one aircraft after the other in plain floats,
equation by equation. From the same states, with the noise off (``ideal`` surveillance, zero
process-noise sigmas; drag stays), both must give the same observation, the same dynamics and
the same safety, reward and termination, step after step, in both worlds of model §18:
``literal`` (velocity as a state, gamma held) and ``v2`` (commanded velocity, vertical pulse).
"""

from __future__ import annotations

import numpy as np
import pytest

from aamrepro.config import ProcessNoiseConfig, world_config
from aamrepro.sim.actions import CONTROLLED_LANDING, EMERGENCY_LANDING, N_ACTIONS
from aamrepro.sim.core import SimState, Simulator
from aamrepro.sim.reference import Episode, LoopSim

#: float64 state, safety and reward agree to rounding; energy and power relative to their size;
#: the float32 observation in the policy's scaled units
TOL = 1e-9
TOL_OBS = 1e-5
EXACT = ("los_count", "collision_count", "los_pair", "collision_pair", "in_lane",
         "out_of_corridor", "done", "status", "acted")


def noiseless(world: str) -> Simulator:
    env = world_config(world, surveillance="ideal").env
    return Simulator(env.replace(process_noise=ProcessNoiseConfig(
        sigma_wind_mps=0.0, sigma_actuator=0.0, sigma_model_mps=0.0)))


def draw_actions(rng: np.random.Generator, mode: str, shape: tuple[int, int]) -> np.ndarray:
    if mode == "maintain":
        return np.zeros(shape, dtype=np.int64)
    a = rng.integers(0, N_ACTIONS, shape)
    # most landings replaced by maintain, so that most aircraft fly the whole run
    landing = (a == EMERGENCY_LANDING) | (a == CONTROLLED_LANDING)
    return np.where(landing & (rng.random(shape) < 0.9), 0, a)


def compare(sim: Simulator, state: SimState, mode: str, steps: int, seed: int) -> SimState:
    """Observe and step both implementations from the same state for ``steps`` steps,
    asserting agreement at every step; returns the final (vectorised) state."""
    loop = LoopSim(sim)
    rng = np.random.default_rng(seed)
    scale = {k: sim.obs_scale(k) for k in (0, 1)}
    for t in range(steps):
        a = draw_actions(rng, mode, state.shape)
        o = sim.observe(state, rng)
        new, res = sim.step(state, a, rng)
        for e in range(state.shape[0]):
            ep = Episode.of(state, e)
            obs_l, risk_l, nbr_l = loop.observe(ep, rng)
            new_l, res_l = loop.step(ep, a[e].tolist(), rng)
            where = f"step {t}, episode {e}"
            sc = np.stack([scale[k] for k in ep.kind])
            np.testing.assert_allclose(o.obs[e] * sc, obs_l * sc, rtol=0, atol=TOL_OBS,
                                       err_msg=f"obs, {where}")
            np.testing.assert_allclose(o.risk[e], risk_l, rtol=0, atol=TOL_OBS,
                                       err_msg=f"risk, {where}")
            np.testing.assert_array_equal(o.neighbors[e], nbr_l, err_msg=f"neighbors, {where}")
            np.testing.assert_allclose(new.pos[e], new_l.pos, rtol=0, atol=TOL,
                                       err_msg=f"pos, {where}")
            np.testing.assert_allclose(new.vel[e], new_l.vel, rtol=0, atol=TOL,
                                       err_msg=f"vel, {where}")
            if new.vel_cmd is None:
                assert new_l.vel_cmd is None
            else:
                np.testing.assert_allclose(new.vel_cmd[e], new_l.vel_cmd, rtol=0, atol=TOL,
                                           err_msg=f"vel_cmd, {where}")
            np.testing.assert_allclose(new.energy[e], new_l.energy, rtol=TOL, atol=0,
                                       err_msg=f"energy, {where}")
            np.testing.assert_allclose(res.power[e], res_l["power"], rtol=TOL, atol=TOL,
                                       err_msg=f"power, {where}")
            for f in ("distance", "reward", "alignment"):
                np.testing.assert_allclose(getattr(res, f)[e], res_l[f], rtol=0, atol=TOL,
                                           err_msg=f"{f}, {where}")
            for f in EXACT:
                np.testing.assert_array_equal(getattr(res, f)[e], res_l[f],
                                              err_msg=f"{f}, {where}")
        state = new
    return state


@pytest.mark.parametrize("world", ["literal", "v2"])
@pytest.mark.parametrize("mode", ["maintain", "random"])
@pytest.mark.parametrize(("b", "n_evtol", "n_uav", "steps", "seed"),
                         [(3, 4, 4, 30, 7), (2, 6, 7, 20, 11), (1, 1, 2, 40, 3)])
def test_fast_step_equals_the_reference(world: str, mode: str, b: int, n_evtol: int,
                                        n_uav: int, steps: int, seed: int) -> None:
    sim = noiseless(world)
    rng = np.random.default_rng(seed)
    # unequal episode sizes in one batch: padding slots too
    ne = np.full(b, n_evtol) - (np.arange(b) % 2)
    state = sim.reset(rng, np.maximum(ne, 0), np.full(b, n_uav))
    assert (state.vel_cmd is None) == (world == "literal")
    end = compare(sim, state, mode, steps, seed)
    if mode == "random" and b > 1:
        assert not end.active.all()  # some aircraft finished: inactive slots were exercised


@pytest.mark.parametrize("mode", ["maintain", "random"])
def test_fast_step_equals_the_reference_with_progress_reward(mode: str) -> None:
    """reward.progress (D80) in both implementations: alpha = v.d / max(|v|, V0)."""
    base = noiseless("v2")
    sim = Simulator(base.cfg.replace(reward=base.cfg.reward.replace(progress=True)))
    rng = np.random.default_rng(13)
    state = sim.reset(rng, np.array([4, 3]), np.array([4, 4]))
    compare(sim, state, mode, 25, 13)
    # the flag is live in both: aircraft below V0 earn less alignment than the paper's alpha
    _, res = sim.step(state, np.full(state.shape, 9), np.random.default_rng(1))  # -20 %
    _, paper = base.step(state, np.full(state.shape, 9), np.random.default_rng(1))
    assert (res.alignment < paper.alignment - 1e-6).any()


def test_the_two_worlds_differ_where_the_reference_says() -> None:
    """The comparison is sensitive to the world: after some vertical maneuvers, the v2
    command (levelled off, drag-free) differs from the realised velocity, and the literal
    reading of the same state (acting on the realised velocity, gamma held) gives another
    step."""
    sim = noiseless("v2")
    rng = np.random.default_rng(5)
    state = sim.reset(rng, np.array([3]), np.array([3]))
    state, _ = sim.step(state, np.full(state.shape, 3), rng)  # vertical maneuver
    state, _ = sim.step(state, np.zeros(state.shape, dtype=np.int64), rng)  # level off
    assert np.all(state.vel_cmd[..., 2] == 0.0)  # the pulse: the command is level again
    assert np.all(state.vel[..., 2] == 0.0)
    np.testing.assert_allclose(np.linalg.norm(state.vel, axis=-1),
                               0.99 * np.linalg.norm(state.vel_cmd, axis=-1))  # drag only
    ep = Episode.of(state, 0)
    literal = LoopSim(noiseless("literal"))
    v2 = LoopSim(sim)
    a = [0] * len(ep.kind)
    lit_new, _ = literal.step(Episode(**{**ep.__dict__, "vel_cmd": None}), a, rng)
    v2_new, _ = v2.step(ep, a, rng)
    assert not np.allclose(lit_new.vel, v2_new.vel)  # drag compounds only when fed back


@pytest.mark.parametrize("mode", ["maintain", "random"])
def test_fast_step_equals_the_reference_in_the_cylinder(mode: str) -> None:
    """env.safety.volume = cylinder (D86) in both implementations, on the world inflight's
    separated start (D85) with per-type training thresholds (the "either side" pair rule)."""
    base = noiseless("inflight")
    sim = Simulator(base.cfg.replace(safety=base.cfg.safety.replace(
        volume="cylinder", vertical_band_m=40.0)))
    rng = np.random.default_rng(17)
    state = sim.reset(rng, np.array([6, 5]), np.array([6, 6]))
    end = compare(sim, state, mode, 40, 17)
    assert end.t == 40
