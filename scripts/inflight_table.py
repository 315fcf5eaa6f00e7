"""The in-flight LOS table of a world (D87): LOS events per episode by origin
(present at t = 0 / arisen in flight) per threshold column at one density, under a fixed policy,
on the evaluation grid's seeds (``aamrepro.evaluation.evaluate.evaluate``).

    PYTHONPATH=$PWD .venv/bin/python scripts/inflight_table.py --world inflight --episodes 50
"""

from __future__ import annotations

import argparse

import pandas as pd

from aamrepro.config import world_config
from aamrepro.evaluation.evaluate import evaluate
from aamrepro.evaluation.factory import make_policy


def inflight_table(world: str, policy: str, n_agents: int, episodes: int,
                   volume: str = "sphere") -> pd.DataFrame:
    """One row per threshold s of the grid: LOS events per episode, at t = 0 and in flight,
    and the events of same-type and UAV-eVTOL pairs (the ``all`` rows of the ``scenarios``
    table), with the LOS volume ``volume`` (D86)."""
    cfg = world_config(world)
    cfg = cfg.replace(env=cfg.env.replace(safety=cfg.env.safety.replace(volume=volume)))
    cfg = cfg.replace(evaluate=cfg.evaluate.replace(episodes=episodes, workers=1))
    seps = list(cfg.evaluate.separations_m)
    res = evaluate(make_policy(policy, cfg.env), cfg, scenarios=[(n_agents, s) for s in seps],
                   record_steps=None, workers=1, progress=False)
    sc = res.scenarios[res.scenarios["type"] == "all"].set_index("separation_m")
    ep = sc["episodes"].astype(float)
    return pd.DataFrame({
        "in_flight_per_episode": sc["los_events_in_flight"] / ep,
        "at_start_per_episode": sc["los_events_at_start"] / ep,
        "same_type_per_episode": sc["los_events_same_type"] / ep,
        "uav_evtol_per_episode": sc["los_events_mixed"] / ep,
    }).round(2)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="inflight")
    ap.add_argument("--policy", default="maintain")
    ap.add_argument("--n-agents", type=int, default=24)
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--volume", default="sphere", choices=("sphere", "cylinder"))
    a = ap.parse_args()
    print(f"world {a.world}, policy {a.policy}, N = {a.n_agents}, {a.episodes} episodes, "
          f"volume {a.volume}")
    print(inflight_table(a.world, a.policy, a.n_agents, a.episodes, a.volume).to_markdown())


if __name__ == "__main__":
    main()
