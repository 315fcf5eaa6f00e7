"""Aircraft dynamics: action effects on velocity, process noise and drag.

Paper §Aircraft Dynamic Model and §Uncertainty Modeling; SPEC §4-5. Everything is vectorised
over arbitrary leading axes (B episodes x N aircraft); per-type constants are gathered from
small arrays indexed by the type index (0 = UAV, 1 = eVTOL).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aamrepro.actions import TURN_LEFT, TURN_RIGHT, VERTICAL
from aamrepro.config import EnvConfig, ProcessNoiseConfig

__all__ = [
    "KinematicParams",
    "turn_rate",
    "turn",
    "heading_and_gamma",
    "vertical_maneuver",
    "change_speed",
    "clip_speed",
    "apply_actions",
    "process_update",
]


@dataclass(frozen=True)
class KinematicParams:
    """Per-type kinematic constants as arrays indexed by type (0 = UAV, 1 = eVTOL)."""

    v0: np.ndarray  # nominal speed (m/s), eq:nominal_speed
    tan_bank: np.ndarray  # tan(phi), eq:bank_angle_type
    gamma_max: np.ndarray  # rad, eq:gamma_type
    gamma_step: np.ndarray  # signed rad, eq:updated_gamma
    v_min: np.ndarray  # speed bounds (m/s), SPEC §4 [A]
    v_max: np.ndarray
    speed_factor: np.ndarray  # (14,) 1 + alpha_a, 1 for non-speed actions, eq:speed_control_rates
    g: float
    dt: float

    def gather(self, kind: np.ndarray) -> KinematicParams:
        """The same constants gathered per aircraft (arrays of ``kind``'s shape, then indexed by
        position instead of type); :func:`apply_actions` accepts either form."""
        k = np.asarray(kind, dtype=np.intp)
        return KinematicParams(v0=self.v0[k], tan_bank=self.tan_bank[k],
                               gamma_max=self.gamma_max[k], gamma_step=self.gamma_step[k],
                               v_min=self.v_min[k], v_max=self.v_max[k],
                               speed_factor=self.speed_factor, g=self.g, dt=self.dt)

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
            g=cfg.uav.gravity,
            dt=cfg.dynamics.dt_s,
        )


def _norm(v: np.ndarray) -> np.ndarray:
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.sqrt(x * x + y * y + z * z)


def turn_rate(speed: np.ndarray, tan_bank: np.ndarray, g: float) -> np.ndarray:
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
    """eq:heading_flight_path_angles with atan2 for the heading (SPEC §4)."""
    psi = np.arctan2(vel[..., 1], vel[..., 0])
    gamma = np.arctan2(vel[..., 2], np.hypot(vel[..., 0], vel[..., 1]))
    return psi, gamma


def vertical_maneuver(vel: np.ndarray, gamma_step: np.ndarray,
                      gamma_max: np.ndarray) -> np.ndarray:
    """eq:updated_gamma and eq:vertical_maneuver_velocity: gamma <- clip(gamma + delta), speed and
    heading kept."""
    speed = _norm(vel)
    psi, gamma = heading_and_gamma(vel)
    g_new = np.clip(gamma + gamma_step, -gamma_max, gamma_max)
    cg = np.cos(g_new)
    return speed[..., None] * np.stack([cg * np.cos(psi), cg * np.sin(psi), np.sin(g_new)], -1)


def change_speed(vel: np.ndarray, factor: np.ndarray) -> np.ndarray:
    """eq:speed_control_action, eq:speed_control_velocity: V^a = V (1 + alpha), direction kept."""
    return vel * factor[..., None]


def clip_speed(vel: np.ndarray, v_min: np.ndarray, v_max: np.ndarray) -> np.ndarray:
    """Keep the speed within [v_min, v_max] of the type, direction kept (SPEC §4 [A])."""
    speed = _norm(vel)
    target = np.clip(speed, v_min, v_max)
    scale = np.divide(target, speed, out=np.ones_like(speed), where=speed > 0)
    return vel * scale[..., None]


def apply_actions(vel: np.ndarray, actions: np.ndarray, kind: np.ndarray | None,
                  kp: KinematicParams) -> np.ndarray:
    """Post-action velocity v^a for every aircraft (step (3) of SPEC §4).

    ``kp`` is either the per-type table (then ``kind`` gives each aircraft's type) or its
    per-aircraft :meth:`KinematicParams.gather` (then ``kind`` is None). Maintain and both
    landings leave the velocity as is (landing ends the flight at the end of the step); the speed
    bound is applied after every action.
    """
    actions = np.asarray(actions)
    if kind is not None:
        kp = kp.gather(kind)
    out = vel.copy()

    is_turn = (actions == TURN_LEFT) | (actions == TURN_RIGHT)
    if is_turn.any():
        speed = _norm(vel[is_turn])
        theta = turn_rate(speed, kp.tan_bank[is_turn], kp.g) * kp.dt
        theta = np.where(actions[is_turn] == TURN_LEFT, theta, -theta)
        out[is_turn] = turn(vel[is_turn], theta)

    is_vert = actions == VERTICAL
    if is_vert.any():
        out[is_vert] = vertical_maneuver(vel[is_vert], kp.gamma_step[is_vert],
                                         kp.gamma_max[is_vert])

    is_speed = actions >= 6
    if is_speed.any():
        out[is_speed] = change_speed(vel[is_speed], kp.speed_factor[actions[is_speed]])

    # Maintain and the landings leave v unchanged; the bound applies to everyone.
    return clip_speed(out, kp.v_min, kp.v_max)


def process_update(vel_a: np.ndarray, rng: np.random.Generator,
                   noise: ProcessNoiseConfig) -> np.ndarray:
    """eq:uncertain_velocity_update: v_{t+1} = (1 - c_d) [(v^a + w) (1 + eta^a) + eta^m].

    w ~ N(0, sigma_w^2 I), eta^a ~ N(0, sigma_a^2 I), eta^m ~ N(0, sigma_m^2 I)
    (eq:process_noise_distributions). One draw of shape (3, *vel.shape) keeps the RNG stream
    independent of which terms are zero.
    """
    z = rng.standard_normal((3, *vel_a.shape), dtype=np.float32)
    w = noise.sigma_wind_mps * z[0]
    eta_a = noise.sigma_actuator * z[1]
    eta_m = noise.sigma_model_mps * z[2]
    return (1.0 - noise.drag_coef) * ((vel_a + w) * (1.0 + eta_a) + eta_m)
