"""Tests of aamrepro.sim.corridor: lane frames, lane coordinates, containment, exits
(model §1-2)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aamrepro.config import CorridorConfig, EnvConfig
from aamrepro.sim.corridor import (
    LANE_DIRECTION,
    LANE_NAMES,
    Corridor,
    lane_coordinates,
    lane_frame,
    local_projection,
)

UAV, EVTOL = 0, 1
CRUISE_A, PASSING_A, PASSING_B, CRUISE_B = range(4)


@pytest.fixture(scope="module")
def geo() -> Corridor:
    return Corridor.from_config(EnvConfig())


@pytest.fixture(scope="module")
def loc() -> Corridor:
    return Corridor.from_local()


# ------------------------------------------------------------------------------------------
# eq:lane_length_direction, eq:lane_unit_vectors, eq:local_lane_coordinates
# ------------------------------------------------------------------------------------------
def test_lane_frame_north_bound_by_hand():
    # P1 = (0,0,150), P2 = (0,2000,150): d = (0,1,0); d x u = (1*1 - 0*0, 0*0 - 0*1, 0) = (1,0,0)
    length, d, s, u = lane_frame(np.array([0.0, 0.0, 150.0]), np.array([0.0, 2000.0, 150.0]))
    assert length == 2000.0
    np.testing.assert_array_equal(d, [0.0, 1.0, 0.0])
    np.testing.assert_array_equal(s, [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(u, [0.0, 0.0, 1.0])


def test_lane_frame_south_bound_by_hand():
    # d = (0,-1,0); d x u = (-1*1 - 0, 0 - 0, 0) = (-1,0,0)
    length, d, s, u = lane_frame(np.array([0.0, 2000.0, 150.0]), np.array([0.0, 0.0, 150.0]))
    assert length == 2000.0
    np.testing.assert_array_equal(d, [0.0, -1.0, 0.0])
    np.testing.assert_array_equal(s, [-1.0, 0.0, 0.0])


def test_lane_frame_diagonal_by_hand():
    # P2 - P1 = (300, 400, 0): L = 500, d = (0.6, 0.8, 0); d x u = (0.8, -0.6, 0)
    length, d, s, u = lane_frame(np.array([10.0, 20.0, 0.0]), np.array([310.0, 420.0, 0.0]))
    assert length == pytest.approx(500.0, abs=1e-12)
    np.testing.assert_allclose(d, [0.6, 0.8, 0.0], atol=1e-15)
    np.testing.assert_allclose(s, [0.8, -0.6, 0.0], atol=1e-15)


def test_lane_frame_sloped_by_hand():
    # P2 - P1 = (3, 0, 4): L = 5, d = (0.6, 0, 0.8); d x u = (0, -0.6, 0), |.| = 0.6 -> (0,-1,0)
    length, d, s, u = lane_frame(np.zeros(3), np.array([3.0, 0.0, 4.0]))
    assert length == pytest.approx(5.0, abs=1e-15)
    np.testing.assert_allclose(d, [0.6, 0.0, 0.8], atol=1e-15)
    np.testing.assert_allclose(s, [0.0, -1.0, 0.0], atol=1e-15)


def test_lane_frame_rejects_degenerate_lanes():
    with pytest.raises(ValueError, match="coincide"):
        lane_frame(np.ones(3), np.ones(3))
    with pytest.raises(ValueError, match="vertical"):
        lane_frame(np.zeros(3), np.array([0.0, 0.0, 100.0]))


def test_lane_coordinates_by_hand():
    p1 = np.array([0.0, 0.0, 150.0])
    d, s, u = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    # r = (10, 500, 10): l = 500, w = 10, h = 10
    np.testing.assert_array_equal(lane_coordinates(np.array([10.0, 500.0, 160.0]), p1, d, s, u),
                                  [500.0, 10.0, 10.0])
    # diagonal frame: d = (0.6, 0.8, 0), s = (0.8, -0.6, 0); r = (7, 1, 3)
    # l = 0.6*7 + 0.8*1 = 5.0, w = 0.8*7 - 0.6*1 = 5.0, h = 3
    out = lane_coordinates(np.array([7.0, 1.0, 3.0]), np.zeros(3), np.array([0.6, 0.8, 0.0]),
                           np.array([0.8, -0.6, 0.0]), u)
    np.testing.assert_allclose(out, [5.0, 5.0, 3.0], atol=1e-14)
    # broadcasting over leading axes
    pts = np.array([[[0.0, 0.0, 150.0], [-3.0, 2000.0, 125.0]]])
    np.testing.assert_array_equal(lane_coordinates(pts, p1, d, s, u),
                                  [[[0.0, 0.0, 0.0], [2000.0, -3.0, -25.0]]])


# ------------------------------------------------------------------------------------------
# the eight lanes
# ------------------------------------------------------------------------------------------
def test_local_corridor_lanes(loc):
    assert LANE_NAMES == ("cruise_A", "passing_A", "passing_B", "cruise_B")
    np.testing.assert_array_equal(LANE_DIRECTION, [1, 1, -1, -1])
    np.testing.assert_array_equal(loc.lane_offsets, [-75.0, -25.0, 25.0, 75.0])
    assert loc.half_span == 100.0
    assert loc.axis_length == 2000.0
    np.testing.assert_array_equal(loc.length, np.full((2, 4), 2000.0))
    for t, z in ((UAV, 150.0), (EVTOL, 450.0)):
        # A lanes start at the entry (y = 0) and fly north; B lanes start at the exit
        np.testing.assert_array_equal(loc.p1[t, CRUISE_A], [-75.0, 0.0, z])
        np.testing.assert_array_equal(loc.p2[t, CRUISE_A], [-75.0, 2000.0, z])
        np.testing.assert_array_equal(loc.p1[t, PASSING_A], [-25.0, 0.0, z])
        np.testing.assert_array_equal(loc.p1[t, PASSING_B], [25.0, 2000.0, z])
        np.testing.assert_array_equal(loc.p2[t, PASSING_B], [25.0, 0.0, z])
        np.testing.assert_array_equal(loc.p1[t, CRUISE_B], [75.0, 2000.0, z])
        for k in (CRUISE_A, PASSING_A):
            np.testing.assert_array_equal(loc.d[t, k], [0.0, 1.0, 0.0])
            np.testing.assert_array_equal(loc.s[t, k], [1.0, 0.0, 0.0])
        for k in (PASSING_B, CRUISE_B):  # reversed frames
            np.testing.assert_array_equal(loc.d[t, k], [0.0, -1.0, 0.0])
            np.testing.assert_array_equal(loc.s[t, k], [-1.0, 0.0, 0.0])


def test_lane_gap_moves_offsets():
    c = Corridor.from_local(lane_gap=10.0)
    np.testing.assert_array_equal(c.lane_offsets, [-90.0, -30.0, 30.0, 90.0])
    assert c.half_span == 1.5 * 60.0 + 25.0
    np.testing.assert_array_equal(c.p1[UAV, :, 0], [-90.0, -30.0, 30.0, 90.0])


def test_from_local_validates():
    with pytest.raises(ValueError, match="lane_width"):
        Corridor.from_local(lane_width=0.0)
    with pytest.raises(ValueError, match="lane_height"):
        Corridor.from_local(lane_height=-1.0)
    with pytest.raises(ValueError, match="lane_gap"):
        Corridor.from_local(lane_gap=-1.0)
    with pytest.raises(ValueError, match="coincide"):
        Corridor.from_local(exit_xy=(0.0, 0.0))


def test_geodetic_default_corridor(geo):
    assert geo.geodetic is not None
    (lat0, lon0), (lat1, lon1) = geo.geodetic
    assert (lat0, lon0) == (41.15, -81.36)
    assert lat1 > lat0 and lon1 == pytest.approx(lon0, abs=1e-9)  # north-bound
    np.testing.assert_allclose(geo.entry_xy, [0.0, 0.0], atol=1e-9)
    assert geo.axis_length == pytest.approx(2000.0, abs=1e-6)
    np.testing.assert_allclose(geo.length, 2000.0, atol=1e-6)
    np.testing.assert_allclose(geo.axis_d, [0.0, 1.0, 0.0], atol=1e-9)  # along +y
    np.testing.assert_allclose(geo.axis_s, [1.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(geo.exit_xy, [0.0, 2000.0], atol=1e-6)
    # world v2 (model §2, §18): centrelines 400 m apart
    np.testing.assert_allclose(geo.lane_offsets, [-600.0, -200.0, 200.0, 600.0])
    assert geo.half_span == pytest.approx(625.0)  # out-of-corridor beyond the outer lane edges
    np.testing.assert_array_equal(geo.layer_z, [150.0, 450.0])
    for t in (UAV, EVTOL):
        np.testing.assert_allclose(geo.d[t, :2], [[0.0, 1.0, 0.0]] * 2, atol=1e-9)
        np.testing.assert_allclose(geo.d[t, 2:], [[0.0, -1.0, 0.0]] * 2, atol=1e-9)
        np.testing.assert_allclose(geo.s[t, 2:], -geo.s[t, :2], atol=1e-12)
        np.testing.assert_allclose(geo.p1[t, :, 0], [-600.0, -200.0, 200.0, 600.0], atol=1e-6)
        np.testing.assert_allclose(geo.p1[t, :, 1], [0.0, 0.0, 2000.0, 2000.0], atol=1e-6)
    # the local-metres corridor is the same geometry
    loc = Corridor.from_local(lane_gap=350.0)
    for name in ("p1", "p2", "d", "s", "length"):
        np.testing.assert_allclose(getattr(geo, name), getattr(loc, name), atol=1e-6)


def test_bearing_rotates_the_corridor():
    c = Corridor.from_config(CorridorConfig(bearing_deg=90.0))  # east-bound
    np.testing.assert_allclose(c.axis_d, [1.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(c.d[UAV, CRUISE_A], [1.0, 0.0, 0.0], atol=1e-6)
    assert c.axis_length == pytest.approx(2000.0, abs=1e-3)


def test_to_geodetic_round_trip(geo):
    np.testing.assert_allclose(geo.to_geodetic(np.array([0.0, 0.0])), [41.15, -81.36],
                               atol=1e-12)
    np.testing.assert_allclose(geo.to_geodetic(geo.exit_xy), geo.geodetic[1], atol=1e-10)
    rng = np.random.default_rng(3)
    xy = rng.uniform(-500.0, 2500.0, size=(20, 2))
    latlon = geo.to_geodetic(xy)
    tf = local_projection(41.15, -81.36)
    x, y = tf.transform(latlon[:, 1], latlon[:, 0])
    np.testing.assert_allclose(np.stack([x, y], -1), xy, atol=1e-6)
    # 2 km north is about 0.018 degrees of latitude
    assert geo.to_geodetic(np.array([0.0, 2000.0]))[0] == pytest.approx(41.168, abs=1e-3)


def test_to_geodetic_needs_a_datum(loc):
    with pytest.raises(ValueError, match="no geodetic datum"):
        loc.to_geodetic(np.zeros(2))


# ------------------------------------------------------------------------------------------
# containment, out-of-corridor, exits
# ------------------------------------------------------------------------------------------
def test_lane_coords_of_hand_points(loc):
    pts = np.array([[-75.0, 500.0, 160.0], [-75.0, 500.0, 160.0], [75.0, 500.0, 450.0]])
    kind = np.array([UAV, UAV, EVTOL])
    lane = np.array([CRUISE_A, CRUISE_B, CRUISE_B])
    out = loc.lane_coords(pts, kind, lane)
    # cruise_A: r = (0, 500, 10); cruise_B from (75, 2000, 150): r = (-150, -1500, 10),
    # l = r.(0,-1,0) = 1500, w = r.(-1,0,0) = 150; eVTOL cruise_B: r = (0, -1500, 0)
    np.testing.assert_array_equal(out, [[500.0, 0.0, 10.0], [1500.0, 150.0, 10.0],
                                        [1500.0, 0.0, 0.0]])


def test_lane_containment_is_inclusive(loc):
    lwh = np.array([
        [0.0, 0.0, 0.0],  # entry face
        [2000.0, 0.0, 0.0],  # exit face
        [1000.0, 25.0, 25.0],  # corner of the cross-section
        [1000.0, -25.0, -25.0],
        [-1e-9, 0.0, 0.0],
        [2000.0 + 1e-9, 0.0, 0.0],
        [1000.0, 25.000001, 0.0],
        [1000.0, -25.000001, 0.0],
        [1000.0, 0.0, 25.000001],
        [1000.0, 0.0, -25.000001],
    ])
    np.testing.assert_array_equal(loc.in_lane(lwh), [True] * 4 + [False] * 6)


def test_out_of_corridor_hand_points(loc):
    pts = np.array([
        [0.0, 1000.0, 150.0],  # on the axis
        [100.0, 1000.0, 150.0],  # on the east edge (|w| = 100 is inside)
        [-100.0, 1000.0, 175.0],  # on the corner
        [100.5, 1000.0, 150.0],  # lateral out
        [-100.5, 1000.0, 150.0],
        [0.0, 1000.0, 175.5],  # vertical out
        [0.0, 1000.0, 124.0],
        [0.0, 1000.0, 450.0],  # a UAV in the eVTOL layer
        [0.0, -5.0, 150.0],  # before the entry: an exit, not out-of-corridor
        [300.0, 2100.0, 150.0],  # beyond the exit
        [0.0, 0.0, 150.0],  # l = 0 inclusive
        [300.0, 0.0, 150.0],  # l = 0, far out laterally
    ])
    kind = np.zeros(len(pts), dtype=int)
    expected = [False, False, False, True, True, True, True, True, False, False, False, True]
    np.testing.assert_array_equal(loc.out_of_corridor(pts, kind), expected)
    # the same altitudes seen by eVTOLs: only the 450 m point is in their layer
    ev = loc.out_of_corridor(pts[[0, 7]], np.array([EVTOL, EVTOL]))
    np.testing.assert_array_equal(ev, [True, False])


def test_exit_status_on_lane_coordinates(loc):
    lwh = np.array([
        [2000.5, 0.0, 0.0],  # through the exit face: valid
        [2000.5, 25.0, -25.0],  # on the edge of the exit face: valid
        [2000.5, 30.0, 0.0],  # beyond, laterally outside: invalid
        [2000.5, 0.0, 26.0],  # beyond, vertically outside: invalid
        [-0.5, 0.0, 0.0],  # back through the entry: invalid
        [-0.5, 40.0, 0.0],
        [2000.0, 0.0, 0.0],  # still on the exit face: no exit
        [0.0, 0.0, 0.0],
        [1000.0, 30.0, 0.0],  # out of track but not leaving the airspace
    ])
    valid, invalid = loc.exit_status(lwh)
    np.testing.assert_array_equal(valid, [True, True, False, False, False, False, False, False,
                                          False])
    np.testing.assert_array_equal(invalid, [False, False, True, True, True, True, False, False,
                                            False])
    assert not np.any(valid & invalid)


def test_exit_classification_of_hand_points(loc):
    pts = np.array([
        [-75.0, 2001.0, 150.0],  # cruise_A, past its exit on the centreline -> valid
        [-75.0, 2001.0, 150.0],  # same point for cruise_B: l = -1 -> invalid
        [-75.0, -1.0, 150.0],  # cruise_B past its exit (y < 0) but 150 m off its lane -> invalid
        [75.0, -1.0, 150.0],  # cruise_B past its exit on its centreline -> valid
        [-25.0, 2001.0, 460.0],  # eVTOL passing_A, valid
        [-25.0, 2001.0, 150.0],  # passing_A for an eVTOL at the UAV altitude -> invalid
    ])
    kind = np.array([UAV, UAV, UAV, UAV, EVTOL, EVTOL])
    lane = np.array([CRUISE_A, CRUISE_B, CRUISE_B, CRUISE_B, PASSING_A, PASSING_A])
    valid, invalid = loc.exit_status(loc.lane_coords(pts, kind, lane))
    np.testing.assert_array_equal(valid, [True, False, False, True, True, False])
    np.testing.assert_array_equal(invalid, [False, True, True, False, False, True])


def test_corners_are_on_the_lane_boundary(loc):
    for t in (UAV, EVTOL):
        for k in range(4):
            c = loc.corners(t, k)
            assert c.shape == (8, 3)
            lwh = loc.lane_coords(c, np.full(8, t), np.full(8, k))
            np.testing.assert_allclose(np.abs(lwh[:, 1:]), 25.0)
            assert set(np.round(lwh[:, 0], 9)) == {0.0, 2000.0}
            assert loc.in_lane(lwh).all()


# ------------------------------------------------------------------------------------------
# the fast axis path equals the generic lane frame
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["geo", "loc", "diag_gap"])
def test_lane_coords_from_axis_equals_lane_coords(which, geo, loc):
    c = {"geo": geo, "loc": loc,
         "diag_gap": Corridor.from_local((100.0, -50.0), (1300.0, 1550.0), lane_gap=7.0)}[which]
    rng = np.random.default_rng(11)
    shape = (6, 40)
    kind = rng.integers(0, 2, shape)
    lane = rng.integers(0, 4, shape)
    pos = np.stack([rng.uniform(-300, 1800, shape), rng.uniform(-300, 2300, shape),
                    rng.uniform(0, 600, shape)], -1)
    generic = c.lane_coords(pos, kind, lane)
    fast = c.lane_coords_from_axis(c.corridor_coords(pos, kind), lane)
    np.testing.assert_allclose(fast, generic, atol=1e-9)
    # and the classification agrees
    np.testing.assert_array_equal(c.in_lane(fast), c.in_lane(generic))


# ------------------------------------------------------------------------------------------
# property: lane coordinates round-trip
# ------------------------------------------------------------------------------------------
_DIAG = Corridor.from_local((0.0, 0.0), (1200.0, 1600.0), lane_gap=5.0)
_LOC = Corridor.from_local()

coord = st.floats(-5000.0, 5000.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(pts=st.lists(st.tuples(coord, coord, st.floats(-100.0, 1000.0)), min_size=1, max_size=8),
       kinds=st.lists(st.integers(0, 1), min_size=8, max_size=8),
       lanes=st.lists(st.integers(0, 3), min_size=8, max_size=8),
       diag=st.booleans())
def test_lane_coords_round_trip(pts, kinds, lanes, diag):
    c = _DIAG if diag else _LOC
    p = np.array(pts, dtype=float)
    kind = np.array(kinds[: len(p)])
    lane = np.array(lanes[: len(p)])
    lwh = c.lane_coords(p, kind, lane)
    back = c.from_lane_coords(lwh, kind, lane)
    np.testing.assert_allclose(back, p, atol=1e-8)
    # and the other way round
    np.testing.assert_allclose(c.lane_coords(c.from_lane_coords(p, kind, lane), kind, lane), p,
                               atol=1e-8)


def test_literal_world_lanes_are_adjacent():
    """World literal (model §18): lane centrelines W_c = 50 m apart, at +-25 / +-75 m."""
    from aamrepro.config import world_config

    lit = Corridor.from_config(world_config("literal").env)
    np.testing.assert_allclose(lit.lane_offsets, [-75.0, -25.0, 25.0, 75.0])
    assert lit.half_span == pytest.approx(100.0)
