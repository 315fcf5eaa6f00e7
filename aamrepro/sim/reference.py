"""The readable per-agent reference of one simulator step (model §4-11), for one episode.

:class:`aamrepro.sim.core.Simulator` computes the step for B episodes x N aircraft at once, on
flat component-major arrays, with each action's formula run on its own group of aircraft. This
module computes the same step the way the paper states it: one aircraft after the other, in
plain Python floats, one equation at a time. It exists to be read and to test the fast step
against (``tests/test_reference.py``, and ``benchmarks/bench_env.py``, which also times it);
nothing in the package runs it.

One step of :meth:`LoopSim.step` (model §4; paper §Aircraft Dynamic Model):

1. the velocity an action acts on (:meth:`LoopSim.command`): the last realised velocity
   (``velocity_model = "state"``, world ``literal``) or the commanded velocity v^c held by the
   flight controller (``"commanded"``, world v2, model §4 and §18 [A]); under
   ``gamma_model = "pulse"`` (world v2) any action other than the vertical maneuver first levels
   the command off, gamma back to 0 with speed and heading kept (:meth:`LoopSim.level_off`);
2. the action's effect (:meth:`LoopSim.apply_action`): eq:speed_turn_rate and eq:turn_velocity
   (turn), eq:updated_gamma and eq:vertical_maneuver_velocity (vertical maneuver),
   eq:speed_control_action and eq:speed_control_velocity (speed control), then the speed bound
   [0.5, 1.5] V0 of model §4 [A]; maintain and the landings leave the velocity as it is;
3. the power of the action at the post-action velocity (eq:power_action_selection; forward,
   turn, climb, descent; :meth:`LoopSim.action_power`);
4. process noise and drag (eq:uncertain_velocity_update, :meth:`LoopSim.realise`): the realised
   velocity of the step. Under ``"commanded"`` it moves the aircraft and is what sensors see,
   but the command is not replaced by it; under ``"state"`` it is the next step's velocity;
5. position p <- p + v dt (eq:position_update) and energy E <- E - P dt (eq:energy_update);
6. safety on the new true positions among the aircraft that flew (eq:pairwise_los_indicator,
   eq:agent_los_count, eq:pairwise_collision_indicator, eq:agent_collision_count; model §9);
7. lane containment (eq:lane_containment), alignment and reward (eq:expanded_reward, model §10);
8. terminations in priority order (model §11): collision, emergency landing, controlled
   landing, energy depletion, valid exit, invalid exit.

:meth:`LoopSim.observe` is step (1) of model §4 in the same style: noisy self state, the K
nearest active aircraft within R_local on true distance, dropout, delay and position noise
(model §5, §7; eq:delayed_neighbor_position, eq:dropout_probability), and the observed LOS
risk of model §9 [A].

The random draws are not those of the vectorised simulator (it draws float32 normals for all
aircraft at once), so the two agree only where the noise is off: ``ideal`` surveillance and
zero process-noise sigmas.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from aamrepro.sim import power, reward
from aamrepro.sim.actions import (
    CONTROLLED_LANDING,
    EMERGENCY_LANDING,
    TURN_LEFT,
    TURN_RIGHT,
    VERTICAL,
)
from aamrepro.sim.core import (
    ACTIVE,
    COLLIDED,
    CONTROLLED_LANDED,
    EMERGENCY_LANDED,
    ENERGY_DEPLETED,
    INVALID_EXIT,
    VALID_EXIT,
    SimState,
    Simulator,
)

__all__ = ["Episode", "LoopSim"]

Vec = list[float]


@dataclass
class Episode:
    """One episode as Python lists: ``pos[i]``, ``vel[i]`` are [x, y, z] lists of floats.

    ``vel`` is the realised velocity of the last step (what sensors observe); ``vel_cmd`` the
    commanded velocity v^c under ``velocity_model = "commanded"`` (world v2), ``None`` under
    ``"state"``, where the realised velocity is what the next action acts on.
    """

    pos: list[Vec]
    vel: list[Vec]
    energy: list[float]
    kind: list[int]
    lane: list[int]
    status: list[int]
    dmin: list[float]
    vel_cmd: list[Vec] | None = None

    @classmethod
    def of(cls, state: SimState, b: int) -> Episode:
        """Episode ``b`` of a batch state of the vectorised simulator."""
        cmd = state.vel_cmd
        return cls(pos=state.pos[b].tolist(), vel=state.vel[b].tolist(),
                   energy=state.energy[b].tolist(), kind=state.kind[b].tolist(),
                   lane=state.lane[b].tolist(), status=state.status[b].tolist(),
                   dmin=state.dmin[b].tolist(),
                   vel_cmd=None if cmd is None else cmd[b].tolist())


def _norm(v: Vec) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


class LoopSim:
    """model §4-11 for one episode, one agent at a time: the reference for
    :meth:`aamrepro.sim.core.Simulator.observe` and :meth:`~aamrepro.sim.core.Simulator.step`.

    Takes its world (config, corridor, per-type kinematic constants) from ``sim``, so that
    both run the same world, literal or v2.
    """

    def __init__(self, sim: Simulator) -> None:
        self.sim = sim
        self.cfg = sim.cfg
        self.cor = sim.corridor
        self.kp = sim.kp
        self.afs = (self.cfg.uav, self.cfg.evtol)
        self.commanded = self.cfg.dynamics.velocity_model == "commanded"
        self.pulse = self.cfg.dynamics.gamma_model == "pulse"

    # ------------------------------------------------------------------------------ observe
    def observe(self, ep: Episode, rng: np.random.Generator
                ) -> tuple[np.ndarray, list[float], list[list[int]]]:
        """(obs (N, d_s) float32, risk [N], neighbours [N][K]) of every slot (model §7)."""
        sv, sens = self.cfg.surveillance, self.cfg.sensing
        n, k = len(ep.kind), sens.k_neighbors
        obs = np.zeros((n, self.sim.obs_dim), dtype=np.float32)
        risk = [0.0] * n
        nbrs = [[-1] * k for _ in range(n)]
        sig_psi, sig_gam = math.radians(sv.sigma_heading_deg), math.radians(sv.sigma_gamma_deg)
        # each aircraft's broadcast state: noisy position, velocity (V, psi, gamma) and energy
        p_hat: list[Vec | None] = [None] * n
        v_hat: list[Vec | None] = [None] * n
        for i in range(n):
            if ep.status[i] != ACTIVE:
                continue
            z = rng.standard_normal(7)
            x, y, h = ep.pos[i]
            vx, vy, vz = ep.vel[i]
            p_hat[i] = [x + sv.sigma_pos_self_m * z[0], y + sv.sigma_pos_self_m * z[1],
                        h + sv.sigma_pos_self_m * z[2]]
            speed = math.sqrt(vx * vx + vy * vy + vz * vz) + sv.sigma_speed_mps * z[3]
            psi = math.atan2(vy, vx) + sig_psi * z[4]
            gam = math.atan2(vz, math.hypot(vx, vy)) + sig_gam * z[5]
            v_hat[i] = [speed * math.cos(gam) * math.cos(psi),
                        speed * math.cos(gam) * math.sin(psi), speed * math.sin(gam)]
            e_hat = ep.energy[i] * (1.0 + sv.sigma_energy_rel * z[6])
            obs[i, 0:3], obs[i, 3:6], obs[i, 6] = p_hat[i], v_hat[i], e_hat
            if sens.include_separation:
                obs[i, -1] = ep.dmin[i]
        # K nearest active aircraft within R_local on true distance, then dropout, packed
        for i in range(n):
            if ep.status[i] != ACTIVE:
                continue
            cands = []
            for j in range(n):
                if j == i or ep.status[j] != ACTIVE:
                    continue
                d = math.dist(ep.pos[i], ep.pos[j])
                if d <= sens.r_local_m:
                    cands.append((d, j))
            cands.sort()
            slot = 0
            for _, j in cands[:k]:
                if rng.random() < sv.p_dropout:  # eq:dropout_probability
                    continue
                tau = sv.tau_max_s * rng.random()
                z = rng.standard_normal(3)
                # eq:delayed_neighbor_position, plus position noise, relative to the observer
                rel = [ep.pos[j][c] - v_hat[j][c] * tau + sv.sigma_pos_neighbor_m * z[c]
                       - p_hat[i][c] for c in range(3)]
                col = 7 + 7 * slot
                obs[i, col:col + 3], obs[i, col + 3:col + 6], obs[i, col + 6] = rel, v_hat[j], tau
                risk[i] += max(0.0, 1.0 - _norm(rel) / ep.dmin[i])
                nbrs[i][slot] = j
                slot += 1
        return obs, risk, nbrs

    # ------------------------------------------------------------------------------ dynamics
    def command(self, ep: Episode, i: int) -> Vec:
        """The velocity aircraft i's action acts on: the commanded velocity v^c (world v2) or
        the last realised velocity (``state`` reading, world ``literal``)."""
        if self.commanded:
            assert ep.vel_cmd is not None, "velocity_model 'commanded' needs Episode.vel_cmd"
            return list(ep.vel_cmd[i])
        return list(ep.vel[i])

    def level_off(self, v: Vec, a: int) -> Vec:
        """The vertical maneuver as a pulse (model §4, world v2 [A]): an action other than the
        vertical maneuver sets gamma back to 0, speed V and heading psi kept, i.e. v rebuilt
        from (V, psi, 0) by eq:vertical_maneuver_velocity. Identity under ``gamma_model =
        "hold"`` (world ``literal``), for the vertical maneuver itself, or when already level.
        """
        if not self.pulse or a == VERTICAL or v[2] == 0.0:
            return v
        speed, psi = _norm(v), math.atan2(v[1], v[0])
        return [speed * math.cos(psi), speed * math.sin(psi), 0.0]

    def apply_action(self, v: Vec, a: int, kind: int) -> Vec:
        """The post-action velocity v^a (step (3) of model §4), then the speed bound."""
        kp, dt = self.kp, self.kp.dt
        if a in (TURN_LEFT, TURN_RIGHT):
            # eq:speed_turn_rate omega = g tan(phi) / V, theta = omega dt; eq:turn_velocity
            # v^a = R(theta) v about the vertical axis, left positive, right negative
            omega = kp.g[kind] * kp.tan_bank[kind] / _norm(v)
            theta = omega * dt if a == TURN_LEFT else -omega * dt
            c, s = math.cos(theta), math.sin(theta)
            v = [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
        elif a == VERTICAL:
            # eq:heading_flight_path_angles (atan2), eq:updated_gamma gamma <- clip(gamma +
            # delta, -gamma_max, gamma_max), eq:vertical_maneuver_velocity from (V, psi, gamma)
            speed = _norm(v)
            psi = math.atan2(v[1], v[0])
            gamma = math.atan2(v[2], math.hypot(v[0], v[1]))
            gmax = kp.gamma_max[kind]
            gamma = min(max(gamma + kp.gamma_step[kind], -gmax), gmax)
            v = [speed * math.cos(gamma) * math.cos(psi), speed * math.cos(gamma) * math.sin(psi),
                 speed * math.sin(gamma)]
        elif a >= 6:
            # eq:speed_control_action, eq:speed_control_velocity: V (1 + alpha), direction kept
            v = [kp.speed_factor[a] * c for c in v]
        # speed bound [v_min, v_max] of the type after every action (model §4 [A])
        speed = _norm(v)
        target = min(max(speed, kp.v_min[kind]), kp.v_max[kind])
        if speed > 0:
            v = [c * (target / speed) for c in v]
        return v

    def action_power(self, v: Vec, a: int, kind: int) -> float:
        """P of eq:power_action_selection at the post-action velocity v^a (docs/deviations.md
        D4): horizontal speed in the forward and turn formulas, |v_z| in the vertical ones."""
        af = self.afs[kind]
        v_h, v_z = math.hypot(v[0], v[1]), abs(v[2])
        if a in (TURN_LEFT, TURN_RIGHT):
            return float(power.turn_power(af, v_h))
        if a == VERTICAL and af.gamma_step_deg >= 0:
            return float(power.climb_power(af, v_z))
        if a in (VERTICAL, EMERGENCY_LANDING, CONTROLLED_LANDING):
            return float(power.descent_power(af, v_z))
        return float(power.forward_power(af, v_h))

    def realise(self, v: Vec, z: np.ndarray) -> Vec:
        """eq:uncertain_velocity_update v = (1 - c_d) [(v^a + w) (1 + eta^a) + eta^m] with
        w = sigma_w z[0:3], eta^a = sigma_a z[3:6], eta^m = sigma_m z[6:9]
        (eq:process_noise_distributions)."""
        pn = self.cfg.process_noise
        return [(1.0 - pn.drag_coef) * ((v[c] + pn.sigma_wind_mps * z[c])
                                        * (1.0 + pn.sigma_actuator * z[3 + c])
                                        + pn.sigma_model_mps * z[6 + c])
                for c in range(3)]

    # ------------------------------------------------------------------------------ step
    def step(self, ep: Episode, actions: list[int], rng: np.random.Generator
             ) -> tuple[Episode, dict[str, list]]:
        """Steps (3)-(9) of model §4; returns (new Episode, dict of per-agent results named as
        the fields of :class:`aamrepro.sim.core.StepResult`)."""
        cfg, cor, dt = self.cfg, self.cor, self.kp.dt
        n = len(ep.kind)
        pos = [list(p) for p in ep.pos]
        vel = [list(v) for v in ep.vel]
        cmd = None if ep.vel_cmd is None else [list(v) for v in ep.vel_cmd]
        energy = list(ep.energy)
        acted = [s == ACTIVE for s in ep.status]
        pw = [0.0] * n
        for i in range(n):
            if not acted[i]:
                continue  # a finished aircraft stays where it is, as it is
            a, kind = actions[i], ep.kind[i]
            v_a = self.apply_action(self.level_off(self.command(ep, i), a), a, kind)
            pw[i] = self.action_power(v_a, a, kind)
            vel[i] = self.realise(v_a, rng.standard_normal(9))
            if cmd is not None:
                cmd[i] = v_a  # the flight controller holds the command; noise does not feed back
            pos[i] = [pos[i][c] + vel[i][c] * dt for c in range(3)]  # eq:position_update
            energy[i] = ep.energy[i] - pw[i] * dt  # eq:energy_update
        # safety on the new true positions, among the aircraft that flew this step
        dist = [[0.0] * n for _ in range(n)]
        los_n, col_n = [0] * n, [0] * n
        los_pair = [[False] * n for _ in range(n)]
        col_pair = [[False] * n for _ in range(n)]
        for i in range(n):
            for j in range(i + 1, n):
                d = math.sqrt(sum((pos[j][c] - pos[i][c]) ** 2 for c in range(3)))
                dist[i][j] = dist[j][i] = d
                if not (acted[i] and acted[j]):
                    continue
                dl = d  # the LOS test's distance: d under the sphere (D86)
                if cfg.safety.volume == "cylinder":  # horizontal, within the vertical band
                    dl = math.hypot(pos[j][0] - pos[i][0], pos[j][1] - pos[i][1])
                    if abs(pos[j][2] - pos[i][2]) >= cfg.safety.vertical_band_m:
                        dl = math.inf
                li, lj = dl < ep.dmin[i], dl < ep.dmin[j]  # each side's own threshold
                los_n[i] += li
                los_n[j] += lj
                los_pair[i][j] = los_pair[j][i] = li or lj  # either side (model §9 events)
                if d < cfg.safety.d_col_m:
                    col_n[i] += 1
                    col_n[j] += 1
                    col_pair[i][j] = col_pair[j][i] = True
        # corridor, reward, terminations
        status = list(ep.status)
        out: dict[str, list] = {k: [0.0] * n for k in ("reward", "alignment")}
        out.update({k: [False] * n for k in ("in_lane", "out_of_corridor", "done")})
        for i in range(n):
            if not acted[i]:
                continue
            kind, lane, p = ep.kind[i], ep.lane[i], np.array(pos[i])
            lwh = cor.lane_coords(p, kind, lane)
            in_lane = bool(cor.in_lane(lwh))
            valid, invalid = (bool(f) for f in cor.exit_status(lwh))
            if cfg.reward.valid_exit_in_lane:
                in_lane = in_lane or valid
            v0 = self.kp.v0[kind] if cfg.reward.progress else None  # D80
            alpha = float(reward.alignment(np.array(vel[i]), cor.d[kind, lane], v0))
            out["reward"][i] = float(reward.reward(alpha, in_lane, los_n[i], col_n[i],
                                                   cfg.reward, actions[i] != 0))
            out["alignment"][i], out["in_lane"][i] = alpha, in_lane
            out["out_of_corridor"][i] = bool(cor.out_of_corridor(p, kind))
            a = actions[i]
            if col_n[i] > 0 and cfg.safety.collision_ends_flight:
                status[i] = COLLIDED
            elif a == EMERGENCY_LANDING:
                status[i] = EMERGENCY_LANDED
            elif a == CONTROLLED_LANDING:
                status[i] = CONTROLLED_LANDED
            elif energy[i] <= 0:
                status[i] = ENERGY_DEPLETED
            elif valid:
                status[i] = VALID_EXIT
            elif invalid:
                status[i] = INVALID_EXIT
            out["done"][i] = status[i] != ACTIVE
        out.update(los_count=los_n, collision_count=col_n, los_pair=los_pair,
                   collision_pair=col_pair, distance=dist, power=pw, status=status,
                   acted=acted)
        new = Episode(pos=pos, vel=vel, energy=energy, kind=ep.kind, lane=ep.lane,
                      status=status, dmin=ep.dmin, vel_cmd=cmd)
        return new, out
