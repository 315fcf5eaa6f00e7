"""Evaluation policies: the trained DQNs and three baselines the paper never ran (issue 4).

Every policy has the interface of :class:`Policy`: ``act(obs, kind, active, rng) -> actions``
on the raw observation of model §7, vectorised over B episodes x N agents, so that
:mod:`aamrepro.study.evaluate` steps any of them through the same grid with the same seeds and the
same degraded observations.

- :class:`MaintainPolicy` - action 0 always (no conflict resolution at all).
- :class:`RandomPolicy` - uniform over the 14 actions, from the explicit Generator.
- :class:`GeometricResolver` - state-based conflict detection with a lookahead (closest point
  of approach on the observed relative state) and a Modified-Voltage-Potential resolution
  (Hoekstra et al., 2002; Eby, 1994) mapped to the nearest discrete action.
- :class:`DQNPolicy` - the frozen greedy Q-networks of :mod:`aamrepro.learn.dqn` (paper §Testing
  Procedure: no exploration, no learning).
- :class:`ShieldedDQNPolicy` - the DQN's greedy action unless the geometric detector predicts a
  conflict under it, then the resolver's action (model §19; a hybrid that needs no training).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from aamrepro.config import DQNConfig, EnvConfig
from aamrepro.learn import qnet
from aamrepro.sim.actions import MAINTAIN, N_ACTIONS, TURN_LEFT, TURN_RIGHT, VERTICAL
from aamrepro.sim.core import EVTOL, UAV, Simulator
from aamrepro.sim.corridor import Corridor
from aamrepro.sim.dynamics import KinematicParams
from aamrepro.study.policies import policy_spec

__all__ = [
    "Policy",
    "MaintainPolicy",
    "RandomPolicy",
    "GeometricResolver",
    "DQNPolicy",
    "ShieldedDQNPolicy",
    "make_policy",
]


@runtime_checkable
class Policy(Protocol):
    """What :mod:`aamrepro.study.evaluate` needs of a policy.

    ``act`` gets the raw observations ``obs (B, N, d_s)`` (float32, SI units, model §7),
    ``kind (B, N)`` int8 type index (0 UAV, 1 eVTOL) and ``active (B, N)`` bool, plus an explicit
    Generator (only stochastic policies draw from it), and returns ``(B, N)`` integer actions in
    0..13 (entries of inactive slots are ignored by the simulator). ``name`` labels the result
    tables' ``policy`` column.
    """

    name: str

    def act(self, obs: np.ndarray, kind: np.ndarray, active: np.ndarray,
            rng: np.random.Generator) -> np.ndarray: ...


class MaintainPolicy:
    """Maintain-only baseline: action 0 (maintain) for every agent, every step."""

    name = "maintain"

    def act(self, obs: np.ndarray, kind: np.ndarray, active: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
        return np.zeros(np.shape(active), dtype=np.intp)


class RandomPolicy:
    """Uniform random baseline over ``actions`` (default all 14, landings included).

    Draws one integer per slot and step from the explicit Generator, active or not, so the
    stream does not depend on which agents are still flying.
    """

    name = "random"

    def __init__(self, actions: Sequence[int] | None = None) -> None:
        self.actions = np.arange(N_ACTIONS) if actions is None else np.asarray(actions, np.intp)
        if self.actions.size == 0 or self.actions.min() < 0 or self.actions.max() >= N_ACTIONS:
            raise ValueError(f"actions must be a non-empty subset of 0..{N_ACTIONS - 1}")

    def act(self, obs: np.ndarray, kind: np.ndarray, active: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
        idx = rng.integers(0, self.actions.size, size=np.shape(active))
        return self.actions[idx]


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


class DQNPolicy:
    """The frozen, greedy UAV and eVTOL Q-networks (paper §Testing Procedure).

    Holds, per type index, the layer weights ``(in, out)``, biases and the fixed input scaling
    ``obs_scale`` (model §7 [A]) of a :class:`aamrepro.learn.dqn.QNetwork`, and evaluates the
    network
    with :func:`aamrepro.learn.qnet.numpy_forward` (equal to the torch module to float tolerance,
    and cheaper than calling the torch module for these small batches; it also keeps torch out of
    the evaluation worker processes). Greedy: ``argmax_a Q`` over ``allowed_actions`` (ties ->
    the lowest index, as torch's argmax); the paper's agents select "the action with the
    highest Q-value among the allowed actions". ``allowed_actions`` (default all 14) is the set
    saved with the policies (``dqn.allowed_actions``, docs/deviations.md D13); both types use
    the same set. No exploration, no learning.
    """

    name = "dqn"
    #: what the policy files say of themselves (set by ``make_policy("dqn", ...)``; issue 11)
    provenance: dict[str, Any] | None = None

    def __init__(self, params: dict[int, tuple[list[np.ndarray], list[np.ndarray], np.ndarray]],
                 name: str = "dqn", allowed_actions: Sequence[int] | None = None) -> None:
        if set(params) != {UAV, EVTOL}:
            raise ValueError("DQNPolicy needs the parameters of both types (0 = UAV, 1 = eVTOL)")
        self.params = {k: ([np.ascontiguousarray(w, dtype=np.float32) for w in ws],
                           [np.asarray(b, dtype=np.float32) for b in bs],
                           np.asarray(scale, dtype=np.float32))
                       for k, (ws, bs, scale) in params.items()}
        self.name = name
        n_out = {int(ws[-1].shape[-1]) for ws, _, _ in self.params.values()}
        if len(n_out) != 1:
            raise ValueError(f"the two networks have different output sizes {sorted(n_out)}")
        n_actions = n_out.pop()
        self.allowed_actions: tuple[int, ...] = qnet.allowed_tuple(allowed_actions, n_actions)
        # additive mask (0 allowed, -inf not), None when every action is allowed
        self._q_mask = qnet.additive_mask(self.allowed_actions, n_actions)

    @staticmethod
    def _from_network(net: Any) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray]:
        lins = net.linears
        ws = [lin.weight.detach().cpu().numpy().T.copy() for lin in lins]
        bs = [lin.bias.detach().cpu().numpy().copy() for lin in lins]
        return ws, bs, net.obs_scale.detach().cpu().numpy().copy()

    @classmethod
    def from_networks(cls, uav_net: Any, evtol_net: Any, name: str = "dqn") -> DQNPolicy:
        """From two :class:`aamrepro.learn.dqn.QNetwork` modules (their obs_scale and
        ``allowed_actions`` included; the two must allow the same actions)."""
        full = [qnet.allowed_tuple(getattr(net, "allowed_actions", None),
                                   net.linears[-1].out_features) for net in (uav_net, evtol_net)]
        if full[0] != full[1]:
            raise ValueError(f"the UAV policy allows actions {list(full[0])} but the eVTOL "
                             f"policy allows {list(full[1])}; both must be trained with the "
                             "same dqn.allowed_actions")
        return cls({UAV: cls._from_network(uav_net), EVTOL: cls._from_network(evtol_net)},
                   name=name, allowed_actions=full[0])

    @classmethod
    def from_files(cls, uav_path: str | Path, evtol_path: str | Path,
                   name: str = "dqn") -> DQNPolicy:
        """Load the ``policy_uav.pt`` / ``policy_evtol.pt`` files that :mod:`aamrepro.learn.train`
        writes with :func:`aamrepro.learn.dqn.save_policy` (state_dict, obs_scale, architecture,
        allowed actions; the two files must allow the same actions)."""
        from aamrepro.learn import dqn

        for p in (uav_path, evtol_path):
            if not Path(p).is_file():
                raise FileNotFoundError(f"policy file {p} does not exist")
        return cls.from_networks(dqn.load_policy(uav_path), dqn.load_policy(evtol_path), name)

    @classmethod
    def random_init(cls, env: EnvConfig | None = None, seed: int = 0,
                    name: str = "dqn_random") -> DQNPolicy:
        """Untrained networks of the paper's architecture (28 -> 128 -> 128 -> 14), initialised
        like ``nn.Linear`` (U(-1/sqrt(fan_in), 1/sqrt(fan_in))) from an explicit Generator;
        for benchmarks and tests."""
        sim = Simulator(env if env is not None else EnvConfig())
        cfg = DQNConfig()
        rng = np.random.default_rng(seed)
        sizes = [sim.obs_dim, *cfg.hidden, cfg.n_actions]
        params = {}
        for k in (UAV, EVTOL):
            ws, bs = [], []
            for fan_in, fan_out in zip(sizes[:-1], sizes[1:]):
                bound = 1.0 / np.sqrt(fan_in)
                ws.append(rng.uniform(-bound, bound, (fan_in, fan_out)).astype(np.float32))
                bs.append(rng.uniform(-bound, bound, fan_out).astype(np.float32))
            params[k] = (ws, bs, sim.obs_scale(k))
        return cls(params, name=name)

    def q_values(self, kind_index: int, obs: np.ndarray) -> np.ndarray:
        """Q(S, .) of type ``kind_index`` for raw observations ``obs (M, d_s)``.

        :func:`aamrepro.learn.qnet.numpy_forward` (torch-free, so that an evaluation worker never
        imports torch; tests compare it with the torch module).
        """
        ws, bs, scale = self.params[kind_index]
        return qnet.numpy_forward(ws, bs, scale, obs)

    def act(self, obs: np.ndarray, kind: np.ndarray, active: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        kind = np.asarray(kind)
        active = np.asarray(active, dtype=bool)
        out = np.zeros(kind.shape, dtype=np.intp)
        for k in (UAV, EVTOL):
            m = (kind == k) & active
            if m.any():
                q = self.q_values(k, obs[m])
                if self._q_mask is not None:
                    q += self._q_mask  # disallowed actions -> -inf: never the argmax
                out[m] = np.argmax(q, axis=-1)
        return out


class ShieldedDQNPolicy:
    """The DQN behind a geometric shield (model §19; issue 19 item 4): for every agent, the DQN's
    greedy action, unless the resolver's detector predicts a conflict under it -- then the
    resolver's action.

    "Under it": the detector (:meth:`GeometricResolver.resolution`, closest point of approach
    within the lookahead on the observed relative state) is run with the agent's own observed
    velocity replaced by the velocity the DQN's action would command
    (:meth:`GeometricResolver.candidate_velocities`, the simulator's action formulas). A landing
    action (4, 5) ends the flight, so it is never overridden. The shield sees the same degraded
    observation as both policies and uses the same threshold as the resolver (the assumed
    350 m, or the observed D_min where the observation carries it, D59). Needs no training: it
    wraps any trained :class:`DQNPolicy`. ``last_overrides`` counts the agents overridden in
    the last :meth:`act` (for diagnostics).
    """

    name = "dqn_shielded"

    def __init__(self, dqn: Policy, resolver: GeometricResolver | None = None,
                 env: EnvConfig | None = None, name: str = "dqn_shielded") -> None:
        self.dqn = dqn
        self.resolver = resolver if resolver is not None else GeometricResolver(env)
        self.name = name
        self.provenance = getattr(dqn, "provenance", None)
        self.last_overrides = 0
        # candidate index of every action (landings: -1, never overridden)
        self._cand_index = np.full(N_ACTIONS, -1, dtype=np.intp)
        self._cand_index[self.resolver.candidates] = np.arange(self.resolver.candidates.size)

    def conflict_under(self, obs: np.ndarray, kind: np.ndarray, active: np.ndarray,
                       actions: np.ndarray) -> np.ndarray:
        """(B, N) bool: the detector predicts a conflict if each agent takes ``actions``."""
        o = np.array(obs, dtype=float)
        kind = np.asarray(kind, dtype=np.intp)
        idx = self._cand_index[np.asarray(actions, dtype=np.intp)]
        v_after = self.resolver.candidate_velocities(o[..., 3:6], kind)  # (B, N, C, 3)
        picked = np.take_along_axis(v_after, np.maximum(idx, 0)[..., None, None], axis=-2)
        o[..., 3:6] = picked[..., 0, :]
        _, conflict = self.resolver.resolution(o, np.asarray(active, dtype=bool))
        return conflict & (idx >= 0)

    def act(self, obs: np.ndarray, kind: np.ndarray, active: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
        active = np.asarray(active, dtype=bool)
        learned = self.dqn.act(obs, kind, active, rng)
        shield = self.conflict_under(obs, kind, active, learned) & active
        self.last_overrides = int(shield.sum())
        if not shield.any():
            return learned
        resolved = self.resolver.act(obs, kind, active, rng)
        return np.where(shield, resolved, learned).astype(np.intp)

    @classmethod
    def from_files(cls, uav_path: str | Path, evtol_path: str | Path, *,
                   env: EnvConfig | None = None, resolver: dict[str, Any] | None = None,
                   **kwargs: Any) -> ShieldedDQNPolicy:
        """The trained policy files behind the shield (the registry's factory): ``kwargs`` go
        to :meth:`DQNPolicy.from_files`, ``resolver`` to the :class:`GeometricResolver`."""
        dqn = DQNPolicy.from_files(uav_path, evtol_path, **kwargs)
        return cls(dqn, GeometricResolver(env, **(resolver or {})), env)


def make_policy(name: str, env: EnvConfig | None = None, *, uav_path: str | Path | None = None,
                evtol_path: str | Path | None = None, **kwargs: Any) -> Policy:
    """A policy of the registry (:data:`aamrepro.study.policies.POLICIES`) by name:
    ``maintain``, ``random``, ``geometric`` (kwargs go to the resolver), ``dqn`` (needs
    ``uav_path`` and ``evtol_path``) or ``dqn_random`` (untrained networks).

    A ``trained`` policy also reads the files' provenance
    (:func:`aamrepro.study.evaluate.policy_provenance`, kept as the policy's ``provenance`` for
    ``evaluate`` and ``meta.json``) and refuses swapped UAV/eVTOL files and policies trained
    under another observation or world config than ``env``
    (:class:`~aamrepro.study.tables.ProvenanceError`) unless ``allow_mismatch=True``."""
    spec = policy_spec(name)
    factory = spec.load()
    if spec.kind != "trained":
        return factory(env, **kwargs) if spec.takes_env else factory(**kwargs)
    if uav_path is None or evtol_path is None:
        raise ValueError(f"policy {name!r} needs uav_path and evtol_path (policy_uav.pt, "
                         "policy_evtol.pt)")
    from aamrepro.study.evaluate import check_provenance, policy_provenance

    allow = kwargs.pop("allow_mismatch", False)
    if spec.takes_env:  # a trained variant that needs the world too (the shield's resolver)
        kwargs["env"] = env
    pol = factory(uav_path, evtol_path, **kwargs)
    pol.provenance = policy_provenance(uav_path, evtol_path)
    check_provenance(pol.provenance, env if env is not None else EnvConfig(),
                     allow_mismatch=allow)
    return pol
