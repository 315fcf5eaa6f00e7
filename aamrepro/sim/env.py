"""The PettingZoo ``ParallelEnv`` over one episode of the vectorised :class:`Simulator`.

One ``step`` is one simulator step of model §4: the live agents' actions (model §8, indices 0-13)
are applied simultaneously, the world advances by dt, every agent's reward (model §10), safety
counts (model §9) and termination (model §11) are returned, and the survivors observe the new state
(model §5, §7). Observations are the raw d_s = 28 vector of model §7 (float32, SI units; 29 with
the separation ablation); the policy's fixed input scaling lives in the policy, not here, unless
``normalize_obs=True`` asks the env for it (below).

Conventions (the simulator's, documented here for users of the wrapper):

- Agents are ``evtol_0 .. evtol_{n_evtol-1}, uav_0 .. uav_{n_uav-1}``, the simulator's slot
  order (eVTOLs first, eq:aircraft_type_assignment). ``possible_agents`` never changes;
  ``agents`` shrinks as aircraft finish (land, exit, collide, run out of energy).
- ``step`` returns entries for exactly the agents alive at the start of the step. An agent that
  finished during the step has ``terminations[agent] = True`` and an all-zero observation
  (model §11: terminal transitions use y = r, so it is never bootstrapped). At the horizon T
  (model §11, 50 steps) every agent still flying gets ``truncations[agent] = True`` with its
  real observation (truncation bootstraps).
- Randomness: the env owns one ``numpy.random.Generator``; ``reset(seed=s)`` replaces it by
  ``np.random.default_rng(s)``, ``reset()`` keeps drawing from it (the first seedless reset
  uses ``make_env``'s ``seed``). Nothing touches numpy's global RNG.

For MARL libraries (issue 14 item 4):

- Infos are numeric by default (TorchRL's ``PettingZooWrapper`` turns every info value into a
  tensor and fails on strings): ``type``, ``lane`` and ``status`` are integer codes, indices
  into ``TYPE_NAMES``, ``LANE_NAMES`` and ``STATUS_NAMES`` (re-exported here).
  ``info_strings=True`` puts the names there instead (the readable form of version 0.1).
- Action masks follow PettingZoo's convention: ``infos[agent]["action_mask"]`` is an int8
  vector of 14, 1 for the actions in ``allowed_actions`` (``dqn.allowed_actions`` of a
  ``Config``; default all 14, docs/deviations.md D13). The observation stays a ``Box`` (so that
  SuperSuit's Box-only wrappers such as ``black_death`` apply); TorchRL's wrapper reads the mask
  from the infos and exposes it as ``(group, "action_mask")`` and in its action spec. Stepping a
  masked action for a live agent raises ``ValueError`` naming the agent and the allowed set.
- Actions for agents not in ``agents`` (finished ones, as SuperSuit's ``black_death`` and
  TorchRL's wrapper keep sending) are ignored, whatever their value. ``step`` after every agent
  has finished is a no-op that returns five empty dicts (``black_death`` steps once more before
  it notices the end); only ``step`` before the first ``reset`` raises.
- ``normalize_obs=True``: observations are the raw vector times ``Simulator.obs_scale(kind)``
  (the fixed scaling of model §7 [A] that the policies apply: positions / L_c, velocities / V0
  of the observer's type, energy / E_max, tau / tau_max), clipped to
  ``[-OBS_BOUND, OBS_BOUND]`` (10; in the default world the scaled values stay within about
  6), in a ``Box(-OBS_BOUND, OBS_BOUND)``. Off by default (raw 28-vector, unbounded ``Box``).
- ``render_mode="rgb_array"``: a top view and a side view of the corridor with the aircraft,
  the lanes and the LOS pairs, (560, 1000, 3) uint8 (:mod:`aamrepro.sim.render`; matplotlib is
  imported only then). ``"ansi"``: a text summary. ``"human"`` is not supported (no window):
  record ``rgb_array`` frames instead.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from aamrepro.config import (
    Config,
    ConfigError,
    DQNConfig,
    EnvConfig,
    apply_surveillance,
    world_overrides,
)
from aamrepro.sim import safety
from aamrepro.sim.actions import ACTION_NAMES, N_ACTIONS
from aamrepro.sim.core import ACTIVE, EVTOL, STATUS_NAMES, TYPE_NAMES, UAV, SimState, Simulator
from aamrepro.sim.corridor import LANE_NAMES
from aamrepro.sim.reward import alignment
from aamrepro.sim.sensing import Observation

__all__ = ["CorridorParallelEnv", "make_env", "ENV_NAME", "OBS_BOUND", "TYPE_NAMES",
           "LANE_NAMES", "STATUS_NAMES"]

ENV_NAME = "aamrepro_corridor_v0"
#: Bound of the normalised observations (``normalize_obs=True``): scaled values are clipped to
#: ``[-OBS_BOUND, OBS_BOUND]``.
OBS_BOUND: float = 10.0


def _check_count(name: str, value: object) -> int:
    """A non-negative Python/numpy integer (bools rejected)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} = {value!r} must be a non-negative integer")
    if value < 0:
        raise ValueError(f"{name} = {value!r} must be a non-negative integer (>= 0)")
    return int(value)


class CorridorParallelEnv(ParallelEnv):
    """Multi-agent corridor conflict resolution (model §1-11) as a PettingZoo ParallelEnv.

    Built by :func:`make_env`; see the module docstring for the step, termination and seeding
    conventions. Per-agent infos (after ``reset`` and every ``step``) hold:

    ``type`` (code of ``TYPE_NAMES``: 0 uav, 1 evtol), ``lane`` (code of ``LANE_NAMES``),
    ``slot`` (simulator index),
    ``t`` (steps taken), ``position`` and ``velocity`` (true, (3,) float64, m and m/s, local ENU),
    ``energy`` (true, J), ``in_lane`` (I_lane as rewarded, model §10), ``out_of_corridor``
    (model §2), ``los_count`` (L_i) and ``collision_count`` (C_i) (model §9), ``status`` (code of
    ``STATUS_NAMES``: 0 active, 1 valid_exit, 2 invalid_exit, 3 emergency_landing,
    4 controlled_landing, 5 collided, 6 energy_depleted), ``dmin_m`` (the agent's own LOS
    threshold), ``alignment``
    (alpha = v_hat . d, model §10; (v . d) / max(|v|, V0) under ``reward.progress``, D80),
    ``risk`` (observed LOS risk of the observation just returned,
    model §9 [A]; 0 once finished), ``power_w`` (power drawn in the step, model §6), ``action``
    (the action index applied in the step; -1 after ``reset``) and ``action_mask`` (int8 (14,),
    1 = allowed, see the module docstring). Every value is a number or a numeric array;
    ``info_strings=True`` gives ``type``, ``lane`` and ``status`` as their names instead.
    """

    metadata: dict[str, Any] = {"name": ENV_NAME, "render_modes": ["ansi", "rgb_array"],
                                "render_fps": 4}

    def __init__(self, n_evtol: int, n_uav: int, separation_m: float | None = None,
                 cfg: EnvConfig | None = None, seed: int | None = None,
                 render_mode: str | None = None, *, info_strings: bool = False,
                 allowed_actions: Sequence[int] | None = None,
                 normalize_obs: bool = False) -> None:
        self.n_evtol = _check_count("n_evtol", n_evtol)
        self.n_uav = _check_count("n_uav", n_uav)
        if self.n_evtol + self.n_uav < 1:
            raise ValueError("an episode needs at least one aircraft (n_evtol + n_uav >= 1)")
        self.cfg = cfg if cfg is not None else EnvConfig()
        if not isinstance(self.cfg, EnvConfig):
            raise TypeError(f"cfg must be an EnvConfig, got {type(self.cfg).__name__}")
        d_col = self.cfg.safety.d_col_m
        if separation_m is not None:
            if isinstance(separation_m, (bool, np.bool_)) or not isinstance(separation_m,
                                                                              numbers.Real):
                raise ValueError(f"separation_m = {separation_m!r} must be None (training draw) "
                                 f"or a number of metres > D_col = {d_col:g} m")
            separation_m = float(separation_m)
            if not np.isfinite(separation_m) or separation_m <= d_col:
                raise ValueError(f"separation_m = {separation_m!r} must be finite and > D_col = "
                                 f"{d_col:g} m")
        self.separation_m = separation_m
        if render_mode == "human":
            raise ValueError("render_mode = 'human' is not supported (the env opens no window); "
                             "use render_mode='rgb_array' and show or save the frames (e.g. as a "
                             f"video), or 'ansi'; allowed: None or {self.metadata['render_modes']}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode = {render_mode!r}; allowed: None or "
                             f"{self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.info_strings = bool(info_strings)
        self.normalize_obs = bool(normalize_obs)
        acts = tuple(range(N_ACTIONS)) if allowed_actions is None else allowed_actions
        try:
            acts = tuple(int(a) for a in np.asarray(acts).reshape(-1))
        except (TypeError, ValueError) as err:
            raise ConfigError(f"allowed_actions = {allowed_actions!r} must be a sequence of "
                              f"action indices in 0..{N_ACTIONS - 1}") from err
        #: The actions agents may take (sorted; ``dqn.allowed_actions``, docs/deviations.md D13).
        self.allowed_actions: tuple[int, ...] = DQNConfig(allowed_actions=acts).allowed_actions
        self._action_mask = np.zeros(N_ACTIONS, dtype=np.int8)
        self._action_mask[list(self.allowed_actions)] = 1

        self.sim = Simulator(self.cfg)
        self.horizon = int(self.cfg.horizon)
        # Feasibility check up front (the traffic error does not depend on the draw), on a
        # throwaway generator so the env's own stream is untouched.
        self.sim.reset(np.random.default_rng(0), self.n_evtol, self.n_uav, self.separation_m)

        self.possible_agents: list[str] = (
            [f"evtol_{i}" for i in range(self.n_evtol)] + [f"uav_{i}" for i in range(self.n_uav)])
        self.agents: list[str] = []
        self._slot: dict[str, int] = {a: i for i, a in enumerate(self.possible_agents)}
        self.obs_dim = int(self.sim.obs_dim)
        kinds = [EVTOL] * self.n_evtol + [UAV] * self.n_uav
        #: (N, d_s) float32 per-slot input scaling (``normalize_obs``; model §7 [A]).
        self._obs_scale = np.stack([self.sim.obs_scale(k) for k in kinds]).astype(np.float32)
        bound = OBS_BOUND if self.normalize_obs else np.inf
        # Built once: observation_space(agent) / action_space(agent) return these objects.
        self.observation_spaces: dict[str, spaces.Box] = {
            a: spaces.Box(-bound, bound, (self.obs_dim,), np.float32)
            for a in self.possible_agents}
        self.action_spaces: dict[str, spaces.Discrete] = {
            a: spaces.Discrete(N_ACTIONS) for a in self.possible_agents}
        n = len(self.possible_agents)
        self.state_space = spaces.Box(-np.inf, np.inf, (6 * n,), np.float32)

        self._rng = np.random.default_rng(_check_seed(seed))
        self._state: SimState | None = None
        self._obs: Observation | None = None

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Box:
        """``Box(-inf, inf, (d_s,), float32)``, d_s = 28 (model §7), or
        ``Box(-OBS_BOUND, OBS_BOUND, ...)`` with ``normalize_obs``; the same object every call."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        """``Discrete(14)`` in the order of model §8; the same object every call."""
        return self.action_spaces[agent]

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray],
                                                               dict[str, dict[str, Any]]]:
        """Draw a new episode (model §3 traffic, thresholds as in training when ``separation_m``
        is None, model §9) and return ``(observations, infos)`` for every agent.

        ``seed`` re-seeds the env's generator; ``options`` is accepted and ignored.
        """
        if seed is not None:
            self._rng = np.random.default_rng(_check_seed(seed))
        state = self.sim.reset(self._rng, self.n_evtol, self.n_uav, self.separation_m)
        expect = np.array([EVTOL] * self.n_evtol + [UAV] * self.n_uav)
        if not np.array_equal(state.kind[0], expect):  # the naming relies on the slot order
            raise RuntimeError("Simulator slot order is not eVTOLs first, then UAVs")
        obs = self.sim.observe(state, self._rng)
        self._state, self._obs = state, obs
        self.agents = list(self.possible_agents)

        n = len(self.possible_agents)
        kind = state.kind[0].astype(np.intp)
        lane = state.lane[0].astype(np.intp)
        corr = self.sim.corridor
        active = state.active[0]
        in_lane = corr.in_lane(corr.lane_coords(state.pos[0], kind, lane)) & active
        ooc = corr.out_of_corridor(state.pos[0], kind) & active
        alpha = alignment(state.vel[0], corr.d[kind, lane],
                          self.sim.kp.v0[kind] if self.cfg.reward.progress else None)  # D80
        los_dir, _, col = safety.los_pairs(state.pos[0], state.dist[0], state.dmin[0], active,
                                           self.cfg.safety.d_col_m, self.cfg.safety.volume,
                                           self.cfg.safety.vertical_band_m)  # D86
        per = {
            "in_lane": in_lane, "out_of_corridor": ooc, "alignment": alpha,
            "los_count": np.count_nonzero(los_dir, -1),
            "collision_count": np.count_nonzero(col, -1),
            "power": np.zeros(n), "action": np.full(n, -1),
        }
        observations = {a: self._observation(obs, self._slot[a]) for a in self.agents}
        infos = {a: self._info(a, per) for a in self.agents}
        return observations, infos

    def _observation(self, obs: Observation, i: int) -> np.ndarray:
        """Slot ``i``'s observation: raw, or scaled and clipped with ``normalize_obs``."""
        o = obs.obs[0, i]
        if not self.normalize_obs:
            return o.copy()
        return np.clip(o * self._obs_scale[i], -OBS_BOUND, OBS_BOUND).astype(np.float32)

    # ------------------------------------------------------------------ step
    def _parse_actions(self, actions: dict[str, Any]) -> np.ndarray:
        """Validate ``actions`` and return the (1, N) action array of the simulator."""
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict agent -> int in 0..{N_ACTIONS - 1}, got "
                             f"{type(actions).__name__}")
        unknown = [a for a in actions if a not in self._slot]
        if unknown:
            raise ValueError(f"unknown agent(s) {unknown!r}; agents are {self.possible_agents}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for live agent(s) {missing}; every live agent needs an "
                             f"action in 0..{N_ACTIONS - 1}")
        out = np.zeros((1, len(self.possible_agents)), dtype=np.intp)
        for agent in actions.keys() - set(self.agents):  # finished: ignored, if valid (D68)
            value = actions[agent]
            if isinstance(value, np.ndarray) and value.shape in ((), (1,)):
                value = value.reshape(()).item()
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral) \
                    or not 0 <= int(value) < N_ACTIONS:
                raise ValueError(f"action of finished agent {agent} = {value!r} is not an "
                                 f"action; allowed an integer in 0..{N_ACTIONS - 1} (ignored)")
        for agent in self.agents:
            value = actions[agent]
            if isinstance(value, np.ndarray) and value.shape in ((), (1,)):
                value = value.reshape(()).item() if value.dtype.kind in "iu" else value
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
                raise ValueError(f"action of {agent} = {value!r} ({type(value).__name__}) must be "
                                 f"an integer in 0..{N_ACTIONS - 1}")
            if not 0 <= int(value) < N_ACTIONS:
                raise ValueError(f"action of {agent} = {int(value)} is out of range; allowed "
                                 f"0..{N_ACTIONS - 1}")
            if not self._action_mask[int(value)]:
                raise ValueError(f"action of {agent} = {int(value)} ({ACTION_NAMES[int(value)]}) "
                                 f"is masked out; allowed actions {list(self.allowed_actions)} "
                                 "(allowed_actions / dqn.allowed_actions; infos[agent]"
                                 "['action_mask'])")
            out[0, self._slot[agent]] = int(value)
        return out

    def step(self, actions: dict[str, Any]) -> tuple[
            dict[str, np.ndarray], dict[str, float], dict[str, bool], dict[str, bool],
            dict[str, dict[str, Any]]]:
        """One simulator step (model §4) for the live agents; returns
        ``(observations, rewards, terminations, truncations, infos)`` for the agents alive at
        the start of the step, then removes the ones that terminated or were truncated.

        Actions of agents not in ``agents`` are ignored. Once no agent is left, ``step`` is a
        no-op returning five empty dicts (what SuperSuit's ``black_death`` relies on).
        """
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if not self.agents:
            if not isinstance(actions, dict):
                raise ValueError(f"actions must be a dict agent -> int in 0..{N_ACTIONS - 1}, "
                                 f"got {type(actions).__name__}")
            return {}, {}, {}, {}, {}
        a = self._parse_actions(actions)
        state, res = self.sim.step(self._state, a, self._rng)
        obs = self.sim.observe(state, self._rng)
        self._state, self._obs = state, obs

        per = {
            "in_lane": res.in_lane[0], "out_of_corridor": res.out_of_corridor[0],
            "alignment": res.alignment[0], "los_count": res.los_count[0],
            "collision_count": res.collision_count[0], "power": res.power[0], "action": a[0],
        }
        live = self.agents
        done = res.done[0]
        truncated = bool(res.truncated)
        observations, rewards, terminations, truncations, infos = {}, {}, {}, {}, {}
        for agent in live:
            i = self._slot[agent]
            observations[agent] = self._observation(obs, i)
            rewards[agent] = float(res.reward[0, i])
            terminations[agent] = bool(done[i])
            truncations[agent] = truncated and not bool(done[i])
            infos[agent] = self._info(agent, per)
        self.agents = [ag for ag in live if not (terminations[ag] or truncations[ag])]
        return observations, rewards, terminations, truncations, infos

    def _info(self, agent: str, per: dict[str, np.ndarray]) -> dict[str, Any]:
        """The per-agent info dict of the current state (see the class docstring)."""
        s, o = self._state, self._obs
        assert s is not None and o is not None
        i = self._slot[agent]
        kind, lane, status = int(s.kind[0, i]), int(s.lane[0, i]), int(s.status[0, i])
        strings = self.info_strings
        return {
            "type": TYPE_NAMES[kind] if strings else kind,
            "lane": LANE_NAMES[lane] if strings else lane,
            "slot": i,
            "t": int(s.t),
            "position": s.pos[0, i].copy(),
            "velocity": s.vel[0, i].copy(),  # realised (model §5)
            "commanded_velocity": s.command[0, i].copy(),  # v^c (model §4; = velocity if state)
            "energy": float(s.energy[0, i]),
            "in_lane": bool(per["in_lane"][i]),
            "out_of_corridor": bool(per["out_of_corridor"][i]),
            "los_count": int(per["los_count"][i]),
            "collision_count": int(per["collision_count"][i]),
            "status": STATUS_NAMES[status] if strings else status,
            "dmin_m": float(s.dmin[0, i]),
            "alignment": float(per["alignment"][i]),
            "risk": float(o.risk[0, i]),
            "power_w": float(per["power"][i]),
            "action": int(per["action"][i]),
            "action_mask": self._action_mask.copy(),
        }

    # ------------------------------------------------------------------ extras
    def state(self) -> np.ndarray:
        """Global state: true positions (N x 3) then true velocities (N x 3), flattened, float32
        (SI, local ENU; finished aircraft keep their last values)."""
        if self._state is None:
            raise RuntimeError("call reset() before state()")
        s = self._state
        return np.concatenate([s.pos[0].ravel(), s.vel[0].ravel()]).astype(np.float32)

    def render(self) -> str | np.ndarray | None:
        """``render_mode="ansi"``: a one-line-per-aircraft text summary; ``"rgb_array"``: an
        (H, W, 3) uint8 frame (top and side view, :func:`aamrepro.sim.render.draw_frame`);
        None without a render mode or before ``reset``."""
        if self._state is None or self.render_mode is None:
            return None
        s = self._state
        if self.render_mode == "rgb_array":
            from aamrepro.sim.render import draw_frame

            title = (f"{ENV_NAME}  t = {s.t}/{self.horizon} s, live {len(self.agents)}/"
                     f"{len(self.possible_agents)}")
            return draw_frame(self.sim.corridor, s, self.cfg.safety.d_col_m, title=title,
                              volume=self.cfg.safety.volume,
                              band_m=self.cfg.safety.vertical_band_m)
        lines = [f"t = {s.t}/{self.horizon}, live {len(self.agents)}/{len(self.possible_agents)}"]
        for agent in self.possible_agents:
            i = self._slot[agent]
            x, y, z = s.pos[0, i]
            lines.append(f"{agent:>9} {LANE_NAMES[int(s.lane[0, i])]:>9} "
                         f"({x:8.1f}, {y:8.1f}, {z:6.1f}) m  |v| = "
                         f"{np.linalg.norm(s.vel[0, i]):5.1f} m/s  "
                         f"{STATUS_NAMES[int(s.status[0, i])]}")
        return "\n".join(lines)

    def close(self) -> None:
        """Nothing to release."""

    @property
    def active_mask(self) -> np.ndarray:
        """(N,) bool, slots still flying (``status == ACTIVE``)."""
        if self._state is None:
            return np.zeros(len(self.possible_agents), dtype=bool)
        return self._state.status[0] == ACTIVE

    @property
    def action_names(self) -> tuple[str, ...]:
        """Names of the 14 actions (model §8)."""
        return ACTION_NAMES


def _check_seed(seed: object) -> int | None:
    """``seed`` as given if None or a non-negative int; else a ValueError/TypeError naming it."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"seed = {seed!r} must be None or a non-negative integer")
    if seed < 0:
        raise ValueError(f"seed = {seed!r} is out of range; allowed: None or an integer >= 0")
    return int(seed)


def make_env(n_evtol: int, n_uav: int, separation_m: float | None = None,
             surveillance: str | None = "paper", seed: int | None = None,
             config: EnvConfig | Config | None = None,
             render_mode: str | None = None, world: str | None = None, *,
             info_strings: bool = False, allowed_actions: Sequence[int] | None = None,
             normalize_obs: bool = False) -> CorridorParallelEnv:
    """The corridor ParallelEnv with ``n_evtol`` eVTOLs and ``n_uav`` UAVs.

    ``separation_m``: None draws D_min,eVTOL and D_min,UAV ~ U(150, 350) m per episode as in
    training (model §9); a number applies one threshold to both types (testing, model §13).
    ``surveillance``: preset ``"paper"`` (keeps ``config``'s configured surveillance, whose
    defaults are the degraded settings of model §5) or ``"ideal"`` (no observation noise, delay
    or dropout); None behaves as ``"paper"`` (D33, :func:`aamrepro.config.apply_surveillance`).
    ``config``: an ``EnvConfig`` or a full ``Config`` (its ``env`` section); default values
    (world v2) otherwise. ``world``: a world of model §18 (``"v2"`` or ``"literal"``,
    :data:`aamrepro.config.WORLDS`) laid over ``config``; None keeps ``config`` as it is.
    ``seed`` seeds the env's generator for the first seedless ``reset``.
    ``render_mode``: None, ``"ansi"`` or ``"rgb_array"`` (``"human"`` raises: no window).
    ``info_strings``: names instead of integer codes for the ``type``, ``lane`` and ``status``
    infos (off by default: TorchRL needs numeric infos). ``allowed_actions``: the actions the
    agents may take (must include 0), reported as ``infos[agent]["action_mask"]``; None takes
    ``config.dqn.allowed_actions`` when ``config`` is a ``Config``, else all 14.
    ``normalize_obs``: scaled and bounded observations (model §7 [A]; see the module docstring).

    Raises ``ConfigError`` (a ``ValueError``) for an unknown preset, ``ValueError`` for negative
    or non-integer counts, a bad separation or traffic that cannot be placed (model §3).
    """
    if config is None:
        cfg = EnvConfig()
    elif isinstance(config, Config):
        cfg = config.env
        if allowed_actions is None:
            allowed_actions = config.dqn.allowed_actions
    elif isinstance(config, EnvConfig):
        cfg = config
    else:
        raise TypeError(f"config must be an EnvConfig, a Config or None, got "
                        f"{type(config).__name__}")
    if world is not None:
        cfg = Config.from_dict(world_overrides(world), base=Config(env=cfg),
                               path=f"world {world}").env
    if surveillance is not None:
        if not isinstance(surveillance, str):
            raise ConfigError(f"surveillance = {surveillance!r} must be a preset name "
                              "('paper' or 'ideal') or None")
        cfg = apply_surveillance(cfg, surveillance)
    return CorridorParallelEnv(n_evtol, n_uav, separation_m=separation_m, cfg=cfg, seed=seed,
                               render_mode=render_mode, info_strings=info_strings,
                               allowed_actions=allowed_actions, normalize_obs=normalize_obs)
