"""The reward (paper eq:expanded_reward; model §10).

R = w_a alpha + r_in I_lane + r_out (1 - I_lane) - c_L L_i - c_C C_i with alpha = v_hat . d_i
(eq:destination_alignment), v_hat the true unit velocity (eq:unit_velocity) and d_i the direction
of the assigned lane. Defaults: 1.5, 0.2, -1.0, 10, 30.

``maneuver_cost`` (model §19 X7, docs/deviations.md D57; 0 in the paper) subtracts a fixed cost on
every step on which the agent chose a non-maintain action: the paper's agents are trained to
"reduce unnecessary maneuvers", but eq:expanded_reward holds no such term, so without it a speed
change is worth exactly what maintain is worth.

``progress`` (model §19 X7, docs/deviations.md D80; off in the paper) makes the alignment term pay
progress instead of direction: alpha = (v . d) / max(|v|, V0), V0 the aircraft type's nominal
speed. At or above V0 it is the paper's v_hat . d; below V0 it falls in proportion to the
speed, so an aircraft that slows down to stay in the corridor pays for it. |alpha| <= 1 at any
speed, so the 1.7 step bound holds.
"""

from __future__ import annotations

import functools

import numpy as np

from aamrepro.config import RewardConfig

__all__ = ["alignment", "reward", "max_step_reward"]


def alignment(vel: np.ndarray, lane_dir: np.ndarray, v0: np.ndarray | float | None = None
              ) -> np.ndarray:
    """eq:destination_alignment: alpha = (v / |v|) . d (0 for a zero velocity); with the nominal
    speed ``v0`` (``reward.progress``, D80) alpha = (v . d) / max(|v|, v0)."""
    x, y, z = vel[..., 0], vel[..., 1], vel[..., 2]
    speed = np.sqrt(x * x + y * y + z * z)
    if v0 is not None:
        speed = np.maximum(speed, v0)
    dot = x * lane_dir[..., 0] + y * lane_dir[..., 1] + z * lane_dir[..., 2]
    return np.divide(dot, speed, out=np.zeros_like(dot), where=speed > 0)


@functools.lru_cache(maxsize=64)
def _weights(rc: RewardConfig) -> tuple[np.ndarray, ...]:
    """The weights as 0-d arrays (numpy binds them faster than Python floats)."""
    return tuple(np.array(float(w)) for w in (rc.w_alignment, rc.in_lane, rc.out_of_lane,
                                                rc.los_penalty, rc.collision_penalty))


def reward(alpha: np.ndarray, in_lane: np.ndarray, los_count: np.ndarray,
           collision_count: np.ndarray, rc: RewardConfig,
           maneuvered: np.ndarray | bool | None = None) -> np.ndarray:
    """eq:expanded_reward, term by term (eq:lateral_reward, eq:lane_reward, eq:safety_penalties),
    less ``rc.maneuver_cost`` where ``maneuvered`` (the action was not maintain; D57). With
    ``maneuver_cost = 0`` (the paper) ``maneuvered`` is ignored and nothing is subtracted."""
    w_a, r_in, r_out, c_los, c_col = _weights(rc)
    lane = np.where(in_lane, r_in, r_out)
    r = w_a * alpha + lane - c_los * los_count - c_col * collision_count
    if rc.maneuver_cost and maneuvered is not None:
        r = r - rc.maneuver_cost * np.asarray(maneuvered, dtype=bool)
    return r


def max_step_reward(rc: RewardConfig) -> float:
    """The per-agent, per-step upper bound: perfectly aligned, in lane, no LOS (model X3: 1.7)."""
    return rc.w_alignment + max(rc.in_lane, rc.out_of_lane)
