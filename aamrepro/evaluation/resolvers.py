"""Classical conflict resolvers on the degraded observation (model §19, issue 4).

- :class:`GeometricResolver` - state-based conflict detection with a lookahead (closest point
  of approach on the observed relative state) and a Modified-Voltage-Potential-like resolution
  (Hoekstra et al., 2002; Eby, 1994) mapped to the nearest discrete action.
"""

from __future__ import annotations

import numpy as np

from aamrepro.config import EnvConfig
from aamrepro.sim.actions import MAINTAIN, TURN_LEFT, TURN_RIGHT, VERTICAL
from aamrepro.sim.corridor import Corridor
from aamrepro.sim.dynamics import KinematicParams


class GeometricResolver:
    """State-based conflict detection and MVP resolution on the degraded observation only.

    Detection (per observed neighbour j of agent i): the neighbour's delayed position is
    extrapolated by its reported delay (``p_j + v_j tau``, the observation carries tau), then
    the closest point of approach of the straight-line relative motion within the lookahead:
    ``t* = clip(-r.v / |v|^2, 0, lookahead)``, miss vector ``m = r + v t*``. A conflict is
    ``|m| < threshold_m``. The paper's observation does not contain the separation threshold
    (model §7), so the resolver assumes one: by default the upper training value, D_min = 350 m
    (model §9), which covers every test threshold. Where the observation carries it
    (``env.sensing.include_separation``, the ``threshold_observed`` reading of model §19) and no
    ``threshold_m`` is given, the resolver uses each agent's observed D_min instead (the last
    entry of its observation), so that it knows what the DQN knows, no more (a fair resolver,
    D59).

    Resolution (Modified Voltage Potential): for every conflict, displace the own aircraft
    against the miss vector by the intrusion ``threshold - |m|`` at the CPA, i.e. a velocity
    change ``-(threshold - |m|) m_hat / max(t*, t_min)``; the changes of all conflicts are summed
    (full responsibility for each aircraft; both sides of a pair resolve). An exactly head-on
    geometry (``|m|`` ~ 0) displaces to the own right, as both aircraft do, which separates
    them. The desired velocity ``v + dv`` is then mapped to the nearest of the discrete actions
    maintain, turn left/right, vertical, speed -20 % .. +20 % (landing is never chosen), with the
    post-action velocities of the simulator's action formulas (:meth:`candidate_velocities`,
    equal to :func:`aamrepro.sim.dynamics.apply_actions`) applied to the observed own velocity.
    Without conflict and with ``recover`` the target is the nominal speed along the corridor
    axis in the own direction of travel (heading recovery after a resolution, using only the
    static corridor map); without ``recover`` it is maintain.

    Fully vectorised over B x N x K; no Python loop over agents.
    """

    name = "geometric"

    def __init__(self, env: EnvConfig | None = None, lookahead_s: float = 20.0,
                 threshold_m: float | None = None, t_min_s: float | None = None,
                 recover: bool = True, axis_d: np.ndarray | None = None) -> None:
        self.env = env if env is not None else EnvConfig()
        if lookahead_s <= 0:
            raise ValueError(f"lookahead_s = {lookahead_s} must be > 0")
        self.lookahead_s = float(lookahead_s)
        #: the threshold read from the observation (D59) rather than assumed
        self.threshold_observed = threshold_m is None and self.env.sensing.include_separation
        self.threshold_m = float(threshold_m if threshold_m is not None
                                 else self.env.safety.train_dmin_max_m)
        if self.threshold_m <= 0:
            raise ValueError(f"threshold_m = {self.threshold_m} must be > 0")
        self.kp = KinematicParams.from_config(self.env)
        self.t_min_s = float(t_min_s if t_min_s is not None else self.env.dynamics.dt_s)
        self.recover = bool(recover)
        self.k = self.env.sensing.k_neighbors
        if axis_d is None and recover:
            axis_d = self._corridor_axis(self.env)
        self.axis_d = None if axis_d is None else np.asarray(axis_d, dtype=float)
        # Candidate actions: maintain, turns, vertical, the eight speed changes (no landing).
        self.candidates = np.array([MAINTAIN, TURN_LEFT, TURN_RIGHT, VERTICAL, *range(6, 14)],
                                   dtype=np.intp)

    @staticmethod
    def _corridor_axis(env: EnvConfig) -> np.ndarray:
        return Corridor.from_config(env).axis_d

    def thresholds(self, obs: np.ndarray) -> np.ndarray | float:
        """The separation threshold each agent resolves for: ``(B, N, 1)`` observed D_min
        where :attr:`threshold_observed` (inactive slots: 0, they have no conflicts), else the
        assumed ``threshold_m``."""
        if not self.threshold_observed:
            return self.threshold_m
        return np.asarray(obs, dtype=float)[..., -1:]

    def resolution(self, obs: np.ndarray, active: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
        """``(dv (B, N, 3), in_conflict (B, N))``: the summed MVP velocity change per agent."""
        o = np.asarray(obs, dtype=float)
        b, n = o.shape[:2]
        v_own = o[..., 3:6]
        nb = o[..., 7:7 + 7 * self.k].reshape(b, n, self.k, 7)
        # An empty slot is zero-padded (model §7); a real neighbour never has an all-zero state.
        valid = np.any(nb[..., :6] != 0.0, axis=-1) & active[..., None]
        v_j = nb[..., 3:6]
        rel = nb[..., 0:3] + v_j * nb[..., 6:7]  # undo the reported delay (eq:delayed_...)
        rv = v_j - v_own[..., None, :]
        rv2 = (rv * rv).sum(-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            t_cpa = np.where(rv2 > 1e-12, -(rel * rv).sum(-1) / np.where(rv2 > 1e-12, rv2, 1.0),
                             0.0)
        t_cpa = np.clip(t_cpa, 0.0, self.lookahead_s)
        miss = rel + rv * t_cpa[..., None]
        dm = np.sqrt((miss * miss).sum(-1))
        threshold = self.thresholds(o)
        conflict = valid & (dm < threshold)
        # Direction of the miss vector; head-on fallback: the intruder counts as on the own
        # left, so the own aircraft displaces to its right (both do: they separate).
        vh = v_own.copy()
        vh[..., 2] = 0.0
        vh_norm = np.sqrt((vh * vh).sum(-1, keepdims=True))
        left = np.stack([-vh[..., 1], vh[..., 0], np.zeros_like(vh[..., 0])], -1)
        left = left / np.where(vh_norm > 0, vh_norm, 1.0)
        small = dm < 1e-6
        with np.errstate(divide="ignore", invalid="ignore"):
            m_hat = np.where(small[..., None], left[..., None, :],
                             miss / np.where(small, 1.0, dm)[..., None])
        intrusion = np.where(conflict, threshold - dm, 0.0)
        dv = -(intrusion / np.maximum(t_cpa, self.t_min_s))[..., None] * m_hat
        return dv.sum(axis=2), conflict.any(axis=-1)

    def target_velocity(self, obs: np.ndarray, kind: np.ndarray, active: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
        """``(target (B, N, 3), in_conflict (B, N))``: the velocity the resolver steers for."""
        v_own = np.asarray(obs, dtype=float)[..., 3:6]
        dv, conflict = self.resolution(obs, active)
        target = v_own + dv
        if self.recover and self.axis_d is not None:
            sign = np.where((v_own * self.axis_d).sum(-1) >= 0, 1.0, -1.0)
            v0 = self.kp.v0[np.asarray(kind, dtype=np.intp)]
            nominal = (sign * v0)[..., None] * self.axis_d
            target = np.where(conflict[..., None], target, nominal)
        return target, conflict

    def candidate_velocities(self, v_own: np.ndarray, kind: np.ndarray) -> np.ndarray:
        """Post-action velocity (B, N, C, 3) of every candidate action, from the observed own
        velocity, with the simulator's own action formulas (model §4; same result as
        :func:`aamrepro.sim.dynamics.apply_actions`, computed per action without masking)."""
        from aamrepro.sim import dynamics

        kp = self.kp
        v = np.array(v_own, dtype=float)
        # Inactive slots have zero observations; a unit velocity keeps the turn-rate formula
        # finite (their action is ignored anyway).
        v[np.sqrt((v * v).sum(-1)) < 1e-9] = (0.0, 1.0, 0.0)
        # under the pulse reading (model §4, world v2) every non-vertical action levels the
        # command off first (dynamics.level_off), as the simulator does
        lv = v
        if self.env.dynamics.gamma_model == "pulse":
            lv = dynamics.level_off(v, np.zeros(v.shape[:-1], dtype=np.intp))
        speed = np.sqrt((lv * lv).sum(-1))
        theta = dynamics.turn_rate(speed, kp.tan_bank[kind], kp.g[kind]) * kp.dt
        cands = [lv, dynamics.turn(lv, theta), dynamics.turn(lv, -theta),
                 dynamics.vertical_maneuver(v, kp.gamma_step[kind], kp.gamma_max[kind])]
        out = np.stack(cands, axis=-2)  # (B, N, 4, 3)
        factors = kp.speed_factor[self.candidates[4:]]  # (8,)
        out = np.concatenate([out, lv[..., None, :] * factors[:, None]], axis=-2)
        v_min = kp.v_min[kind][..., None]
        v_max = kp.v_max[kind][..., None]
        return dynamics.clip_speed(out, v_min, v_max)

    def act(self, obs: np.ndarray, kind: np.ndarray, active: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
        kind = np.asarray(kind, dtype=np.intp)
        active = np.asarray(active, dtype=bool)
        v_own = np.asarray(obs, dtype=float)[..., 3:6]
        target, conflict = self.target_velocity(obs, kind, active)
        v_after = self.candidate_velocities(v_own, kind)
        err = ((v_after - target[:, :, None, :]) ** 2).sum(-1)
        best = self.candidates[np.argmin(err, axis=-1)]  # ties -> the first: maintain
        if not self.recover:
            best = np.where(conflict, best, MAINTAIN)
        return np.where(active, best, MAINTAIN).astype(np.intp)
