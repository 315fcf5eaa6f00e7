"""Aircraft dynamics: action effects on velocity, process noise and drag.

Paper §Aircraft Dynamic Model and §Uncertainty Modeling; model §4-5. Everything is vectorised
over arbitrary leading axes (B episodes x N aircraft); per-type constants are gathered from
small arrays indexed by the type index (0 = UAV, 1 = eVTOL).
"""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from aamrepro.config import EnvConfig, ProcessNoiseConfig
from aamrepro.sim import draws
from aamrepro.sim.actions import TURN_LEFT, TURN_RIGHT, VERTICAL

__all__ = [
    "KinematicParams",
    "turn_rate",
    "turn",
    "heading_and_gamma",
    "vertical_maneuver",
    "vertical_maneuver_t",
    "change_speed",
    "clip_speed",
    "norm_t",
    "ActionGroups",
    "apply_actions",
    "apply_actions_t",
    "level_off",
    "level_off_t",
    "process_update",
    "process_update_t",
    "process_normals",
]


@dataclass(frozen=True)
class KinematicParams:
    """Per-type kinematic constants as arrays indexed by type (0 = UAV, 1 = eVTOL)."""

    v0: np.ndarray  # nominal speed (m/s), eq:nominal_speed
    tan_bank: np.ndarray  # tan(phi), eq:bank_angle_type
    gamma_max: np.ndarray  # rad, eq:gamma_type
    gamma_step: np.ndarray  # signed rad, eq:updated_gamma
    v_min: np.ndarray  # speed bounds (m/s), model §4 [A]
    v_max: np.ndarray
    speed_factor: np.ndarray  # (14,) 1 + alpha_a, 1 for non-speed actions, eq:speed_control_rates
    g: np.ndarray  # gravitational acceleration (m/s^2) of each type's airframe, eq:speed_turn_rate
    dt: float

    def gather(self, kind: np.ndarray) -> KinematicParams:
        """The same constants gathered per aircraft (arrays of ``kind``'s shape, then indexed by
        position instead of type); :func:`apply_actions` accepts either form."""
        k = np.asarray(kind, dtype=np.intp)
        return KinematicParams(v0=self.v0[k], tan_bank=self.tan_bank[k],
                               gamma_max=self.gamma_max[k], gamma_step=self.gamma_step[k],
                               v_min=self.v_min[k], v_max=self.v_max[k],
                               speed_factor=self.speed_factor, g=self.g[k], dt=self.dt)

    @classmethod
    def from_config(cls, cfg: EnvConfig) -> KinematicParams:
        afs = (cfg.uav, cfg.evtol)
        v0 = np.array([a.nominal_speed_mps for a in afs])
        factor = np.ones(14)
        factor[6:14] = 1.0 + np.asarray(cfg.dynamics.speed_rates)
        return cls(
            v0=v0,
            tan_bank=np.tan(np.radians([a.bank_angle_deg for a in afs])),
            gamma_max=np.radians([a.gamma_max_deg for a in afs]),
            gamma_step=np.radians([a.gamma_step_deg for a in afs]),
            v_min=cfg.dynamics.speed_min_factor * v0,
            v_max=cfg.dynamics.speed_max_factor * v0,
            speed_factor=factor,
            g=np.array([a.gravity for a in afs]),
            dt=cfg.dynamics.dt_s,
        )


def _norm(v: np.ndarray) -> np.ndarray:
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.sqrt(x * x + y * y + z * z)


def turn_rate(speed: np.ndarray, tan_bank: np.ndarray, g: float | np.ndarray) -> np.ndarray:
    """eq:speed_turn_rate: omega = g tan(phi) / V (rad/s)."""
    return g * tan_bank / speed


def turn(vel: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """eq:turn_velocity: v^a = R(theta) v, a rotation about the vertical axis (theta > 0 left)."""
    c, s = np.cos(theta), np.sin(theta)
    out = vel.copy()
    out[..., 0] = c * vel[..., 0] - s * vel[..., 1]
    out[..., 1] = s * vel[..., 0] + c * vel[..., 1]
    return out


def heading_and_gamma(vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """eq:heading_flight_path_angles with atan2 for the heading (model §4)."""
    psi = np.arctan2(vel[..., 1], vel[..., 0])
    gamma = np.arctan2(vel[..., 2], np.hypot(vel[..., 0], vel[..., 1]))
    return psi, gamma


def vertical_maneuver_t(vel_t: np.ndarray, gamma_step: np.ndarray,
                        gamma_max: np.ndarray) -> np.ndarray:
    """:func:`vertical_maneuver` on component-major velocities (3, ...); returns (3, ...)."""
    x, y, z = vel_t[0], vel_t[1], vel_t[2]
    speed = norm_t(vel_t)
    psi = np.arctan2(y, x)
    gamma = np.arctan2(z, np.hypot(x, y))
    g_new = gamma + gamma_step
    np.minimum(np.maximum(g_new, -gamma_max, out=g_new), gamma_max, out=g_new)  # np.clip
    out = np.empty(vel_t.shape, dtype=np.result_type(vel_t, float))
    cg = np.cos(g_new)
    np.multiply(cg, np.cos(psi), out=out[0])
    np.multiply(cg, np.sin(psi), out=out[1])
    np.sin(g_new, out=out[2])
    out *= speed
    return out


def vertical_maneuver(vel: np.ndarray, gamma_step: np.ndarray,
                      gamma_max: np.ndarray) -> np.ndarray:
    """eq:updated_gamma and eq:vertical_maneuver_velocity: gamma <- clip(gamma + delta), speed and
    heading kept (gamma and the heading psi from eq:heading_flight_path_angles)."""
    vel = np.asarray(vel, dtype=float)
    shape = np.broadcast_shapes(vel.shape[:-1], np.shape(gamma_step), np.shape(gamma_max))
    m = math.prod(shape)
    vt = np.broadcast_to(vel, (*shape, 3)).reshape(m, 3).T
    gs, gm = (np.broadcast_to(np.asarray(x, dtype=float), shape).reshape(m)
              for x in (gamma_step, gamma_max))
    return np.ascontiguousarray(vertical_maneuver_t(vt, gs, gm).T).reshape(*shape, 3)


def change_speed(vel: np.ndarray, factor: np.ndarray) -> np.ndarray:
    """eq:speed_control_action, eq:speed_control_velocity: V^a = V (1 + alpha), direction kept."""
    return vel * factor[..., None]


def clip_speed(vel: np.ndarray, v_min: np.ndarray, v_max: np.ndarray) -> np.ndarray:
    """Keep the speed within [v_min, v_max] of the type, direction kept (model §4 [A])."""
    speed = _norm(vel)
    target = np.clip(speed, v_min, v_max)
    scale = np.divide(target, speed, out=np.ones_like(speed), where=speed > 0)
    return vel * scale[..., None]


def norm_t(v: np.ndarray) -> np.ndarray:
    """|v| of component-major vectors (3, ...): sqrt((x x + y y) + z z), the operation order of
    :func:`_norm` (a reduction over the leading axis adds its rows in order)."""
    s = np.add.reduce(v * v, axis=0)
    if not isinstance(s, np.ndarray):  # a single vector
        return np.sqrt(s)
    return np.sqrt(s, out=s)


_ZERO = np.array(0.0)
_ONE = np.array(1.0)


class ActionGroups(NamedTuple):
    """Aircraft grouped by action, so that each action's formula runs on its own members only.

    ``members(a0, a1)`` are the flat indices of the aircraft whose action is in ``a0 .. a1 - 1``,
    in increasing action order (a stable argsort of the actions); ``counts[a]`` how many took
    action ``a``.
    """

    counts: tuple[int, ...]
    start: tuple[int, ...]
    order: np.ndarray | None  # None when nobody needs a per-action formula (all maintain)

    @classmethod
    def of(cls, actions: np.ndarray) -> ActionGroups:
        """Group flat (M,) integer actions in 0..13."""
        counts = np.bincount(actions, minlength=14).tolist()
        start = [0, *itertools.accumulate(counts)]
        order = None
        if counts[0] != actions.size:  # a stable radix sort on bytes
            order = np.argsort(actions.astype(np.uint8), kind="stable")
        return cls(tuple(counts), tuple(start), order)

    def count(self, a0: int, a1: int) -> int:
        return self.start[a1] - self.start[a0]

    def members(self, a0: int, a1: int) -> np.ndarray:
        if self.order is None:
            return _NO_MEMBERS
        return self.order[self.start[a0]:self.start[a1]]


_NO_MEMBERS = np.zeros(0, dtype=np.intp)
_NO_MEMBERS.setflags(write=False)


def level_off_t(vel_t: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """The vertical maneuver as a pulse (model §4, world v2 [A]): every aircraft whose action is
    not the vertical maneuver has the flight-path angle of its command set back to 0, speed V and
    heading psi kept (v rebuilt from (V, psi, 0) as in eq:vertical_maneuver_velocity), so it
    levels off at its new altitude; consecutive vertical actions keep accumulating gamma
    (eq:updated_gamma). Component-major (3, M) velocities, flat (M,) actions; returns
    ``vel_t`` itself when nobody needs levelling (the common case), else a new array.
    """
    climbing = vel_t[2] != _ZERO
    climbing &= actions != VERTICAL
    if not climbing.any():
        return vel_t
    idx = np.flatnonzero(climbing)
    v = vel_t[:, idx]
    horiz = np.hypot(v[0], v[1])
    # |v| / |v_h| = 1 / cos(gamma); gamma is bounded by gamma_max < 90 deg, so |v_h| > 0
    f = np.divide(norm_t(v), horiz, out=np.zeros_like(horiz), where=horiz > _ZERO)
    out = vel_t.copy()
    out[0, idx] = v[0] * f
    out[1, idx] = v[1] * f
    out[2, idx] = 0.0
    return out


def level_off(vel: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """:func:`level_off_t` on (..., 3) velocities with actions of the leading shape."""
    vel = np.asarray(vel, dtype=float)
    shape = vel.shape
    m = int(np.prod(shape[:-1], dtype=np.int64))
    a = np.broadcast_to(np.asarray(actions, dtype=np.intp), shape[:-1]).reshape(m)
    out = level_off_t(np.ascontiguousarray(vel.reshape(m, 3).T), a)
    return np.ascontiguousarray(out.T).reshape(shape)


def apply_actions_t(vel_t: np.ndarray, actions: np.ndarray, kp: KinematicParams,
                    groups: ActionGroups | None = None) -> np.ndarray:
    """:func:`apply_actions` on component-major velocities ``vel_t`` (3, M) with flat (M,)
    actions and per-aircraft constants ``kp`` (:meth:`KinematicParams.gather` of a flat (M,)
    kind). Returns a new (3, M) array; the simulator's hot path.

    Each formula runs on the aircraft taking that action only (no trigonometry for maintain or
    speed control); the arithmetic of every formula is that of :func:`turn`,
    :func:`vertical_maneuver`, :func:`change_speed` and :func:`clip_speed`.
    """
    g = groups if groups is not None else ActionGroups.of(actions)
    out = vel_t if g.counts[0] == actions.size else vel_t.copy()  # read-only when all maintain
    if g.count(TURN_LEFT, TURN_RIGHT + 1):
        it = g.members(TURN_LEFT, TURN_RIGHT + 1)  # left turns first, then right turns
        vt = vel_t[:, it]
        theta = turn_rate(norm_t(vt), kp.tan_bank[it], kp.g[it]) * kp.dt
        n_left = g.counts[TURN_LEFT]
        np.negative(theta[n_left:], out=theta[n_left:])  # eq:turn_velocity: left +, right -
        c, s = np.cos(theta), np.sin(theta)
        out[0, it] = c * vt[0] - s * vt[1]
        out[1, it] = s * vt[0] + c * vt[1]
    if g.counts[VERTICAL]:
        iv = g.members(VERTICAL, VERTICAL + 1)
        out[:, iv] = vertical_maneuver_t(vel_t[:, iv], kp.gamma_step[iv], kp.gamma_max[iv])
    if g.count(6, 14):  # change_speed; the factor is exactly 1 for every other action
        out *= kp.speed_factor[actions]
    # Maintain and the landings leave v unchanged; the bound applies to everyone (clip_speed;
    # where the speed is 0 the vector stays 0 whatever the scale).
    speed = norm_t(out)
    scale = np.minimum(np.maximum(speed, kp.v_min), kp.v_max)  # np.clip
    np.divide(scale, speed, out=scale, where=speed > _ZERO)
    return out * scale


def apply_actions(vel: np.ndarray, actions: np.ndarray, kind: np.ndarray | None,
                  kp: KinematicParams) -> np.ndarray:
    """Post-action velocity v^a for every aircraft (step (3) of model §4).

    ``kp`` is either the per-type table (then ``kind`` gives each aircraft's type) or its
    per-aircraft :meth:`KinematicParams.gather` (then ``kind`` is None). Maintain and both
    landings leave the velocity as is (landing ends the flight at the end of the step); the speed
    bound is applied after every action. (Flattens and calls :func:`apply_actions_t`.)
    """
    vel = np.asarray(vel, dtype=float)
    actions = np.asarray(actions, dtype=np.intp)
    if kind is not None:
        kp = kp.gather(kind)
    shape = vel.shape
    m = int(np.prod(shape[:-1], dtype=np.int64))
    flat = [np.broadcast_to(np.asarray(f), shape[:-1]).reshape(m)
            for f in (kp.v0, kp.tan_bank, kp.gamma_max, kp.gamma_step, kp.v_min, kp.v_max, kp.g)]
    kpf = KinematicParams(*flat[:6], speed_factor=kp.speed_factor, g=flat[6], dt=kp.dt)
    a = np.broadcast_to(actions, shape[:-1]).reshape(m)
    out = apply_actions_t(vel.reshape(m, 3).T, a, kpf)
    return np.ascontiguousarray(out.T).reshape(shape)


@functools.lru_cache(maxsize=64)
def _noise_consts(noise: ProcessNoiseConfig) -> tuple[np.ndarray, tuple[bool, bool, bool],
                                                        np.ndarray]:
    """(sigma_w, sigma_a, sigma_m) as a (3, 1, 1) array, which are non-zero, and 1 - c_d."""
    sig = (noise.sigma_wind_mps, noise.sigma_actuator, noise.sigma_model_mps)
    arr = np.array(sig).reshape(3, 1, 1)
    arr.setflags(write=False)
    return arr, tuple(bool(x) for x in sig), np.array(1.0 - noise.drag_coef)


def process_update_t(vel_t: np.ndarray, z: np.ndarray, noise: ProcessNoiseConfig) -> np.ndarray:
    """eq:uncertain_velocity_update on component-major velocities ``vel_t`` (3, M) with the
    standard normals ``z`` (3, 3, M) of (w, eta^a, eta^m). Returns a new array.

    Same operation order as written, v = (1 - c_d)[(v^a + w)(1 + eta^a) + eta^m], in float64
    (a float32 ``z`` is converted once); a term whose sigma is zero is skipped (adding 0 or
    multiplying by 1 exactly).
    """
    sig, nonzero, drag = _noise_consts(noise)
    if not any(nonzero):
        return vel_t * drag
    t = z.astype(np.float64)
    t *= sig  # w, eta^a, eta^m
    out = vel_t + t[0] if nonzero[0] else np.array(vel_t, dtype=np.float64)
    if nonzero[1]:
        t[1] += _ONE
        out *= t[1]
    if nonzero[2]:
        out += t[2]
    out *= drag
    return out


def process_normals(rng: np.random.Generator, m: int) -> np.ndarray:
    """The (3, 3, m) float32 standard normals of :func:`process_update_t` for m aircraft: one
    draw whatever the sigmas, so the stream does not depend on which terms are zero."""
    n = 9 * m
    return draws.normals(draws.raw_bits(rng, n + n % 2))[:n].reshape(3, 3, m)


def process_update(vel_a: np.ndarray, rng: np.random.Generator,
                   noise: ProcessNoiseConfig) -> np.ndarray:
    """eq:uncertain_velocity_update: v_{t+1} = (1 - c_d) [(v^a + w) (1 + eta^a) + eta^m].

    w ~ N(0, sigma_w^2 I), eta^a ~ N(0, sigma_a^2 I), eta^m ~ N(0, sigma_m^2 I)
    (eq:process_noise_distributions), float32 draws (:mod:`aamrepro.sim.draws`); one draw of
    9 x (number of aircraft) normals keeps the RNG stream independent of which terms are zero.
    """
    vel_a = np.asarray(vel_a, dtype=float)
    shape = vel_a.shape
    m = int(np.prod(shape[:-1], dtype=np.int64))
    out = process_update_t(vel_a.reshape(m, 3).T, process_normals(rng, m), noise)
    return np.ascontiguousarray(out.T).reshape(shape)
