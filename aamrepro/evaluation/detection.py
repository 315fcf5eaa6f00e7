"""State-based conflict detection (issue 29): linear extrapolation over a lookahead.

The model is the one of BlueSky's state-based detector (``bluesky/traffic/asas/statebased.py``,
Hoekstra and Ellerbroek 2016), written here from its equations and vectorised over any leading
shape: ``(B, N, K)`` for the K observed neighbours of model §7, ``(B, N, N)`` for every pair of
the true state (the upper bound). For an ownship i and an intruder j with relative position
``r = p_j - p_i`` and relative velocity ``v = v_j - v_i`` (both extrapolated linearly):

- ``tcpa = -r.v / |v|^2`` (time to the closest point of approach, may be negative),
- ``dcpa = |r + v tcpa|`` (miss distance),
- ``t_in, t_out``: the times of entering and leaving the protected zone, and a conflict is
  ``dcpa < R and t_in <= t_out and t_out > 0 and t_in < lookahead``; a loss of separation
  (LOS) is the zone violated now.

Two zones:

- ``"sphere"`` - the paper's separation (model §9: 3-D distance below D_min): tcpa, dcpa in 3-D,
  ``t_in/out = tcpa -/+ sqrt(R^2 - dcpa^2) / |v|``.
- ``"cylinder"`` - BlueSky's zone: horizontal radius R and vertical half-height H. tcpa and dcpa
  are horizontal; the horizontal entry/exit times are intersected with the times of crossing
  the slab ``|dz| < H`` (``t = (dz -/+ H) / -v_z``).

As in BlueSky, ``|v|^2`` is floored (at 1e-6) so that parallel tracks give finite times; a
level pair (``|v_z| < 1e-6``) is in the vertical slab for all time or never (BlueSky floors v_z
at +1e-6, which differs only on the boundary ``|dz| = H``, where it is one-sided, D96). A
conflict needs the horizontal miss (the sphere: the 3-D miss) below R. Detection never
resolves: :mod:`aamrepro.evaluation.mvp` and the shield
(:class:`aamrepro.evaluation.trained.ShieldedDQNPolicy`) take its :class:`Conflicts`.

Inputs from the world: :func:`observed_pairs` (the degraded observation the DQN gets, the
neighbour's reported delay undone as the geometric resolver does) and :func:`true_pairs`
(the simulator's true state).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

__all__ = ["Conflicts", "ZONES", "detect", "observed_pairs", "true_pairs"]

Zone = Literal["sphere", "cylinder"]
ZONES: tuple[str, ...] = ("sphere", "cylinder")
#: floor of |v|^2 (m^2/s^2) and |v_z| (m/s), as BlueSky's detector (parallel tracks stay finite)
_V2_FLOOR = 1e-6
_VZ_FLOOR = 1e-6


@dataclass(frozen=True)
class Conflicts:
    """Per-pair detection results, each of the pairs' shape ``(..., M)`` (M intruders per own).

    ``tcpa`` (s), ``dcpa`` (m), ``t_in``, ``t_out`` (s; +1e8 / -1e8 where the horizontal
    (sphere: 3-D) miss is not below R, BlueSky's convention), ``dist`` current distance (m;
    horizontal for the cylinder), ``conflict`` and ``los`` bool (invalid pairs False)."""

    tcpa: np.ndarray
    dcpa: np.ndarray
    t_in: np.ndarray
    t_out: np.ndarray
    dist: np.ndarray
    conflict: np.ndarray
    los: np.ndarray

    @property
    def in_conflict(self) -> np.ndarray:
        """``(...)`` bool: the ownship has at least one conflict."""
        return self.conflict.any(axis=-1)

    def pair_list(self) -> list[tuple[int, ...]]:
        """The conflict pairs as index tuples (each pair seen from both sides where both are
        owns, as BlueSky's ``confpairs``)."""
        return [tuple(int(i) for i in ix) for ix in zip(*np.nonzero(self.conflict))]


def _zone_times(tcpa: np.ndarray, dcpa2: np.ndarray, v2: np.ndarray, r: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(inside, t_in, t_out) of a disc/ball of radius r around the CPA of a straight line."""
    inside = dcpa2 < r * r
    half = np.sqrt(np.maximum(0.0, r * r - dcpa2)) / np.sqrt(v2)  # half the time in the zone
    return inside, np.where(inside, tcpa - half, 1e8), np.where(inside, tcpa + half, -1e8)


def detect(rel_pos: np.ndarray, rel_vel: np.ndarray, valid: np.ndarray,
           radius_m: float | np.ndarray, lookahead_s: float, *, zone: Zone = "sphere",
           half_height_m: float | np.ndarray | None = None) -> Conflicts:
    """State-based detection on relative states ``rel_pos, rel_vel (..., M, 3)``
    (intruder minus own), ``valid (..., M)`` bool (a real pair); ``radius_m`` R and
    ``half_height_m`` H (cylinder only; default R) broadcast against ``(..., M)``.

    Returns per-pair :class:`Conflicts` (see the module docstring for the equations)."""
    if zone not in ZONES:
        raise ValueError(f"zone = {zone!r}; allowed: {', '.join(ZONES)}")
    if not lookahead_s > 0:
        raise ValueError(f"lookahead_s = {lookahead_s} must be > 0")
    r = np.asarray(rel_pos, dtype=float)
    v = np.asarray(rel_vel, dtype=float)
    valid = np.asarray(valid, dtype=bool)
    big_r = np.broadcast_to(np.asarray(radius_m, dtype=float), valid.shape)
    nd = 3 if zone == "sphere" else 2  # the horizontal test of the cylinder is 2-D
    rh, vh = r[..., :nd], v[..., :nd]
    v2 = np.maximum((vh * vh).sum(-1), _V2_FLOOR)
    d2 = (rh * rh).sum(-1)
    tcpa = -(rh * vh).sum(-1) / v2
    dcpa2 = np.abs(d2 - tcpa * tcpa * v2)  # |r + v tcpa|^2 by Pythagoras (non-negative)
    inside, t_in, t_out = _zone_times(tcpa, dcpa2, v2, big_r)
    dist = np.sqrt(d2)
    los = dist < big_r
    if zone == "cylinder":
        h = big_r if half_height_m is None else np.broadcast_to(
            np.asarray(half_height_m, dtype=float), valid.shape)
        dz = r[..., 2]
        vz = v[..., 2]
        level = np.abs(vz) < _VZ_FLOOR
        vz = np.where(level, _VZ_FLOOR, vz)
        # times of crossing the slab |dz + vz t| < H (BlueSky: tcrosshi / tcrosslo); a level
        # pair is inside the slab for all time or never (BlueSky's +1e-6 floor makes the
        # boundary |dz| = H one-sided; here it is symmetric in the pair)
        t_hi, t_lo = (-dz + h) / vz, (-dz - h) / vz
        in_slab = np.abs(dz) < h
        t_in_v = np.where(level, np.where(in_slab, -1e9, 1e9), np.minimum(t_hi, t_lo))
        t_out_v = np.where(level, np.where(in_slab, 1e9, -1e9), np.maximum(t_hi, t_lo))
        t_in = np.maximum(t_in, t_in_v)
        t_out = np.minimum(t_out, t_out_v)
        los = los & (np.abs(dz) < h)
    conflict = valid & inside & (t_in <= t_out) & (t_out > 0.0) & (t_in < lookahead_s)
    return Conflicts(tcpa=tcpa, dcpa=np.sqrt(dcpa2), t_in=t_in, t_out=t_out, dist=dist,
                     conflict=conflict, los=los & valid)


def observed_pairs(obs: np.ndarray, active: np.ndarray, k: int
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rel_pos, rel_vel, valid)`` of the K observed neighbours, ``(B, N, K, 3)`` and
    ``(B, N, K)``, from the raw observation of model §7 (own velocity at 3:6, then K blocks of
    (dx, dy, dz, vx, vy, vz, tau)). The neighbour's reported delay tau is undone by linear
    extrapolation (``r + v_j tau``, eq:delayed_observation), as the geometric resolver does;
    an all-zero block is an empty slot (model §7)."""
    o = np.asarray(obs, dtype=float)
    b, n = o.shape[:2]
    nb = o[..., 7:7 + 7 * k].reshape(b, n, k, 7)
    valid = np.any(nb[..., :6] != 0.0, axis=-1) & np.asarray(active, dtype=bool)[..., None]
    v_j = nb[..., 3:6]
    rel_pos = nb[..., 0:3] + v_j * nb[..., 6:7]
    rel_vel = v_j - o[..., None, 3:6]
    return rel_pos, rel_vel, valid


def true_pairs(pos: np.ndarray, vel: np.ndarray, active: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rel_pos, rel_vel, valid)`` of every pair of the true state, ``(B, N, N, 3)`` and
    ``(B, N, N)`` (``[b, i, j]``: j relative to i; the diagonal and inactive slots invalid)."""
    p = np.asarray(pos, dtype=float)
    v = np.asarray(vel, dtype=float)
    a = np.asarray(active, dtype=bool)
    n = p.shape[-2]
    valid = a[..., :, None] & a[..., None, :] & ~np.eye(n, dtype=bool)
    return p[..., None, :, :] - p[..., :, None, :], v[..., None, :, :] - v[..., :, None, :], valid
