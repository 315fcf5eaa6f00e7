"""Digests a second machine can check (issue 18): the simulator, a short training and an
evaluation, each one SHA-256 in full, compared with the recorded ones of
tests/data/digests.json.

* ``sim_literal``, ``sim_v2``: :func:`benchmarks.sim_fingerprint.fingerprint` of both worlds
  (every simulator output over 50 steps at six batch shapes);
* ``train_uav``, ``train_evtol``: the two policies after :data:`TRAIN_EPISODES` episodes of the
  fast profile (params.yaml with params-fast.yaml laid over it, world v2 as the ``primary``
  study, seed 42; :func:`aamrepro.orchestration.studies.training_config`): SHA-256 of each network's
  parameters (name, dtype, shape and bytes of every tensor of its state_dict, in order);
* ``eval_dqn``: the evaluation tables (``scenarios``, ``episodes``, ``events``) of the fixed
  untrained DQN policy ``DQNPolicy.random_init(seed=0)`` (numpy forward pass: OpenBLAS's
  sgemm) on the scenarios :data:`EVAL_SCENARIOS` of the same config;
* ``eval_geometric``: the same for the geometric baseline (numpy only);
* ``policy_q``: the raw Q-values of that fixed DQN policy, both types, on the observations of
  one reset of 50 x 24 aircraft (the forward pass's bits, which the tables above see only
  where a rounding difference flips an argmax).

    python benchmarks/portable_digests.py          # print, compare; exit 1 on a mismatch
    python benchmarks/portable_digests.py --write  # record them (after a simulator change)
    AAMREPRO_PORTABLE=0 python benchmarks/portable_digests.py --no-check  # native numerics

Portable mode is applied before numpy loads (:func:`aamrepro.numerics.apply`); the digests are
recorded for portable mode only (``--write`` refuses otherwise), since native digests depend
on the host. About 15 s on one core.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aamrepro import numerics  # noqa: E402

numerics.apply()  # before numpy and torch load

import argparse  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

#: the recorded digests (one data file; ``--write`` regenerates it)
DIGESTS_FILE = ROOT / "tests" / "data" / "digests.json"
TRAIN_EPISODES = 200
TRAIN_SEED = 42
#: (n_agents, separation_m) pairs of the fast profile's grid
EVAL_SCENARIOS: tuple[tuple[int, float], ...] = ((4, 150.0), (12, 250.0), (24, 350.0))
NAMES = ("sim_literal", "sim_v2", "train_uav", "train_evtol", "eval_dqn", "eval_geometric",
         "policy_q")


def fast_config() -> Any:
    """The fast profile's config of the ``primary`` study (world v2) as a keyed run trains it."""
    from aamrepro.config import world_config
    from aamrepro.params import load_config, read_params

    fast = read_params(ROOT / "params-fast.yaml")
    return world_config("v2", base=load_config(ROOT / "params.yaml", overrides=fast))


def state_digest(state: dict[str, Any]) -> str:
    """SHA-256 of a state_dict's tensors (name, dtype, shape, bytes), in order."""
    h = hashlib.sha256()
    for name, t in state.items():
        a = t.detach().cpu().contiguous().numpy()
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def frames_digest(frames: dict[str, Any]) -> str:
    """SHA-256 of DataFrames: per table its name, then per column its name, dtype and values
    (numeric columns as their bytes, others as their text)."""
    h = hashlib.sha256()
    for table, df in frames.items():
        h.update(f"[{table}|{len(df)}]".encode())
        for col in df.columns:
            v = df[col].to_numpy()
            h.update(f"{col}|{v.dtype.str}|".encode())
            if v.dtype.kind in "biufcM":
                h.update(np.ascontiguousarray(v).tobytes())
            else:
                h.update("\x1f".join(map(str, v)).encode())
    return h.hexdigest()


def train_digests(cfg: Any, episodes: int = TRAIN_EPISODES) -> dict[str, str]:
    import torch

    from aamrepro.learn.train import train
    from aamrepro.orchestration.studies import training_config

    cfg = training_config(cfg)
    cfg = cfg.replace(train=cfg.train.replace(episodes=episodes, checkpoint_every=10**6))
    with tempfile.TemporaryDirectory() as d:
        res = train(cfg, TRAIN_SEED, Path(d) / "run", progress=False)
        return {f"train_{k}": state_digest(torch.load(res.paths[f"policy_{k}"],
                                                      weights_only=True)["state_dict"])
                for k in ("uav", "evtol")}


def eval_digests(cfg: Any) -> dict[str, str]:
    from aamrepro.evaluation.evaluate import evaluate
    from aamrepro.evaluation.factory import make_policy
    from aamrepro.sim.core import Simulator

    out = {}
    policy = make_policy("dqn_random", cfg.env, seed=0)
    sim = Simulator(cfg.env)
    rng = np.random.default_rng(0)
    obs = sim.observe(sim.reset(rng, np.full(50, 12), np.full(50, 12)), rng).obs
    h = hashlib.sha256()
    for k in (0, 1):
        h.update(np.ascontiguousarray(policy.q_values(k, obs.reshape(-1, obs.shape[-1])))
                 .tobytes())
    for key, name, kw in (("eval_dqn", "dqn_random", {"seed": 0}), ("eval_geometric",
                                                                    "geometric", {})):
        res = evaluate(make_policy(name, cfg.env, **kw), cfg, scenarios=EVAL_SCENARIOS,
                       record_steps=None, workers=1, progress=False)
        out[key] = frames_digest({t: getattr(res, t) for t in ("scenarios", "episodes",
                                                                "events")})
    out["policy_q"] = h.hexdigest()
    return out


def compute(parts: tuple[str, ...] = ("sim", "train", "eval")) -> dict[str, str]:
    """The digests of :data:`NAMES` whose prefix is in ``parts``, in that order."""
    from benchmarks.sim_fingerprint import fingerprint

    out: dict[str, str] = {}
    cfg = fast_config()
    if "sim" in parts:
        out.update({f"sim_{w}": fingerprint(world=w) for w in ("literal", "v2")})
    if "train" in parts:
        out.update(train_digests(cfg))
    if "eval" in parts:
        out.update(eval_digests(cfg))
    return out


def load_recorded(path: Path = DIGESTS_FILE) -> dict[str, Any]:
    """The recorded digests file: ``{"digests": {name: hex}, "recorded_on": provenance, ...}``."""
    return json.loads(path.read_text())


def mismatches(now: dict[str, str], recorded: dict[str, str]) -> list[str]:
    """One line per digest of ``now`` that differs from (or is missing in) ``recorded``."""
    return [f"{k}: {v} here, recorded {recorded.get(k)}" for k, v in now.items()
            if recorded.get(k) != v]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true",
                    help=f"record this host's digests in {DIGESTS_FILE.relative_to(ROOT)}")
    ap.add_argument("--no-check", action="store_true", help="print only, do not compare")
    ap.add_argument("--parts", default="sim,train,eval",
                    help="comma-separated subset of sim, train, eval")
    args = ap.parse_args(argv)
    parts = tuple(p.strip() for p in args.parts.split(",") if p.strip())
    bad = set(parts) - {"sim", "train", "eval"}
    if bad:
        ap.error(f"--parts: unknown {sorted(bad)}; allowed: sim, train, eval")
    t0 = time.perf_counter()
    now = compute(parts)
    prov = numerics.provenance()
    for k, v in now.items():
        print(f"{k:15s} {v}")
    print(f"# {time.perf_counter() - t0:.1f} s; portable={prov['portable']} cpu={prov['cpu']!r} "
          f"numpy={prov['numpy_dispatch']} openblas={prov['openblas_core']} "
          f"torch={prov['torch_capability']}")
    if args.write:
        if not prov["portable"]:
            print("--write records portable-mode digests only (unset AAMREPRO_PORTABLE)",
                  file=sys.stderr)
            return 2
        if set(parts) != {"sim", "train", "eval"}:
            print("--write needs every part", file=sys.stderr)
            return 2
        DIGESTS_FILE.parent.mkdir(parents=True, exist_ok=True)
        DIGESTS_FILE.write_text(json.dumps({
            "note": "written by benchmarks/portable_digests.py --write; checked by "
                    "tests/test_portable_digests.py (docs/reproducibility.md)",
            "train_episodes": TRAIN_EPISODES, "train_seed": TRAIN_SEED,
            "eval_scenarios": [list(p) for p in EVAL_SCENARIOS],
            "recorded_on": {k: prov[k] for k in ("cpu", "machine", "numpy_dispatch",
                                                 "openblas_core", "torch_capability",
                                                 "numpy", "torch", "settings")},
            "digests": now}, indent=1) + "\n")
        print(f"wrote {DIGESTS_FILE.relative_to(ROOT)}")
        return 0
    if args.no_check:
        return 0
    bad_lines = mismatches(now, load_recorded()["digests"])
    for line in bad_lines:
        print("MISMATCH " + line, file=sys.stderr)
    return 1 if bad_lines else 0


if __name__ == "__main__":
    raise SystemExit(main())
