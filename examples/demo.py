"""Fly one scenario of the test grid with trained policies and write an animation (``make demo``).

No training: the script loads the two committed policies of the primary study
(``policies/primary/seed42/policy_{uav,evtol}.pt``, docs/demo.md), builds the PettingZoo env
of the world they were trained in (the config saved in the policy file), flies one episode of
one grid scenario (N aircraft, one separation threshold s for both types; docs/model.md §13)
with greedy actions, records every step through ``render_mode="rgb_array"``
(:mod:`aamrepro.sim.render`) and writes the frames as an animated GIF (matplotlib's animation
with the pillow writer). It prints the scenario's LOS and collision counts (docs/model.md §9):

- LOS agent-steps: sum over steps and aircraft of L_i (eq:agent_los_count), as the env's
  ``infos[agent]["los_count"]`` report them;
- LOS events: maximal runs of steps in which a pair is in LOS (either side's threshold; model
  §9, deviations A27), counted by :func:`aamrepro.sim.safety.pair_events`;
- collisions: pairs closer than D_col = 10 m (eq:pairwise_collision_indicator), as events.

Run: ``python examples/demo.py [--policy-dir DIR] [--n 16] [--separation 325] [--out GIF]``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aamrepro.config import Config
from aamrepro.learn.dqn import QNetwork, load_checked, load_policy
from aamrepro.sim import safety
from aamrepro.sim.aamrepro_corridor_v0 import parallel_env

#: Where the pipeline's committed policies of the primary study live (docs/demo.md).
DEFAULT_POLICY_DIR = Path("policies/primary/seed42")


@dataclass(frozen=True)
class DemoResult:
    """What one demo episode measured (counts over the whole episode)."""

    n_aircraft: int
    separation_m: float
    steps: int
    los_agent_steps: int
    los_events: int
    collision_events: int
    frames: list[np.ndarray]


def load_policies(policy_dir: Path) -> tuple[dict[str, QNetwork], Config]:
    """The UAV and eVTOL Q-networks of ``policy_dir`` and the config they were trained under
    (both files carry it; the UAV file's is used)."""
    paths = {kind: policy_dir / f"policy_{kind}.pt" for kind in ("uav", "evtol")}
    missing = [str(p) for p in paths.values() if not p.is_file()]
    if missing:
        raise FileNotFoundError(f"policy file(s) {', '.join(missing)} not found; pass "
                                "--policy-dir with a folder holding policy_uav.pt and "
                                "policy_evtol.pt (docs/demo.md)")
    nets = {kind: load_policy(p) for kind, p in paths.items()}
    payload = load_checked(paths["uav"], "policy file", allow_unsealed=True)
    return nets, Config.from_dict(payload.get("config"), path=str(paths["uav"]))


def fly(policy_dir: Path, n_aircraft: int, separation_m: float, seed: int = 0,
        max_steps: int | None = None, render: bool = True) -> DemoResult:
    """One greedy episode of grid scenario (``n_aircraft``, ``separation_m``), model §13:
    N_eVTOL = N // 2, N_UAV = N - N // 2, one threshold for both types."""
    nets, config = load_policies(policy_dir)
    grid = config.evaluate
    if n_aircraft not in grid.densities:
        raise ValueError(f"n = {n_aircraft} is not a density of the test grid; allowed: "
                         f"{list(grid.densities)}")
    if float(separation_m) not in grid.separations_m:
        raise ValueError(f"separation = {separation_m} m is not a threshold of the test grid; "
                         f"allowed: {list(grid.separations_m)}")
    env = parallel_env(n_evtol=n_aircraft // 2, n_uav=n_aircraft - n_aircraft // 2,
                       separation_m=float(separation_m), config=config, seed=seed,
                       render_mode="rgb_array" if render else None)
    obs, _ = env.reset(seed=seed)
    agents = env.possible_agents
    index = {a: k for k, a in enumerate(agents)}
    pair_i, pair_j = safety.upper_pairs(len(agents))
    frames = [env.render()] if render else []
    los_flags, col_flags, los_agent_steps, steps = [], [], 0, 0
    limit = env.horizon if max_steps is None else min(max_steps, env.horizon)
    while env.agents and steps < limit:
        actions = {a: int(nets[a.split("_")[0]].greedy(obs[a][None])[0]) for a in env.agents}
        obs, _, _, _, infos = env.step(actions)
        steps += 1
        # pairs on the true positions after the step, among the aircraft that flew in it
        pos = np.zeros((len(agents), 3))
        dmin = np.full(len(agents), np.inf)
        present = np.zeros(len(agents), dtype=bool)
        for a, info in infos.items():
            k = index[a]
            pos[k], dmin[k], present[k] = info["position"], info["dmin_m"], True
            los_agent_steps += info["los_count"]
        dist = safety.pairwise_distance(pos)
        _, los_pair, col_pair = safety.los_matrices(dist, dmin, present,
                                                    config.env.safety.d_col_m)
        los_flags.append(los_pair[pair_i, pair_j])
        col_flags.append(col_pair[pair_i, pair_j])
        if render:
            frames.append(env.render())
    env.close()
    los = safety.pair_events(np.asarray(los_flags)[:, None, :]) if steps else {"b": []}
    col = safety.pair_events(np.asarray(col_flags)[:, None, :]) if steps else {"b": []}
    return DemoResult(n_aircraft, float(separation_m), steps, int(los_agent_steps),
                      len(los["b"]), len(col["b"]), frames)


def write_gif(frames: Sequence[np.ndarray], path: Path, fps: int = 4) -> Path:
    """The frames as an animated GIF (matplotlib ``FuncAnimation`` + ``PillowWriter``)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import animation
    from matplotlib.figure import Figure

    if not frames:
        raise ValueError("no frames to write")
    h, w = frames[0].shape[:2]
    fig = Figure(figsize=(w / 100, h / 100), dpi=100)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    image = ax.imshow(frames[0])

    def show(k: int) -> list:
        image.set_data(frames[k])
        return [image]

    anim = animation.FuncAnimation(fig, show, frames=len(frames), blit=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    anim.save(path, writer=animation.PillowWriter(fps=fps), dpi=100)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="examples/demo.py", description=__doc__.split("\n")[0])
    parser.add_argument("--policy-dir", type=Path, default=DEFAULT_POLICY_DIR,
                        help=f"folder with policy_uav.pt and policy_evtol.pt "
                             f"(default {DEFAULT_POLICY_DIR})")
    # N = 16, s = 325 m: a scenario with loss of separation to watch (UAVs stacked 300 m under
    # eVTOLs across the layer gap are in LOS for s > 300 m, model §18)
    parser.add_argument("--n", type=int, default=16,
                        help="total aircraft N, a density of the grid (default 16)")
    parser.add_argument("--separation", type=float, default=325.0,
                        help="separation threshold s (m), a threshold of the grid (default 325)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    parser.add_argument("--steps", type=int, default=None,
                        help="stop after this many steps (default: the horizon, 50)")
    parser.add_argument("--fps", type=int, default=4, help="GIF frames per second (default 4)")
    parser.add_argument("--out", type=Path, default=Path("runs/demo/demo.gif"),
                        help="the GIF to write (default runs/demo/demo.gif)")
    args = parser.parse_args(argv)
    try:
        result = fly(args.policy_dir, args.n, args.separation, seed=args.seed,
                     max_steps=args.steps)
    except (FileNotFoundError, ValueError) as err:
        print(f"demo: error: {err}", file=sys.stderr)
        return 2
    write_gif(result.frames, args.out, fps=args.fps)
    print(f"scenario N = {result.n_aircraft}, s = {result.separation_m:g} m, "
          f"{result.steps} steps: {result.los_events} LOS events, "
          f"{result.los_agent_steps} LOS agent-steps, {result.collision_events} collisions")
    print(f"animation: {args.out} ({len(result.frames)} frames)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
