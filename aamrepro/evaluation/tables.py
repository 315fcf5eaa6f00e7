"""The result tables of an evaluated grid and the training log: schemas, reading and writing.

model §13 lists what the testing grid records; :mod:`aamrepro.evaluation.evaluate` computes it and
this module holds the table side (issue 12: "table reading lives with the tables"), so that
the report and the notebooks read the tables without importing the evaluation machinery:

- :data:`SCHEMAS`, the exact column lists of the four tables ``scenarios``, ``episodes``,
  ``events``, ``steps`` (docs/architecture.md, "Result tables");
- :class:`EvalResult`, the four tables of one grid plus ``meta``;
- :func:`write_tables` / :func:`load_tables`, parquet I/O of one folder as one unit (issue
  11): the five files are written into a sibling temporary folder, flushed to disk and swapped
  in with renames; ``meta.json`` records the SHA-256 of every table (``table_sha256``) and of
  itself (``meta_sha256``), and :func:`load_tables` refuses a folder whose files do not match
  (a table of another run, flipped bytes, a truncated file) with a one-line
  :class:`~aamrepro.files.CorruptFileError` naming the file;
- :class:`ProvenanceError`, raised where an evaluation, its policies, a params file and a
  training log do not belong together (:func:`check_belongs`, :mod:`aamrepro.evaluation.evaluate`);
- :func:`load_training_rewards`, the per-episode training reward of a run folder written by
  :mod:`aamrepro.learn.train` (claim C10, model §12 / §16).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from aamrepro.files import (
    CorruptFileError,
    file_sha256,
    fsync_path,
    naming_errors,
    publish_folder,
    publish_lock,
    wait_for_swap,
)
from aamrepro.sim.rollout import (
    ACTION_COUNT_COLUMNS,
    LOS_CLASS_COLUMNS,
    OUTCOME_COLUMNS,
    SPEED_DIRECTION_COLUMNS,
)

__all__ = [
    "SCHEMAS",
    "TABLES",
    "COUNT_COLUMNS",
    "empty_table",
    "EVAL_FILES",
    "EvalResult",
    "CorruptFileError",
    "ProvenanceError",
    "write_tables",
    "load_tables",
    "config_diff",
    "check_belongs",
    "load_training_rewards",
]


class ProvenanceError(ValueError):
    """Files that do not belong together: an evaluation and the policies, params file or
    training log it is read with (issue 11 item 3); the message names the files and fields."""

_KEYS = ["policy", "surveillance", "n_agents", "separation_m"]
#: The per-agent count columns shared by the ``scenarios`` and ``episodes`` tables.
COUNT_COLUMNS = [*ACTION_COUNT_COLUMNS, "out_of_track_steps", "out_of_track_events",
                 "out_of_corridor_steps", "out_of_corridor_events"]

#: Exact column lists of the result tables (docs/architecture.md, "Result tables").
SCHEMAS: dict[str, list[str]] = {
    "scenarios": _KEYS + ["type", "episodes", "los_events", "los_events_at_start",
                          "los_events_in_flight", "los_events_same_type", "los_events_mixed",
                          "los_agent_steps",
                          "los_agent_runs", "los_agent_steps_observed", "los_agent_runs_observed",
                          "collisions",
                          *COUNT_COLUMNS, *SPEED_DIRECTION_COLUMNS, "speed_ratio_sum",
                          "valid_exits", "invalid_exits", "energy_depleted",
                          "reward_mean", "reward_std",
                          # D89: later columns, at the end; tables evaluated before
                          # them load unchanged and read as NaN (analysis.outcomes)
                          "landed_emergency", "landed_controlled", "collided",
                          "flying_at_horizon", *LOS_CLASS_COLUMNS],
    "episodes": _KEYS + ["episode", "reward", "reward_uav", "reward_evtol", "los_events",
                         "los_agent_steps", "collisions", *COUNT_COLUMNS,
                         # D111: later columns, at the end (the per-episode in-flight LOS
                         # events and aircraft outcomes, for intervals over episodes); tables
                         # evaluated before them load unchanged and lack them
                         "los_events_in_flight", *OUTCOME_COLUMNS],
    "events": _KEYS + ["episode", "i", "j", "type_i", "type_j", "kind", "start", "duration_s",
                       "min_distance_m", "threshold_m", "open_at_end", "at_start"],
    "steps": _KEYS + ["episode", "t", "agent", "type", "x", "y", "z", "vx", "vy", "vz", "energy",
                      "action", "action_class", "risk", "risk_next", "alignment", "in_lane",
                      "out_of_corridor", "status", "reward", "los", "los_count"],
}
TABLES: tuple[str, ...] = ("scenarios", "episodes", "events", "steps")


def empty_table(table: str) -> pd.DataFrame:
    """Table ``table`` with its :data:`SCHEMAS` columns and no row."""
    return pd.DataFrame({c: [] for c in SCHEMAS[table]})


#: The files of an evaluation folder: the four tables and ``meta.json``.
EVAL_FILES: tuple[str, ...] = (*(f"{t}.parquet" for t in TABLES), "meta.json")
_RERUN = ("re-run the evaluation into this folder (notebook 03_evaluate_grid, dvc stage "
          "'evaluate', or `python -m aamrepro evaluate`)")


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


def config_diff(prefix: str, a: Any, b: Any) -> list[str]:
    """The leaves where two config dicts (or values) differ, as ``"<path>: <a> vs <b>"``
    (tuples and lists compare alike)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += config_diff(f"{prefix}.{k}", a.get(k), b.get(k))
        return out
    a, b = (list(v) if isinstance(v, (list, tuple)) else v for v in (a, b))
    return [] if a == b else [f"{prefix}: {a!r} vs {b!r}"]


def _canonical(meta: dict[str, Any]) -> str:
    """The one text of ``meta`` that ``meta.json`` holds (sorted keys, 2-space indent)."""
    return json.dumps(meta, indent=2, sort_keys=True, default=str) + "\n"


def write_tables(result: EvalResult, out_dir: str | Path) -> Path:
    """Write the four ``<table>.parquet`` files and ``meta.json`` as one unit.

    The files go into a sibling temporary folder ``.<name>.tmp-<pid>-...``, each flushed to
    disk; ``meta.json`` records the SHA-256 of every table (``table_sha256``) and of its own
    content (``meta_sha256``). The folder is then published with
    :func:`aamrepro.files.publish_folder` (one atomic swap: ``out_dir`` is never absent, D64)
    under :func:`aamrepro.files.publish_lock` (the OS lock of training folders; a busy or
    read-only target fails first, and a half-swapped state left by a kill is repaired). An
    existing ``out_dir`` holding anything other than an evaluation's files is refused
    (``FileExistsError``), never deleted. ``result.meta`` becomes the meta as written (JSON
    types, with ``table_sha256``).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"{out} exists and is not a folder: it cannot hold evaluation "
                              "tables")
    with publish_lock(out):
        if out.is_dir():
            foreign = sorted(p.name for p in out.iterdir() if p.name not in EVAL_FILES
                             and not (p.name.startswith(".") and p.name.endswith(".tmp")))
            if foreign:
                raise FileExistsError(f"{out} holds files that are not an evaluation's "
                                      f"({', '.join(foreign[:5])}); the tables replace the "
                                      "whole folder: choose another --out / out_dir or move "
                                      "them away")
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-{os.getpid()}-", dir=out.parent))
        try:
            hashes = {}
            for t, df in result.tables().items():
                p = tmp / f"{t}.parquet"
                with naming_errors(out / p.name):
                    df.to_parquet(p, index=False)
                fsync_path(p)
                hashes[p.name] = file_sha256(p)
            body = {k: v for k, v in result.meta.items() if k != "meta_sha256"}
            body["table_sha256"] = hashes
            body = json.loads(_canonical(body))  # the JSON types, as load_tables gives them
            text = _canonical({**body, "meta_sha256": hashlib.sha256(
                _canonical(body).encode()).hexdigest()})
            (tmp / "meta.json").write_text(text, encoding="utf-8")
            fsync_path(tmp / "meta.json")
            mask = os.umask(0)
            os.umask(mask)
            os.chmod(tmp, 0o777 & ~mask)  # mkdtemp creates 0700
            fsync_path(tmp)
            publish_folder(tmp, out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    result.meta = body
    return out


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split())[:200] or type(err).__name__


def load_tables(out_dir: str | Path, *, cfg: Any = None) -> EvalResult:
    """Read a folder written by :func:`write_tables`, verifying it is one unit.

    With ``cfg`` (a :class:`~aamrepro.config.Config`), also that the tables belong to it
    (:func:`check_belongs` without the grid: the world, the surveillance preset, the collision
    weight); the analysis notebooks pass their study's config, so that another world's
    evaluation is refused where it is read (issue 20).

    Raises ``FileNotFoundError`` naming the folder and the missing files when any of the four
    tables or ``meta.json`` is absent (a partial folder is never read as an empty result), and
    :class:`~aamrepro.files.CorruptFileError` (a ``ValueError``; one line naming the file) when
    ``meta.json`` is not valid JSON, records no hashes, or does not match its own hash, or when
    a table's SHA-256 differs from the one ``meta.json`` records (a table of another run,
    damaged bytes) or the table cannot be read as parquet.
    """
    d = Path(out_dir)
    if not d.exists():  # between the two renames of a fallback swap: wait or read the old set
        d = wait_for_swap(d) or d
    missing = [f for f in EVAL_FILES if not (d / f).is_file()]
    if missing:
        raise FileNotFoundError(f"{d} holds no complete evaluation tables (missing "
                                f"{', '.join(missing)}): run the evaluation first (notebook "
                                "03_evaluate_grid, dvc stage 'evaluate', or `python -m "
                                "aamrepro evaluate`)")
    meta_path = d / "meta.json"
    try:
        text = meta_path.read_bytes().decode("utf-8")
        meta = json.loads(text)
    except (UnicodeDecodeError, ValueError) as err:
        raise CorruptFileError(meta_path, f"not valid JSON ({_one_line(err)})", _RERUN) from None
    if not isinstance(meta, dict) or not isinstance(meta.get("table_sha256"), dict) \
            or not isinstance(meta.get("meta_sha256"), str):
        raise CorruptFileError(meta_path, "it records no table hashes (table_sha256, "
                               "meta_sha256): not written by this version of write_tables, "
                               "so the folder cannot be checked", _RERUN)
    body = {k: v for k, v in meta.items() if k != "meta_sha256"}
    if _canonical(meta) != text or \
            hashlib.sha256(_canonical(body).encode()).hexdigest() != meta["meta_sha256"]:
        raise CorruptFileError(meta_path, "its content does not match its own SHA-256 "
                               "(meta_sha256): edited or damaged", _RERUN)
    hashes = body["table_sha256"]
    tables = {}
    for t in TABLES:
        p = d / f"{t}.parquet"
        data = p.read_bytes()
        got, want = hashlib.sha256(data).hexdigest(), hashes.get(p.name)
        if got != want:
            raise CorruptFileError(p, f"its SHA-256 {got[:12]}... differs from the "
                                   f"{str(want)[:12]}... that {meta_path.name} records: the "
                                   "folder mixes files of different runs, or the file is "
                                   "damaged", _RERUN)
        try:
            tables[t] = pd.read_parquet(io.BytesIO(data))
        except Exception as err:  # noqa: BLE001 - any failure to decode is a damaged file
            raise CorruptFileError(p, f"not a readable parquet table ({type(err).__name__})",
                                   _RERUN) from None
    result = EvalResult(**tables, meta=body)
    if cfg is not None:
        check_belongs(result, cfg, d, grid=False)
    return result


#: The fields of an evaluation's ``evaluate`` section that fix its tables (not ``workers``).
_GRID_FIELDS: tuple[str, ...] = ("densities", "separations_m", "episodes", "seed")
#: The fields of an evaluation's ``analysis`` section that fix its tables: the collision
#: weight chose the Pareto scenarios whose steps it recorded (model §14, ``record_steps=
#: "pareto"``). The other analysis fields are read only by the analysis and the report.
_ANALYSIS_FIELDS: tuple[str, ...] = ("collision_weight",)


def check_belongs(tables: Any, cfg: Any, where: str | Path,
                  run_dir: str | Path | None = None, *, grid: bool = True) -> None:
    """Refuse evaluation tables that do not belong to ``cfg`` and the training run ``run_dir``
    (issue 11 item 3, issue 20): the config recorded in their ``meta.json`` (``env`` under its
    surveillance preset, the ``evaluate`` grid, ``analysis.collision_weight``) must be
    ``cfg``'s, and the policy files whose SHA-256 it records must be ``run_dir``'s
    ``policy_uav.pt`` / ``policy_evtol.pt`` (the run whose training log is reported beside
    them). Another value of an analysis field that does not change the tables (thresholds,
    bins, windows) is accepted with a one-line :class:`~aamrepro.params.ParamsNotice`: ``cfg``'s
    is used. Tables without a recorded ``env`` (synthetic ones) are not checked;
    ``grid=False`` leaves the grid out (the one-run ``report`` command and the analysis
    notebooks, whose grid may be a subset). Raises :class:`ProvenanceError`.
    """
    import warnings

    from aamrepro.config import apply_surveillance, with_later_defaults
    from aamrepro.params import ParamsNotice

    meta = getattr(tables, "meta", None) or {}
    bad: list[str] = []
    if isinstance(meta.get("env"), dict):
        surv = str(meta.get("surveillance", "paper"))
        # an evaluation made before a field of config.LATER_FIELDS existed ran at its default
        recorded = with_later_defaults({"env": meta["env"]})["env"]
        bad += config_diff("env", recorded, apply_surveillance(cfg.env, surv).to_dict())
    if grid and isinstance(meta.get("env"), dict) and isinstance(meta.get("evaluate"), dict):
        want, got = cfg.evaluate.to_dict(), meta["evaluate"]
        fields = [k for k in _GRID_FIELDS if k in got]
        bad += config_diff("evaluate", {k: got[k] for k in fields}, {k: want[k] for k in fields})
    notes: list[str] = []
    if isinstance(meta.get("env"), dict) and isinstance(meta.get("analysis"), dict):
        want, got = cfg.analysis.to_dict(), meta["analysis"]
        for k in sorted(set(got) & set(want)):
            (bad if k in _ANALYSIS_FIELDS else notes).extend(
                config_diff(f"analysis.{k}", got[k], want[k]))
    if bad:
        shown = "; ".join(bad[:4]) + (f"; and {len(bad) - 4} more" if len(bad) > 4 else "")
        raise ProvenanceError(f"{where}: the evaluation was run under another config than the "
                              f"study's (evaluated vs study: {shown}); evaluate it again under "
                              "this params file (dvc repro), or report it with its own params")
    if notes:
        warnings.warn(f"{where}: evaluated under {'; '.join(notes)} (evaluated vs now); these "
                      "do not change the tables, the current values are used", ParamsNotice,
                      stacklevel=2)
    pols = meta.get("policies")
    if run_dir is not None and isinstance(pols, dict):
        for slot, rec in sorted(pols.items()):
            f = Path(run_dir) / f"policy_{slot}.pt"
            if not f.is_file():
                raise ProvenanceError(f"{where}: its {slot} policy (SHA-256 "
                                      f"{str(rec.get('sha256'))[:12]}...) cannot be checked: "
                                      f"{f} does not exist")
            if file_sha256(f) != rec.get("sha256"):
                raise ProvenanceError(f"{where}: evaluated with another {slot} policy than "
                                      f"{f} (SHA-256 {str(rec.get('sha256'))[:12]}... in "
                                      f"meta.json, {file_sha256(f)[:12]}... on disk): the "
                                      "training run and its log are not the evaluated ones; "
                                      "evaluate the run's policies again")


#: Training-log names, in the order they are looked for (``train_log.csv`` is what
#: :mod:`aamrepro.learn.train` writes); not ``episodes.*``: that is an evaluation table.
LOG_NAMES: tuple[str, ...] = ("train_log.csv", "train_log.parquet", "log.csv", "log.parquet")
#: Reward columns, in the order they are looked for (``total_reward``: aamrepro.learn.train).
REWARD_COLUMNS: tuple[str, ...] = ("total_reward", "reward", "episode_reward", "reward_total")


def load_training_rewards(train_dir: str | Path | None) -> np.ndarray | None:
    """The per-episode total training reward of a run folder (model §12; claim C10).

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

