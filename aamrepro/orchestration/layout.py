"""The pipeline's data layout, named in one place (model §18, issue 17).

Every study writes under ``data/<study>/`` (:func:`study_dir`): its evaluation grids in
``eval/<name>/`` (:func:`eval_dir`), one per policy and surveillance preset, named by
:func:`dqn_eval_name` for a seed's trained DQNs (``dqn_s<seed>`` under the paper's degraded
surveillance, ``dqn_s<seed>_ideal`` under ideal surveillance, ``dqn_shielded_s<seed>`` for
the same DQNs behind the shield of ``pipeline.shield_detector``, D93) and by the registry name
(:data:`aamrepro.evaluation.registry.BASELINES`) for a baseline; the world audit in ``world/``;
the analysis tables in ``analysis/`` (among them the surveillance-degradation curve of every
policy, :func:`degradation_file`, notebook 10), the DVC metrics in ``metrics/<stage>.json`` and the
DVC plot series in ``plots/``; its figures under ``figures/<study>/``. The keyed training runs
live in ``data/runs/`` (:data:`RUNS_DIR`, a keyed cache that no stage declares), and each
study's manifest of its runs in ``data/<study>/runs.json`` (:func:`manifest_file`, issue 31).
A training run's folder holds the two policy files
:data:`POLICY_FILES` (written by :mod:`aamrepro.learn.train`, whose ``OUTPUT_FILES`` a test
keeps in step). Standard library only: notebook 03 (which writes the folders), the report
(which reads them) and the command line use it without importing torch or the simulator.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["DATA_DIR", "FIGURES_DIR", "RUNS_DIR", "POLICY_FILES", "SURVEILLANCE_SUFFIX",
           "SEED_POLICIES", "dqn_eval_name", "policy_files", "study_dir", "eval_dir", "world_dir",
           "degradation_file", "manifest_file", "MANIFEST_NAME"]

#: The roots of the pipeline's outputs (dvc.yaml's outs), relative to the repository root.
DATA_DIR, FIGURES_DIR, RUNS_DIR = Path("data"), Path("figures"), Path("data/runs")

#: The policy files of one training run, UAV then eVTOL (aamrepro.learn.train.OUTPUT_FILES).
POLICY_FILES: tuple[str, str] = ("policy_uav.pt", "policy_evtol.pt")
#: Suffix of a DQN evaluation folder per surveillance preset (model §5: paper, ideal).
SURVEILLANCE_SUFFIX: dict[str, str] = {"paper": "", "ideal": "_ideal"}


#: The trained policies evaluated per seed (aamrepro.evaluation.registry, kind ``trained``): the
#: DQNs themselves and the DQNs behind the shield (model §19, issue 19 item 4; D93).
SEED_POLICIES: tuple[str, ...] = ("dqn", "dqn_shielded")


def dqn_eval_name(seed: int, surveillance: str = "paper", policy: str = "dqn") -> str:
    """``dqn_s<seed>`` (paper surveillance) or ``dqn_s<seed>_ideal``: the evaluation folder
    and ``policy`` column of a seed's trained DQNs; ``policy="dqn_shielded"``:
    ``dqn_shielded_s<seed>``, the same DQNs behind the shield."""
    if surveillance not in SURVEILLANCE_SUFFIX:
        raise ValueError(f"surveillance = {surveillance!r}; allowed: "
                         f"{', '.join(SURVEILLANCE_SUFFIX)}")
    if policy not in SEED_POLICIES:
        raise ValueError(f"policy = {policy!r}; allowed: {', '.join(SEED_POLICIES)}")
    return f"{policy}_s{int(seed)}{SURVEILLANCE_SUFFIX[surveillance]}"


def policy_files(run_dir: str | Path) -> tuple[Path, Path]:
    """The (UAV, eVTOL) policy files of the training run in ``run_dir``."""
    return Path(run_dir) / POLICY_FILES[0], Path(run_dir) / POLICY_FILES[1]


def study_dir(data_dir: str | Path, study: str) -> Path:
    """``<data_dir>/<study>/``: everything the per-study stages write."""
    return Path(data_dir) / study


def eval_dir(data_dir: str | Path, study: str, name: str = "") -> Path:
    """``<data_dir>/<study>/eval/<name>/`` (``name`` empty: the folder of all grids)."""
    root = study_dir(data_dir, study) / "eval"
    return root / name if name else root


def world_dir(data_dir: str | Path, study: str) -> Path:
    """``<data_dir>/<study>/world/``: the world audit's tables (notebook 00)."""
    return study_dir(data_dir, study) / "world"


def degradation_file(data_dir: str | Path, study: str) -> Path:
    """``<data_dir>/<study>/analysis/degradation.csv``: the cost curve of every policy of the
    study along the degradation axis (D88, D106; notebook 10 writes it beside its ``.md``,
    the report reads it)."""
    return study_dir(data_dir, study) / "analysis" / "degradation.csv"


#: The file name of a study's run manifest (stage ``train@<study>``, issue 31).
MANIFEST_NAME = "runs.json"


def manifest_file(data_dir: str | Path, study: str) -> Path:
    """``<data_dir>/<study>/runs.json``: the study's manifest of its training runs (seed ->
    run key, status, SHA-256 of the run's files; :mod:`aamrepro.orchestration.manifest`), the
    only output of ``train@<study>`` and what the stages that read the runs depend on."""
    return study_dir(data_dir, study) / MANIFEST_NAME
