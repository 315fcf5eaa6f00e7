"""What the notebooks of the DVC pipeline share (``notebooks/``, ``dvc.yaml``).

Each notebook is a driver: it opens with :func:`open_notebook`, which returns the run's
:class:`~aamrepro.config.Config`, its :class:`StudyValues` (the ``pipeline:`` values of the
params file and the study's folders, named by :mod:`aamrepro.orchestration.layout`) and the label
its figures carry; everything else it calls is library code. One ``study`` parameter replaces
the paths a notebook once took: a study of the params file's ``studies:`` block (empty: the
first, the primary study, so that a notebook opened by hand shows its results), the pipeline
passing ``-p study <name>``. The smoke test is a tiny study of its own (``params-smoke.yaml``).
This module imports nothing heavy, so a stage that only trains does not depend on the
plotting code.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from aamrepro.config import Config, ConfigError
from aamrepro.orchestration import layout
from aamrepro.params import read_params

__all__ = ["open_notebook", "StudyValues", "training_metrics", "notebook_config", "check_params",
           "PIPELINE_KEYS", "check_pipeline", "DegradationPlan", "degradation_plan"]

#: Every key of a params file's ``pipeline:`` block, what it must be and who reads it (issue 30,
#: N11/N16): validated like the config sections (type, allowed values, no unread key).
PIPELINE_KEYS: dict[str, str] = {
    "baselines": "a string of comma-separated baseline names, e.g. maintain,random (notebook 03)",
    "dqn_ideal": "true or false (notebook 03)",
    "shielded": "true or false (notebook 03)",
    "shield_detector": "geometric or mvp: the shield's detector and fallback (notebook 03, D93)",
    "ray": "true or false (notebooks 02, 03)",
    "encounter_margin_s": "an integer >= 0 (notebook 07)",
    "corridor_sample_n_agents": "an integer >= 1 (notebook 01)",
    "corridor_sample_seed": "an integer >= 0 (notebook 01)",
    "degradation": "a mapping of levels, densities, separations_m, episodes (notebook 10; "
                   "its values checked by degradation_plan, D106)",
}
#: The shields of ``pipeline.shield_detector``: registry name of the shielded DQN it evaluates.
SHIELD_DETECTORS: dict[str, str] = {"geometric": "dqn_shielded", "mvp": "dqn_shielded_mvp"}
_INT_MIN = {"encounter_margin_s": 0, "corridor_sample_n_agents": 1, "corridor_sample_seed": 0}


@dataclasses.dataclass(frozen=True)
class StudyValues:
    """The pipeline values and the folders of one study's notebooks (model §18).

    ``values`` is the params file's ``pipeline:`` section (with the overrides' ``pipeline``
    laid over it); the folders follow :mod:`aamrepro.orchestration.layout` under ``data_dir`` and
    ``figures_dir``. ``study`` is empty for a notebook outside any study (01, 09).
    """

    params_file: Path
    study: str = ""
    title: str = ""
    seeds: tuple[int, ...] = ()
    values: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    data_dir: Path = layout.DATA_DIR
    figures_root: Path = layout.FIGURES_DIR
    runs_dir: Path = layout.RUNS_DIR

    def __getitem__(self, name: str) -> Any:
        """A value of the ``pipeline:`` section, e.g. ``p["encounter_margin_s"]``."""
        if name not in self.values:
            raise KeyError(f"{self.params_file}: pipeline.{name} is not set; it has "
                           f"{sorted(self.values)}")
        return self.values[name]

    @property
    def ray(self) -> bool:
        """``pipeline.ray`` (default true): the sweep and the grids run as Ray tasks; false
        runs them in the notebook's process, one after the other (the smoke study). A boolean
        (:func:`check_pipeline`), so ``"false"`` is refused rather than read as true."""
        return self.values.get("ray", True) is True

    @property
    def eval_root(self) -> Path:
        """``data/<study>/eval/``: every policy's grid of the study (notebook 03 writes)."""
        return layout.eval_dir(self.data_dir, self.study)

    @property
    def eval_dir(self) -> Path:
        """The first seed's DQN grid (paper surveillance), read by notebooks 04-07."""
        return layout.eval_dir(self.data_dir, self.study, layout.dqn_eval_name(self.seeds[0]))

    @property
    def analysis_dir(self) -> Path:
        return layout.study_dir(self.data_dir, self.study) / "analysis"

    @property
    def world_dir(self) -> Path:
        return layout.world_dir(self.data_dir, self.study)

    @property
    def figures_dir(self) -> Path:
        """``figures/<study>/`` (``figures/`` outside a study)."""
        return self.figures_root / self.study if self.study else self.figures_root

    def metrics_file(self, stage: str) -> Path:
        """``data/<study>/metrics/<stage>.json``: a stage's DVC metrics."""
        return layout.study_dir(self.data_dir, self.study) / "metrics" / f"{stage}.json"

    def plots_file(self, name: str) -> Path:
        """``data/<study>/plots/<name>.csv``: a DVC plot series."""
        return layout.study_dir(self.data_dir, self.study) / "plots" / f"{name}.csv"

    @property
    def degradation(self) -> DegradationPlan:
        """``pipeline.degradation`` validated (:func:`degradation_plan`, notebook 10)."""
        return degradation_plan(self["degradation"], f"{self.params_file}: pipeline.degradation")

    @property
    def degradation_file(self) -> Path:
        """``data/<study>/analysis/degradation.csv`` (:func:`layout.degradation_file`)."""
        return layout.degradation_file(self.data_dir, self.study)

    def run_dir(self, seed: int) -> Path:
        """The training run of (study, ``seed``): ``runs_dir/<run key>``, the key computed from
        the study's config (:func:`aamrepro.orchestration.studies.run_key`), so a study reads
        exactly the run its config and seed define, never another study's."""
        from aamrepro.orchestration.studies import run_key, study_config

        return self.runs_dir / run_key(study_config(self.params_file, self.study, seed))


def open_notebook(study: str | None = "", *, params_file: str | Path = "params.yaml",
                  overrides: Mapping[str, Any] | str | None = None
                  ) -> tuple[Config, StudyValues, str]:
    """A notebook's first call: ``(config, pipeline values and folders, figure label)``.

    ``study`` names a study of ``params_file``'s ``studies:`` block; ``""`` is its first
    study (the primary one); ``None`` is no study (notebooks 01 and 09: the params file's
    config sections, figures in ``figures/``, an empty label). The config is
    :func:`aamrepro.orchestration.studies.study_config` (the study's first seed) with ``overrides``
    laid over it (:func:`notebook_config`); the label, ``"study <name>: <title>"``, goes to
    :func:`aamrepro.presentation.plots.save_figure` so that a figure never passes for another
    study's.
    """
    from aamrepro.orchestration.studies import load_studies

    params_file = Path(params_file)
    if study is None:
        cfg, values = notebook_config(params_file, overrides)
        return cfg, StudyValues(params_file, values=values), ""
    _run_from_repository_root()
    studies = load_studies(params_file)
    name = study or next(iter(studies))
    if name not in studies:
        raise ConfigError(f"study = {name!r} is not in {params_file}; allowed: "
                          f"{', '.join(studies)}")
    st = studies[name]
    cfg, values = notebook_config(params_file, overrides, study=name, seed=st.seeds[0])
    label = f"study {name}" + (f": {st.title}" if st.title else "")
    return cfg, StudyValues(params_file, name, st.title, st.seeds, values), label


def check_params(**flags: Any) -> None:
    """Refuse notebook parameters that must be booleans but are not (issue 11 item 7).

    Papermill passes ``-p sweep False`` as a bool, but ``-r sweep False`` or an API call with
    ``{"sweep": "False"}`` passes the string ``"False"``, which is truthy: called with each
    bool parameter of a notebook by name, in the cell after its parameters, this raises a
    ``TypeError`` naming the parameter instead.
    """
    for name, value in flags.items():
        if not isinstance(value, bool):
            raise TypeError(f"notebook parameter {name} = {value!r} is a "
                            f"{type(value).__name__}; allowed: True or False (a boolean, "
                            f"e.g. papermill -p {name} False or -y '{name}: false')")


def check_pipeline(values: Mapping[str, Any], where: str = "params") -> dict[str, Any]:
    """``values`` (a ``pipeline:`` block) checked key by key against :data:`PIPELINE_KEYS`:
    an unknown (unread) key, a string where a boolean belongs (``"false"`` would be true under
    ``bool()``) or an integer out of range raises :class:`~aamrepro.config.ConfigError` naming
    ``pipeline.<key>`` and what is allowed; returns the block as a dict."""
    if not isinstance(values, Mapping):
        raise ConfigError(f"{where}: pipeline is a {type(values).__name__}; allowed: a mapping "
                          f"of {', '.join(PIPELINE_KEYS)}")
    out = dict(values)
    for key, value in out.items():
        if key not in PIPELINE_KEYS:
            raise ConfigError(f"{where}: pipeline.{key} is an unknown key (read by nothing); "
                              f"allowed keys: {', '.join(PIPELINE_KEYS)}")
        bad = f"{where}: pipeline.{key} = {value!r} ({type(value).__name__}); allowed: " \
              f"{PIPELINE_KEYS[key]}"
        if key in ("dqn_ideal", "shielded", "ray"):
            ok = isinstance(value, bool)
        elif key == "shield_detector":
            ok = value in SHIELD_DETECTORS
        elif key == "degradation":  # its keys and values: degradation_plan, where it is read
            ok = isinstance(value, Mapping)
        elif key in _INT_MIN:
            ok = isinstance(value, int) and not isinstance(value, bool) \
                and value >= _INT_MIN[key]
        else:  # baselines: the names are checked against the registry where the grids are
            # built (make_policy names the allowed ones); importing it here would make every
            # stage depend on it
            ok = isinstance(value, str) and all(b.strip().isidentifier()
                                                for b in value.split(",") if b.strip())
        if not ok:
            raise ConfigError(bad)
    return out


def notebook_config(params_file: str | Path | None = None,
                    overrides: Mapping[str, Any] | str | None = None,
                    section: str | None = None, *, study: str | None = None,
                    seed: int | None = None) -> tuple[Config, dict[str, Any]]:
    """The :class:`~aamrepro.config.Config` and the ``pipeline:`` section a notebook runs with.

    ``params_file`` is a ``params.yaml`` (config sections ``env``, ``dqn``, ``train``,
    ``evaluate``, ``analysis`` plus an optional top-level ``pipeline:`` section of
    notebook-only values); empty or ``None`` means the package defaults. ``overrides`` is
    a nested mapping (or its YAML text) laid over it, for example
    ``{"train": {"episodes": 3}}``. Unknown config keys raise
    :class:`~aamrepro.config.ConfigError` naming the key and the allowed ones. ``section``
    reads everything under that top-level key of the file instead (as ``load_config``).
    ``study`` names a study of the file's ``studies:`` block (model §18): the config is then
    :func:`aamrepro.orchestration.studies.study_config` (params, world, the study's overrides,
    ``train.seed = seed`` if given) with ``overrides`` laid over it.
    """
    import yaml

    from aamrepro.orchestration.studies import study_config

    _run_from_repository_root()
    if isinstance(overrides, str):  # -p overrides TEXT, or a YAML string inside -y (issue 20)
        try:
            overrides = yaml.safe_load(overrides) or {}
        except yaml.YAMLError as err:
            raise ConfigError(f"notebook parameter overrides = {overrides!r} is not valid YAML "
                              f"({' '.join(str(err).split())}); allowed: a nested mapping of "
                              "config sections, e.g. -y 'overrides: {train: {episodes: 3}}'"
                              ) from None
    if overrides is not None and not isinstance(overrides, Mapping):
        raise ConfigError(f"notebook parameter overrides = {overrides!r} is a "
                          f"{type(overrides).__name__}; allowed: a nested mapping of config "
                          "sections, e.g. -y 'overrides: {train: {episodes: 3}}'")
    path = params_file or None
    if study and path is None:
        raise ConfigError(f"study = {study!r} needs a params_file with a studies: block")
    raw = read_params(path, section) if path is not None else {}
    pipeline = dict(raw.get("pipeline") or {})
    extra: Mapping[str, Any] | None = overrides
    if overrides and isinstance(overrides, Mapping):
        pipeline.update(overrides.get("pipeline") or {})
        if study:  # the pipeline values are not config sections
            extra = {k: v for k, v in overrides.items() if k != "pipeline"}
    pipeline = check_pipeline(pipeline, str(path or "overrides"))
    cfg = study_config(path, study or None, seed if study else None, section=section,
                       overrides=extra)
    return cfg, pipeline


def _run_from_repository_root() -> None:
    """A notebook opened in JupyterLab from ``notebooks/`` runs in that folder; its relative
    paths (``data/<study>/...``, ``params.yaml``) are the repository root's, so change
    to the root (the folder above that holds ``dvc.yaml``) once, with a note. The pipeline
    (papermill from the root) and tests (a scratch folder) are unaffected."""
    import os

    cwd = Path.cwd()
    if cwd.name == "notebooks" and (cwd.parent / "dvc.yaml").is_file() \
            and (cwd.parent / "aamrepro").is_dir():
        os.chdir(cwd.parent)
        print(f"aamrepro: running from the repository root {cwd.parent} (relative paths of "
              "the notebook's parameters are the root's)")


def training_metrics(values: StudyValues) -> dict[str, Any]:
    """The DVC metrics of a study's training (claim C10): the first seed's convergence check
    and, under ``seeds``, every seed's, read from each run's ``metrics.json``."""
    import json

    keep = ("final_moving_average", "relative_change", "converged")
    per_seed = {str(sd): json.loads((values.run_dir(sd) / "metrics.json").read_text())
                for sd in values.seeds}
    first = per_seed[str(values.seeds[0])]
    return {**{k: first.get(k) for k in keep},
            "seeds": {sd: {k: m.get(k) for k in keep} for sd, m in per_seed.items()}}


@dataclasses.dataclass(frozen=True)
class DegradationPlan:
    """The degradation sub-grid of notebook 10 (``pipeline.degradation``, D106): the levels of
    :data:`aamrepro.config.DEGRADATION_LEVELS` (``paper`` first: the paired differences are
    to it), the densities and thresholds of the study's testing grid it flies, and the
    episodes per scenario."""

    levels: tuple[str, ...]
    densities: tuple[int, ...]
    separations_m: tuple[float, ...]
    episodes: int

    def scenarios(self, evaluate: Any) -> list[tuple[int, float]]:
        """The ``(N, s)`` pairs of the plan, every one a scenario of ``evaluate``'s grid (an
        :class:`~aamrepro.config.EvalConfig`), so that each keeps its grid seed (common random
        numbers with notebook 03); a density or threshold outside the grid raises
        :class:`~aamrepro.config.ConfigError` naming the grid's values."""
        for name, mine, grid in (("densities", self.densities, evaluate.densities),
                                 ("separations_m", self.separations_m, evaluate.separations_m)):
            outside = [v for v in mine if float(v) not in {float(g) for g in grid}]
            if outside:
                raise ConfigError(f"pipeline.degradation.{name} = {list(mine)} has {outside}, "
                                  f"which the study's testing grid lacks; allowed: values of "
                                  f"evaluate.{name} {list(grid)}")
        return [(n, s) for n in self.densities for s in self.separations_m]


_PLAN_KEYS = ("levels", "densities", "separations_m", "episodes")


def _positive_list(where: str, value: Any, kind: type) -> tuple[Any, ...]:
    """A non-empty list of positive numbers (``kind`` int: whole numbers), without repeats."""
    ok = isinstance(value, (list, tuple)) and len(value) > 0 and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0
        and (kind is float or float(v).is_integer()) for v in value)
    if not ok or len(set(value)) != len(value):
        what = "whole numbers" if kind is int else "numbers"
        raise ConfigError(f"{where} = {value!r}; allowed: a non-empty list of distinct positive "
                          f"{what}")
    return tuple(kind(v) for v in value)


def degradation_plan(block: Any, where: str = "pipeline.degradation") -> DegradationPlan:
    """``pipeline.degradation`` (a mapping with exactly the keys ``levels``, ``densities``,
    ``separations_m``, ``episodes``) as a :class:`DegradationPlan`; anything else raises
    :class:`~aamrepro.config.ConfigError` naming the key and what is allowed."""
    from aamrepro.config import DEGRADATION_LEVELS

    if not isinstance(block, Mapping):
        raise ConfigError(f"{where} = {block!r}; allowed: a mapping with keys "
                          f"{', '.join(_PLAN_KEYS)}")
    unknown = sorted(set(block) - set(_PLAN_KEYS))
    missing = [k for k in _PLAN_KEYS if k not in block]
    if unknown or missing:
        raise ConfigError(f"{where}: unknown keys {unknown}, missing keys {missing}; "
                          f"allowed: exactly {', '.join(_PLAN_KEYS)}")
    levels = block["levels"]
    if (not isinstance(levels, (list, tuple)) or not levels or len(set(levels)) != len(levels)
            or any(lv not in DEGRADATION_LEVELS for lv in levels)):
        raise ConfigError(f"{where}.levels = {levels!r}; allowed: a list of distinct names of "
                          f"{list(DEGRADATION_LEVELS)}")
    if levels[0] != "paper":
        raise ConfigError(f"{where}.levels = {list(levels)} starts with {levels[0]!r}; allowed:"
                          " 'paper' first (the paired differences are to the paper level)")
    episodes = block["episodes"]
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ConfigError(f"{where}.episodes = {episodes!r}; allowed: a whole number >= 1")
    return DegradationPlan(tuple(str(lv) for lv in levels),
                           _positive_list(f"{where}.densities", block["densities"], int),
                           _positive_list(f"{where}.separations_m", block["separations_m"],
                                          float), episodes)
