"""The PettingZoo module convention (aamrepro.sim.aamrepro_corridor_v0): ``parallel_env()`` is the
simulator's ParallelEnv, ``env()`` the same world as an AEC env through ``parallel_to_aec``,
and both pass PettingZoo's own API tests."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.test import api_test, parallel_api_test

from aamrepro.sim import aamrepro_corridor_v0
from aamrepro.sim.env import CorridorParallelEnv


def test_constructors_give_the_two_apis() -> None:
    par = aamrepro_corridor_v0.parallel_env(n_evtol=2, n_uav=3, separation_m=200.0, seed=0)
    aec = aamrepro_corridor_v0.env(n_evtol=2, n_uav=3, separation_m=200.0, seed=0)
    assert isinstance(par, CorridorParallelEnv) and isinstance(par, ParallelEnv)
    assert isinstance(aec, AECEnv)
    assert aec.possible_agents == par.possible_agents == [
        "evtol_0", "evtol_1", "uav_0", "uav_1", "uav_2"]
    assert aamrepro_corridor_v0.metadata["name"] == par.metadata["name"]
    # without arguments, as PettingZoo's test helpers call env factories
    assert len(aamrepro_corridor_v0.parallel_env().possible_agents) == 8


def test_aec_api_test() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the API test reports soft failures as warnings
        # a finished agent observes all zeros (model §11: its transition is terminal, never
        # bootstrapped; env.py's documented convention), which the AEC test flags softly
        warnings.filterwarnings("ignore", message="Observation numpy array is all zeros")
        # bounded (normalised) observations: no warning may remain
        api_test(aamrepro_corridor_v0.env(n_evtol=3, n_uav=3, seed=0, normalize_obs=True),
                 num_cycles=60)
        # the raw 28-vector (model §7) is an unbounded Box on purpose: only that is tolerated
        warnings.filterwarnings("ignore", message=".*observation space value is .?infinity")
        api_test(aamrepro_corridor_v0.env(n_evtol=2, n_uav=2, separation_m=250.0,
                                          surveillance="ideal", seed=1), num_cycles=60)


def test_parallel_api_test() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(aamrepro_corridor_v0.parallel_env(n_evtol=2, n_uav=3, seed=2),
                          num_cycles=60)


def test_aec_cycle_equals_one_parallel_step() -> None:
    """One AEC cycle with the same actions advances the world exactly as one parallel step:
    the AEC form is a view of the same simulator, not a second implementation."""
    par = aamrepro_corridor_v0.parallel_env(n_evtol=2, n_uav=2, separation_m=250.0, seed=5)
    aec = aamrepro_corridor_v0.env(n_evtol=2, n_uav=2, separation_m=250.0, seed=5)
    obs_p, _ = par.reset(seed=11)
    aec.reset(seed=11)
    for agent in par.agents:
        np.testing.assert_array_equal(aec.observe(agent), obs_p[agent])
    actions = {a: k for a, k in zip(par.agents, (0, 1, 10, 6))}
    obs_p, rew_p, *_ = par.step(actions)
    for agent in aec.agent_iter(max_iter=len(actions)):
        aec.step(actions[agent])
    for agent in par.agents:
        np.testing.assert_array_equal(aec.observe(agent), obs_p[agent])
        assert aec.rewards[agent] == pytest.approx(rew_p[agent])
