"""The cost of degraded surveillance (D88): ``cost_curve`` of fixed policies along
``config.DEGRADATION_LEVELS`` on a small grid, printed as one Markdown table per metric
(mean per episode [95 % interval over episodes]; Δ = the paired difference to the paper level).

    PYTHONPATH=$PWD .venv/bin/python scripts/degradation_table.py --world inflight --episodes 50
"""

from __future__ import annotations

import argparse

import pandas as pd

from aamrepro.config import world_config
from aamrepro.evaluation.degradation import cost_curve
from aamrepro.evaluation.factory import make_policy


def _cell(mean: float, lo: float, hi: float) -> str:
    return f"{mean:.2f} [{lo:.2f}, {hi:.2f}]"


def degradation_tables(world: str, policies: list[str], n_agents: int,
                       separations: list[float], episodes: int, dqn_dir: str | None = None
                       ) -> dict[str, pd.DataFrame]:
    """``{metric: level x (policy, policy Δ) table}`` of :func:`cost_curve` at one density;
    ``dqn_dir`` adds the DQN of its ``policy_uav.pt`` / ``policy_evtol.pt`` as ``dqn``."""
    cfg = world_config(world)
    scen = [(n_agents, s) for s in separations]
    pols = {p: make_policy(p, cfg.env) for p in policies}
    if dqn_dir is not None:
        pols["dqn"] = make_policy("dqn", cfg.env, uav_path=f"{dqn_dir}/policy_uav.pt",
                                  evtol_path=f"{dqn_dir}/policy_evtol.pt")
        policies = [*policies, "dqn"]
    curve = pd.concat([cost_curve(pol, cfg, scenarios=scen, episodes=episodes,
                                  policy_name=name) for name, pol in pols.items()],
                      ignore_index=True)
    curve["value"] = [_cell(m, lo, hi) for m, lo, hi in zip(curve["mean"], curve["lo"],
                                                             curve["hi"])]
    curve["delta"] = [_cell(m, lo, hi) for m, lo, hi in zip(
        curve["delta_mean"], curve["delta_lo"], curve["delta_hi"])]
    levels = list(dict.fromkeys(curve["level"]))
    out = {}
    for metric, d in curve.groupby("metric", sort=False):
        wide = d.pivot(index="level", columns="policy", values=["value", "delta"])
        wide.columns = [p if k == "value" else f"{p} Δ" for k, p in wide.columns]
        out[str(metric)] = wide.reindex(levels)[[c for p in policies for c in (p, f"{p} Δ")]]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="inflight")
    ap.add_argument("--policies", default="maintain,geometric")
    ap.add_argument("--n-agents", type=int, default=24)
    ap.add_argument("--separations", default="150,250,350")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--dqn", default=None, help="a folder with policy_uav.pt, policy_evtol.pt")
    a = ap.parse_args()
    seps = [float(s) for s in a.separations.split(",")]
    print(f"world {a.world}, N = {a.n_agents}, s = {seps} m, {a.episodes} episodes each")
    for metric, table in degradation_tables(a.world, a.policies.split(","), a.n_agents, seps,
                                            a.episodes, a.dqn).items():
        print(f"\n{metric} per episode\n")
        print(table.to_markdown())


if __name__ == "__main__":
    main()
