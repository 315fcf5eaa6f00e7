"""State-based detection, MVP, the MVP and VO resolvers (issue 29): hand-computed values and
invariants."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aamrepro.config import Config
from aamrepro.evaluation.detection import Conflicts, detect, true_pairs
from aamrepro.evaluation.mvp import MVPResolver, mvp_pair, mvp_velocity_change
from aamrepro.evaluation.vo import VelocityObstacleResolver
from aamrepro.sim.actions import CONTROLLED_LANDING, EMERGENCY_LANDING


def _one(r: list[float], v: list[float], radius: float = 100.0, look: float = 60.0,
         **kw: Any) -> Conflicts:
    return detect(np.array([[r]], float), np.array([[v]], float), np.ones((1, 1), bool),
                  radius, look, **kw)


def test_head_on_sphere_by_hand() -> None:
    # 1000 m apart, closing at 20 m/s, 30 m lateral offset: tcpa 50, dcpa 30,
    # half-chord sqrt(100^2 - 30^2) = 95.39 m -> 4.770 s either side
    c = _one([30.0, 1000.0, 0.0], [0.0, -20.0, 0.0])
    assert c.tcpa[0, 0] == pytest.approx(50.0)
    assert c.dcpa[0, 0] == pytest.approx(30.0)
    half = np.sqrt(100 ** 2 - 30 ** 2) / 20.0
    assert c.t_in[0, 0] == pytest.approx(50.0 - half)
    assert c.t_out[0, 0] == pytest.approx(50.0 + half)
    assert c.conflict[0, 0] and not c.los[0, 0]
    # beyond the lookahead: no conflict
    assert not _one([30.0, 1000.0, 0.0], [0.0, -20.0, 0.0], look=40.0).conflict[0, 0]


def test_cylinder_vertical_window_by_hand() -> None:
    # crossing horizontally at 30 m miss, but 200 m below and climbing at 5 m/s: the slab
    # |dz| < 50 is entered at t = 30 s and left at 50 s; horizontally inside 45.23..54.77 s
    c = _one([30.0, 1000.0, -200.0], [0.0, -20.0, 5.0], zone="cylinder", half_height_m=50.0)
    assert c.tcpa[0, 0] == pytest.approx(50.0)
    half = np.sqrt(100 ** 2 - 30 ** 2) / 20.0
    assert c.t_in[0, 0] == pytest.approx(50.0 - half)
    assert c.t_out[0, 0] == pytest.approx(50.0)
    assert c.conflict[0, 0]
    # level 200 m apart: never in the slab
    assert not _one([30.0, 1000.0, -200.0], [0.0, -20.0, 0.0], zone="cylinder",
                    half_height_m=50.0).conflict[0, 0]


def test_diverging_and_los() -> None:
    c = _one([0.0, 50.0, 0.0], [0.0, 10.0, 0.0])
    assert c.los[0, 0] and c.t_out[0, 0] == pytest.approx(5.0) and c.conflict[0, 0]
    assert not _one([0.0, 500.0, 0.0], [0.0, 10.0, 0.0]).conflict[0, 0]


def test_mvp_head_on_by_hand() -> None:
    # exactly head-on, 1000 m, closing 20 m/s, level: dcpa 0 -> BlueSky's 10 m perpendicular
    # (r_y, -r_x)/|r| * 10 = (10, 0); outside the zone, the tangent correction:
    # R_m = 105, erratum = cos(asin(105/1000) - asin(10/1000)), dv = (R_m/err - 10)/(50 * 10) * 10
    r, v = np.array([[[0.0, 1000.0, 0.0]]]), np.array([[[0.0, -20.0, 0.0]]])
    c = detect(r, v, np.ones((1, 1), bool), 100.0, 60.0, zone="cylinder", half_height_m=50.0)
    dv = mvp_pair(r, v, c, 100.0, 50.0, 60.0, margin_h=1.05, margin_v=1.05)
    err = np.cos(np.arcsin(105 / 1000) - np.arcsin(10 / 1000))
    assert dv[0, 0, 0] == pytest.approx((105 / err - 10) / 50.0)
    assert dv[0, 0, 1] == pytest.approx(0.0)
    # level pair: i_V = H_m - |dz| = 52.5 over t_in
    assert dv[0, 0, 2] == pytest.approx(52.5 / c.t_in[0, 0])
    own = mvp_velocity_change(dv, c.conflict)
    assert own[0, 0] == pytest.approx(-dv[0, 0, 0])
    assert own[0, 2] == pytest.approx(-26.25 / c.t_in[0, 0])


vec = st.lists(st.floats(-2000, 2000, allow_nan=False), min_size=3, max_size=3)
vel = st.lists(st.floats(-40, 40, allow_nan=False), min_size=3, max_size=3)


@settings(max_examples=60, deadline=None)
@given(vec, vec, vel, vel, st.sampled_from(["sphere", "cylinder"]))
def test_detection_symmetric_and_mvp_finite(p1: list[float], p2: list[float], v1: list[float],
                                            v2: list[float], zone: str) -> None:
    pos = np.array([[p1, p2]], float)
    v = np.array([[v1, v2]], float)
    rp, rv, valid = true_pairs(pos, v, np.ones((1, 2), bool))
    c = detect(rp, rv, valid, 300.0, 30.0, zone=zone, half_height_m=100.0)  # type: ignore[arg-type]
    for q in ("tcpa", "dcpa", "t_in", "t_out", "conflict", "los"):
        a = getattr(c, q)[0]
        assert a[0, 1] == pytest.approx(a[1, 0]) if a.dtype != bool else a[0, 1] == a[1, 0]
    dv = mvp_pair(rp, rv, c, 300.0, 100.0, 30.0)
    assert np.isfinite(mvp_velocity_change(dv, c.conflict)).all()


@pytest.mark.parametrize("cls", [MVPResolver, VelocityObstacleResolver])
def test_resolvers_never_land_and_reset(cls: type) -> None:
    from aamrepro.sim.core import Simulator

    cfg = Config()
    sim = Simulator(cfg.env)
    rng = np.random.default_rng(3)
    st_ = sim.reset(rng, 6, 6)
    pol = cls(cfg.env)
    for _ in range(3):
        ob = sim.observe(st_, rng)
        a = pol.act(ob.obs, st_.kind, st_.active, rng)
        assert not np.isin(a[st_.active], [EMERGENCY_LANDING, CONTROLLED_LANDING]).any()
        st_, _ = sim.step(st_, a, rng)
    if hasattr(pol, "reset"):
        pol.reset()
        assert pol._latched is None


def test_mvp_latch_holds_until_past_cpa() -> None:
    """After a conflict clears while the intruder is still before its CPA, the latch keeps
    the own aircraft on maintain (no recovery) - BlueSky's resume logic."""
    cfg = Config()
    pol = MVPResolver(cfg.env, lookahead_s=5.0)
    obs = np.zeros((1, 1, 28), np.float32)
    obs[0, 0, 0:3] = (-600.0, 500.0, 150.0)
    obs[0, 0, 3:6] = (0.0, 7.0, 0.0)
    # 1000 m ahead, closing at 14 m/s, 20 m off: t_in ~46 s, beyond the 5 s lookahead
    obs[0, 0, 7:14] = (20.0, 1000.0, 0.0, 0.0, -7.0, 0.0, 0.0)
    kind, active = np.zeros((1, 1), np.intp), np.ones((1, 1), bool)
    pol._latched = np.ones((1, 1), bool)  # it resolved on the previous step
    assert pol.act(obs, kind, active, np.random.default_rng(0))[0, 0] == 0
    assert pol._latched[0, 0]
    obs[0, 0, 7:14] = (20.0, -1000.0, 0.0, 0.0, -7.0, 0.0, 0.0)  # behind, receding
    pol.act(obs, kind, active, np.random.default_rng(0))
    assert not pol._latched[0, 0]


def test_shield_with_the_mvp_detector() -> None:
    """``dqn_shielded_mvp``: the committed primary DQNs behind the tuned MVP (no latch); an
    overridden agent takes MVP's action, the others the DQN's."""
    from pathlib import Path

    from aamrepro.evaluation.factory import make_policy
    from aamrepro.evaluation.mvp import TUNED
    from aamrepro.sim.core import Simulator

    root = Path(__file__).resolve().parents[1] / "policies" / "primary" / "seed42"
    cfg = Config()
    pol = make_policy("dqn_shielded_mvp", cfg.env, uav_path=root / "policy_uav.pt",
                      evtol_path=root / "policy_evtol.pt")
    assert pol.name == "dqn_shielded_mvp" and isinstance(pol.resolver, MVPResolver)
    assert pol.resolver.lookahead_s == TUNED["lookahead_s"] and not pol.resolver.latch
    sim = Simulator(cfg.env)
    rng = np.random.default_rng(5)
    st_ = sim.reset(rng, 8, 8)
    ob = sim.observe(st_, rng)
    a = pol.act(ob.obs, st_.kind, st_.active, np.random.default_rng(0))
    learned = pol.dqn.act(ob.obs, st_.kind, st_.active, np.random.default_rng(0))
    shield = pol.conflict_under(ob.obs, st_.kind, st_.active, learned) & st_.active
    resolved = pol.resolver.act(ob.obs, st_.kind, st_.active, np.random.default_rng(0))
    np.testing.assert_array_equal(a, np.where(shield, resolved, learned))
