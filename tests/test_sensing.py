"""Tests of aamrepro.sim.sensing: the observation model (model §5, §7)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aamrepro.config import IDEAL_SURVEILLANCE, SensingConfig, SurveillanceConfig
from aamrepro.sim.safety import observed_risk
from aamrepro.sim.sensing import obs_dim, observe, observed_velocity

SENS = SensingConfig()
IDEAL = IDEAL_SURVEILLANCE
PAPER = SurveillanceConfig()

# Five aircraft of one episode, hand placed: distances from aircraft 0 are 50, 120, 300, 1600.
POS = np.array([[
    [0.0, 0.0, 150.0],
    [0.0, 50.0, 150.0],
    [120.0, 0.0, 150.0],
    [0.0, 0.0, 450.0],
    [0.0, 1600.0, 150.0],
]])
VEL = np.array([[
    [0.0, 7.0, 0.0],
    [0.0, -7.0, 0.0],
    [1.0, 6.0, -0.5],
    [0.0, 26.0, 0.0],
    [3.0, 4.0, 0.0],
]])
ENERGY = np.array([[1.0e6, 1.1e6, 1.2e6, 5.0e7, 0.9e6]])
DMIN = np.full((1, 5), 200.0)


def run(surv=IDEAL, sens=SENS, active=None, pos=POS, vel=VEL, energy=ENERGY, dmin=DMIN, seed=0):
    if active is None:
        active = np.ones(pos.shape[:2], dtype=bool)
    return observe(pos, vel, energy, active, dmin, np.random.default_rng(seed), surv, sens)


def slot(obs, b, i, k):
    return obs[b, i, 7 + 7 * k: 14 + 7 * k]


def test_obs_dim():
    assert obs_dim(SENS) == 28
    assert obs_dim(SensingConfig(include_separation=True)) == 29
    assert obs_dim(SensingConfig(k_neighbors=5)) == 42
    o = run()
    assert o.obs.shape == (1, 5, 28) and o.obs.dtype == np.float32
    assert o.risk.shape == (1, 5) and o.neighbors.shape == (1, 5, 3)


def test_ideal_self_part_is_the_true_state():
    o = run()
    np.testing.assert_array_equal(o.obs[..., 0:3], POS.astype(np.float32))
    np.testing.assert_array_equal(o.obs[..., 6], ENERGY.astype(np.float32))
    # velocity is rebuilt from (V, psi, gamma) with zero noise: equal to float32 precision
    np.testing.assert_allclose(o.obs[..., 3:6], VEL, rtol=1e-6, atol=1e-6)


def test_ideal_neighbours_true_relative_nearest_first_within_r_local():
    o = run()
    obs = o.obs
    # observer 0: neighbours 1 (50 m), 2 (120 m), 3 (300 m); 4 at 1600 m > R_local
    np.testing.assert_array_equal(o.neighbors[0, 0], [1, 2, 3])
    for k, j in enumerate([1, 2, 3]):
        s = slot(obs, 0, 0, k)
        np.testing.assert_allclose(s[0:3], POS[0, j] - POS[0, 0], atol=1e-6)
        np.testing.assert_allclose(s[3:6], VEL[0, j], atol=1e-5)
        assert s[6] == 0.0  # tau = 0 under ideal surveillance
    # observer 4 (at y = 1600): 1 at 1550 m is beyond R_local = 1500; nobody else within range
    np.testing.assert_array_equal(o.neighbors[0, 4], [-1, -1, -1])
    np.testing.assert_array_equal(obs[0, 4, 7:], 0.0)
    # observer 3 (eVTOL at 450 m): 0 at 300, 1 at sqrt(300^2+50^2)=304.1, 2 at 323.1
    np.testing.assert_array_equal(o.neighbors[0, 3], [0, 1, 2])
    # K = 3 of 4 candidates for observer 1: 0 (50), 2 (130), 3 (304.1); 4 at 1550 m excluded
    np.testing.assert_array_equal(o.neighbors[0, 1], [0, 2, 3])
    np.testing.assert_allclose(slot(obs, 0, 1, 1)[0:3], [120.0, -50.0, 0.0], atol=1e-6)


def test_r_local_is_inclusive_on_true_distance():
    pos = np.array([[[0.0, 0.0, 150.0], [0.0, 1500.0, 150.0], [0.0, -1500.001, 150.0]]])
    vel = np.tile([0.0, 7.0, 0.0], (1, 3, 1))
    o = run(pos=pos, vel=vel, energy=np.ones((1, 3)), dmin=np.full((1, 3), 200.0))
    np.testing.assert_array_equal(o.neighbors[0, 0], [1, -1, -1])


def test_k_nearest_among_many():
    rng = np.random.default_rng(1)
    pos = rng.uniform(0, 800, size=(2, 12, 3))
    vel = np.tile([0.0, 7.0, 0.0], (2, 12, 1))
    energy = np.ones((2, 12))
    o = run(pos=pos, vel=vel, energy=energy, dmin=np.full((2, 12), 200.0))
    d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
    for b in range(2):
        for i in range(12):
            di = d[b, i].copy()
            di[i] = np.inf
            np.testing.assert_array_equal(o.neighbors[b, i], np.argsort(di)[:3])
            rel = o.obs[b, i, 7:].reshape(3, 7)[:, :3]
            np.testing.assert_allclose(np.linalg.norm(rel, axis=1), np.sort(di)[:3], rtol=1e-5)


def test_zero_padding_with_fewer_neighbours():
    # two aircraft: one filled slot, two zero slots
    o = run(pos=POS[:, :2], vel=VEL[:, :2], energy=ENERGY[:, :2], dmin=DMIN[:, :2])
    assert o.obs.shape == (1, 2, 28)
    np.testing.assert_array_equal(o.neighbors[0], [[1, -1, -1], [0, -1, -1]])
    np.testing.assert_allclose(slot(o.obs, 0, 0, 0)[:3], [0.0, 50.0, 0.0], atol=1e-6)
    np.testing.assert_array_equal(o.obs[0, :, 14:], 0.0)
    # a single aircraft: every neighbour slot empty, self part still there
    o = run(pos=POS[:, :1], vel=VEL[:, :1], energy=ENERGY[:, :1], dmin=DMIN[:, :1])
    np.testing.assert_array_equal(o.neighbors, [[[-1, -1, -1]]])
    np.testing.assert_array_equal(o.obs[0, 0, 7:], 0.0)
    np.testing.assert_array_equal(o.obs[0, 0, :3], POS[0, 0].astype(np.float32))
    assert o.risk[0, 0] == 0.0


@pytest.mark.parametrize("n", [3, 4])
def test_n_equal_to_and_one_above_k(n):
    # n = K takes the "all candidates" path, n = K + 1 the partial-selection path
    o = run(pos=POS[:, :n], vel=VEL[:, :n], energy=ENERGY[:, :n], dmin=DMIN[:, :n])
    d = np.linalg.norm(POS[0, :n, None] - POS[0, None, :n], axis=-1)
    for i in range(n):
        di = d[i].copy()
        di[i] = np.inf
        order = np.argsort(di)[: min(3, n - 1)]
        got = o.neighbors[0, i]
        np.testing.assert_array_equal(got[: order.size], order)
        np.testing.assert_array_equal(got[order.size:], -1)
        np.testing.assert_array_equal(o.obs[0, i, 7 + 7 * order.size:], 0.0)


def test_inactive_agents_give_zero_rows_and_are_not_observed():
    active = np.array([[True, False, True, True, True]])
    o = run(active=active)
    np.testing.assert_array_equal(o.obs[0, 1], 0.0)
    np.testing.assert_array_equal(o.neighbors[0, 1], [-1, -1, -1])
    assert o.risk[0, 1] == 0.0
    assert not np.any(o.neighbors == 1)
    # observer 0 now sees 2 (120 m), 3 (300 m); 4 is out of range
    np.testing.assert_array_equal(o.neighbors[0, 0], [2, 3, -1])
    np.testing.assert_array_equal(slot(o.obs, 0, 0, 2), 0.0)


def test_dropout_one_empties_every_slot_zero_none():
    o = run(surv=IDEAL.replace(p_dropout=1.0))
    np.testing.assert_array_equal(o.obs[..., 7:], 0.0)
    np.testing.assert_array_equal(o.neighbors, -1)
    np.testing.assert_array_equal(o.risk, 0.0)
    # self part untouched
    np.testing.assert_array_equal(o.obs[..., :3], POS.astype(np.float32))
    o0 = run(surv=IDEAL.replace(p_dropout=0.0))
    ref = run()
    np.testing.assert_array_equal(o0.neighbors, ref.neighbors)


def test_dropout_rate_and_packing():
    rng = np.random.default_rng(0)
    pos = rng.uniform(0, 500, size=(50, 10, 3))
    vel = np.tile([0.0, 7.0, 0.0], (50, 10, 1))
    o = run(surv=IDEAL.replace(p_dropout=0.3), pos=pos, vel=vel, energy=np.ones((50, 10)),
            dmin=np.full((50, 10), 200.0), seed=3)
    filled = o.neighbors >= 0
    assert abs(filled.mean() - 0.7) < 0.03  # 1500 slots, all candidates in range
    # survivors are packed first: no empty slot before a filled one
    assert not np.any(~filled[..., :-1] & filled[..., 1:])
    # and remain ordered nearest first
    rel = o.obs[..., 7:].reshape(50, 10, 3, 7)[..., :3]
    dist = np.linalg.norm(rel, axis=-1)
    both = filled[..., :-1] & filled[..., 1:]
    assert np.all(np.diff(dist, axis=-1)[both] >= -1e-3)


def test_delay_shifts_neighbour_position_by_v_hat_tau():
    surv = IDEAL.replace(tau_max_s=0.5)
    o = run(surv=surv, seed=7)
    taus = []
    for i in range(5):
        for k in range(3):
            j = o.neighbors[0, i, k]
            if j < 0:
                continue
            s = slot(o.obs, 0, i, k)
            tau = float(s[6])
            taus.append(tau)
            assert 0.0 <= tau <= 0.5
            expected = POS[0, j] - VEL[0, j] * tau - POS[0, i]
            np.testing.assert_allclose(s[0:3], expected, atol=1e-4)
            np.testing.assert_allclose(s[3:6], VEL[0, j], atol=1e-5)
    assert len(set(taus)) == len(taus) > 5  # drawn per (observer, neighbour)


def test_include_separation_appends_dmin():
    sens = SensingConfig(include_separation=True)
    dmin = np.array([[150.0, 175.0, 200.0, 300.0, 350.0]])
    o = run(sens=sens, dmin=dmin)
    assert o.obs.shape == (1, 5, 29)
    np.testing.assert_array_equal(o.obs[0, :, -1], dmin[0].astype(np.float32))
    np.testing.assert_array_equal(o.obs[..., :28], run().obs)
    active = np.array([[True, True, False, True, True]])
    assert run(sens=sens, dmin=dmin, active=active).obs[0, 2, -1] == 0.0


def test_risk_by_hand():
    o = run()
    # observer 0, D_min = 200: slots at 50, 120, 300 m -> (1 - 50/200) + (1 - 120/200) + 0
    assert o.risk[0, 0] == pytest.approx(0.75 + 0.4, abs=1e-6)
    # observer 3: 300, 304.1, 323.1 m -> 0
    assert o.risk[0, 3] == 0.0
    # observer 1: 0 at 50, 2 at 130, 3 at 304.1 -> 0.75 + 0.35
    assert o.risk[0, 1] == pytest.approx(0.75 + 0.35, abs=1e-6)
    # per-observer threshold: observer 0 with D_min = 100 -> 1 - 50/100 = 0.5
    o = run(dmin=np.array([[100.0, 200.0, 200.0, 200.0, 200.0]]))
    assert o.risk[0, 0] == pytest.approx(0.5, abs=1e-6)
    assert observed_risk(np.array([50.0, 150.0, 300.0]), np.array([True, True, True]),
                         np.array(200.0)) == pytest.approx(1.0)


def test_paper_noise_magnitudes():
    rng = np.random.default_rng(0)
    b, n = 200, 10
    pos = np.stack([rng.uniform(-75, 75, (b, n)), rng.uniform(0, 2000, (b, n)),
                    np.full((b, n), 150.0)], -1)
    vel = np.tile([0.0, 7.0, 0.0], (b, n, 1))
    energy = np.full((b, n), 1.0e6)
    o = run(surv=PAPER, pos=pos, vel=vel, energy=energy, dmin=np.full((b, n), 200.0), seed=5)
    err_p = o.obs[..., 0:3] - pos
    np.testing.assert_allclose(err_p.reshape(-1, 3).std(0), 5.0, rtol=0.05)
    assert np.all(np.abs(err_p.reshape(-1, 3).mean(0)) < 0.3)
    speed = np.linalg.norm(o.obs[..., 3:6], axis=-1)
    assert speed.std() == pytest.approx(0.2, rel=0.06)
    psi = np.arctan2(o.obs[..., 4], o.obs[..., 3])
    assert np.degrees(psi).std() == pytest.approx(1.0, rel=0.06)
    assert (o.obs[..., 6] / 1.0e6).std() == pytest.approx(0.01, rel=0.06)
    tau = o.obs[..., 7:].reshape(b, n, 3, 7)[..., 6][o.neighbors >= 0]
    assert tau.min() >= 0.0 and tau.max() <= 0.5 and abs(tau.mean() - 0.25) < 0.01
    assert abs((o.neighbors >= 0).mean() - 0.95) < 0.02  # dropout 5 %


def test_observed_velocity_zero_noise_and_noise():
    v = np.array([[3.0, 4.0, 1.0]])
    np.testing.assert_allclose(observed_velocity(v, np.zeros((1, 3)), IDEAL), v, atol=1e-12)
    # one sigma of speed noise only: V_hat = |v| + 0.2, direction kept
    out = observed_velocity(v, np.array([[1.0, 0.0, 0.0]]), PAPER)
    sp = math.sqrt(26.0)
    np.testing.assert_allclose(out, v * (sp + 0.2) / sp, atol=1e-12)


def test_observe_is_deterministic():
    a, b = run(surv=PAPER, seed=11), run(surv=PAPER, seed=11)
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(a.risk, b.risk)
    np.testing.assert_array_equal(a.neighbors, b.neighbors)
    assert np.all(np.isfinite(a.obs))
