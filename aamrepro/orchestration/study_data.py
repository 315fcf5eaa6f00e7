"""The pipeline's evaluation folders of every study of a params file, loaded for the report
(:class:`aamrepro.presentation.report.StudyData`; layout: :mod:`aamrepro.orchestration.layout`).
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from aamrepro.evaluation.registry import BASELINES
from aamrepro.evaluation.tables import (  # check_belongs re-exported: report.check_belongs
    check_belongs,
    load_tables,
    load_training_rewards,
)
from aamrepro.orchestration import layout
from aamrepro.orchestration.manifest import read_manifest
from aamrepro.presentation.report import StudyData


def load_study_data(params_file: str | Path, data_dir: str | Path = layout.DATA_DIR,
                    runs_dir: str | Path = layout.RUNS_DIR, *,
                    studies: list[str] | tuple[str, ...] | None = None
                    ) -> dict[str, StudyData]:
    """Every study of ``params_file``'s ``studies:`` block as :class:`StudyData` (``studies``:
    only these, in this order, e.g. one report's studies of the ``reports:`` block, issue 31).

    Layout (:mod:`aamrepro.orchestration.layout`, issue 13):
    ``<data_dir>/<study>/eval/dqn_s<seed>/`` (paper surveillance, required for every seed),
    ``.../dqn_s<seed>_ideal/``, ``.../dqn_shielded_s<seed>/`` and one folder per baseline (each
    optional), and the training logs ``<runs_dir>/<key>/``, the keys read from the study's
    manifest ``<data_dir>/<study>/runs.json`` (stage ``train@<study>``,
    :mod:`aamrepro.orchestration.manifest`), else from ``<runs_dir>/index.json`` = {study:
    {seed: key}} (what the runner writes; a seed without a log: C10 not comparable); the
    degradation curve of every policy ``<data_dir>/<study>/analysis/degradation.csv``
    (notebook 10, optional).
    """
    from aamrepro.orchestration import studies as st

    data, runs = Path(data_dir), Path(runs_dir)
    index_path = runs / "index.json"
    index = json.loads(index_path.read_text()) if index_path.is_file() else {}
    declared = st.load_studies(params_file)
    unknown = [s for s in (studies or ()) if s not in declared]
    if unknown:
        raise ValueError(f"studies {unknown} are not studies of {params_file}; allowed: "
                         f"{', '.join(declared)}")
    out: dict[str, StudyData] = {}
    for name in (list(studies) if studies else list(declared)):
        study = declared[name]
        ev = layout.eval_dir(data, name)
        seeds = [int(s) for s in study.seeds]
        manifest = layout.manifest_file(data, name)
        keys = (read_manifest(manifest) if manifest.is_file()
                else {str(k): v for k, v in (index.get(name) or {}).items()})
        paper = {s: ev / layout.dqn_eval_name(s) for s in seeds}
        ideal_dirs = {s: ev / layout.dqn_eval_name(s, "ideal") for s in seeds}
        dqn = {s: load_tables(paper[s]) for s in seeds}
        ideal = {s: load_tables(d) for s, d in ideal_dirs.items() if d.is_dir()}
        shield_dirs = {s: ev / layout.dqn_eval_name(s, policy="dqn_shielded") for s in seeds}
        shielded = {s: load_tables(d) for s, d in shield_dirs.items() if d.is_dir()}
        base = {b: load_tables(ev / b) for b in BASELINES if (ev / b).is_dir()}
        training = {s: load_training_rewards(runs / keys[str(s)]) if str(s) in keys
                    else None for s in seeds}
        cfg = st.study_config(params_file, study)
        for s in seeds:  # issue 11: the tables, the params and the run belong together
            run = runs / keys[str(s)] if str(s) in keys else None
            check_belongs(dqn[s], cfg, paper[s], run)
            if s in ideal:
                check_belongs(ideal[s], cfg, ideal_dirs[s], run)
            if s in shielded:
                check_belongs(shielded[s], cfg, shield_dirs[s], run)
        for b, t in base.items():
            check_belongs(t, cfg, ev / b)
        audit_csv = layout.world_dir(data, name) / "audit_summary.csv"
        curve_csv = layout.degradation_file(data, name)  # notebook 10 (D106); older runs: none
        out[name] = StudyData(name=name, title=str(study.title or name),
                              cfg=cfg, dqn=dqn,
                              dqn_ideal=ideal, training=training, baselines=base,
                              shielded=shielded,
                              world=str(study.world),
                              overrides=dict(getattr(study, "overrides", {}) or {}),
                              audit=pd.read_csv(audit_csv) if audit_csv.is_file() else None,
                              degradation_curve=(pd.read_csv(curve_csv)
                                                 if curve_csv.is_file() else None))
    return out
