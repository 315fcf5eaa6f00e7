"""Deep Q-learning for the two aircraft types (model §12, paper §DQN Architecture, §Training).

Read top to bottom, as in CleanRL:

1. :func:`epsilon` -- the exploration schedule eps_e = max(eps_min, eps0 * beta^e)
   (eq:epsilon_decay).
2. :class:`QNetwork` -- the reference policy module, MLP 28 -> 128 -> 128 -> 14 with ReLU
   (tab:dqn_architecture, model §8 [X1]) and the fixed per-type input scaling of model §7 as a
   non-trainable buffer ``obs_scale`` multiplied on the input. This is what is saved, loaded and
   evaluated.
3. :class:`ReplayBuffer` -- a preallocated ring buffer of (S, a, r, S', d) transitions
   (eq:replay_transition), filled many agents at a time, sampled uniformly from an explicit
   ``numpy.random.Generator``.
4. :class:`DQNLearner` -- K independent DQNs (here K = 2: UAV and eVTOL) whose parameters are
   stacked so that one batched matmul serves both; the update minimises the squared TD error
   (eq:dqn_training_loss) against the target network (eq:dqn_training_target), with y = r for
   terminal transitions (eq:terminal_target); Adam, lr 1e-4, gamma 0.99, batch 64. The target
   and the loss (and the model §19 variants: double-Q, Huber, n-step) are the functions of
   :mod:`aamrepro.learn.td`, which the textbook reference calls too.
5. Batched greedy / epsilon-greedy action selection (eq:greedy_action, eq:epsilon_greedy): one
   call per policy per step for all of its agents, on live views of the weights (no copy,
   never stale).

Allowed actions (``dqn.allowed_actions``, docs/deviations.md D13): the paper's agents choose
"the action with the highest Q-value among the allowed actions". Exploration draws uniformly
among the allowed actions, the greedy action is the argmax over them and the TD target's
max_a' is taken over them (the others masked to -inf). The set travels with a saved policy
(:func:`save_policy` / :func:`load_policy`, ``QNetwork.allowed_actions``). The default, all 14,
takes exactly the code path of an unmasked DQN, so its results are bit-identical to it.

Why the learner is not two ``nn.Module`` + ``torch.optim.Adam`` pairs: the paper's training is
2 million gradient steps of a tiny network, where per-op and autograd overheads dominate. The
learner therefore

* keeps policy k's parameters as row k of one (2K, P) tensor whose rows K..2K-1 are the target
  networks, so every layer is one ``bmm`` for all policies and targets; rows never interact
  (each row's loss depends only on its own parameters, and the total loss is the sum of the
  per-policy mean losses), so this is *exactly* K independent DQNs;
* writes the backward pass of the 3-layer MLP by hand (four matmuls and two ReLU masks per
  policy, public tensor ops only) into a preallocated gradient tensor, instead of building an
  autograd graph per step;
* runs Adam through ``torch.optim.adam.adam(fused=True)``, the public functional form of
  ``torch.optim.Adam(fused=True)`` (same kernel, same arithmetic, without the optimiser
  object's per-step bookkeeping), with one state (moments and step count) per policy row; a
  policy that is not learning yet (its buffer holds fewer than ``learning_starts``
  transitions) is left out of the Adam call, so neither its weights nor its Adam state move --
  precisely what an independent optimiser that is not stepped does. Where this torch lacks
  that function or its arguments, the learner warns and steps a ``torch.optim.Adam(fused=True)``
  over the same rows and state instead (:func:`functional_adam`, tests/test_torch_api.py).

``tests/test_dqn.py`` checks the equivalence against two plain ``nn.Module`` DQNs with
``torch.optim.Adam`` on the same batches, to float tolerance; ``benchmarks/bench_learner.py``
measures both (the stacked learner is about 3-4x cheaper per update pair).

Run the learner with one torch thread (``train.torch_threads``, default 1) inside
:func:`denormals_flushed`, as :func:`aamrepro.learn.train.train` does: with torch's default of one
thread per core, OpenMP workers spin between these tiny ops and, on a busy machine, make every
update many times slower.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import io
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from aamrepro.config import DQNConfig
from aamrepro.files import CorruptFileError, atomic_write_bytes, read_sealed, seal_zip
from aamrepro.learn import td
from aamrepro.learn.qnet import additive_mask, allowed_action_mask, greedy_actions, numpy_forward
from aamrepro.learn.qnet import allowed_tuple as _allowed_tuple

__all__ = [
    "OBS_DIM",
    "epsilon",
    "QNetwork",
    "ReplayBuffer",
    "DQNLearner",
    "numpy_forward",
    "greedy_actions",
    "allowed_action_mask",
    "save_policy",
    "load_policy",
    "denormals_flushed",
    "atomic_write_bytes",
    "atomic_torch_save",
    "load_checked",
]

#: d_s of model §7 (7 self features + K = 3 neighbours x 7).
OBS_DIM = 28


@contextlib.contextmanager
def denormals_flushed() -> Iterator[None]:
    """Flush subnormal floats to zero (CPU FTZ/DAZ) inside the block, then restore the default.

    Adam's moments of parameters whose gradient is often exactly zero (dead ReLUs, always-zero
    inputs) decay geometrically into the subnormal range, where x86 arithmetic is ~100x slower;
    a 2,000-update run then takes minutes instead of seconds. Flushing them changes values only
    below 1.2e-38 and keeps every run deterministic. PyTorch's default (off) is restored.
    """
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(False)


# --------------------------------------------------------------------------------------------
# 1. Exploration schedule
# --------------------------------------------------------------------------------------------
def epsilon(episode: int | np.ndarray, cfg: DQNConfig) -> float | np.ndarray:
    """eps_e = max(eps_min, eps0 * beta^e) (eq:epsilon_decay).

    ``episode`` is the paper's 1-based index e = 1, ..., N_ep (eq:training_episode_index), so
    the first episode already explores with eps0 * beta.
    """
    e = np.asarray(episode, dtype=np.float64)
    if np.any(e < 1):
        raise ValueError(f"episode = {episode!r}; the paper's index starts at 1 "
                         "(eq:training_episode_index)")
    eps = np.maximum(cfg.eps_min, cfg.eps_start * np.power(cfg.eps_decay, e))
    return float(eps) if eps.ndim == 0 else eps


# --------------------------------------------------------------------------------------------
# 2. Q-network (reference module; what is saved and evaluated)
# --------------------------------------------------------------------------------------------
def _linear_init(fan_in: int, fan_out: int, generator: torch.Generator
                 ) -> tuple[torch.Tensor, torch.Tensor]:
    """PyTorch's default ``nn.Linear`` initialisation, from an explicit generator.

    kaiming_uniform(a=sqrt(5)) gives weights ~ U(-1/sqrt(fan_in), 1/sqrt(fan_in)), and the bias
    uses the same bound; drawn here without the global RNG. Returned weight is (in, out).
    """
    bound = 1.0 / np.sqrt(fan_in)
    w = (torch.rand(fan_out, fan_in, generator=generator) * 2 - 1) * bound
    b = (torch.rand(fan_out, generator=generator) * 2 - 1) * bound
    return w.t().contiguous(), b


class QNetwork(nn.Module):
    """Q(S, .; theta): obs -> 14 Q-values (eq:q_function, eq:dqn_mapping, tab:dqn_architecture).

    ``obs_scale`` is the fixed per-type input scaling of model §7 [A] (positions / L_c,
    velocities / V0, energy / E_max, tau / tau_max), a registered *buffer*: it travels with the
    state_dict but is never trained. The network sees ``obs * obs_scale``; callers pass raw
    SI observations.

    The layers are initialised as ``nn.Linear`` does by default, but from ``generator`` (a
    fresh one seeded 0 when ``None``), never from torch's global RNG.

    ``allowed_actions`` (default all) is the set the policy chooses from (``dqn.allowed_actions``,
    docs/deviations.md D13): :meth:`forward` returns all Q-values, :meth:`greedy` the argmax
    over the allowed ones. It is a plain attribute (not in the state_dict); :func:`save_policy`
    stores it beside the weights.
    """

    def __init__(self, obs_scale: np.ndarray | torch.Tensor | None = None,
                 obs_dim: int = OBS_DIM, hidden: Sequence[int] = (128, 128),
                 n_actions: int = 14, generator: torch.Generator | None = None,
                 allowed_actions: Sequence[int] | None = None) -> None:
        super().__init__()
        self.allowed_actions = _allowed_tuple(allowed_actions, n_actions)
        if generator is None:
            generator = torch.Generator().manual_seed(0)
        scale = torch.ones(obs_dim) if obs_scale is None else torch.as_tensor(
            np.asarray(obs_scale, dtype=np.float32))
        if scale.shape != (obs_dim,):
            raise ValueError(f"obs_scale has shape {tuple(scale.shape)}; expected ({obs_dim},)")
        self.register_buffer("obs_scale", scale.clone())
        sizes = [obs_dim, *hidden, n_actions]
        layers: list[nn.Module] = []
        for i in range(len(sizes) - 1):
            lin = nn.utils.skip_init(nn.Linear, sizes[i], sizes[i + 1])
            w, b = _linear_init(sizes[i], sizes[i + 1], generator)
            with torch.no_grad():
                lin.weight.copy_(w.t())
                lin.bias.copy_(b)
            layers.append(lin)
            if i < len(sizes) - 2:
                layers.append(nn.ReLU())
        self.net = nn.Sequential(*layers)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs * self.obs_scale)

    @torch.no_grad()
    def greedy(self, obs: np.ndarray | torch.Tensor) -> np.ndarray:
        """The greedy action among ``allowed_actions`` for every row of raw ``obs``."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        return greedy_actions(self(x).numpy(), self.allowed_actions)

    @property
    def linears(self) -> list[nn.Linear]:
        return [m for m in self.net if isinstance(m, nn.Linear)]


def _config_allowed(payload: dict[str, Any]) -> list[int] | None:
    cfg = payload.get("config")
    if isinstance(cfg, dict) and isinstance(cfg.get("dqn"), dict):
        allowed = cfg["dqn"].get("allowed_actions")
        return None if allowed is None else [int(a) for a in allowed]
    return None


def save_policy(path: str | Path, net: QNetwork, **extra: Any) -> None:
    """Write a policy file: ``state_dict``, ``obs_scale``, architecture, ``allowed_actions``
    and ``extra`` (e.g. the config dict it was trained under, whose
    ``dqn.allowed_actions`` must then equal the network's). Atomic: written beside ``path``
    and renamed."""
    hidden = [m.out_features for m in net.linears[:-1]]
    allowed = list(net.allowed_actions)
    payload = {"state_dict": net.state_dict(), "obs_scale": net.obs_scale.clone(),
               "obs_dim": net.linears[0].in_features, "hidden": hidden,
               "n_actions": net.linears[-1].out_features, "allowed_actions": allowed, **extra}
    from_cfg = _config_allowed(payload)
    if from_cfg is not None and sorted(from_cfg) != allowed:
        raise ValueError(f"the network allows actions {allowed} but its config says "
                         f"dqn.allowed_actions = {from_cfg}")
    bad = _non_finite(payload)
    if bad:
        raise ValueError(f"refusing to save policy {path}: non-finite values in {bad}")
    atomic_torch_save(payload, path)


def load_policy(path: str | Path, *, allow_unsealed: bool | None = None) -> QNetwork:
    """Read a file written by :func:`save_policy` into a :class:`QNetwork` in eval mode.

    A file without an integrity seal is refused unless ``allow_unsealed`` (default: the
    environment's opt-in, :func:`aamrepro.files.unsealed_allowed`; D63).

    Its ``allowed_actions`` come from the file's ``allowed_actions`` entry or, failing that, the
    saved config's ``dqn.allowed_actions`` (all actions if neither is there: files written
    before the field existed); a file where the two disagree is refused.
    """
    payload = load_checked(path, "policy file", allow_unsealed=allow_unsealed)
    try:
        n_actions = int(payload["n_actions"])
        obs_scale, obs_dim = payload["obs_scale"], int(payload["obs_dim"])
        hidden = tuple(int(h) for h in payload["hidden"])
        state_dict = payload["state_dict"]
    except (KeyError, TypeError, ValueError) as err:
        raise CorruptFileError(path, f"it is not a policy file ({type(err).__name__}: {err})",
                               "train the policy again") from None
    stored, from_cfg = payload.get("allowed_actions"), _config_allowed(payload)
    if stored is not None and from_cfg is not None and \
            _allowed_tuple(stored, n_actions) != _allowed_tuple(from_cfg, n_actions):
        raise ValueError(f"policy file {path}: allowed_actions {list(stored)} disagrees with "
                         f"its config's dqn.allowed_actions {from_cfg}")
    allowed = stored if stored is not None else from_cfg
    net = QNetwork(obs_scale, obs_dim=obs_dim, hidden=hidden, n_actions=n_actions,
                   allowed_actions=allowed)
    net.load_state_dict(state_dict)
    return net.eval()


def atomic_torch_save(obj: Any, path: str | Path) -> None:
    """``torch.save`` with :func:`atomic_write_bytes`, sealed with the SHA-256 of its bytes
    (:func:`aamrepro.files.seal_zip`; still an ordinary file for ``torch.load``)."""
    buf = io.BytesIO()
    torch.save(obj, buf)
    atomic_write_bytes(path, seal_zip(buf.getvalue()))


def _non_finite(obj: Any, where: str = "", skip: frozenset[str] = frozenset()) -> list[str]:
    """Names of the floating tensors in ``obj`` (nested dicts, lists, tuples) holding NaN or
    +-inf; top-level keys in ``skip`` are not looked at."""
    if isinstance(obj, torch.Tensor):
        if obj.is_floating_point() and not bool(torch.isfinite(obj).all()):
            return [where or "the tensor"]
        return []
    out: list[str] = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            if not where and k in skip:
                continue
            out += _non_finite(v, f"{where}.{k}" if where else str(k))
    elif isinstance(obj, list | tuple):
        for i, v in enumerate(obj):
            out += _non_finite(v, f"{where}[{i}]")
    return out


def load_checked(path: str | Path, what: str = "checkpoint", *,
                 allow_unsealed: bool | None = None,
                 finite_skip: Sequence[str] = ()) -> Any:
    """Read a file written by :func:`atomic_torch_save`, refusing anything damaged.

    The SHA-256 seal is verified and the zip CRC-32 checked (flipped bytes, truncation; files
    without a seal are accepted only with ``allow_unsealed`` or the environment's opt-in,
    D63), the content must unpickle with ``weights_only=True`` and every floating tensor
    must be finite (except under the top-level keys ``finite_skip``). Every refusal is a
    :class:`~aamrepro.files.CorruptFileError` naming the file; ``what`` names its role.
    """
    data, _sealed = read_sealed(path, allow_unsealed=allow_unsealed)
    hint = (f"the {what} was not used; delete it or move it away and write it again "
            f"(train again)")
    try:
        obj = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - any failure to decode is a damaged file
        raise CorruptFileError(path, f"it cannot be read as a {what} ({type(err).__name__})",
                               hint) from None
    bad = _non_finite(obj, skip=frozenset(finite_skip))
    if bad:
        shown = ", ".join(bad[:3]) + (f" and {len(bad) - 3} more" if len(bad) > 3 else "")
        raise CorruptFileError(path, f"non-finite values (NaN or inf) in {shown}", hint)
    return obj


# --------------------------------------------------------------------------------------------
# 3. Replay buffer
# --------------------------------------------------------------------------------------------
class ReplayBuffer:
    """Preallocated ring buffer of transitions (S, a, r, S', d) (eq:replay_transition).

    ``terminal`` is d: True only when the agent's flight ended in that step (landing, exit,
    collision, energy); a transition cut by the horizon T is stored with terminal False so that
    it bootstraps (model §11 [A]). When full, the oldest transitions are overwritten.

    With ``n_step > 1`` (``dqn.n_step``, model §19 A9) a transition is (S_t, a_t, R, S_{t+k}, d)
    with R the k-step discounted return (:func:`aamrepro.learn.td.n_step_returns`) and the
    buffer also stores k in ``steps`` (k < n where the flight or the horizon cut it short);
    with ``n_step = 1`` there is no ``steps`` array (k = 1), as before it existed.
    """

    def __init__(self, capacity: int, obs_dim: int = OBS_DIM, n_step: int = 1) -> None:
        if capacity < 1:
            raise ValueError(f"capacity = {capacity}; must be >= 1")
        if n_step < 1:
            raise ValueError(f"n_step = {n_step}; must be >= 1")
        self.capacity = int(capacity)
        self.obs_dim = int(obs_dim)
        self.n_step = int(n_step)
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.action = np.zeros(capacity, dtype=np.int64)
        self.reward = np.zeros(capacity, dtype=np.float32)
        self.terminal = np.zeros(capacity, dtype=bool)
        self.steps: np.ndarray | None = (np.ones(capacity, dtype=np.int16) if n_step > 1
                                         else None)
        self.pos = 0  # next slot to write
        self.size = 0  # filled slots

    def __len__(self) -> int:
        return self.size

    def add_batch(self, obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
                  next_obs: np.ndarray, terminal: np.ndarray,
                  steps: np.ndarray | None = None) -> None:
        """Append n transitions at once (all agents of one type in one step), oldest first.
        ``steps`` (k of each, default 1) only for a buffer with ``n_step > 1``."""
        action = np.asarray(action).reshape(-1)
        n = action.shape[0]
        if n == 0:
            return
        obs = np.asarray(obs, dtype=np.float32).reshape(n, self.obs_dim)
        next_obs = np.asarray(next_obs, dtype=np.float32).reshape(n, self.obs_dim)
        reward = np.asarray(reward, dtype=np.float32).reshape(n)
        terminal = np.asarray(terminal, dtype=bool).reshape(n)
        if steps is not None:
            steps = np.asarray(steps, dtype=np.int64).reshape(n)
            if self.steps is None or steps.min() < 1 or steps.max() > self.n_step:
                raise ValueError(f"steps must lie in [1, {self.n_step}] (this buffer's n_step)")
        if n > self.capacity:  # only the newest `capacity` survive; write just those
            skip = n - self.capacity
            self.pos = (self.pos + skip) % self.capacity
            self.size = self.capacity
            obs, action, reward = obs[skip:], action[skip:], reward[skip:]
            next_obs, terminal = next_obs[skip:], terminal[skip:]
            steps = None if steps is None else steps[skip:]
            n = self.capacity
        # at most two contiguous slices (before and after the wrap): cheaper than fancy indexing
        first = min(n, self.capacity - self.pos)
        for dst, src in ((slice(self.pos, self.pos + first), slice(0, first)),
                         (slice(0, n - first), slice(first, n))):
            if src.stop > src.start:
                self.obs[dst] = obs[src]
                self.action[dst] = action[src]
                self.reward[dst] = reward[src]
                self.next_obs[dst] = next_obs[src]
                self.terminal[dst] = terminal[src]
                if self.steps is not None:
                    self.steps[dst] = 1 if steps is None else steps[src]
        self.pos = int((self.pos + n) % self.capacity)
        self.size = int(min(self.size + n, self.capacity))

    def sample_indices(self, rng: np.random.Generator, batch_size: int) -> np.ndarray:
        """Uniform indices into the filled part, with replacement (as CleanRL / SB3 sample)."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        return rng.integers(0, self.size, size=batch_size)

    def state_dict(self) -> dict[str, Any]:
        """Only the filled part is stored (a checkpoint early in training stays small)."""
        n = self.size
        return {"capacity": self.capacity, "obs_dim": self.obs_dim, "pos": self.pos,
                "size": n, "obs": torch.from_numpy(self.obs[:n].copy()),
                "next_obs": torch.from_numpy(self.next_obs[:n].copy()),
                "action": torch.from_numpy(self.action[:n].copy()),
                "reward": torch.from_numpy(self.reward[:n].copy()),
                "terminal": torch.from_numpy(self.terminal[:n].copy()),
                **({} if self.steps is None else
                   {"steps": torch.from_numpy(self.steps[:n].copy())})}

    def discounts(self, idx: np.ndarray, gamma: float) -> np.ndarray:
        """gamma^k (1 - d) of the transitions ``idx`` (:func:`aamrepro.learn.td.discounts`)."""
        return td.discounts(self.terminal[idx], gamma,
                            None if self.steps is None else self.steps[idx])

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if int(state["capacity"]) != self.capacity or int(state["obs_dim"]) != self.obs_dim:
            raise ValueError(f"buffer state is for capacity {state['capacity']} / obs_dim "
                             f"{state['obs_dim']}, not {self.capacity} / {self.obs_dim}")
        n = int(state["size"])
        if ("steps" in state) != (self.steps is not None):
            raise ValueError(f"buffer state is {'n-step' if 'steps' in state else 'one-step'}; "
                             f"this buffer has n_step = {self.n_step}")
        names = ("obs", "next_obs", "action", "reward", "terminal")
        for name in names + (("steps",) if self.steps is not None else ()):
            arr = getattr(self, name)
            arr[:] = 0
            arr[:n] = state[name].numpy()
        self.pos, self.size = int(state["pos"]), n


# --------------------------------------------------------------------------------------------
# 4. Learner: K independent DQNs, stacked
# --------------------------------------------------------------------------------------------
#: Arguments :meth:`DQNLearner._adam` passes to ``torch.optim.adam.adam`` (all by keyword).
_ADAM_ARGS = frozenset({"params", "grads", "exp_avgs", "exp_avg_sqs", "max_exp_avg_sqs",
                        "state_steps", "fused", "amsgrad", "beta1", "beta2", "lr",
                        "weight_decay", "eps", "maximize"})
#: Adam's hyperparameters besides lr (torch.optim.Adam's defaults, as the paper's Adam).
_ADAM_HYPER = {"amsgrad": False, "beta1": 0.9, "beta2": 0.999, "weight_decay": 0.0,
               "eps": 1e-8, "maximize": False}


@functools.cache
def functional_adam() -> Callable[..., None] | None:
    """``torch.optim.adam.adam`` -- the functional Adam that ``torch.optim.Adam.step`` calls,
    in that module's ``__all__`` -- if this torch has it with the arguments used here and it
    runs ``fused=True`` on the CPU; ``None`` otherwise.

    Checked once per process: by signature, then by one fused step on a 1-element tensor
    compared with Adam's closed form for step 1 (p - lr * sign(g), to float precision).
    With ``None``, :class:`DQNLearner` warns and uses ``torch.optim.Adam(fused=True)``.
    """
    try:
        from torch.optim.adam import adam
        names = inspect.signature(adam).parameters.keys()
    except (ImportError, TypeError, ValueError):
        return None
    if not _ADAM_ARGS <= names:
        return None
    p, g = torch.ones(1), torch.full((1,), 0.5)
    m, v, step = torch.zeros(1), torch.zeros(1), torch.zeros(())
    try:
        adam(params=[p], grads=[g], exp_avgs=[m], exp_avg_sqs=[v], max_exp_avg_sqs=[],
             state_steps=[step], fused=True, lr=0.1, **_ADAM_HYPER)
    except (TypeError, RuntimeError, NotImplementedError):
        return None
    ok = float(step) == 1.0 and abs(float(p) - 0.9) < 1e-6 and float(m) > 0 and float(v) > 0
    return adam if ok else None


class DQNLearner:
    """K independent DQN policies (k = 0: UAV, k = 1: eVTOL) updated together.

    Memory layout: one (2K, P) tensor ``self.rows`` holds every parameter; row k < K is policy
    k's online network theta_k, row K + k its target network theta^-_k. ``self.params`` and
    ``self.target`` are the two halves. Per layer l, ``self.w[l]`` (2K, in, out) and
    ``self.b[l]`` (2K, 1, out) are views into it, so *one* ``baddbmm`` per layer evaluates the
    online networks on S and the target networks on S' of every policy at once. Action
    selection reads the online rows through views, so it always sees the current weights.

    One :meth:`update` is one gradient step for every policy whose buffer holds at least
    ``cfg.learning_starts`` transitions; the others are untouched (weights and Adam state).

    ``cfg.allowed_actions`` restricts every policy's choices (exploration, greedy action, the
    target's max); with all 14 allowed (the default) no mask is applied at all.
    """

    def __init__(self, obs_scales: np.ndarray, cfg: DQNConfig | None = None,
                 generator: torch.Generator | None = None) -> None:
        self.cfg = cfg if cfg is not None else DQNConfig()
        scales = np.asarray(obs_scales, dtype=np.float32)
        if scales.ndim != 2:
            raise ValueError(f"obs_scales has shape {scales.shape}; expected (K, obs_dim)")
        self.k, self.obs_dim = scales.shape
        self.sizes = [self.obs_dim, *self.cfg.hidden, self.cfg.n_actions]
        self.n_layers = len(self.sizes) - 1
        k, bsz = self.k, self.cfg.batch_size
        if generator is None:
            generator = torch.Generator().manual_seed(0)

        # ---- parameters, packed per row as W_0, b_0, W_1, b_1, ... with W_l (in, out)
        self._shapes = []
        for i in range(self.n_layers):
            self._shapes += [(self.sizes[i], self.sizes[i + 1]), (1, self.sizes[i + 1])]
        self.n_params = sum(a * b for a, b in self._shapes)
        self.rows = torch.zeros(2 * k, self.n_params)
        self.params, self.target = self.rows[:k], self.rows[k:]
        self.w, self.b = self._views(self.rows, 2 * k)
        self.grads = torch.zeros(k, self.n_params)
        self.grad_w, self.grad_b = self._views(self.grads, k)
        for row in range(k):  # policy by policy, layer by layer: same draws as K nn.Modules
            for i in range(self.n_layers):
                w, b = _linear_init(self.sizes[i], self.sizes[i + 1], generator)
                self.w[i][row].copy_(w)
                self.b[i][row, 0].copy_(b)
        self.sync_target()
        self.obs_scales = scales.copy()
        self._scale_t = torch.from_numpy(self.obs_scales)  # shares obs_scales' memory
        self._scale2 = np.concatenate([scales, scales])[:, None, :]  # for S (online) and S'
        # per-policy (W, b) views of the online rows, for action selection
        self._policy_views = [[(w[row], b[row, 0]) for w, b in zip(self.w, self.b)]
                              for row in range(k)]

        # ---- Adam state, one per policy row (moments and step count), as torch.optim.Adam
        self.exp_avg = torch.zeros(k, self.n_params)
        self.exp_avg_sq = torch.zeros(k, self.n_params)
        self.adam_steps = [torch.zeros((), dtype=torch.float32) for _ in range(k)]
        self.n_updates = np.zeros(k, dtype=np.int64)
        self._adam_lists: dict[tuple[int, ...], tuple[list[torch.Tensor], ...]] = {}
        self._adam_fn = functional_adam()
        self._optimizer: torch.optim.Adam | None = None
        if self._adam_fn is None:
            warnings.warn(f"torch {torch.__version__}: torch.optim.adam.adam(fused=True) is "
                          "missing or takes other arguments than aamrepro's learner passes; "
                          "stepping torch.optim.Adam(fused=True) instead (same arithmetic, "
                          "slower; see tests/test_torch_api.py)", RuntimeWarning)
            self._optimizer = self._make_optimizer()

        # ---- preallocated batch and work tensors: nothing is allocated per update.
        # Rows [0, K) of the input are S of each policy's batch, rows [K, 2K) its S'.
        # The numpy arrays are filled by sampling; the torch tensors share their memory.
        self._in_np = np.zeros((2 * k, bsz, self.obs_dim), dtype=np.float32)
        self._act_np = np.zeros((k, bsz, 1), dtype=np.int64)
        self._rew_np = np.zeros((k, bsz, 1), dtype=np.float32)
        self._disc_np = np.zeros((k, bsz, 1), dtype=np.float32)  # gamma * (1 - d)
        self._in = torch.from_numpy(self._in_np)
        self._act = torch.from_numpy(self._act_np)
        self._rew = torch.from_numpy(self._rew_np)
        self._disc = torch.from_numpy(self._disc_np)
        self._h = [torch.zeros(2 * k, bsz, s) for s in self.sizes[1:-1]]  # post-ReLU
        self._dh = [torch.zeros(k, bsz, s) for s in self.sizes[1:-1]]
        self._relu_d = [torch.zeros(k, bsz, s) for s in self.sizes[1:-1]]  # ReLU' (0 or 1)
        self._q = torch.zeros(2 * k, bsz, self.cfg.n_actions)
        self._dq = torch.zeros(k, bsz, self.cfg.n_actions)
        self._y = torch.zeros(k, bsz, 1)
        self._qa = torch.zeros(k, bsz, 1)
        self._td = torch.zeros(k, bsz, 1)
        self._mask_key: tuple[int, ...] | None = None
        # transposed views used by the backward pass, made once
        self._in_t = self._in[:k].transpose(1, 2)
        self._h_t = [h[:k].transpose(1, 2) for h in self._h]
        self._w_t = [w[:k].transpose(1, 2) for w in self.w]

    def _views(self, flat: torch.Tensor, n: int) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        views, off = [], 0
        for a, b in self._shapes:
            views.append(flat[:, off:off + a * b].view(n, a, b))
            off += a * b
        return views[0::2], views[1::2]

    # ---------------------------------------------------------------- action selection
    def _masks(self) -> tuple[np.ndarray, np.ndarray | None, torch.Tensor | None]:
        """(allowed actions as int64 array, additive numpy mask, additive torch mask) for
        ``self.cfg.allowed_actions``; the masks (0 where allowed, -inf elsewhere) are ``None``
        when every action is allowed. Recomputed only when ``self.cfg`` changes the set."""
        key = tuple(self.cfg.allowed_actions)
        if key != self._mask_key:
            allowed = np.asarray(_allowed_tuple(key, self.cfg.n_actions), dtype=np.int64)
            np_mask = additive_mask(key, self.cfg.n_actions)
            t_mask = None if np_mask is None else torch.from_numpy(np_mask.copy()).view(1, 1, -1)
            self._mask_cache = (allowed, np_mask, t_mask)
            self._mask_key = key
        return self._mask_cache

    def q_values(self, k: int, obs: np.ndarray) -> np.ndarray:
        """Q(S, .; theta_k) for a batch of raw observations (n, obs_dim), float32 numpy.

        Runs ``addmm`` on live views of policy k's online weights (no copy to refresh after an
        update). Measured alternative: the same in numpy is no faster for the dozen-to-hundred
        agents of a step with single-threaded BLAS, and numpy's OpenBLAS, which spawns threads
        for such matmuls unless OPENBLAS_NUM_THREADS=1, was 5-50x slower on a busy 2-core
        machine; torch obeys ``torch.set_num_threads``.
        """
        x = torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float32)) * self._scale_t[k]
        layers = self._policy_views[k]
        for w, b in layers[:-1]:
            x = torch.addmm(b, x, w).relu_()
        w, b = layers[-1]
        return torch.addmm(b, x, w).numpy()

    def greedy(self, k: int, obs: np.ndarray) -> np.ndarray:
        """a* = argmax_a Q(S, a; theta_k) over the allowed actions, for every row of ``obs``
        (eq:greedy_action; ties -> the lowest index)."""
        if len(obs) == 0:
            return np.zeros(0, dtype=np.int64)
        q = self.q_values(k, obs)
        np_mask = self._masks()[1]
        if np_mask is not None:
            q += np_mask  # q is a fresh array; disallowed actions become -inf
        return np.argmax(q, axis=1)

    def epsilon_greedy(self, k: int, obs: np.ndarray, eps: float | np.ndarray,
                       rng: np.random.Generator) -> np.ndarray:
        """eq:epsilon_greedy for every agent independently: with probability eps an action drawn
        uniformly among the allowed ones, else the greedy one. Always draws n uniforms then n
        actions, so the random stream does not depend on the network's output (with all 14
        allowed, the draw is ``integers(0, 14)`` itself)."""
        n = len(obs)
        allowed, np_mask, _ = self._masks()
        explore = rng.random(n) < eps
        random_a = rng.integers(0, len(allowed), size=n)
        if np_mask is not None:
            random_a = allowed[random_a]
        if n == 0 or explore.all():
            return random_a
        return np.where(explore, random_a, self.greedy(k, obs))

    # ---------------------------------------------------------------- learning
    def ready(self, buffers: Sequence[ReplayBuffer]) -> list[int]:
        """Policies whose buffer holds >= learning_starts transitions (model §12 [A])."""
        return [k for k, b in enumerate(buffers) if len(b) >= self.cfg.learning_starts]

    def sample(self, buffers: Sequence[ReplayBuffer], rng: np.random.Generator,
               policies: Sequence[int]) -> None:
        """Draw one uniform mini-batch per policy in ``policies`` into the batch tensors."""
        for k in policies:
            self.sample_row(k, buffers[k], rng)

    def sample_row(self, row: int, buf: ReplayBuffer, rng: np.random.Generator) -> None:
        """Draw one uniform mini-batch from ``buf`` into the batch tensors of row ``row`` (the
        stacked learner of several seeds fills each seed's rows from that seed's buffers and
        replay stream, :mod:`aamrepro.learn.stack`)."""
        idx = buf.sample_indices(rng, self.cfg.batch_size)
        # np.take with out= writes straight into the (torch-shared) batch arrays
        np.take(buf.obs, idx, axis=0, out=self._in_np[row])
        np.take(buf.next_obs, idx, axis=0, out=self._in_np[self.k + row])
        np.take(buf.action, idx, out=self._act_np[row, :, 0])
        np.take(buf.reward, idx, out=self._rew_np[row, :, 0])
        self._disc_np[row, :, 0] = buf.discounts(idx, self.cfg.gamma)

    def set_batch(self, k: int, obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
                  next_obs: np.ndarray, terminal: np.ndarray,
                  steps: np.ndarray | None = None) -> None:
        """Load an explicit mini-batch for policy k (tests; same layout as :meth:`sample`);
        ``steps`` = k of n-step transitions (None: one-step)."""
        self._in_np[k] = obs
        self._in_np[self.k + k] = next_obs
        self._act_np[k, :, 0] = action
        self._rew_np[k, :, 0] = reward
        self._disc_np[k, :, 0] = td.discounts(terminal, self.cfg.gamma, steps)

    def update(self, buffers: Sequence[ReplayBuffer], rng: np.random.Generator
               ) -> np.ndarray:
        """One gradient step per ready policy; returns the per-policy loss (NaN if skipped)."""
        policies = self.ready(buffers)
        if not policies:
            return np.full(self.k, np.nan)
        self.sample(buffers, rng, policies)
        return self.step(policies)

    @torch.no_grad()
    def step(self, policies: Sequence[int]) -> np.ndarray:
        """TD loss, manual backward and Adam on the loaded batch, for ``policies``.

        y = R + gamma^k * max_a' Q(S', a'; theta^-)     (eq:dqn_training_target; a' allowed)
        y = R                      if S' is terminal     (eq:terminal_target: gamma^k (1-d) = 0)
        L = mean_batch [y - Q(S, a; theta)]^2             (eq:dqn_training_loss)

        with the paper's k = 1 and R = r; ``dqn.n_step``, ``dqn.double_q`` and ``dqn.loss``
        select the variants of model §19 A9, all computed by :mod:`aamrepro.learn.td` (the
        functions the textbook reference uses too).

        All K rows are computed (one bmm per layer serves every policy); only the rows in
        ``policies`` are stepped by Adam, the others are left exactly as they were. The batch
        is consumed (scaled in place); sample or set a new one before the next call.
        """
        k, last = self.k, self.n_layers - 1
        # fixed input scaling obs * obs_scale (QNetwork.forward), in place on the batch rows
        # of ``policies`` (S and S'): rows not stepped keep their old batch (never rescaled)
        for row in policies:
            for r in (row, k + row):
                np.multiply(self._in_np[r], self._scale2[r], out=self._in_np[r])

        # -- forward: online rows on S, target rows on S', one baddbmm per layer
        h = self._in
        for i in range(last):
            torch.baddbmm(self.b[i], h, self.w[i], out=self._h[i])
            h = self._h[i].relu_()
        torch.baddbmm(self.b[last], h, self.w[last], out=self._q)
        q, q_next = self._q[:k], self._q[k:]
        q_next_online = None
        if self.cfg.double_q:  # the online rows on S' as well (they choose a*)
            h = self._in[k:]
            for i in range(last):
                h = torch.baddbmm(self.b[i][:k], h, self.w[i][:k]).relu_()
            q_next_online = torch.baddbmm(self.b[last][:k], h, self.w[last][:k])

        # -- y = R + gamma^k (1 - d) Q^-(S', a*) over the allowed a' (td.py); TD error
        value = td.bootstrap(q_next, q_next_online, self._masks()[2])
        td.td_target(self._rew, self._disc, value, out=self._y)
        torch.gather(q, 2, self._act, out=self._qa)
        torch.sub(self._qa, self._y, out=self._td)
        sq = td.loss_sum(self._td, self.cfg.loss, self.cfg.huber_delta)  # sum over the batch

        # -- backward of sum_k mean_b loss(Q_k - y_k): dL/dQ(S,a) from td.loss_grad, 0 elsewhere
        self._dq.zero_().scatter_(2, self._act, td.loss_grad(
            self._td, self.cfg.batch_size, self.cfg.loss, self.cfg.huber_delta))
        g = self._dq
        for i in range(last, -1, -1):
            inp_t = self._in_t if i == 0 else self._h_t[i - 1]
            torch.bmm(inp_t, g, out=self.grad_w[i])
            torch.sum(g, dim=1, keepdim=True, out=self.grad_b[i])
            if i > 0:
                dh = self._dh[i - 1]
                torch.bmm(g, self._w_t[i], out=dh)
                # ReLU backward: keep the gradient where the output h > 0. h >= 0, so sign(h)
                # is ReLU' (1 or 0); autograd's threshold_backward gives the same values (a
                # masked entry may be -0.0 here, +0.0 there; sums and Adam are unchanged)
                dh.mul_(torch.sign(self._h[i - 1][:k], out=self._relu_d[i - 1]))
                g = dh

        if self.cfg.grad_clip > 0:  # per policy, as torch.nn.utils.clip_grad_norm_
            norm = torch.linalg.vector_norm(self.grads, dim=1, keepdim=True)
            self.grads.mul_(torch.clamp(self.cfg.grad_clip / (norm + 1e-6), max=1.0))

        self._adam(tuple(policies))
        sq = sq.numpy().reshape(-1)
        loss = np.full(self.k, np.nan)
        for k in policies:
            self.n_updates[k] += 1
            loss[k] = sq[k] / self.cfg.batch_size
        return loss

    def _adam(self, policies: tuple[int, ...]) -> None:
        """Adam on the rows in ``policies``: ``torch.optim.adam.adam(fused=True)``.

        That is the function ``torch.optim.Adam(fused=True).step()`` runs, called directly
        because the optimiser object's per-step Python bookkeeping costs about a fifth of an
        update on these 22k-parameter rows (benchmarks/bench_learner.py); the arithmetic is the
        same (tests compare with ``torch.optim.Adam``). Each row has its own step count, so the
        bias corrections are those of an independent optimiser. Without that function (see
        :func:`functional_adam`) a ``torch.optim.Adam(fused=True)`` steps the same rows.
        """
        if self._optimizer is not None:
            for k, row in enumerate(self._optimizer.param_groups[0]["params"]):
                row.grad = self.grads[k] if k in policies else None  # None: not stepped
            self._optimizer.param_groups[0]["lr"] = self.cfg.lr
            self._optimizer.step()
            return
        lists = self._adam_lists.get(policies)
        if lists is None:
            lists = ([self.params[k] for k in policies], [self.grads[k] for k in policies],
                     [self.exp_avg[k] for k in policies],
                     [self.exp_avg_sq[k] for k in policies],
                     [self.adam_steps[k] for k in policies])
            self._adam_lists[policies] = lists
        params, grads, m, v, steps = lists
        self._adam_fn(params=params, grads=grads, exp_avgs=m, exp_avg_sqs=v, max_exp_avg_sqs=[],
                      state_steps=steps, fused=True, lr=self.cfg.lr, **_ADAM_HYPER)

    def _make_optimizer(self) -> torch.optim.Adam:
        """The fallback: ``torch.optim.Adam(fused=True)`` over the K online rows, its state
        being views of ``exp_avg``, ``exp_avg_sq`` and ``adam_steps`` (so checkpoints and
        :meth:`load_state_dict`, which copy into those, work unchanged)."""
        rows = [self.params[k] for k in range(self.k)]  # views; leaves (no requires_grad)
        opt = torch.optim.Adam(rows, lr=self.cfg.lr,
                               betas=(_ADAM_HYPER["beta1"], _ADAM_HYPER["beta2"]),
                               eps=_ADAM_HYPER["eps"], weight_decay=_ADAM_HYPER["weight_decay"],
                               amsgrad=_ADAM_HYPER["amsgrad"], fused=True)
        for k, row in enumerate(rows):
            opt.state[row] = {"step": self.adam_steps[k], "exp_avg": self.exp_avg[k],
                              "exp_avg_sq": self.exp_avg_sq[k]}
        return opt

    def sync_target(self) -> None:
        """theta^- <- theta for every policy (every ``target_sync_episodes`` episodes)."""
        self.target.copy_(self.params)

    # ---------------------------------------------------------------- the learner seam
    # :class:`aamrepro.learn.seam.Learner`, the interface ``train()`` drives a learner through
    def act(self, k: int, obs: np.ndarray, eps: float | np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
        """The seam's action choice: :meth:`epsilon_greedy`."""
        return self.epsilon_greedy(k, obs, eps, rng)

    def sync(self) -> None:
        """The seam's target sync: :meth:`sync_target`."""
        self.sync_target()

    def state(self) -> dict[str, Any]:
        """The seam's checkpoint state: :meth:`state_dict`."""
        return self.state_dict()

    def load_state(self, state: dict[str, Any]) -> None:
        """The seam's restore: :meth:`load_state_dict`."""
        self.load_state_dict(state)

    # ---------------------------------------------------------------- export / checkpoint
    def policy(self, k: int) -> QNetwork:
        """Policy k as a plain :class:`QNetwork` (a copy; weights transposed to (out, in))."""
        net = QNetwork(self.obs_scales[k], obs_dim=self.obs_dim, hidden=self.cfg.hidden,
                       n_actions=self.cfg.n_actions, allowed_actions=self.cfg.allowed_actions)
        with torch.no_grad():
            for lin, w, b in zip(net.linears, self.w, self.b):
                lin.weight.copy_(w[k].t())
                lin.bias.copy_(b[k, 0])
        return net

    def state_dict(self) -> dict[str, Any]:
        return {"params": self.params.clone(), "target": self.target.clone(),
                "exp_avg": self.exp_avg.clone(), "exp_avg_sq": self.exp_avg_sq.clone(),
                "adam_steps": torch.stack(self.adam_steps).clone(),
                "n_updates": torch.from_numpy(self.n_updates.copy()),
                "obs_scales": torch.from_numpy(self.obs_scales.copy()),
                "sizes": list(self.sizes)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if list(state["sizes"]) != self.sizes or tuple(state["params"].shape) != (
                self.k, self.n_params):
            raise ValueError(f"learner state has layer sizes {state['sizes']} for "
                             f"{tuple(state['params'].shape)[0]} policies; this learner has "
                             f"{self.sizes} for {self.k}")
        # copy_ keeps every view (and the numpy views) pointing at the same memory
        self.params.copy_(state["params"])
        self.target.copy_(state["target"])
        self.exp_avg.copy_(state["exp_avg"])
        self.exp_avg_sq.copy_(state["exp_avg_sq"])
        for k in range(self.k):
            self.adam_steps[k].copy_(state["adam_steps"][k])
        self.n_updates[:] = state["n_updates"].numpy()
        self.obs_scales[:] = state["obs_scales"].numpy()
        self._scale2[:, 0, :] = np.concatenate([self.obs_scales, self.obs_scales])
