"""Velocity obstacles over the discrete candidates (issue 29; BlueSky's SSD family as the
reference: Balasooriyan 2017, the state-based "solution space diagram").

A candidate action is conflict-free when, with the own velocity replaced by the candidate's
post-action velocity (the simulator's action formulas,
:meth:`aamrepro.evaluation.resolvers.GeometricResolver.candidate_velocities`), the detector
(:func:`aamrepro.evaluation.detection.detect`) finds no conflict with any observed neighbour
within the lookahead: its velocity lies outside every neighbour's velocity obstacle truncated
at the lookahead. Among the conflict-free candidates the one nearest the lane velocity
(:func:`aamrepro.evaluation.mvp.lane_velocity`; SSD's "optimal": nearest the desired velocity)
is chosen; when every candidate conflicts, the one with the widest predicted miss (the largest
smallest dcpa over its conflicts: least intrusion; ties: nearest the lane velocity). Landings
are never candidates.
"""

from __future__ import annotations

import numpy as np

from aamrepro.config import EnvConfig
from aamrepro.evaluation.detection import ZONES, Zone, detect, observed_pairs
from aamrepro.evaluation.mvp import lane_velocity
from aamrepro.evaluation.resolvers import GeometricResolver
from aamrepro.sim.actions import MAINTAIN
from aamrepro.sim.corridor import Corridor

__all__ = ["VelocityObstacleResolver"]


class VelocityObstacleResolver(GeometricResolver):
    """The conflict-free candidate action nearest the lane velocity (module docstring)."""

    name = "vo"

    def __init__(self, env: EnvConfig | None = None, lookahead_s: float = 20.0,
                 margin: float = 1.05, zone: Zone = "sphere",
                 half_height_m: float | None = None, threshold_m: float | None = None,
                 recovery_time_s: float = 10.0, name: str = "vo") -> None:
        super().__init__(env, lookahead_s=lookahead_s, threshold_m=threshold_m, recover=True)
        if zone not in ZONES:
            raise ValueError(f"zone = {zone!r}; allowed: {', '.join(ZONES)}")
        if not margin > 0 or not recovery_time_s > 0:
            raise ValueError(f"margin = {margin}, recovery_time_s = {recovery_time_s}: "
                             "both must be > 0")
        self.margin, self.zone, self.half_height_m = float(margin), zone, half_height_m
        self.recovery_time_s = float(recovery_time_s)
        self.name = name
        self.corridor = Corridor.from_config(self.env)

    def candidate_conflicts(self, obs: np.ndarray, kind: np.ndarray, active: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(v_after (B, N, C, 3), conflicted (B, N, C), smallest miss distance of its
        conflicts (B, N, C); inf without conflict)``."""
        o = np.asarray(obs, dtype=float)
        rel_pos, rel_vel, valid = observed_pairs(o, active, self.k)
        v_own = o[..., 3:6]
        v_after = self.candidate_velocities(v_own, kind)  # (B, N, C, 3)
        v_int = rel_vel + v_own[..., None, :]  # (B, N, K, 3)
        rv = v_int[..., None, :, :] - v_after[..., :, None, :]  # (B, N, C, K, 3)
        big_r = np.broadcast_to(self.thresholds(o), valid.shape)[..., None, :] * self.margin
        big_h = big_r if self.half_height_m is None else self.half_height_m * self.margin
        c = detect(rel_pos[..., None, :, :], rv, valid[..., None, :], big_r, self.lookahead_s,
                   zone=self.zone, half_height_m=big_h)
        miss = np.where(c.conflict, c.dcpa, np.inf).min(-1)
        return v_after, c.conflict.any(-1), miss

    def resolution(self, obs: np.ndarray, active: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
        """``(zeros (B, N, 3), in_conflict (B, N))``: the detector on the current velocity (the
        shield's interface; the VO has no velocity change of its own)."""
        rel_pos, rel_vel, valid = observed_pairs(obs, active, self.k)
        big_r = np.broadcast_to(self.thresholds(obs), valid.shape) * self.margin
        c = detect(rel_pos, rel_vel, valid, big_r, self.lookahead_s, zone=self.zone,
                   half_height_m=None if self.half_height_m is None
                   else self.half_height_m * self.margin)
        return np.zeros(np.shape(obs)[:2] + (3,)), c.in_conflict

    def act(self, obs: np.ndarray, kind: np.ndarray, active: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
        kind = np.asarray(kind, dtype=np.intp)
        active = np.asarray(active, dtype=bool)
        v_after, conflicted, miss = self.candidate_conflicts(obs, kind, active)
        want = lane_velocity(obs, kind, self.corridor, self.kp.v0, self.recovery_time_s)
        err = ((v_after - want[..., None, :]) ** 2).sum(-1)
        free = ~conflicted
        # conflict-free first (nearest the lane velocity), else the widest predicted miss
        score = np.where(free, err, np.inf)
        pick_free = np.argmin(score, axis=-1)
        widest = miss.max(-1, keepdims=True)
        pick_wide = np.argmin(np.where(miss >= widest - 1e-9, err, np.inf), axis=-1)
        pick = np.where(free.any(-1), pick_free, pick_wide)
        return np.where(active, self.candidates[pick], MAINTAIN).astype(np.intp)
