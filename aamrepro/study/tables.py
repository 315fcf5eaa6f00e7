"""The result tables of an evaluated grid and the training log: schemas, reading and writing.

SPEC §13 lists what the testing grid records; :mod:`aamrepro.study.evaluate` computes it and
this module holds the table side (issue 12: "table reading lives with the tables"), so that
the report and the notebooks read the tables without importing the evaluation machinery:

- :data:`SCHEMAS`, the exact column lists of the four tables ``scenarios``, ``episodes``,
  ``events``, ``steps`` (docs/architecture.md, "Result tables");
- :class:`EvalResult`, the four tables of one grid plus ``meta``;
- :func:`write_tables` / :func:`load_tables`, atomic parquet I/O of one folder;
- :func:`load_training_rewards`, the per-episode training reward of a run folder written by
  :mod:`aamrepro.learn.train` (claim C10, SPEC §12 / §16).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from aamrepro.files import atomic_write

__all__ = [
    "SCHEMAS",
    "TABLES",
    "EvalResult",
    "write_tables",
    "load_tables",
    "load_training_rewards",
]

_KEYS = ["policy", "surveillance", "n_agents", "separation_m"]
_COUNTS = ["n_maintain", "n_turn", "n_vertical", "n_emergency_landing", "n_controlled_landing",
           "n_speed", "out_of_track_steps", "out_of_track_events", "out_of_corridor_steps",
           "out_of_corridor_events"]

#: Exact column lists of the result tables (docs/architecture.md, "Result tables").
SCHEMAS: dict[str, list[str]] = {
    "scenarios": _KEYS + ["type", "episodes", "los_events", "los_agent_steps",
                          "los_agent_runs", "los_agent_steps_observed", "los_agent_runs_observed",
                          "collisions",
                          *_COUNTS, "valid_exits", "invalid_exits", "energy_depleted",
                          "reward_mean", "reward_std"],
    "episodes": _KEYS + ["episode", "reward", "reward_uav", "reward_evtol", "los_events",
                         "los_agent_steps", "collisions", *_COUNTS],
    "events": _KEYS + ["episode", "i", "j", "type_i", "type_j", "kind", "start", "duration_s",
                       "min_distance_m", "threshold_m", "open_at_end"],
    "steps": _KEYS + ["episode", "t", "agent", "type", "x", "y", "z", "vx", "vy", "vz", "energy",
                      "action", "action_class", "risk", "risk_next", "alignment", "in_lane",
                      "out_of_corridor", "status", "reward", "los", "los_count"],
}
TABLES: tuple[str, ...] = ("scenarios", "episodes", "events", "steps")


@dataclass
class EvalResult:
    """The four tables of one evaluated grid (one policy under one surveillance preset)."""

    scenarios: pd.DataFrame
    episodes: pd.DataFrame
    events: pd.DataFrame
    steps: pd.DataFrame
    meta: dict[str, Any] = field(default_factory=dict)

    def tables(self) -> dict[str, pd.DataFrame]:
        return {t: getattr(self, t) for t in TABLES}


def write_tables(result: EvalResult, out_dir: str | Path) -> Path:
    """Write ``<table>.parquet`` for the four tables and ``meta.json``, each atomically
    (a temporary file in the same folder, then ``os.replace``)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for t, df in result.tables().items():
        atomic_write(out / f"{t}.parquet", lambda p, df=df: df.to_parquet(p, index=False))
    text = json.dumps(result.meta, indent=2, sort_keys=True, default=str)
    atomic_write(out / "meta.json", lambda p: p.write_text(text))
    return out


def load_tables(out_dir: str | Path) -> EvalResult:
    """Read a folder written by :func:`write_tables`.

    Raises ``FileNotFoundError`` naming the folder and the missing files when any of the four
    tables or ``meta.json`` is absent (:func:`write_tables` always writes all five, so a
    partial folder is never read as an empty result).
    """
    d = Path(out_dir)
    names = [f"{t}.parquet" for t in TABLES] + ["meta.json"]
    missing = [f for f in names if not (d / f).is_file()]
    if missing:
        raise FileNotFoundError(f"{d} holds no complete evaluation tables (missing "
                                f"{', '.join(missing)}): run the evaluation first (notebook "
                                "03_evaluate_grid, dvc stage 'evaluate', or `python -m "
                                "aamrepro evaluate`)")
    tables = {t: pd.read_parquet(d / f"{t}.parquet") for t in TABLES}
    meta = json.loads((d / "meta.json").read_text())
    return EvalResult(**tables, meta=meta)


#: Training-log names, in the order they are looked for (``train_log.csv`` is what
#: :mod:`aamrepro.learn.train` writes); not ``episodes.*``: that is an evaluation table.
LOG_NAMES: tuple[str, ...] = ("train_log.csv", "train_log.parquet", "log.csv", "log.parquet")
#: Reward columns, in the order they are looked for (``total_reward``: aamrepro.learn.train).
REWARD_COLUMNS: tuple[str, ...] = ("total_reward", "reward", "episode_reward", "reward_total")


def load_training_rewards(train_dir: str | Path | None) -> np.ndarray | None:
    """The per-episode total training reward of a run folder (SPEC §12; claim C10).

    Looks for a log file (:data:`LOG_NAMES`) with a reward column (:data:`REWARD_COLUMNS`),
    ordered by its ``episode`` column when there is one. None if there is none.
    """
    if train_dir is None:
        return None
    d = Path(train_dir)
    for name in LOG_NAMES:
        p = d / name
        if not p.is_file():
            continue
        df = pd.read_parquet(p) if p.suffix == ".parquet" else pd.read_csv(p)
        if "episode" in df.columns:
            df = df.sort_values("episode", kind="stable")
        for col in REWARD_COLUMNS:
            if col in df.columns:
                return df[col].to_numpy(float)
    return None
