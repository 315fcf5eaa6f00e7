"""The shielded DQN and the fair resolver (model §19, issue 19 item 4; docs/deviations.md D59).

- The shield passes the DQN's action through where the detector sees no conflict under it, and
  takes the resolver's action where it does: on the scripted head-on encounter of
  tests/test_baselines.py a maintain-only "DQN" behind the shield separates like the resolver.
- A landing action is never overridden.
- The resolver takes the threshold from the observation where the study lets the DQN see it,
  and assumes 350 m otherwise.
"""

from __future__ import annotations

import numpy as np
import pytest

from aamrepro.config import world_config
from aamrepro.evaluation.baselines import MaintainPolicy, Policy
from aamrepro.evaluation.factory import make_policy
from aamrepro.evaluation.resolvers import GeometricResolver
from aamrepro.evaluation.trained import ShieldedDQNPolicy
from aamrepro.sim.actions import CONTROLLED_LANDING
from aamrepro.sim.core import EVTOL, UAV, Simulator
from tests.test_baselines import _head_on_state, _min_distance


class FixedPolicy:
    """A stand-in for the DQN: the same action for every agent."""

    name = "fixed"

    def __init__(self, action: int) -> None:
        self.action = action

    def act(self, obs: np.ndarray, kind: np.ndarray, active: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
        return np.full(np.shape(active), self.action, dtype=np.intp)


def _head_on_obs(distance: float) -> np.ndarray:
    obs = np.zeros((1, 2, 28), dtype=np.float32)
    obs[0, :, 4] = 26.0  # both flying north; agent 0 sees a head-on intruder ahead
    obs[0, 0, 7:14] = [0.0, distance, 0.0, 0.0, -26.0, 0.0, 0.0]
    return obs


def test_shield_passes_safe_actions_and_overrides_conflicting_ones() -> None:
    resolver = GeometricResolver(recover=False)
    shield = ShieldedDQNPolicy(FixedPolicy(0), resolver)
    assert isinstance(shield, Policy)
    kind, active, rng = np.ones((1, 2), np.int8), np.ones((1, 2), bool), np.random.default_rng()
    far = _head_on_obs(3000.0)  # CPA beyond the lookahead: maintain is safe
    assert shield.act(far, kind, active, rng).tolist() == [[0, 0]]
    assert shield.last_overrides == 0
    near = _head_on_obs(1000.0)
    got = shield.act(near, kind, active, rng)
    assert got.tolist() == resolver.act(near, kind, active, rng).tolist() == [[2, 0]]
    assert shield.last_overrides == 1  # only the agent in conflict
    # the prediction is made under the DQN's own action: a turn that already resolves ...
    turned = _head_on_obs(1000.0)
    turned[0, 0, 7:14] = [400.0, 1000.0, 0.0, 0.0, -26.0, 0.0, 0.0]  # offset 400 m: no conflict
    assert not shield.conflict_under(turned, kind, active, np.zeros((1, 2), int)).any()
    # ... and a landing action is never overridden
    land = ShieldedDQNPolicy(FixedPolicy(CONTROLLED_LANDING), resolver)
    assert land.act(near, kind, active, rng).tolist() == [[CONTROLLED_LANDING] * 2]


@pytest.mark.parametrize("kind", [EVTOL, UAV])
def test_shielded_maintain_separates_the_scripted_head_on(kind: int) -> None:
    sim = Simulator()
    shield = ShieldedDQNPolicy(FixedPolicy(0), GeometricResolver(sim.cfg))
    for seed in range(2):
        d_maintain = _min_distance(sim, MaintainPolicy(), _head_on_state(sim, kind), seed)
        d_shield = _min_distance(sim, shield, _head_on_state(sim, kind), seed)
        assert d_maintain < 100.0 < d_shield


def test_resolver_threshold_is_observed_where_the_dqn_observes_it() -> None:
    env = world_config("v2").env
    assert not GeometricResolver(env).threshold_observed  # the paper: assumes 350 m
    assert GeometricResolver(env).thresholds(np.zeros((1, 1, 28))) == 350.0
    seen = env.replace(sensing=env.sensing.replace(include_separation=True))
    res = GeometricResolver(seen, recover=False)
    assert res.threshold_observed
    assert not GeometricResolver(seen, threshold_m=300.0).threshold_observed  # explicit wins
    # an intruder passing 250 m abeam: a conflict for D_min = 300 m, none for D_min = 200 m
    obs = np.zeros((1, 2, 29), dtype=np.float32)
    obs[0, :, 4] = 26.0
    obs[0, :, 7:14] = [250.0, 200.0, 0.0, 0.0, -26.0, 0.0, 0.0]
    obs[0, :, -1] = [300.0, 200.0]
    _, conflict = res.resolution(obs, np.ones((1, 2), bool))
    assert conflict.tolist() == [[True, False]]
    sim = Simulator(seen)  # the observation's last entry is the agent's own D_min
    rng = np.random.default_rng(0)
    state = sim.reset(rng, np.array([3]), np.array([3]), separation_m=225.0)
    o = sim.observe(state, rng).obs
    np.testing.assert_array_equal(res.thresholds(o)[state.active], 225.0)


def test_make_policy_builds_the_shield(tmp_path) -> None:  # noqa: ANN001
    from tests.test_baselines import random_networks

    sim = Simulator()
    random_networks(tmp_path, "p", sim, seed=1)
    pol = make_policy("dqn_shielded", sim.cfg, uav_path=tmp_path / "p_0.pt",
                      evtol_path=tmp_path / "p_1.pt", allow_mismatch=True)
    assert isinstance(pol, ShieldedDQNPolicy) and pol.name == "dqn_shielded"
    rng = np.random.default_rng(3)
    state = sim.reset(rng, np.array([8]), np.array([8]), separation_m=300.0)
    obs = sim.observe(state, rng).obs
    a = pol.act(obs, state.kind, state.active, rng)
    learned = pol.dqn.act(obs, state.kind, state.active, rng)
    shield = pol.conflict_under(obs, state.kind, state.active, learned)
    np.testing.assert_array_equal(a[~shield], learned[~shield])
    resolved = pol.resolver.act(obs, state.kind, state.active, rng)
    np.testing.assert_array_equal(a[shield], resolved[shield])


def test_every_observed_threshold_study_gets_the_fair_resolver() -> None:
    """Issue 19 item 4: where a study lets the DQN observe the threshold, the geometric baseline
    and the shield's detector, built as notebook 03 builds them (``make_policy(name, cfg.env)``
    with the study's config), read the same observed threshold; elsewhere they assume 350 m."""
    from pathlib import Path

    from aamrepro.evaluation.factory import make_policy
    from aamrepro.orchestration.studies import load_studies, study_config

    params = Path(__file__).resolve().parents[1] / "params.yaml"
    seen = 0
    for name in load_studies(params):  # every study of every report (issue 31)
        env = study_config(params, name, 42).env
        geo = make_policy("geometric", env)
        shield = ShieldedDQNPolicy(MaintainPolicy(), env=env)
        observed = env.sensing.include_separation
        assert geo.threshold_observed is observed, name
        assert shield.resolver.threshold_observed is observed, name
        seen += observed
    assert seen >= 2  # threshold_observed and resolvable (at least)
