"""Modified Voltage Potential resolution (issue 29), as BlueSky's ``mvp.py`` computes it.

Hoekstra, van Gent and Ruigrok (2002); the equations follow BlueSky's implementation
(``bluesky/traffic/asas/mvp.py``, ``resolution.py``), written here vectorised from its
equations (no code of it is used) and checked against it in ``tests/test_bluesky_check.py``.

Per conflict pair (:func:`mvp_pair`), with the zone enlarged by the margin factors
``R_m = R f_h``, ``H_m = H f_v``, the horizontal tcpa of the pair and its predicted CPA
``d = r + v tcpa`` (r, v: intruder minus own):

- horizontal: the displacement of the CPA to the zone edge, ``dv_h = (R_m - |d_h|) d_h /
  (|tcpa| |d_h|)``; where the intruder is still outside the zone (``R_m < |r_h|`` and ``|d_h| <
  |r_h|``) the intrusion is enlarged to ``R_m / cos(asin(R_m/|r_h|) - asin(|d_h|/|r_h|)) -
  |d_h|``, so that the resolved track is tangent to the zone rather than grazing it; a head-on
  miss (``|d_h| <= 10 m``) is replaced by 10 m perpendicular to ``r_h``;
- vertical: ``dv_z = (i_V / t_V) (-sign v_z)`` with ``i_V = H_m`` and ``t_V = |r_z / v_z|``
  (level pairs: ``i_V = H_m - |r_z|``, ``t_V = t_in``; ``t_V`` beyond the lookahead: ``t_V =
  t_in``, ``i_V = H_m``);
- the own aircraft's change is minus the sum over its conflicts, the vertical term halved
  (both aircraft of a pair resolve: BlueSky's cooperative default).

Departures from BlueSky, for a finite answer on every input (D94): ``|tcpa|`` and ``|t_V|`` are
floored at ``t_min_s`` (one time step; BlueSky divides by them unguarded).
"""

from __future__ import annotations

import numpy as np

from aamrepro.config import EnvConfig
from aamrepro.evaluation.detection import ZONES, Conflicts, Zone, detect, observed_pairs
from aamrepro.evaluation.resolvers import GeometricResolver
from aamrepro.sim.actions import MAINTAIN
from aamrepro.sim.corridor import LANE_DIRECTION, Corridor

__all__ = ["mvp_pair", "mvp_velocity_change", "lane_velocity", "MVPResolver", "TUNED", "tuned_mvp",
           "untuned_mvp"]

#: BlueSky's head-on exception: a horizontal miss at most this (m) is set to it, perpendicular
_HEAD_ON_M = 10.0


def _floor_abs(x: np.ndarray, floor: float) -> np.ndarray:
    """``x`` with ``|x| >= floor``, the sign kept (0 -> +floor)."""
    return np.where(np.abs(x) < floor, np.where(x < 0, -floor, floor), x)


def _horizontal(r: np.ndarray, v: np.ndarray, tcpa: np.ndarray, rpz_m: np.ndarray,
                t_min_s: float) -> np.ndarray:
    """The horizontal MVP term (..., M, 2) along the predicted horizontal CPA."""
    dist = np.sqrt((r[..., :2] ** 2).sum(-1))
    dcpa = r[..., :2] + v[..., :2] * tcpa[..., None]
    dabs = np.sqrt((dcpa ** 2).sum(-1))
    intrusion = rpz_m - dabs
    head_on = dabs <= _HEAD_ON_M
    safe_dist = np.where(dist > 0, dist, 1.0)
    perp = np.stack([r[..., 1], -r[..., 0]], -1) / safe_dist[..., None] * _HEAD_ON_M
    dcpa = np.where(head_on[..., None], perp, dcpa)
    dabs = np.where(head_on, _HEAD_ON_M, dabs)
    # outside the zone: aim at the tangent of the (enlarged) zone, not at its edge (erratum)
    outside = (rpz_m < dist) & (dabs < dist)
    with np.errstate(invalid="ignore", divide="ignore"):
        err = np.cos(np.arcsin(np.clip(rpz_m / safe_dist, -1, 1))
                     - np.arcsin(np.clip(dabs / safe_dist, -1, 1)))
        grazing = rpz_m / np.where(outside, err, 1.0) - dabs
    intrusion = np.where(outside, grazing, intrusion)
    t = np.maximum(np.abs(tcpa), t_min_s)
    return (intrusion / (t * dabs))[..., None] * dcpa


def mvp_pair(rel_pos: np.ndarray, rel_vel: np.ndarray, c: Conflicts, radius_m: float | np.ndarray,
             half_height_m: float | np.ndarray, lookahead_s: float, *, margin_h: float = 1.05,
             margin_v: float = 1.05, t_min_s: float = 1.0) -> np.ndarray:
    """BlueSky's per-pair MVP vector ``dv_mvp (..., M, 3)`` (pointing to the intruder's side
    of the CPA; the own aircraft moves against it), for every pair whether in conflict or not
    (mask with ``c.conflict``). ``c`` supplies t_in (BlueSky's tLOS); the horizontal tcpa is
    recomputed from the relative state (the cylinder's, whichever zone detected)."""
    r = np.asarray(rel_pos, dtype=float)
    v = np.asarray(rel_vel, dtype=float)
    shape = r.shape[:-1]
    rpz_m = np.broadcast_to(np.asarray(radius_m, dtype=float), shape) * margin_h
    hpz_m = np.broadcast_to(np.asarray(half_height_m, dtype=float), shape) * margin_v
    v2h = np.maximum((v[..., :2] ** 2).sum(-1), 1e-6)
    tcpa = -(r[..., :2] * v[..., :2]).sum(-1) / v2h
    dvh = _horizontal(r, v, tcpa, rpz_m, t_min_s)
    vz, dz = v[..., 2], r[..., 2]
    moving = np.abs(vz) > 0.0
    t_los = c.t_in
    with np.errstate(divide="ignore", invalid="ignore"):
        t_v = np.where(moving, np.abs(dz / np.where(moving, vz, 1.0)), t_los)
    i_v = np.where(moving, hpz_m, hpz_m - np.abs(dz))
    late = t_v > lookahead_s  # too slow to solve vertically within the lookahead: within t_in
    t_v = _floor_abs(np.where(late, t_los, t_v), t_min_s)
    i_v = np.where(late, hpz_m, i_v)
    dvz = np.where(moving, (i_v / t_v) * -np.sign(vz), i_v / t_v)
    return np.concatenate([dvh, dvz[..., None]], axis=-1)


def mvp_velocity_change(dv_pair: np.ndarray, conflict: np.ndarray) -> np.ndarray:
    """The own aircraft's velocity change ``(..., 3)``: minus the sum of its conflicts' MVP
    vectors, the vertical term halved (cooperative resolution, BlueSky without priority)."""
    dv = np.where(np.asarray(conflict, dtype=bool)[..., None], dv_pair, 0.0)
    dv = dv * np.array([1.0, 1.0, 0.5])
    return -dv.sum(axis=-2)


def lane_velocity(obs: np.ndarray, kind: np.ndarray, corridor: Corridor, v0: np.ndarray,
                  recovery_time_s: float) -> np.ndarray:
    """The recovery velocity ``(B, N, 3)``: the nominal speed V0 of the type along the corridor
    axis in the own direction of travel, plus a lateral and a vertical term that bring the
    aircraft back to the nearest lane centreline of its direction and to its layer's centre in
    ``recovery_time_s`` (each capped at V0 / 2) once it is outside the lane's width or height
    (within them: V0 along the axis alone), from the observed own position and velocity and the
    static corridor map only."""
    o = np.asarray(obs, dtype=float)
    kind = np.asarray(kind, dtype=np.intp)
    c = corridor.corridor_coords(o[..., 0:3], kind)
    axis_d = np.zeros(3)
    axis_d[:2] = corridor.axis_d[:2]
    axis_s = np.zeros(3)
    axis_s[:2] = corridor.axis_s[:2]
    sign = np.where(o[..., 3:6] @ axis_d >= 0, 1, -1)
    offsets = corridor.lane_offsets  # (4,)
    same_dir = LANE_DIRECTION[None, None, :] == sign[..., None]
    gap = np.where(same_dir, offsets - c[..., 1:2], np.inf)
    lateral = np.take_along_axis(gap, np.argmin(np.abs(gap), axis=-1)[..., None], -1)[..., 0]
    vk = v0[kind]
    # inside the lane (|w| <= W/2, |h| <= H/2) no correction: the observed position is noisy
    # (model §5), and a correction there would only make the resolver weave
    lateral = np.where(np.abs(lateral) > corridor.lane_width / 2, lateral, 0.0)
    vertical = np.where(np.abs(c[..., 2]) > corridor.lane_height / 2, -c[..., 2], 0.0)
    lat = np.clip(lateral / recovery_time_s, -vk / 2, vk / 2)
    vert = np.clip(vertical / recovery_time_s, -vk / 2, vk / 2)
    return ((sign * vk)[..., None] * axis_d + lat[..., None] * axis_s
            + vert[..., None] * np.array([0.0, 0.0, 1.0]))


class MVPResolver(GeometricResolver):
    """MVP on the degraded observation, mapped onto the 14 actions (issue 29; D93, D94).

    Each step, per agent: detection (:func:`aamrepro.evaluation.detection.detect`, the
    ``zone``, the lookahead) on the K observed neighbours; in conflict, the target velocity is
    ``v + dv`` (:func:`mvp_pair`, :func:`mvp_velocity_change`; ``mode="both"``, the default,
    adds the vertical term, BlueSky's ``RMETHH OFF``; ``"horizontal"`` keeps the own vertical
    speed, BlueSky's own default). Defaults for this world (D93): the paper's sphere as the
    zone (what LOS counts, model §9) and the vertical term, because most losses of separation
    under maintain are between the two layers, 300 m apart against D_min up to 350 m, which a
    horizontal manoeuvre alone resolves poorly; the action is
    the candidate (maintain, turns, vertical pulse, speed changes; never a landing) whose
    post-action velocity is nearest the target (:meth:`candidate_velocities`).

    The latch (BlueSky's ``resumenav``): an agent that resolved keeps its velocity (maintain)
    after the conflict list clears while any observed neighbour is before its CPA (``r.v < 0``)
    with a horizontal miss below ``hold_factor`` R_m, or inside R horizontally, or flying within
    30 deg of the own track inside R_m (a "bouncing" pair). The observation carries no
    identities, so "the resolved pair" of BlueSky is any neighbour meeting that test (D93). Once
    released it recovers to the lane centreline and layer (:func:`lane_velocity`) instead of
    BlueSky's route. The latch is per-agent state across steps: :meth:`reset` clears it, and
    :func:`aamrepro.evaluation.scenario.run_scenario` calls it before each episode batch.
    """

    name = "mvp"

    def __init__(self, env: EnvConfig | None = None, lookahead_s: float = 20.0,
                 margin: float = 1.05, margin_v: float = 1.05, zone: Zone = "sphere",
                 half_height_m: float | None = None, threshold_m: float | None = None,
                 mode: str = "both", latch: bool = True, recover: bool = True,
                 hold_factor: float = 2.0, recovery_time_s: float = 10.0,
                 name: str = "mvp") -> None:
        super().__init__(env, lookahead_s=lookahead_s, threshold_m=threshold_m, recover=recover)
        if zone not in ZONES:
            raise ValueError(f"zone = {zone!r}; allowed: {', '.join(ZONES)}")
        if mode not in ("horizontal", "both"):
            raise ValueError(f"mode = {mode!r}; allowed: horizontal, both")
        for key, val in (("margin", margin), ("margin_v", margin_v),
                         ("hold_factor", hold_factor), ("recovery_time_s", recovery_time_s)):
            if not val > 0:
                raise ValueError(f"{key} = {val} must be > 0")
        self.margin, self.margin_v = float(margin), float(margin_v)
        self.zone: Zone = zone
        self.half_height_m = half_height_m
        self.mode, self.latch, self.hold_factor = mode, bool(latch), float(hold_factor)
        self.recovery_time_s = float(recovery_time_s)
        self.name = name
        self.corridor = Corridor.from_config(self.env)
        self._latched: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the latch (a new episode batch begins)."""
        self._latched = None

    def detect(self, obs: np.ndarray, active: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, Conflicts, np.ndarray, np.ndarray]:
        """``(rel_pos, rel_vel, conflicts, R, H)`` on the K observed neighbours."""
        rel_pos, rel_vel, valid = observed_pairs(obs, active, self.k)
        big_r = np.broadcast_to(self.thresholds(obs), valid.shape)
        big_h = big_r if self.half_height_m is None else np.full(valid.shape, self.half_height_m)
        c = detect(rel_pos, rel_vel, valid, big_r, self.lookahead_s, zone=self.zone,
                   half_height_m=big_h)
        return rel_pos, rel_vel, c, big_r, big_h

    def resolution(self, obs: np.ndarray, active: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
        """``(dv (B, N, 3), in_conflict (B, N))`` (no latch: a pure function, the shield's
        detector)."""
        rel_pos, rel_vel, c, big_r, big_h = self.detect(obs, np.asarray(active, dtype=bool))
        dvp = mvp_pair(rel_pos, rel_vel, c, big_r, big_h, self.lookahead_s, margin_h=self.margin,
                       margin_v=self.margin_v, t_min_s=self.t_min_s)
        dv = mvp_velocity_change(dvp, c.conflict)
        if self.mode == "horizontal":
            dv[..., 2] = 0.0
        return dv, c.in_conflict

    def _hold(self, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """(B, N) bool: some observed neighbour keeps the latch (see the class docstring)."""
        rel_pos, rel_vel, c, big_r, _ = self.detect(obs, active)
        valid = np.any(rel_pos != 0, -1) & active[..., None]
        rh, vh = rel_pos[..., :2], rel_vel[..., :2]
        before_cpa = (rh * vh).sum(-1) < 0.0
        v2 = np.maximum((vh * vh).sum(-1), 1e-6)
        t = -(rh * vh).sum(-1) / v2
        miss = np.sqrt(((rh + vh * t[..., None]) ** 2).sum(-1))
        hdist = np.sqrt((rh * rh).sum(-1))
        r_m = big_r * self.margin
        v_own = np.asarray(obs, dtype=float)[..., None, 3:5]
        v_int = v_own + vh
        cosang = (v_own * v_int).sum(-1) / np.maximum(
            np.linalg.norm(v_own, axis=-1) * np.linalg.norm(v_int, axis=-1), 1e-12)
        bouncing = (cosang > np.cos(np.radians(30.0))) & (hdist < r_m)
        keep = (before_cpa & (miss < self.hold_factor * r_m)) | (hdist < big_r) | bouncing
        return (keep & valid).any(-1)

    def act(self, obs: np.ndarray, kind: np.ndarray, active: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
        kind = np.asarray(kind, dtype=np.intp)
        active = np.asarray(active, dtype=bool)
        o = np.asarray(obs, dtype=float)
        v_own = o[..., 3:6]
        dv, conflict = self.resolution(o, active)
        if self._latched is None or self._latched.shape != active.shape:
            self._latched = np.zeros(active.shape, dtype=bool)
        hold = np.zeros_like(conflict)
        if self.latch:
            hold = self._latched & ~conflict & self._hold(o, active)
            self._latched = (conflict | hold) & active
        if self.recover:
            free = lane_velocity(o, kind, self.corridor, self.kp.v0, self.recovery_time_s)
        else:
            free = v_own
        target = np.where(conflict[..., None], v_own + dv, free)
        v_after = self.candidate_velocities(v_own, kind)
        err = ((v_after - target[:, :, None, :]) ** 2).sum(-1)
        best = self.candidates[np.argmin(err, axis=-1)]  # ties -> the first: maintain
        best = np.where(hold | (~conflict & ~np.bool_(self.recover)), MAINTAIN, best)
        return np.where(active, best, MAINTAIN).astype(np.intp)


#: The lookahead and zone margin chosen by ``scripts/tune_mvp.py`` on training traffic
#: (docs/mvp_tuning.csv, D95); MVPResolver's own defaults are the untuned variant.
TUNED: dict[str, float] = {"lookahead_s": 45.0, "margin": 1.2}


def tuned_mvp(env: EnvConfig | None = None, **kwargs: object) -> MVPResolver:
    """The registry's ``mvp``: :class:`MVPResolver` with the :data:`TUNED` values (kwargs win)."""
    return MVPResolver(env, **{**TUNED, **kwargs})  # type: ignore[arg-type]


def untuned_mvp(env: EnvConfig | None = None, **kwargs: object) -> MVPResolver:
    """The registry's ``mvp_untuned``: :class:`MVPResolver` with its own defaults (20 s
    lookahead, BlueSky's margin 1.05), named ``mvp_untuned``."""
    return MVPResolver(env, **{"name": "mvp_untuned", **kwargs})  # type: ignore[arg-type]
