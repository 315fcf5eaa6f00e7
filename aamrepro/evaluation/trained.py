"""The trained policies: frozen greedy Q-networks and the same networks behind a shield.

- :class:`DQNPolicy` - the frozen greedy Q-networks of :mod:`aamrepro.learn.dqn` (paper §Testing
  Procedure: no exploration, no learning).
- :class:`ShieldedDQNPolicy` - the DQN's greedy action unless the geometric detector predicts a
  conflict under it, then the resolver's action (model §19; a hybrid that needs no training).
"""

from __future__ import annotations

import errno
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from aamrepro.config import DQNConfig, EnvConfig
from aamrepro.evaluation.baselines import Policy
from aamrepro.evaluation.resolvers import GeometricResolver
from aamrepro.learn import qnet
from aamrepro.sim.actions import N_ACTIONS
from aamrepro.sim.core import EVTOL, UAV, Simulator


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
            if Path(p).is_dir():  # C40: a folder is not a missing file
                raise IsADirectoryError(errno.EISDIR, "is a folder, not a policy file (give "
                                        "policy_uav.pt / policy_evtol.pt inside it, or the "
                                        "folder as --train-dir)", str(p))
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

    @classmethod
    def from_files_mvp(cls, uav_path: str | Path, evtol_path: str | Path, *,
                       env: EnvConfig | None = None, resolver: dict[str, Any] | None = None,
                       **kwargs: Any) -> ShieldedDQNPolicy:
        """The trained policy files behind the MVP shield (issue 29): the tuned MVP's detector
        (:func:`aamrepro.evaluation.mvp.tuned_mvp`) predicts, its action resolves; without the
        latch (the shield consults the resolver only on a predicted conflict)."""
        from aamrepro.evaluation.mvp import tuned_mvp

        dqn = DQNPolicy.from_files(uav_path, evtol_path, **kwargs)
        res = tuned_mvp(env, **{"latch": False, **(resolver or {})})
        return cls(dqn, res, env, name="dqn_shielded_mvp")
