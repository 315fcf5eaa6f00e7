"""Tests of aamrepro.sim.traffic: spacing rule, lane assignment, initial state (model §3)."""

from __future__ import annotations

import numpy as np
import pytest

from aamrepro.config import EnvConfig, TrafficConfig
from aamrepro.sim.corridor import Corridor
from aamrepro.sim.traffic import (
    InfeasibleTrafficError,
    generate,
    group_positions,
    sample_training_counts,
)
from aamrepro.sim.traffic import test_counts as split_counts  # aliased: pytest would collect test_*

UAV, EVTOL = 0, 1
CFG = EnvConfig()
CORRIDOR = Corridor.from_local()


def _no_jitter() -> EnvConfig:
    return CFG.replace(traffic=TrafficConfig(jitter_m=0.0))


# ------------------------------------------------------------------------------------------
# spacing rule (eq:usable_length_spacing, eq:minimum_spacing_rule,
# eq:longitudinal_initial_distance)
# ------------------------------------------------------------------------------------------
def test_spacing_four_per_group_by_hand():
    # L_use = 2000 - 300 = 1700, Delta = 1700 / 5 = 340 > 300: l_k = 100 + 340 (k+1)
    ell = group_positions(np.random.default_rng(0), 4, 2000.0, _no_jitter())
    np.testing.assert_allclose(ell, [440.0, 780.0, 1120.0, 1460.0], atol=1e-12)
    ell = group_positions(np.random.default_rng(0), 4, 2000.0, CFG)
    dev = ell - np.array([440.0, 780.0, 1120.0, 1460.0])
    assert np.all(np.abs(dev) <= 20.0) and np.any(dev != 0.0)


def test_spacing_six_per_group_uses_the_minimum_spacing():
    # Delta = 1700 / 7 = 242.86 < 300: Delta_bar = 300, l_k = 100 + 300 (k+1)
    ell = group_positions(np.random.default_rng(0), 6, 2000.0, _no_jitter())
    np.testing.assert_allclose(ell, [400.0, 700.0, 1000.0, 1300.0, 1600.0, 1900.0], atol=1e-12)


def test_spacing_one_and_zero_per_group():
    # Delta = 1700 / 2 = 850: l_0 = 950
    np.testing.assert_allclose(group_positions(np.random.default_rng(0), 1, 2000.0,
                                               _no_jitter()), [950.0])
    assert group_positions(np.random.default_rng(0), 0, 2000.0, CFG).shape == (0,)


def test_jitter_bounds():
    rng = np.random.default_rng(5)
    base = np.array([440.0, 780.0, 1120.0, 1460.0])
    dev = np.stack([group_positions(rng, 4, 2000.0, CFG) - base for _ in range(2000)])
    assert dev.min() >= -20.0 and dev.max() <= 20.0
    assert dev.min() < -19.5 and dev.max() > 19.5  # the whole interval is used
    assert abs(dev.mean()) < 0.5  # U(-20, 20) has mean 0, std 11.5; 8000 draws


def test_infeasible_group_raises_naming_group_and_count():
    # 7 per lane: last slot up to 100 + 7*300 + 20 = 2220 > 2000
    with pytest.raises(InfeasibleTrafficError, match="my group: 7 aircraft"):
        group_positions(np.random.default_rng(0), 7, 2000.0, CFG, "my group")
    # 28 UAVs -> 7 in every UAV lane
    with pytest.raises(InfeasibleTrafficError, match=r"group uav/\w+: 7 aircraft"):
        generate(np.random.default_rng(0), CFG, CORRIDOR, 4, 28)
    # 25 eVTOLs -> one eVTOL lane gets 7
    with pytest.raises(InfeasibleTrafficError, match=r"group evtol/\w+: 7 aircraft") as err:
        generate(np.random.default_rng(0), CFG, CORRIDOR, 25, 4)
    assert "at most 6 per lane" in str(err.value)
    assert issubclass(InfeasibleTrafficError, ValueError)


def test_six_per_lane_is_feasible():
    tr = generate(np.random.default_rng(0), CFG, CORRIDOR, 24, 24)
    assert tr.kind.size == 48


def test_short_corridor_is_infeasible_earlier():
    short = Corridor.from_local(exit_xy=(0.0, 1000.0))
    # 2 per lane: L_use = 700, Delta = 233 -> 300, worst slot 100 + 600 + 20 = 720 <= 1000
    tr = generate(np.random.default_rng(0), CFG, short, 8, 8)
    assert tr.kind.size == 16
    # 3 per lane: worst slot 100 + 900 + 20 = 1020 > 1000
    with pytest.raises(InfeasibleTrafficError, match="3 aircraft do not fit in a 1000 m lane"):
        generate(np.random.default_rng(0), CFG, short, 4, 12)


def test_bad_counts_raise():
    with pytest.raises(ValueError, match="n_uav"):
        generate(np.random.default_rng(0), CFG, CORRIDOR, 2, -1)
    with pytest.raises(ValueError, match="n_evtol"):
        generate(np.random.default_rng(0), CFG, CORRIDOR, 2.5, 1)


# ------------------------------------------------------------------------------------------
# lane assignment and the initial state
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n_evtol,n_uav", [(0, 1), (1, 0), (4, 4), (5, 7), (13, 18), (18, 9)])
def test_generated_traffic(n_evtol, n_uav):
    rng = np.random.default_rng(100 + n_evtol * 31 + n_uav)
    tr = generate(rng, CFG, CORRIDOR, n_evtol, n_uav)
    n = n_evtol + n_uav
    assert tr.kind.shape == tr.lane.shape == tr.energy.shape == (n,)
    assert tr.pos.shape == tr.vel.shape == (n, 3)
    # eVTOLs first, then UAVs
    np.testing.assert_array_equal(tr.kind, [EVTOL] * n_evtol + [UAV] * n_uav)
    for kind, count in ((EVTOL, n_evtol), (UAV, n_uav)):
        m = tr.kind == kind
        sizes = np.bincount(tr.lane[m], minlength=4)
        assert sizes.sum() == count
        assert sizes.max() - sizes.min() <= 1  # round-robin
    # on the centreline of the own lane, at the layer altitude, inside the lane
    lwh = CORRIDOR.lane_coords(tr.pos, tr.kind, tr.lane)
    np.testing.assert_allclose(lwh[:, 1:], 0.0, atol=1e-9)
    z = np.where(tr.kind == EVTOL, 450.0, 150.0)
    np.testing.assert_allclose(tr.pos[:, 2], z, atol=1e-9)
    assert np.all(CORRIDOR.in_lane(lwh))
    assert np.all(lwh[:, 0] >= 100.0 - 20.0)
    # every group is ordered along its own lane and spaced by at least 300 - 40 m
    for kind in (UAV, EVTOL):
        for g in range(4):
            ell = np.sort(lwh[(tr.kind == kind) & (tr.lane == g), 0])
            assert np.all(np.diff(ell) >= 300.0 - 40.0)
    # V(0) = V0 U(0.9, 1.1) along d
    v0 = np.where(tr.kind == EVTOL, 26.0, 7.0)
    speed = np.linalg.norm(tr.vel, axis=1)
    assert np.all(speed >= 0.9 * v0 - 1e-12) and np.all(speed <= 1.1 * v0 + 1e-12)
    d = CORRIDOR.d[tr.kind, tr.lane]
    np.testing.assert_allclose(tr.vel, speed[:, None] * d, atol=1e-12)
    # E(0) = E_max U(0.6, 1.0)
    e_max = np.where(tr.kind == EVTOL, 61.2e6, 1.26e6)
    ratio = tr.energy / e_max
    assert np.all(ratio >= 0.6) and np.all(ratio <= 1.0)


def test_lane_order_is_random_and_every_lane_is_used():
    seen_first = set()
    for seed in range(40):
        tr = generate(np.random.default_rng(seed), CFG, CORRIDOR, 1, 1)
        seen_first.add((int(tr.lane[0]), int(tr.lane[1])))
    lanes_e = {a for a, _ in seen_first}
    lanes_u = {b for _, b in seen_first}
    assert lanes_e == {0, 1, 2, 3} and lanes_u == {0, 1, 2, 3}


def test_initial_speed_and_energy_ranges_are_covered():
    rng = np.random.default_rng(9)
    speeds, ratios = [], []
    for _ in range(30):
        tr = generate(rng, CFG, CORRIDOR, 18, 18)
        v0 = np.where(tr.kind == EVTOL, 26.0, 7.0)
        speeds.append(np.linalg.norm(tr.vel, axis=1) / v0)
        ratios.append(tr.energy / np.where(tr.kind == EVTOL, 61.2e6, 1.26e6))
    s, r = np.concatenate(speeds), np.concatenate(ratios)
    assert s.min() < 0.91 and s.max() > 1.09
    assert r.min() < 0.61 and r.max() > 0.99


def test_generate_is_deterministic_given_the_generator():
    a = generate(np.random.default_rng(123), CFG, CORRIDOR, 9, 11)
    b = generate(np.random.default_rng(123), CFG, CORRIDOR, 9, 11)
    c = generate(np.random.default_rng(124), CFG, CORRIDOR, 9, 11)
    for name in ("kind", "lane", "pos", "vel", "energy"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.pos, c.pos)


# ------------------------------------------------------------------------------------------
# counts
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n,expected", [(4, (2, 2)), (5, (2, 3)), (14, (7, 7)), (24, (12, 12)),
                                        (1, (0, 1)), (0, (0, 0))])
def test_test_split(n, expected):
    assert split_counts(n) == expected


def test_test_split_rejects_negative():
    with pytest.raises(ValueError):
        split_counts(-1)


def test_training_counts_uniform_4_to_18_independent():
    ne, nu = sample_training_counts(np.random.default_rng(0), CFG, size=5000)
    for n in (ne, nu):
        assert n.min() == 4 and n.max() == 18
        counts = np.bincount(n, minlength=19)[4:]
        assert counts.size == 15 and np.all(counts > 5000 / 15 * 0.7)
    assert np.mean(ne == nu) < 0.15  # independent: P(equal) = 1/15
    assert abs(np.corrcoef(ne, nu)[0, 1]) < 0.05
    e1, u1 = sample_training_counts(np.random.default_rng(1), CFG)
    assert 4 <= int(e1) <= 18 and 4 <= int(u1) <= 18
