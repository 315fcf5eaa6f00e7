"""The vectorised simulator: B independent episodes x N aircraft as arrays, pure reset/step.

One step (SPEC §4): (1) every active agent observes (:meth:`Simulator.observe`), (2) all choose
actions simultaneously (the caller), (3) actions are applied to velocity, (4) process noise and
drag, (5) p <- p + v dt (eq:position_update), (6) energy E <- E - P dt (eq:energy_update),
(7) safety metrics on the new true positions, (8) rewards, (9) terminations. No Python loop over
agents or episodes; episodes of different sizes share a batch through ``ABSENT`` padding slots.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from aamrepro import dynamics, safety, sensing, traffic
from aamrepro.actions import (
    ACTION_CLASS,
    ACTION_NAMES,
    CLASS_NAMES,
    CONTROLLED_LANDING,
    EMERGENCY_LANDING,
    N_ACTIONS,
    check_actions,
)
from aamrepro.config import EnvConfig, SurveillanceConfig
from aamrepro.corridor import LANE_NAMES, Corridor
from aamrepro.power import PowerModel
from aamrepro.reward import alignment, reward

__all__ = [
    "UAV", "EVTOL", "TYPE_NAMES", "ACTION_NAMES", "ACTION_CLASS", "CLASS_NAMES", "LANE_NAMES",
    "N_ACTIONS", "ACTIVE", "VALID_EXIT", "INVALID_EXIT", "EMERGENCY_LANDED",
    "CONTROLLED_LANDED", "COLLIDED", "ENERGY_DEPLETED", "ABSENT", "STATUS_NAMES",
    "SimState", "StepResult", "Simulator", "PAPER_TAU_MAX_S",
]

UAV, EVTOL = 0, 1
TYPE_NAMES: tuple[str, ...] = ("uav", "evtol")

ACTIVE, VALID_EXIT, INVALID_EXIT, EMERGENCY_LANDED, CONTROLLED_LANDED = 0, 1, 2, 3, 4
COLLIDED, ENERGY_DEPLETED, ABSENT = 5, 6, 7
STATUS_NAMES: tuple[str, ...] = ("active", "valid_exit", "invalid_exit", "emergency_landing",
                                 "controlled_landing", "collided", "energy_depleted", "absent")

#: tau_max of the paper preset; the policy's input scaling uses it under every preset so that a
#: policy trained under degraded surveillance sees identically scaled inputs under ``ideal``.
PAPER_TAU_MAX_S = 0.5


@dataclass(frozen=True)
class SimState:
    """Simulation state of B episodes x N slots (eVTOLs first, then UAVs, then padding).

    Arrays are never modified in place by :class:`Simulator`; :meth:`Simulator.step` returns a
    new state.
    """

    pos: np.ndarray  # (B, N, 3) m, local ENU
    vel: np.ndarray  # (B, N, 3) m/s
    energy: np.ndarray  # (B, N) J
    kind: np.ndarray  # (B, N) int8, 0 = UAV, 1 = eVTOL
    lane: np.ndarray  # (B, N) int8, index into LANE_NAMES
    status: np.ndarray  # (B, N) int8, STATUS_NAMES
    dmin: np.ndarray  # (B, N) m, LOS threshold of the agent's type in its episode
    t: int = 0
    dist: np.ndarray | None = None  # (B, N, N) true distances of ``pos`` (a cache, derivable)

    @property
    def active(self) -> np.ndarray:
        return self.status == ACTIVE

    @property
    def present(self) -> np.ndarray:
        """Slots holding an aircraft (active or finished), as opposed to padding."""
        return self.status != ABSENT

    @property
    def shape(self) -> tuple[int, int]:
        return self.status.shape  # type: ignore[return-value]

    def replace(self, **changes: object) -> SimState:
        """A copy with some fields changed; new positions drop the cached distance matrix."""
        if "pos" in changes and "dist" not in changes:
            changes["dist"] = None
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class _AgentConsts:
    """Per-aircraft constants of a batch (they depend only on ``kind`` and ``lane``, which never
    change during an episode); built once per batch and reused by every step."""

    kind: np.ndarray  # the arrays these were built from (identity-checked)
    lane: np.ndarray
    kp: dynamics.KinematicParams
    power: object
    lane_dir: np.ndarray  # (B, N, 3)


@dataclass(frozen=True)
class StepResult:
    """What one step produced, for every slot (values of slots not ``acted`` are zero/False)."""

    reward: np.ndarray  # (B, N)
    los_count: np.ndarray  # (B, N) L_i, eq:agent_los_count
    collision_count: np.ndarray  # (B, N) C_i, eq:agent_collision_count
    los_pair: np.ndarray  # (B, N, N) bool, symmetric, either side's threshold
    collision_pair: np.ndarray  # (B, N, N) bool
    distance: np.ndarray  # (B, N, N) true distances on the new positions
    in_lane: np.ndarray  # (B, N) bool, I_lane as rewarded
    out_of_corridor: np.ndarray  # (B, N) bool
    alignment: np.ndarray  # (B, N) alpha
    acted: np.ndarray  # (B, N) bool, active at the start of the step
    done: np.ndarray  # (B, N) bool, left the flight during this step
    terminal: np.ndarray  # (B, N) bool, y = r targets (every way of leaving is terminal)
    power: np.ndarray  # (B, N) W
    status: np.ndarray  # (B, N) new status
    truncated: bool  # the horizon T was reached


class Simulator:
    """The corridor world of SPEC §1-11 for a batch of episodes.

    ``reset`` / ``observe`` / ``step`` are pure functions of (state, explicit Generator).
    """

    def __init__(self, cfg: EnvConfig | None = None, corridor: Corridor | None = None) -> None:
        self.cfg = cfg if cfg is not None else EnvConfig()
        self.corridor = corridor if corridor is not None else Corridor.from_config(self.cfg)
        self.kp = dynamics.KinematicParams.from_config(self.cfg)
        self.power_model = PowerModel(self.cfg.uav, self.cfg.evtol)
        self.obs_dim = sensing.obs_dim(self.cfg.sensing)
        self.e_max = np.array([self.cfg.uav.energy_max_j, self.cfg.evtol.energy_max_j])
        self._consts: _AgentConsts | None = None

    def _agent_consts(self, state: SimState) -> _AgentConsts:
        c = self._consts
        if c is None or c.kind is not state.kind or c.lane is not state.lane:
            kind = state.kind.astype(np.intp)
            lane = state.lane.astype(np.intp)
            c = _AgentConsts(kind=state.kind, lane=state.lane, kp=self.kp.gather(kind),
                             power=self.power_model.gather(kind),
                             lane_dir=self.corridor.d[kind, lane])
            self._consts = c
        return c

    # ------------------------------------------------------------------ configuration views
    def with_surveillance(self, surv: SurveillanceConfig) -> Simulator:
        """The same world under other observation settings (e.g. the ``ideal`` preset)."""
        return Simulator(self.cfg.replace(surveillance=surv), self.corridor)

    def obs_scale(self, kind: int) -> np.ndarray:
        """Fixed multiplicative input scaling of a type's policy (SPEC §7 [A]).

        Positions / L_c, velocities / V0 of the observer's type, energy / E_max, tau / tau_max
        (paper value), separation / L_c for the optional ablation column.
        """
        if kind not in (UAV, EVTOL):
            raise ValueError(f"kind = {kind!r}; allowed 0 (UAV) or 1 (eVTOL)")
        af = self.cfg.evtol if kind == EVTOL else self.cfg.uav
        lc = float(self.corridor.axis_length)
        v0 = af.nominal_speed_mps
        nbr = [1 / lc] * 3 + [1 / v0] * 3 + [1 / PAPER_TAU_MAX_S]
        scale = [1 / lc] * 3 + [1 / v0] * 3 + [1 / af.energy_max_j]
        scale += nbr * self.cfg.sensing.k_neighbors
        if self.cfg.sensing.include_separation:
            scale.append(1 / lc)
        return np.asarray(scale, dtype=np.float32)

    # ------------------------------------------------------------------ reset
    def reset(self, rng: np.random.Generator, n_evtol: int | np.ndarray, n_uav: int | np.ndarray,
              separation_m: float | np.ndarray | None = None) -> SimState:
        """New episodes. ``n_evtol``/``n_uav``: ints (one episode) or length-B arrays.

        ``separation_m=None`` draws D_min,eVTOL and D_min,UAV ~ U(150, 350) independently per
        episode (eq:training_minimum_separation); a number or a length-B array applies one
        threshold to both types (testing).
        """
        ne = np.atleast_1d(np.asarray(n_evtol))
        nu = np.atleast_1d(np.asarray(n_uav))
        if ne.ndim != 1 or nu.shape != ne.shape:
            raise ValueError(f"n_evtol {ne.shape} and n_uav {nu.shape} must be ints or equal-length"
                             " 1-D arrays")
        b = ne.size
        n = int((ne + nu).max()) if b else 0
        if n < 1:
            raise ValueError("an episode needs at least one aircraft (n_evtol + n_uav >= 1)")
        sc = self.cfg.safety
        if separation_m is None:
            thr = rng.uniform(sc.train_dmin_min_m, sc.train_dmin_max_m, size=(b, 2))
            thr = thr[:, [1, 0]]  # draw order (eVTOL, UAV) -> columns (UAV, eVTOL)
        else:
            s = np.broadcast_to(np.asarray(separation_m, dtype=float), (b,))
            if np.any(~np.isfinite(s)) or np.any(s <= sc.d_col_m):
                raise ValueError(f"separation_m = {s.tolist()} must be finite and > D_col = "
                                 f"{sc.d_col_m} m")
            thr = np.stack([s, s], axis=1)
        pos = np.zeros((b, n, 3))
        vel = np.zeros((b, n, 3))
        vel[..., 1] = 1.0  # padding slots keep a unit velocity so nothing divides by zero
        energy = np.zeros((b, n))
        kind = np.zeros((b, n), dtype=np.int8)
        lane = np.zeros((b, n), dtype=np.int8)
        status = np.full((b, n), ABSENT, dtype=np.int8)
        for e in range(b):  # per-episode draw at reset only; the step has no such loop
            tr = traffic.generate(rng, self.cfg, self.corridor, int(ne[e]), int(nu[e]))
            m = tr.kind.size
            pos[e, :m], vel[e, :m], energy[e, :m] = tr.pos, tr.vel, tr.energy
            kind[e, :m], lane[e, :m], status[e, :m] = tr.kind, tr.lane, ACTIVE
        dmin = np.take_along_axis(thr, kind.astype(np.intp), axis=1)
        return SimState(pos=pos, vel=vel, energy=energy, kind=kind, lane=lane, status=status,
                        dmin=dmin, t=0, dist=safety.pairwise_distance(pos))

    # ------------------------------------------------------------------ observe
    def observe(self, state: SimState, rng: np.random.Generator) -> sensing.Observation:
        """Step (1): the raw d_s-vector of every slot (SPEC §7), with noise, delay and dropout."""
        return sensing.observe(state.pos, state.vel, state.energy, state.active, state.dmin,
                               rng, self.cfg.surveillance, self.cfg.sensing, dist=state.dist)

    # ------------------------------------------------------------------ step
    def step(self, state: SimState, actions: np.ndarray,
             rng: np.random.Generator) -> tuple[SimState, StepResult]:
        """Steps (3)-(9) for all episodes at once. ``actions`` (B, N) ints in 0..13; entries of
        inactive slots are ignored."""
        a = check_actions(actions, state.shape)
        acted = state.active
        a = np.where(acted, a, 0)
        kind = state.kind
        consts = self._agent_consts(state)
        dt = self.kp.dt

        # (3)-(5) dynamics
        vel_a = dynamics.apply_actions(state.vel, a, None, consts.kp)
        vel_n = dynamics.process_update(vel_a, rng, self.cfg.process_noise)
        vel_n = np.where(acted[..., None], vel_n, state.vel)
        pos_n = np.where(acted[..., None], state.pos + vel_n * dt, state.pos)

        # (6) energy, at the post-action velocity (docs/deviations.md D4)
        v_h = np.hypot(vel_a[..., 0], vel_a[..., 1])
        power = self.power_model.action_power(kind, a, v_h, vel_a[..., 2], consts.power)
        power = np.where(acted, power, 0.0)
        energy_n = state.energy - power * dt

        # (7) safety on the new true positions, among the aircraft that flew this step
        dist = safety.pairwise_distance(pos_n)
        los_dir, los_pair, col_pair = safety.los_matrices(dist, state.dmin, acted,
                                                          self.cfg.safety.d_col_m)
        los_count = np.count_nonzero(los_dir, axis=-1)
        col_count = np.count_nonzero(col_pair, axis=-1)

        # corridor status
        caxis = self.corridor.corridor_coords(pos_n, kind)
        lwh = self.corridor.lane_coords_from_axis(caxis, state.lane)
        in_lane = self.corridor.in_lane(lwh)
        valid_exit, invalid_exit = self.corridor.exit_status(lwh)
        if self.cfg.reward.valid_exit_in_lane:
            in_lane = in_lane | valid_exit
        in_lane &= acted
        ooc = self.corridor.out_of_corridor_axis(caxis) & acted

        # (8) reward
        alpha = np.where(acted, alignment(vel_n, consts.lane_dir), 0.0)
        r = np.where(acted, reward(alpha, in_lane, los_count, col_count, self.cfg.reward), 0.0)

        # (9) terminations, in priority order
        status = state.status.copy()
        collided = acted & (col_count > 0) & self.cfg.safety.collision_ends_flight
        rules = (
            (collided, COLLIDED),
            (acted & (a == EMERGENCY_LANDING), EMERGENCY_LANDED),
            (acted & (a == CONTROLLED_LANDING), CONTROLLED_LANDED),
            (acted & (energy_n <= 0), ENERGY_DEPLETED),
            (acted & valid_exit, VALID_EXIT),
            (acted & invalid_exit, INVALID_EXIT),
        )
        for mask, code in reversed(rules):  # highest priority written last
            status = np.where(mask, code, status)
        done = acted & (status != ACTIVE)

        t = state.t + 1
        new = SimState(pos=pos_n, vel=vel_n, energy=energy_n, kind=state.kind, lane=state.lane,
                       status=status.astype(np.int8), dmin=state.dmin, t=t, dist=dist)
        res = StepResult(
            reward=r, los_count=np.where(acted, los_count, 0),
            collision_count=np.where(acted, col_count, 0), los_pair=los_pair,
            collision_pair=col_pair, distance=dist, in_lane=in_lane, out_of_corridor=ooc,
            alignment=alpha, acted=acted, done=done, terminal=done, power=power,
            status=new.status, truncated=t >= self.cfg.horizon,
        )
        return new, res

    # ------------------------------------------------------------------ conveniences
    def all_done(self, state: SimState) -> np.ndarray:
        """(B,) episodes with no active agent or at the horizon."""
        return ~state.active.any(-1) | (state.t >= self.cfg.horizon)
