"""The structured corridor: geodetic waypoints, the local ENU frame, and the eight lanes.

Paper: §Airspace Corridor Design, eq:lane_length_direction, eq:lane_unit_vectors,
eq:local_lane_coordinates, eq:lane_containment. model §1-2.

The corridor axis runs from an entry waypoint to an exit waypoint. Each of the two layers (UAV
at 150 m, eVTOL at 450 m) holds four adjacent lanes, in lateral order cruise-A, passing-A,
passing-B, cruise-B, centred at (k - 1.5) (W_c + gap) from the axis. Lanes ``A`` fly entry ->
exit, lanes ``B`` exit -> entry, so each lane has its own frame (P1, d, s, u) with P1 at the
lane's own start.

All arrays are indexed ``[type, lane]`` with type 0 = UAV layer, 1 = eVTOL layer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aamrepro.config import CorridorConfig, EnvConfig

__all__ = [
    "LANE_NAMES",
    "LANE_DIRECTION",
    "Corridor",
    "local_projection",
    "lane_frame",
    "lane_coordinates",
]

LANE_NAMES: tuple[str, ...] = ("cruise_A", "passing_A", "passing_B", "cruise_B")
#: +1 for lanes flown entry -> exit (A), -1 for exit -> entry (B).
LANE_DIRECTION = np.array([1, 1, -1, -1], dtype=np.int8)

_UP = np.array([0.0, 0.0, 1.0])


def local_projection(lat0_deg: float, lon0_deg: float):
    """A pyproj transformer from WGS84 (lon, lat) to an azimuthal-equidistant frame in metres
    centred on (lat0, lon0): x east, y north (model §1; the paper used PyProj)."""
    from pyproj import CRS, Transformer

    aeqd = CRS.from_proj4(
        f"+proj=aeqd +lat_0={lat0_deg} +lon_0={lon0_deg} +x_0=0 +y_0=0 +datum=WGS84 +units=m"
    )
    return Transformer.from_crs(CRS.from_epsg(4326), aeqd, always_xy=True)


def lane_frame(p1: np.ndarray, p2: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """``(L_c, d, s, u)`` of a lane from its entry/exit waypoints.

    eq:lane_length_direction: L_c = |P2 - P1|, d = (P2 - P1) / L_c;
    eq:lane_unit_vectors: u = (0, 0, 1), s = d x u / |d x u|.
    """
    p1 = np.asarray(p1, dtype=float)
    p2 = np.asarray(p2, dtype=float)
    delta = p2 - p1
    length = float(np.linalg.norm(delta))
    if length <= 0:
        raise ValueError("lane waypoints P1 and P2 coincide; a lane needs a positive length")
    d = delta / length
    cross = np.cross(d, _UP)
    norm = float(np.linalg.norm(cross))
    if norm < 1e-9:
        raise ValueError("a lane cannot be vertical: d x u vanishes (eq:lane_unit_vectors)")
    return length, d, cross / norm, _UP.copy()


def lane_coordinates(p: np.ndarray, p1: np.ndarray, d: np.ndarray, s: np.ndarray,
                     u: np.ndarray) -> np.ndarray:
    """eq:local_lane_coordinates: (l, w, h) = (r.d, r.s, r.u) with r = P - P1.

    Broadcasts over leading axes: ``p`` (..., 3) with frames (..., 3) or (3,).
    """
    r = np.asarray(p, dtype=float) - p1
    return np.stack([(r * d).sum(-1), (r * s).sum(-1), (r * u).sum(-1)], axis=-1)


@dataclass(frozen=True)
class Corridor:
    """The two-layer, eight-lane corridor in the local frame (metres).

    ``p1, p2, d, s`` have shape (2, 4, 3) and ``length`` (2, 4), indexed [type, lane].
    """

    entry_xy: np.ndarray
    exit_xy: np.ndarray
    layer_z: np.ndarray  # (2,) UAV, eVTOL
    lane_width: float
    lane_height: float
    lane_gap: float
    p1: np.ndarray
    p2: np.ndarray
    d: np.ndarray
    s: np.ndarray
    length: np.ndarray
    axis_d: np.ndarray  # (3,) entry -> exit, horizontal unit vector
    axis_s: np.ndarray  # (3,) lateral unit vector of the axis (right of lane A's travel)
    axis_length: float
    geodetic: tuple[tuple[float, float], tuple[float, float]] | None = None

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_local(
        cls,
        entry_xy: tuple[float, float] = (0.0, 0.0),
        exit_xy: tuple[float, float] = (0.0, 2000.0),
        layer_z: tuple[float, float] = (150.0, 450.0),
        lane_width: float = 50.0,
        lane_height: float = 50.0,
        lane_gap: float = 0.0,
        geodetic: tuple[tuple[float, float], tuple[float, float]] | None = None,
    ) -> Corridor:
        """Build directly in local metres (tests, synthetic studies)."""
        for name, val in (("lane_width", lane_width), ("lane_height", lane_height)):
            if not val > 0:
                raise ValueError(f"{name} = {val!r} must be > 0")
        if lane_gap < 0:
            raise ValueError(f"lane_gap = {lane_gap!r} must be >= 0")
        entry = np.array([entry_xy[0], entry_xy[1], 0.0])
        exit_ = np.array([exit_xy[0], exit_xy[1], 0.0])
        axis_length, axis_d, axis_s, _ = lane_frame(entry, exit_)
        offsets = (np.arange(4) - 1.5) * (lane_width + lane_gap)
        p1 = np.zeros((2, 4, 3))
        p2 = np.zeros((2, 4, 3))
        for t in range(2):
            z = np.array([0.0, 0.0, layer_z[t]])
            for k in range(4):
                a = entry + offsets[k] * axis_s + z
                b = exit_ + offsets[k] * axis_s + z
                p1[t, k], p2[t, k] = (a, b) if LANE_DIRECTION[k] > 0 else (b, a)
        frames = [lane_frame(p1[t, k], p2[t, k]) for t in range(2) for k in range(4)]
        length = np.array([f[0] for f in frames]).reshape(2, 4)
        d = np.array([f[1] for f in frames]).reshape(2, 4, 3)
        s = np.array([f[2] for f in frames]).reshape(2, 4, 3)
        return cls(
            entry_xy=entry[:2], exit_xy=exit_[:2], layer_z=np.asarray(layer_z, dtype=float),
            lane_width=float(lane_width), lane_height=float(lane_height),
            lane_gap=float(lane_gap), p1=p1, p2=p2, d=d, s=s, length=length, axis_d=axis_d,
            axis_s=axis_s, axis_length=axis_length, geodetic=geodetic,
        )

    @classmethod
    def from_geodetic(
        cls,
        entry_latlon: tuple[float, float],
        exit_latlon: tuple[float, float],
        layer_z: tuple[float, float] = (150.0, 450.0),
        lane_width: float = 50.0,
        lane_height: float = 50.0,
        lane_gap: float = 0.0,
    ) -> Corridor:
        """Project geodetic waypoints (lat, lon in degrees; altitudes above ground are the layer
        heights) to the azimuthal-equidistant frame centred on the entry."""
        tf = local_projection(*entry_latlon)
        ex, ey = tf.transform(entry_latlon[1], entry_latlon[0])
        xx, xy = tf.transform(exit_latlon[1], exit_latlon[0])
        return cls.from_local((ex, ey), (xx, xy), layer_z, lane_width, lane_height, lane_gap,
                              geodetic=(tuple(entry_latlon), tuple(exit_latlon)))

    @classmethod
    def from_config(cls, cfg: CorridorConfig | EnvConfig) -> Corridor:
        """The model §1 default: a corridor of ``length_m`` on ``bearing_deg`` from the entry,
        its exit found on the WGS84 ellipsoid (pyproj.Geod), then projected."""
        from pyproj import Geod

        c = cfg.corridor if isinstance(cfg, EnvConfig) else cfg
        lon2, lat2, _ = Geod(ellps="WGS84").fwd(c.entry_lon_deg, c.entry_lat_deg, c.bearing_deg,
                                                c.length_m)
        return cls.from_geodetic((c.entry_lat_deg, c.entry_lon_deg), (lat2, lon2),
                                 (c.uav_layer_z_m, c.evtol_layer_z_m), c.lane_width_m,
                                 c.lane_height_m, c.lane_gap_m)

    # ------------------------------------------------------------------ geometry queries
    @property
    def half_span(self) -> float:
        """Lateral half-width of the four-lane bounding box of a layer (m)."""
        return 1.5 * (self.lane_width + self.lane_gap) + 0.5 * self.lane_width

    def to_geodetic(self, xy: np.ndarray) -> np.ndarray:
        """Local (x, y) metres back to (lat, lon) degrees (needs a geodetic corridor)."""
        if self.geodetic is None:
            raise ValueError("this corridor was built in local metres; it has no geodetic datum")
        tf = local_projection(*self.geodetic[0])
        xy = np.asarray(xy, dtype=float)
        lon, lat = tf.transform(xy[..., 0], xy[..., 1], direction="INVERSE")
        return np.stack([lat, lon], axis=-1)

    def lane_coords(self, pos: np.ndarray, kind: np.ndarray, lane: np.ndarray) -> np.ndarray:
        """(l, w, h) of each aircraft in its assigned lane; ``pos`` (..., 3), kind/lane (...)."""
        kind = np.asarray(kind, dtype=np.intp)
        lane = np.asarray(lane, dtype=np.intp)
        return lane_coordinates(pos, self.p1[kind, lane], self.d[kind, lane], self.s[kind, lane],
                                _UP)

    def from_lane_coords(self, lwh: np.ndarray, kind: np.ndarray, lane: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`lane_coords`: P = P1 + l d + w s + h u."""
        kind = np.asarray(kind, dtype=np.intp)
        lane = np.asarray(lane, dtype=np.intp)
        lwh = np.asarray(lwh, dtype=float)
        return (self.p1[kind, lane] + lwh[..., 0:1] * self.d[kind, lane]
                + lwh[..., 1:2] * self.s[kind, lane] + lwh[..., 2:3] * _UP)

    @property
    def lane_offsets(self) -> np.ndarray:
        """(4,) lateral offset of each lane centre from the axis, along ``axis_s`` (m)."""
        return (np.arange(4) - 1.5) * (self.lane_width + self.lane_gap)

    def lane_coords_from_axis(self, caxis: np.ndarray, lane: np.ndarray) -> np.ndarray:
        """Lane coordinates from :meth:`corridor_coords` (same result as :meth:`lane_coords`).

        Every lane is parallel to the axis, so (l, w, h) of lane k are (l_ax, w_ax - o_k, h) for
        A lanes and (L - l_ax, o_k - w_ax, h) for B lanes: two multiply-adds instead of a
        gather of three frame vectors per aircraft (this is the simulator's hot path).
        """
        lane = np.asarray(lane, dtype=np.intp)
        sign = LANE_DIRECTION[lane].astype(float)
        off = self.lane_offsets[lane]
        out = np.empty_like(caxis)
        out[..., 0] = np.where(sign > 0, caxis[..., 0], self.axis_length - caxis[..., 0])
        out[..., 1] = sign * (caxis[..., 1] - off)
        out[..., 2] = caxis[..., 2]
        return out

    def in_lane(self, lwh: np.ndarray) -> np.ndarray:
        """eq:lane_containment on lane coordinates (..., 3)."""
        length = self.axis_length
        return ((lwh[..., 0] >= 0) & (lwh[..., 0] <= length)
                & (np.abs(lwh[..., 1]) <= self.lane_width / 2)
                & (np.abs(lwh[..., 2]) <= self.lane_height / 2))

    def corridor_coords(self, pos: np.ndarray, kind: np.ndarray) -> np.ndarray:
        """(l, w, h) of each aircraft in its own layer's axis frame (entry -> exit)."""
        kind = np.asarray(kind, dtype=np.intp)
        pos = np.asarray(pos, dtype=float)
        rx = pos[..., 0] - self.entry_xy[0]
        ry = pos[..., 1] - self.entry_xy[1]
        out = np.empty(pos.shape)
        out[..., 0] = rx * self.axis_d[0] + ry * self.axis_d[1]
        out[..., 1] = rx * self.axis_s[0] + ry * self.axis_s[1]
        out[..., 2] = pos[..., 2] - self.layer_z[kind]
        return out

    def out_of_corridor(self, pos: np.ndarray, kind: np.ndarray) -> np.ndarray:
        """Outside the bounding box of the four lanes of the aircraft's own layer, while still
        longitudinally inside the corridor (model §2 [A])."""
        return self.out_of_corridor_axis(self.corridor_coords(pos, kind))

    def out_of_corridor_axis(self, c: np.ndarray) -> np.ndarray:
        """:meth:`out_of_corridor` from axis coordinates (:meth:`corridor_coords`)."""
        inside_l = (c[..., 0] >= 0) & (c[..., 0] <= self.axis_length)
        outside = (np.abs(c[..., 1]) > self.half_span) | (np.abs(c[..., 2]) > self.lane_height / 2)
        return inside_l & outside

    def exit_status(self, lwh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(valid_exit, invalid_exit) from lane coordinates (model §11 [A]).

        Valid: l > L_c within the lane's lateral and vertical bounds (through the exit face).
        Invalid: any other departure from 0 <= l <= L_c.
        """
        lat_ok = (np.abs(lwh[..., 1]) <= self.lane_width / 2) & (
            np.abs(lwh[..., 2]) <= self.lane_height / 2)
        beyond = lwh[..., 0] > self.axis_length
        valid = beyond & lat_ok
        invalid = (beyond & ~lat_ok) | (lwh[..., 0] < 0)
        return valid, invalid

    def corners(self, kind: int, lane: int) -> np.ndarray:
        """The 8 corners (8, 3) of a lane's prism, for drawing (F1)."""
        p1, d, s = self.p1[kind, lane], self.d[kind, lane], self.s[kind, lane]
        length, w, h = self.length[kind, lane], self.lane_width / 2, self.lane_height / 2
        out = []
        for a in (0.0, length):
            for b in (-w, w):
                for c in (-h, h):
                    out.append(p1 + a * d + b * s + c * _UP)
        return np.array(out)
