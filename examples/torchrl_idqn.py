"""Independent DQN on the corridor env through TorchRL's ``PettingZooWrapper`` (an example).

This is a *usage example* of the PettingZoo env with a MARL library, not the paper's learner
(that is :mod:`aamrepro.learn`, the one the published numbers come from). It shows the pieces a
TorchRL user needs:

- ``make_env(..., normalize_obs=True, allowed_actions=...)`` wrapped by
  ``PettingZooWrapper(env, use_mask=True, done_on_any=False)``: agents finish at different
  times, so ``use_mask`` gives each group a ``"mask"`` of the agents still flying, and
  ``done_on_any=False`` ends (and resets) the episode only when all have finished.
- TorchRL groups the agents by name: ``"evtol"`` (``evtol_0 ..``) and ``"uav"``. Each group has
  one Q-network shared by its agents (independent learners, one policy per aircraft type, as in
  the paper), an epsilon-greedy policy restricted to ``(group, "action_mask")`` (the env's
  ``infos[agent]["action_mask"]``, i.e. ``dqn.allowed_actions``), a TorchRL ``ReplayBuffer`` of
  the live agents' transitions and a target network.
- Terminal transitions (``terminated``) are not bootstrapped; truncated ones at the horizon are.

Run: ``python examples/torchrl_idqn.py --steps 300`` (needs the ``marl`` extra:
``pip install -c constraints.txt -e '.[marl]'``). A few hundred steps take seconds on a CPU;
they show the loop runs, not that it learns the task.
"""

from __future__ import annotations

import argparse
import json
import warnings
from collections.abc import Sequence
from typing import Any

import torch
from tensordict import TensorDict
from torch import nn
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.envs import PettingZooWrapper

from aamrepro import make_env

__all__ = ["make_torchrl_env", "run", "main"]


def make_torchrl_env(n_evtol: int, n_uav: int, seed: int,
                     allowed_actions: Sequence[int] | None = None,
                     horizon: int | None = None) -> PettingZooWrapper:
    """The corridor env (normalised observations, action masks) as a TorchRL env.

    ``horizon`` shortens the episode (model §11 default: 50 steps) for quick runs.
    """
    from aamrepro.config import EnvConfig

    cfg = EnvConfig() if horizon is None else EnvConfig().replace(horizon=horizon)
    env = make_env(n_evtol, n_uav, seed=seed, config=cfg, normalize_obs=True,
                   allowed_actions=allowed_actions)
    with warnings.catch_warnings():  # "PettingZoo in TorchRL is tested using version 1.24.3"
        warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested")
        return PettingZooWrapper(env, use_mask=True, done_on_any=False, seed=seed)


def _qnet(obs_dim: int, n_actions: int, hidden: int) -> nn.Module:
    return nn.Sequential(nn.Linear(obs_dim, hidden), nn.ReLU(), nn.Linear(hidden, hidden),
                         nn.ReLU(), nn.Linear(hidden, n_actions))


def _masked_max(q: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    return q.masked_fill(~mask, float("-inf")).max(-1).values


def run(steps: int = 300, n_evtol: int = 3, n_uav: int = 3, seed: int = 0,
        allowed_actions: Sequence[int] | None = None, horizon: int | None = None,
        hidden: int = 64, batch_size: int = 64, buffer_size: int = 10_000,
        learning_starts: int = 64, gamma: float = 0.99, lr: float = 1e-3,
        target_every: int = 50, eps_start: float = 1.0, eps_end: float = 0.05) -> dict[str, Any]:
    """Train independent DQNs for ``steps`` env steps; return a summary dict.

    Summary keys: ``steps``, ``episodes`` (finished), ``updates`` (gradient steps per group),
    ``loss`` (last TD loss per group), ``return`` (mean per-agent return of the finished
    episodes per group), ``actions`` (the sorted set of actions taken by live agents).
    """
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    env = make_torchrl_env(n_evtol, n_uav, seed, allowed_actions, horizon)
    groups = list(env.group_map)
    obs_dim = env.observation_spec[groups[0], "observation"].shape[-1]
    n_actions = env.full_action_spec[groups[0], "action"].space.n
    qnets = {g: _qnet(obs_dim, n_actions, hidden) for g in groups}
    targets = {g: _qnet(obs_dim, n_actions, hidden) for g in groups}
    for g in groups:
        targets[g].load_state_dict(qnets[g].state_dict())
    optims = {g: torch.optim.Adam(qnets[g].parameters(), lr=lr) for g in groups}
    buffers = {g: ReplayBuffer(storage=LazyTensorStorage(buffer_size), batch_size=batch_size)
               for g in groups}
    updates = dict.fromkeys(groups, 0)
    losses: dict[str, float] = dict.fromkeys(groups, float("nan"))
    ep_return = {g: torch.zeros(len(env.group_map[g])) for g in groups}
    returns: dict[str, list[float]] = {g: [] for g in groups}
    taken: set[int] = set()
    episodes = 0

    td = env.reset()
    for t in range(steps):
        eps = eps_end + (eps_start - eps_end) * max(0.0, 1.0 - t / max(1, steps // 2))
        for g in groups:
            obs, amask = td[g, "observation"], td[g, "action_mask"]
            with torch.no_grad():
                greedy = qnets[g](obs).masked_fill(~amask, float("-inf")).argmax(-1)
            # uniform among the allowed actions: argmax of random scores on the mask
            rand = torch.rand(amask.shape, generator=gen).masked_fill(~amask, -1.0).argmax(-1)
            explore = torch.rand(greedy.shape, generator=gen) < eps
            td[g, "action"] = torch.where(explore, rand, greedy)
        td, td_next = env.step_and_maybe_reset(td)
        for g in groups:
            live = td[g, "mask"]  # agents flying at the start of this step
            nxt = td["next", g]
            ep_return[g] += nxt["reward"].squeeze(-1) * live
            if not bool(live.any()):
                continue
            taken.update(td[g, "action"][live].tolist())
            buffers[g].extend(TensorDict({
                "obs": td[g, "observation"][live], "action": td[g, "action"][live],
                "reward": nxt["reward"][live].squeeze(-1),
                "terminated": nxt["terminated"][live].squeeze(-1).float(),
                "next_obs": nxt["observation"][live], "next_mask": nxt["action_mask"][live],
            }, batch_size=[int(live.sum())]))
        if bool(td["next", "done"]):
            episodes += 1
            for g in groups:
                returns[g].append(float(ep_return[g].mean()))
                ep_return[g].zero_()
        for g in groups:
            if len(buffers[g]) < learning_starts:
                continue
            b = buffers[g].sample()
            q = qnets[g](b["obs"]).gather(-1, b["action"].long().unsqueeze(-1)).squeeze(-1)
            with torch.no_grad():
                q_next = _masked_max(targets[g](b["next_obs"]), b["next_mask"].bool())
                y = b["reward"] + gamma * (1.0 - b["terminated"]) * q_next
            loss = nn.functional.smooth_l1_loss(q, y)
            optims[g].zero_grad()
            loss.backward()
            optims[g].step()
            updates[g] += 1
            losses[g] = float(loss.detach())
            if updates[g] % target_every == 0:
                targets[g].load_state_dict(qnets[g].state_dict())
        td = td_next
    env.close()
    return {
        "steps": steps, "episodes": episodes, "updates": updates, "loss": losses,
        "return": {g: (sum(r) / len(r) if r else float("nan")) for g, r in returns.items()},
        "actions": sorted(taken),
    }


def main(argv: Sequence[str] | None = None) -> None:
    """Command line: ``python examples/torchrl_idqn.py [--steps N] [--no-landing] ...``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--n-evtol", type=int, default=3)
    ap.add_argument("--n-uav", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-landing", action="store_true",
                    help="mask out actions 4 and 5 (the no_landing ablation, D13)")
    args = ap.parse_args(argv)
    allowed = [a for a in range(14) if a not in (4, 5)] if args.no_landing else None
    summary = run(args.steps, args.n_evtol, args.n_uav, args.seed, allowed_actions=allowed)
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
