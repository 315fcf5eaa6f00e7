"""The vectorised simulator: B independent episodes x N aircraft as arrays, pure reset/step.

One step (model §4): (1) every active agent observes (:meth:`Simulator.observe`), (2) all choose
actions simultaneously (the caller), (3) actions are applied to velocity, (4) process noise and
drag, (5) p <- p + v dt (eq:position_update), (6) energy E <- E - P dt (eq:energy_update),
(7) safety metrics on the new true positions, (8) rewards, (9) terminations. No Python loop over
agents or episodes; episodes of different sizes share a batch through ``ABSENT`` padding slots.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from aamrepro.config import SEPARATION_MAX_M, EnvConfig, SurveillanceConfig
from aamrepro.sim import draws, dynamics, safety, sensing, traffic
from aamrepro.sim.actions import (
    ACTION_CLASS,
    ACTION_NAMES,
    CLASS_NAMES,
    CONTROLLED_LANDING,
    EMERGENCY_LANDING,
    N_ACTIONS,
    VERTICAL,
    check_actions,
)
from aamrepro.sim.corridor import LANE_DIRECTION, LANE_NAMES, Corridor
from aamrepro.sim.power import CLIMB, PowerModel
from aamrepro.sim.reward import reward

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

def _build(cls, **fields):
    """An instance of the frozen dataclass ``cls`` from all of its fields, without the generated
    ``__init__`` (which sets each field through ``object.__setattr__``: ~10 us for StepResult's 14
    fields, a few percent of a small step). The instance is the same: frozen, compared and
    printed by its fields."""
    obj = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj


@functools.lru_cache(maxsize=16)
def _diag_index(b: int, n: int) -> np.ndarray:
    """Flat indices of the i == j entries of a partner-major (N, B N) matrix."""
    ar = np.arange(b * n)
    idx = (ar % n) * (b * n) + ar
    idx.setflags(write=False)
    return idx


_SHIFT8 = np.array(8, dtype=np.uint32)


def _bits_threshold(p: float) -> np.ndarray:
    """ceil(p 2**24) as a 0-d uint32: a 24-bit draw k is below it iff k 2**-24 < p."""
    return np.array(math.ceil(p * 2**24), dtype=np.uint32)


def _channel_rng(rng: np.random.Generator) -> np.random.Generator:
    """A Generator for the burst channel (D88) seeded by a hash of ``rng``'s current state,
    which it leaves unchanged: the channel's draws do not shift the simulator stream (so a
    level with bursts meets the traffic and noise draws of the paper preset), are
    deterministic in the seed, and differ from step to step (the state advances). Hashed
    through a SeedSequence, so consecutive steps' blocks are unrelated even where the stream
    advances by fewer values than a block holds."""
    st = rng.bit_generator.state
    inner = st.get("state")
    if isinstance(inner, dict) and isinstance(inner.get("state"), int):
        entropy = [inner["state"], int(inner.get("inc", 0))]  # PCG64 (numpy's default)
    else:  # other bit generators: a hash of the whole state
        import hashlib

        entropy = [int.from_bytes(hashlib.sha256(repr(st).encode()).digest()[:16], "little")]
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([*entropy, 0x6E11])))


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
    vel: np.ndarray  # (B, N, 3) m/s, the realised velocity of the last step (what moved the
    # aircraft and what sensors observe; at reset the initial velocity)
    energy: np.ndarray  # (B, N) J
    kind: np.ndarray  # (B, N) int8, 0 = UAV, 1 = eVTOL
    lane: np.ndarray  # (B, N) int8, index into LANE_NAMES
    status: np.ndarray  # (B, N) int8, STATUS_NAMES
    dmin: np.ndarray  # (B, N) m, LOS threshold of the agent's type in its episode
    t: int = 0
    dist: np.ndarray | None = None  # (B, N, N) true distances of ``pos`` (a cache, derivable)
    #: (B, N, 3) m/s, the commanded velocity v^c held by the flight controller (world v2,
    #: ``velocity_model = "commanded"``, model §4); None under the ``state`` reading, where the
    #: realised velocity ``vel`` is fed back as the next step's v^a
    vel_cmd: np.ndarray | None = None
    #: (B, N, N) bool, the surveillance link (observer i, neighbour j) is in the bad state of
    #: the burst-dropout channel (``surveillance.burst_dropout_rate``, model §5, D88); None
    #: without bursts
    link_bad: np.ndarray | None = None

    @property
    def command(self) -> np.ndarray:
        """The velocity the next step's actions act on: ``vel_cmd``, or ``vel`` when None."""
        return self.vel if self.vel_cmd is None else self.vel_cmd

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
    """Per-aircraft constants of a batch, flat over the M = B N slots (they depend only on
    ``kind`` and ``lane``, which never change during an episode); built once per batch and
    reused by every step."""

    kind: np.ndarray  # the arrays these were built from (identity-checked)
    lane: np.ndarray
    kp: dynamics.KinematicParams  # (M,) fields
    power: object  # PowerModel.gather, (M,) fields
    climb_sign: np.ndarray  # (M,) +1 where the vertical maneuver uses the climb formula, else -1
    lane_dir: np.ndarray  # (3, M) direction d of the assigned lane
    lane_dir_z: bool  # any lane direction with a vertical component
    geo_off: np.ndarray  # (4, M) offsets of the corridor geometry rows (Simulator._geo)
    ell_sign: np.ndarray  # (M,) +1 (lane A, l = l_ax) / -1 (lane B, l = L_c - l_ax)
    ell_ofs: np.ndarray  # (M,) 0 (A) / L_c (B)


@dataclass(frozen=True)
class _SepConsts:
    """Per-batch LOS thresholds in the partner-major layout of :func:`safety.distance_jmajor`."""

    dmin: np.ndarray  # the array these were built from (identity-checked)
    row: np.ndarray  # (M,) D_min of each observer
    pair: np.ndarray | None  # (N, M) max(D_min,i, D_min,j) ("either side"), None if uniform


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
    power: np.ndarray  # (B, N) W
    status: np.ndarray  # (B, N) new status
    truncated: bool  # the horizon T was reached
    exit_continues: bool  # env.exit_continues: a valid exit is a truncation (D56)

    @property
    def terminal(self) -> np.ndarray:
        """(B, N) bool, the slots whose DQN target is y = r: the same array as ``done``, since
        every way of leaving the flight is terminal (D20); reaching the horizon is not. With
        ``env.exit_continues`` (model §19 A8, D56) a valid exit is not terminal either: the
        corridor is a segment of a longer flight, and its target bootstraps from the state at
        the exit (:meth:`Simulator.observe_at_exit`)."""
        if not self.exit_continues:
            return self.done
        return self.done & (self.status != VALID_EXIT)

    @property
    def exit_truncated(self) -> np.ndarray:
        """(B, N) bool, the slots that left the flight in this step without a terminal target
        (valid exits under ``env.exit_continues``; all False otherwise)."""
        return self.done & ~self.terminal


def _count_array(name: str, value: int | np.ndarray) -> np.ndarray:
    """``value`` (an int or a 1-D array of ints, each >= 0) as a 1-D int64 array; a float, a
    bool or a negative count is refused with a message naming ``name`` (no silent truncation).
    """
    arr = np.atleast_1d(np.asarray(value))
    if arr.dtype == bool or not np.issubdtype(arr.dtype, np.integer):
        raise TypeError(f"{name} = {value!r} must be an int or a 1-D array of ints (aircraft "
                        f"per episode, >= 0); got dtype {arr.dtype}")
    if np.any(arr < 0):
        raise ValueError(f"{name} = {value!r} must be >= 0 (aircraft per episode)")
    return arr.astype(np.int64)


class Simulator:
    """The corridor world of model §1-11 for a batch of episodes.

    ``reset`` / ``observe`` / ``step`` are pure functions of (state, explicit Generator).
    """

    def __init__(self, cfg: EnvConfig | None = None, corridor: Corridor | None = None) -> None:
        if cfg is not None and not isinstance(cfg, EnvConfig):
            hint = " (pass config.env)" if hasattr(cfg, "env") else ""
            raise TypeError(f"Simulator(cfg): cfg is a {type(cfg).__name__}; allowed: an "
                            f"EnvConfig or None{hint}")
        self.cfg = cfg if cfg is not None else EnvConfig()
        self.corridor = corridor if corridor is not None else Corridor.from_config(self.cfg)
        self.kp = dynamics.KinematicParams.from_config(self.cfg)
        self.power_model = PowerModel(self.cfg.uav, self.cfg.evtol)
        self.obs_dim = sensing.obs_dim(self.cfg.sensing)
        self._commanded = self.cfg.dynamics.velocity_model == "commanded"
        self._pulse = self.cfg.dynamics.gamma_model == "pulse"
        self._volume = self.cfg.safety.volume  # D86: the LOS volume (safety.los_distance)
        self._band = float(self.cfg.safety.vertical_band_m)
        self._bursts = self.cfg.surveillance.bursts  # D88: the burst-dropout channel
        self._consts: _AgentConsts | None = None
        self._sep: _SepConsts | None = None
        cor = self.corridor
        # corridor geometry of the step as one product: rows (w_ax, z, w_ax, l_ax) of A p, from
        # which per-aircraft offsets give the lane's lateral offset w, the height h above the
        # layer, the corridor's lateral offset w_ax and the axis coordinate l_ax
        # (Corridor.corridor_coords and lane_coords_from_axis, regrouped)
        ad = np.array([cor.axis_d[0], cor.axis_d[1], 0.0])
        sd = np.array([cor.axis_s[0], cor.axis_s[1], 0.0])
        self._geo = np.stack([sd, [0.0, 0.0, 1.0], sd, ad])
        entry = np.array([cor.entry_xy[0], cor.entry_xy[1], 0.0])
        self._geo_entry = self._geo @ entry
        f64 = np.float64
        self._k = SimpleNamespace(  # 0-d arrays: bound faster than Python floats by numpy
            active=np.array(ACTIVE, dtype=np.int8), zero=np.array(0.0),
            length=np.array(cor.axis_length),
            lat=np.array([[cor.lane_width / 2], [cor.lane_height / 2], [cor.half_span]]),
            d_col=np.array(self.cfg.safety.d_col_m, dtype=f64),
            dt=None if self.kp.dt == 1.0 else np.array(self.kp.dt),
            codes={code: np.array(code, dtype=np.int8) for code in range(len(STATUS_NAMES))},
        )

    def _agent_consts(self, state: SimState) -> _AgentConsts:
        c = self._consts
        if c is None or c.kind is not state.kind or c.lane is not state.lane:
            kind = state.kind.reshape(-1).astype(np.intp)
            lane = state.lane.reshape(-1).astype(np.intp)
            cor = self.corridor
            climbs = self.power_model.power_kind_table[:, VERTICAL] == CLIMB
            lane_dir = np.ascontiguousarray(cor.d[kind, lane].T)
            lane_a = LANE_DIRECTION[lane] > 0
            geo_off = np.repeat(self._geo_entry[:, None], kind.size, axis=1)
            geo_off[0] += cor.lane_offsets[lane]
            geo_off[1] += cor.layer_z[kind]
            c = _AgentConsts(
                kind=state.kind, lane=state.lane, kp=self.kp.gather(kind),
                power=self.power_model.gather(kind),
                climb_sign=np.where(climbs[kind], 1.0, -1.0),
                lane_dir=lane_dir, lane_dir_z=bool(np.any(lane_dir[2] != 0)), geo_off=geo_off,
                ell_sign=np.where(lane_a, 1.0, -1.0),
                ell_ofs=np.where(lane_a, 0.0, cor.axis_length))
            self._consts = c
        return c

    def _sep_consts(self, state: SimState) -> _SepConsts:
        c = self._sep
        if c is None or c.dmin is not state.dmin:
            b, n = state.shape
            dmin = np.asarray(state.dmin, dtype=float)
            pair = None
            if not np.all(dmin == dmin[:, :1]):
                # pair[j, b N + i] = max(D_min of i, D_min of j) within episode b
                pair = np.maximum(dmin[None, :, :], dmin.T[:, :, None]).reshape(n, b * n)
            c = _SepConsts(dmin=state.dmin, row=dmin.reshape(-1), pair=pair)
            self._sep = c
        return c

    # ------------------------------------------------------------------ configuration views
    def with_surveillance(self, surv: SurveillanceConfig) -> Simulator:
        """The same world under other observation settings (e.g. the ``ideal`` preset)."""
        return Simulator(self.cfg.replace(surveillance=surv), self.corridor)

    def obs_scale(self, kind: int) -> np.ndarray:
        """Fixed multiplicative input scaling of a type's policy (model §7 [A]).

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
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng = {rng!r} must be a numpy.random.Generator (e.g. "
                            "np.random.default_rng(seed)); every draw takes an explicit one")
        ne = _count_array("n_evtol", n_evtol)
        nu = _count_array("n_uav", n_uav)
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
            s = np.asarray(separation_m)
            if s.dtype == bool or not (np.issubdtype(s.dtype, np.integer)
                                       or np.issubdtype(s.dtype, np.floating)):
                raise TypeError(f"separation_m = {separation_m!r} must be None, a number or a "
                                f"length-{b} array of numbers (m)")
            if s.ndim > 1 or (s.ndim == 1 and s.size != b):
                raise ValueError(f"separation_m has shape {s.shape}; allowed: None, a number or "
                                 f"a 1-D array of length B = {b} (one threshold per episode)")
            s = np.broadcast_to(s.astype(float), (b,))
            if not np.all((s > sc.d_col_m) & (s <= SEPARATION_MAX_M)):  # NaN fails too
                raise ValueError(f"separation_m = {s.tolist()} is out of range; allowed "
                                 f"(D_col = {sc.d_col_m} m, {SEPARATION_MAX_M:g} m] (D67)")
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
        if self.cfg.traffic.start_separated:  # D85: drawn after the paper's, so off = unchanged
            pos = traffic.separate_start(rng, pos, kind, lane, status != ABSENT, dmin,
                                         self.corridor, self.cfg)
        # the initial command is the initial velocity v(0) = V(0) d_g (eq:initial_speed); the
        # arrays are never written in place, so both fields may share one
        return SimState(pos=pos, vel=vel, energy=energy, kind=kind, lane=lane, status=status,
                        dmin=dmin, t=0, dist=safety.pairwise_distance(pos),
                        vel_cmd=vel if self._commanded else None,
                        link_bad=self._links(None, rng, (b, n)) if self._bursts else None)

    # ------------------------------------------------------------------ LOS and links
    def los_matrices(self, state: SimState, present: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(los_dir, los_pair, col_pair)`` (B, N, N) of ``state``'s true positions among the
        slots ``present`` (default: the active ones), in this world's LOS volume
        (:func:`aamrepro.sim.safety.los_pairs`, model §9, D86): what :meth:`step` counts."""
        dist = state.dist if state.dist is not None else safety.pairwise_distance(state.pos)
        return safety.los_pairs(state.pos, dist, np.asarray(state.dmin, dtype=float),
                                state.active if present is None else present,
                                self.cfg.safety.d_col_m, self._volume, self._band)

    def _links(self, link_bad: np.ndarray | None, rng: np.random.Generator,
               shape: tuple[int, int]) -> np.ndarray | None:
        """The burst channel's link states after one step (model §5, D88): None without
        bursts (no draw); from None, a draw of the stationary distribution (P(bad) = r); else
        one Markov step, bad -> good with 1 / L and good -> bad with r / ((1 - r) L). One
        (B, N, N) block of uniforms per call, from a stream seeded by ``rng``'s state without
        drawing from it (:func:`_channel_rng`): every other draw of the episode is that of the
        same seed without bursts, so the degradation levels share their traffic and noise."""
        surv = self.cfg.surveillance
        if not surv.bursts:
            return None
        b, n = shape
        # 24-bit uniforms k 2**-24 from raw words (draws.below's integer test): u < p iff
        # k < ceil(p 2**24); a bad link stays bad with 1 - P(bad -> good)
        k = draws.raw_bits(_channel_rng(rng), b * n * n).reshape(b, n, n) >> _SHIFT8
        p_gb, p_bg = surv.burst_transitions()
        if link_bad is None or link_bad.shape != (b, n, n):
            return k < _bits_threshold(surv.burst_dropout_rate)
        thr = np.where(link_bad, _bits_threshold(1.0 - p_bg), _bits_threshold(p_gb))
        return k < thr

    # ------------------------------------------------------------------ observe
    def observe(self, state: SimState, rng: np.random.Generator) -> sensing.Observation:
        """Step (1): the raw d_s-vector of every slot (model §7), with noise, delay and dropout."""
        return sensing.observe(state.pos, state.vel, state.energy, state.active, state.dmin,
                               rng, self.cfg.surveillance, self.cfg.sensing, dist=state.dist,
                               link_bad=state.link_bad)

    def observe_at_exit(self, state: SimState, exited: np.ndarray, rng: np.random.Generator
                        ) -> np.ndarray:
        """(B, N, d_s) observations of the slots ``exited`` as if they were still flying, at
        ``state`` (the state after the step in which they left): what a DQN target bootstraps
        from when a valid exit is a truncation (``env.exit_continues``, model §19 A8, D56).

        Their neighbours are the aircraft still flying and the others that left in the same
        step; the rows of the other slots are zero. Draws one observation block of
        :meth:`observe` from ``rng`` (callers draw it only on steps with such exits, so a run
        without ``exit_continues`` never does).
        """
        exited = np.asarray(exited, dtype=bool)
        obs = sensing.observe(state.pos, state.vel, state.energy, state.active | exited,
                              state.dmin, rng, self.cfg.surveillance, self.cfg.sensing,
                              dist=state.dist, link_bad=state.link_bad).obs
        obs[~exited] = 0.0
        return obs

    # ------------------------------------------------------------------ step
    def step(self, state: SimState, actions: np.ndarray,
             rng: np.random.Generator) -> tuple[SimState, StepResult]:
        """Steps (3)-(9) for all episodes at once. ``actions`` (B, N) ints in 0..13; entries of
        inactive slots are ignored.

        Internally the M = B N slots are flat and vectors component-major (3, M); the new
        ``pos``/``vel`` are (B, N, 3) views of such buffers, and ``distance``, ``los_pair`` and
        ``collision_pair`` (B, N, N) views of the partner-major matrices of
        :func:`safety.distance_jmajor` (the values are those of the documented layout).
        """
        a = check_actions(actions, state.shape)
        # one reduction, not an isfinite pass: a NaN or inf anywhere makes the sum non-finite
        if not math.isfinite(state.pos.sum()):
            raise ValueError("state.pos holds NaN or inf; allowed: finite positions (m), as "
                             "reset and step produce them")
        b, n = state.shape
        m = b * n
        k = self._k
        acted = state.status.reshape(m) == k.active
        idle = None if np.count_nonzero(acted) == m else ~acted
        a = a.reshape(m)
        if idle is not None:
            a = a.copy()
            a[idle] = 0
        c = self._agent_consts(state)
        sep = self._sep_consts(state)
        pos_t = state.pos.reshape(m, 3).T
        vel_t = state.vel.reshape(m, 3).T
        cmd_t = vel_t if state.vel_cmd is None else state.vel_cmd.reshape(m, 3).T
        groups = dynamics.ActionGroups.of(a)

        # (3)-(5) dynamics: the actions act on the command (world v2) or on the last realised
        # velocity (state reading); process noise and drag give the realised velocity
        if self._pulse:
            cmd_t = dynamics.level_off_t(cmd_t, a)
        vel_a = dynamics.apply_actions_t(cmd_t, a, c.kp, groups)
        vel_n = dynamics.process_update_t(vel_a, dynamics.process_normals(rng, m),
                                          self.cfg.process_noise)
        if idle is not None:
            np.copyto(vel_n, vel_t, where=idle)
            if self._commanded:
                np.copyto(vel_a, cmd_t, where=idle)
        pos_n = pos_t + (vel_n if k.dt is None else vel_n * k.dt)
        if idle is not None:
            np.copyto(pos_n, pos_t, where=idle)

        # (6) energy, at the post-action velocity (docs/deviations.md D4)
        vert = groups.members(VERTICAL, CONTROLLED_LANDING + 1)  # 3, then the landings 4, 5
        vsign = np.full(vert.size, -1.0)
        n_vert = groups.counts[VERTICAL]
        if n_vert:
            vsign[:n_vert] = c.climb_sign[vert[:n_vert]]
        power = self.power_model.grouped_power(np.hypot(vel_a[0], vel_a[1]), vel_a[2], c.power,
                                               groups.members(1, VERTICAL), vert, vsign)
        if idle is not None:
            power[idle] = 0.0
        energy_n = state.energy.reshape(m) - (power if k.dt is None else power * k.dt)
        # the battery floors at zero: the last step's overdraft is not stored energy (D69)
        np.maximum(energy_n, k.zero, out=energy_n)

        # (7) safety on the new true positions, among the aircraft that flew this step
        dist3 = safety.distance_jmajor(pos_n, b, n)  # [j, b, i] = d_ij
        dist = dist3.reshape(n, m)
        # the LOS test's distance: dist itself under the paper's sphere, the horizontal distance
        # within the vertical band under the cylinder (safety.los_distance_jmajor, D86)
        sep_d = dist if self._volume == "sphere" else safety.los_distance_jmajor(
            pos_n, b, n, dist3, self._volume, self._band).reshape(n, m)
        # pairs that count: both flew this step and i != j. With everyone flying, the diagonal
        # is cleared by index; otherwise one (N, B, N) mask (partner side by np.repeat, which
        # is several times cheaper than an & with an operand broadcast along the inner axis),
        # rather than a copy of the distances with +inf at the aircraft that did not fly
        los = np.less(sep_d, sep.row)  # los[j, i] = d_ij < D_min of i (eq:pairwise_los_indicator)
        los_pair = los if sep.pair is None else np.less(sep_d, sep.pair)
        col = np.less(dist, k.d_col)  # eq:pairwise_collision_indicator
        flags = (los, col) if sep.pair is None else (los, los_pair, col)
        diag = _diag_index(b, n)
        if idle is None:
            for f in flags:
                f.reshape(-1)[diag] = False
        else:
            act2 = acted.reshape(b, n)
            pair_ok = np.repeat(act2.T.reshape(-1), n).reshape(n, m)  # partner j flew
            ok3 = pair_ok.reshape(n, b, n)
            ok3 &= act2  # observer i flew
            pair_ok.reshape(-1)[diag] = False
            for f in flags:
                f &= pair_ok
        los_count = safety.count_partners(los)
        col_count = safety.count_partners(col)

        # corridor status (Corridor.lane_coords_from_axis / in_lane / exit_status /
        # out_of_corridor_axis on the rows of one product, see __init__)
        geo = np.matmul(self._geo, pos_n)
        geo -= c.geo_off  # rows: w (lane), h, w_ax, l_ax
        ell = geo[3] * c.ell_sign
        ell += c.ell_ofs
        if idle is not None:
            ell[idle] = np.nan  # every test on l below is False for the aircraft that did not fly
        ok = np.abs(geo[0:3], out=geo[0:3]) <= k.lat  # |w| <= W/2, |h| <= H/2, |w_ax| <= span
        behind = ell < k.zero
        beyond = ell > k.length
        lat_ok = ok[0] & ok[1]
        inside_l = ell <= k.length
        inside_l &= ~behind
        in_lane = inside_l & lat_ok
        valid_exit = beyond & lat_ok
        invalid_exit = beyond & ~lat_ok
        invalid_exit |= behind
        if self.cfg.reward.valid_exit_in_lane:
            in_lane |= valid_exit
        ooc = ~(ok[1] & ok[2])
        ooc &= inside_l

        # (8) reward (reward.alignment on the flat components, then reward.reward)
        d = c.lane_dir
        dot = vel_n[0] * d[0]
        dot += vel_n[1] * d[1]
        if c.lane_dir_z:
            dot += vel_n[2] * d[2]
        speed = dynamics.norm_t(vel_n)
        if self.cfg.reward.progress:  # D80: alpha = v.d / max(|v|, V0)
            np.maximum(speed, c.kp.v0, out=speed)
        alpha = np.divide(dot, speed, out=dot, where=speed > k.zero)  # v = 0: dot = 0
        if idle is not None:
            alpha[idle] = 0.0
        r = reward(alpha, in_lane, los_count, col_count, self.cfg.reward,
                   a != 0 if self.cfg.reward.maneuver_cost else None)  # D57; a = 0 if idle
        if idle is not None:
            r[idle] = 0.0

        # (9) terminations, in priority order (highest priority written last)
        codes = k.codes
        status = state.status.reshape(m).copy()
        np.copyto(status, codes[INVALID_EXIT], where=invalid_exit)
        np.copyto(status, codes[VALID_EXIT], where=valid_exit)
        np.copyto(status, codes[ENERGY_DEPLETED], where=energy_n <= k.zero)
        if groups.counts[CONTROLLED_LANDING]:
            np.copyto(status, codes[CONTROLLED_LANDED], where=a == CONTROLLED_LANDING)
        if groups.counts[EMERGENCY_LANDING]:
            np.copyto(status, codes[EMERGENCY_LANDED], where=a == EMERGENCY_LANDING)
        if self.cfg.safety.collision_ends_flight:
            np.copyto(status, codes[COLLIDED], where=col_count.astype(bool))
        done = status != k.active
        if idle is not None:  # a finished aircraft keeps its status (e.g. depleted energy)
            np.copyto(status, state.status.reshape(m), where=idle)
            done &= acted

        t = state.t + 1
        bn, bnn = (b, n), (n, b, n)
        status = status.reshape(bn)
        done = done.reshape(bn)
        new = _build(SimState, pos=pos_n.T.reshape(b, n, 3), vel=vel_n.T.reshape(b, n, 3),
                     energy=energy_n.reshape(bn), kind=state.kind, lane=state.lane,
                     status=status, dmin=state.dmin, t=t, dist=dist3.transpose(1, 0, 2),
                     vel_cmd=vel_a.T.reshape(b, n, 3) if self._commanded else None,
                     link_bad=self._links(state.link_bad, rng, (b, n)) if self._bursts
                     else None)
        res = _build(
            StepResult,
            reward=r.reshape(bn), los_count=los_count.reshape(bn),
            collision_count=col_count.reshape(bn),
            los_pair=los_pair.reshape(bnn).transpose(1, 0, 2),
            collision_pair=col.reshape(bnn).transpose(1, 0, 2), distance=new.dist,
            in_lane=in_lane.reshape(bn), out_of_corridor=ooc.reshape(bn),
            alignment=alpha.reshape(bn), acted=acted.reshape(bn), done=done,
            power=power.reshape(bn), status=status, truncated=t >= self.cfg.horizon,
            exit_continues=self.cfg.exit_continues,
        )
        return new, res

    # ------------------------------------------------------------------ conveniences
    def all_done(self, state: SimState) -> np.ndarray:
        """(B,) episodes with no active agent or at the horizon."""
        return ~state.active.any(-1) | (state.t >= self.cfg.horizon)
