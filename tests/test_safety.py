"""Tests of aamrepro.sim.safety: distances, LOS/collision counting, pair events (model §9)."""

from __future__ import annotations

import numpy as np
import pytest

from aamrepro.sim.safety import (
    los_matrices,
    observed_risk,
    pair_events,
    pairwise_distance,
    runs,
    upper_pairs,
)

D_COL = 10.0


def test_pairwise_distance_by_hand():
    pos = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [0.0, 0.0, 12.0]])
    d = pairwise_distance(pos)
    # d01 = 5, d02 = 12, d12 = sqrt(9 + 16 + 144) = 13
    np.testing.assert_allclose(d, [[0.0, 5.0, 12.0], [5.0, 0.0, 13.0], [12.0, 13.0, 0.0]],
                               atol=1e-12)
    batched = pairwise_distance(np.stack([pos, pos + 7.0]))
    assert batched.shape == (2, 3, 3)
    np.testing.assert_allclose(batched[1], d, atol=1e-12)


def test_mixed_pair_uses_each_sides_threshold():
    # UAV (threshold 150) and eVTOL (threshold 300) at distance 200
    pos = np.array([[0.0, 0.0, 150.0], [0.0, 200.0, 150.0]])
    dmin = np.array([150.0, 300.0])  # i = 0 UAV, i = 1 eVTOL
    dist = pairwise_distance(pos)
    los_dir, los_pair, col = los_matrices(dist, dmin, np.array([True, True]), D_COL)
    np.testing.assert_array_equal(los_dir, [[False, False], [True, False]])
    np.testing.assert_array_equal(los_dir.sum(-1), [0, 1])  # eVTOL counts, UAV does not
    np.testing.assert_array_equal(los_pair, [[False, True], [True, False]])  # pair flag set
    assert not col.any()


def test_los_counts_collisions_and_strict_thresholds():
    # aircraft on the y axis: 0 at 0, 1 at 5, 2 at 100, 3 at 200, 4 at 210 (all D_min = 200)
    y = np.array([0.0, 5.0, 100.0, 200.0, 210.0])
    pos = np.stack([np.zeros(5), y, np.full(5, 150.0)], -1)
    dmin = np.full(5, 200.0)
    los_dir, los_pair, col = los_matrices(pairwise_distance(pos), dmin, np.ones(5, bool), D_COL)
    # 0: 1 (5), 2 (100); 3 is at exactly 200 -> not LOS (d < D_min is strict)
    # 1: 0, 2, 3 (195); 2: all four; 3: 1 (195), 2, 4 (10); 4: 2 (110), 3 (10), not 1 (205)
    np.testing.assert_array_equal(los_dir.sum(-1), [2, 3, 4, 3, 2])
    np.testing.assert_array_equal(los_dir, los_dir.T)  # one threshold: symmetric
    np.testing.assert_array_equal(los_pair, los_dir)
    # collisions: 0-1 at 5 m; 3-4 at exactly 10 m is not a collision (strict)
    np.testing.assert_array_equal(col.sum(-1), [1, 1, 0, 0, 0])
    assert col[0, 1] and col[1, 0]
    assert not np.any(np.diag(los_dir)) and not np.any(np.diag(col))


def test_collision_count_two_partners():
    # 0 at y = 0, 1 at +6, 2 at -6: 0 collides with both, 1-2 are 12 m apart
    pos = np.array([[0.0, 0.0, 0.0], [0.0, 6.0, 0.0], [0.0, -6.0, 0.0]])
    los_dir, _, col = los_matrices(pairwise_distance(pos), np.full(3, 150.0), np.ones(3, bool),
                                   D_COL)
    np.testing.assert_array_equal(col.sum(-1), [2, 1, 1])
    assert not col[1, 2]
    np.testing.assert_array_equal(los_dir.sum(-1), [2, 2, 2])
    # 1 and 2 at 4 m from 0 are 8 m apart: now all three pairs collide
    pos[1, 1], pos[2, 1] = 4.0, -4.0
    _, _, col = los_matrices(pairwise_distance(pos), np.full(3, 150.0), np.ones(3, bool), D_COL)
    np.testing.assert_array_equal(col.sum(-1), [2, 2, 2])


def test_absent_aircraft_are_ignored():
    pos = np.zeros((1, 3, 3))
    pos[0, 1, 1] = 50.0
    pos[0, 2, 1] = 3.0
    present = np.array([[True, True, False]])
    los_dir, los_pair, col = los_matrices(pairwise_distance(pos), np.full((1, 3), 200.0),
                                          present, D_COL)
    np.testing.assert_array_equal(los_dir[0].sum(-1), [1, 1, 0])
    assert not col.any()
    assert not los_pair[0, 2].any() and not los_pair[0, :, 2].any()


def test_upper_pairs():
    i, j = upper_pairs(4)
    np.testing.assert_array_equal(i, [0, 0, 0, 1, 1, 2])
    np.testing.assert_array_equal(j, [1, 2, 3, 2, 3, 3])


# ------------------------------------------------------------------------------------------
# runs and pair events
# ------------------------------------------------------------------------------------------
def test_runs_1d_by_hand():
    flags = np.array([0, 1, 1, 0, 1, 0, 0, 1, 1, 1], dtype=bool)
    where, start, length, open_end = runs(flags)
    assert where == ()
    np.testing.assert_array_equal(start, [1, 4, 7])
    np.testing.assert_array_equal(length, [2, 1, 3])
    np.testing.assert_array_equal(open_end, [False, False, True])


def test_runs_2d_by_hand():
    # (T = 6, P = 3): pair 0 has two runs split by a gap, pair 1 none, pair 2 runs from t = 0
    flags = np.array([
        [1, 0, 1],
        [1, 0, 1],
        [0, 0, 1],
        [1, 0, 1],
        [0, 0, 1],
        [0, 0, 1],
    ], dtype=bool)
    (p,), start, length, open_end = runs(flags)
    got = sorted(zip(p.tolist(), start.tolist(), length.tolist(), open_end.tolist()))
    assert got == [(0, 0, 2, False), (0, 3, 1, False), (2, 0, 6, True)]


def test_runs_empty_and_all_false():
    (p,), start, length, open_end = runs(np.zeros((5, 4), bool))
    assert p.size == start.size == length.size == open_end.size == 0


def test_pair_events_durations_and_min_distance():
    # T = 7, B = 2 episodes, P = 2 pairs
    flags = np.zeros((7, 2, 2), dtype=bool)
    dist = np.full((7, 2, 2), 500.0)
    # episode 0, pair 1: LOS at t = 1, 2, 3 (distances 180, 120, 160), gap, t = 5, 6 (open)
    flags[1:4, 0, 1] = True
    dist[1:4, 0, 1] = [180.0, 120.0, 160.0]
    flags[5:7, 0, 1] = True
    dist[5:7, 0, 1] = [190.0, 185.0]
    # episode 1, pair 0: a single step at t = 0 at 140 m
    flags[0, 1, 0] = True
    dist[0, 1, 0] = 140.0
    ev = pair_events(flags, dist)
    rows = sorted(zip(ev["b"].tolist(), ev["p"].tolist(), ev["start"].tolist(),
                      ev["duration"].tolist(), ev["min_distance"].tolist(),
                      ev["open_at_end"].tolist()))
    assert rows == [(0, 1, 1, 3.0, 120.0, False), (0, 1, 5, 2.0, 185.0, True),
                    (1, 0, 0, 1.0, 140.0, False)]
    # duration in seconds scales with dt
    ev = pair_events(flags, dist, dt=0.5)
    assert sorted(ev["duration"].tolist()) == [0.5, 1.0, 1.5]
    # without distances the minimum is NaN
    ev = pair_events(flags)
    assert ev["b"].size == 3 and np.all(np.isnan(ev["min_distance"]))


def test_pair_events_empty_and_bad_shapes():
    ev = pair_events(np.zeros((5, 1, 3), bool), np.ones((5, 1, 3)))
    for key in ("b", "p", "start", "duration", "min_distance", "open_at_end"):
        assert ev[key].size == 0
    with pytest.raises(ValueError, match=r"\(T, B, P\)"):
        pair_events(np.zeros((5, 3), bool))
    with pytest.raises(ValueError, match="distance shape"):
        pair_events(np.ones((5, 1, 3), bool), np.ones((5, 1, 2)))


# ------------------------------------------------------------------------------------------
# observed risk
# ------------------------------------------------------------------------------------------
def test_observed_risk_by_hand():
    rel = np.array([[50.0, 150.0, 300.0], [0.0, 100.0, 100.0]])
    valid = np.array([[True, True, True], [True, False, True]])
    dmin = np.array([200.0, 100.0])
    # row 0: (1 - 50/200) + (1 - 150/200) + max(0, 1 - 1.5) = 0.75 + 0.25 + 0 = 1.0
    # row 1: 1 - 0/100 = 1, masked slot, 1 - 100/100 = 0 -> 1.0
    np.testing.assert_allclose(observed_risk(rel, valid, dmin), [1.0, 1.0], atol=1e-15)
    valid[0, 0] = False
    assert observed_risk(rel, valid, dmin)[0] == pytest.approx(0.25)
    assert observed_risk(rel, np.zeros_like(valid), dmin).tolist() == [0.0, 0.0]
