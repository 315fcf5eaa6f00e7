"""A study's manifest of its training runs (issue 31): ``data/<study>/runs.json``.

The keyed run store ``data/runs/<key>/`` is a resumable cache that no DVC stage declares (two
studies, or two reports, that share a run share its folder); stage ``train@<study>`` writes
this manifest as its only data output, and the stages that read a study's runs
(``training_curve@``, ``evaluate@``, ``degradation@``, ``policies@``, the reports) depend on it.
It holds, per seed, the run key (:func:`aamrepro.orchestration.studies.run_key`), the run's
status (``metrics.json``) and the SHA-256 of the files the later stages read, so that a run
retrained with other numbers changes the manifest and re-runs what depends on it. Nothing in
it depends on the machine or the wall time (D98): two trainings of the same keys write the
same bytes. Standard library only (the report reads it without torch).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from aamrepro.files import atomic_write_text
from aamrepro.orchestration.layout import POLICY_FILES

__all__ = ["MANIFEST_FORMAT", "HASHED_FILES", "build_manifest", "write_manifest",
           "read_manifest"]

MANIFEST_FORMAT = 1  # bump when the meaning of a field changes
#: The files of a run folder whose digests the manifest records: the two policies, the
#: training log and the metrics (aamrepro.learn.train.OUTPUT_FILES; a test keeps them in step).
#: Not the checkpoint (it is rewritten while a run trains) nor run.json (its list of the
#: studies using the run grows as studies are added) nor timing.json (wall time, D98).
HASHED_FILES: tuple[str, ...] = (*POLICY_FILES, "train_log.csv", "metrics.json")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def build_manifest(study: str, runs: Iterable[tuple[int, str]],
                   runs_dir: str | Path) -> dict[str, Any]:
    """The manifest of ``study``: ``runs`` is its (seed, run key) pairs, in seed order; each
    run folder ``runs_dir/<key>/`` must hold every :data:`HASHED_FILES` (a finished run).

    Raises :class:`FileNotFoundError` naming the study, the seed and the missing file."""
    runs_dir = Path(runs_dir)
    out: dict[str, Any] = {}
    for seed, key in runs:
        folder = runs_dir / key
        missing = [n for n in HASHED_FILES if not (folder / n).is_file()]
        if missing:
            raise FileNotFoundError(f"study {study!r} seed {seed}: run {folder} lacks "
                                    f"{missing}; train it first (stage train@{study})")
        metrics = json.loads((folder / "metrics.json").read_text())
        out[str(seed)] = {"key": key, "status": str(metrics.get("status", "completed")),
                          "sha256": {n: _sha256(folder / n) for n in HASHED_FILES}}
    return {"format": MANIFEST_FORMAT, "study": study, "runs": out}


def write_manifest(path: str | Path, manifest: Mapping[str, Any]) -> Path:
    """Write ``manifest`` to ``path`` (sorted keys, atomically); return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return path


def read_manifest(path: str | Path) -> dict[str, str]:
    """seed (a string, as JSON keys are) -> run key of the manifest at ``path``.

    Raises :class:`ValueError` naming the file for a manifest of another format."""
    data = json.loads(Path(path).read_text())
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT \
            or not isinstance(data.get("runs"), dict):
        raise ValueError(f"{path} is not a run manifest of format {MANIFEST_FORMAT} (write it "
                         f"again with stage train@<study>)")
    return {str(seed): str(run["key"]) for seed, run in data["runs"].items()}
