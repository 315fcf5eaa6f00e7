"""Helpers for the notebooks of the DVC pipeline (``notebooks/``, ``dvc.yaml``).

The notebooks stay thin: they call the library and use :func:`notebook_config` to read the
pipeline's ``params.yaml`` (the :class:`~aamrepro.config.Config` sections plus the
notebook-only ``pipeline:`` section) with optional overrides, as papermill passes them.
This module imports nothing heavy, so a stage that only trains does not depend on the
plotting code.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from aamrepro.config import Config, ConfigError, read_params

__all__ = ["notebook_config", "check_params", "study_run_dir", "study_seeds",
           "CONFIG_SECTIONS", "module_imports",
           "module_closure", "stage_module_deps", "dep_covers", "DIRECTORY_DEPS",
           "OPTIONAL_MODULES", "STAGE_EXCEPTIONS"]

#: The top-level params.yaml sections that are :class:`~aamrepro.config.Config` fields.
CONFIG_SECTIONS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Config))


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
    ``study`` names a study of the file's ``studies:`` block (SPEC §18): the config is then
    :func:`aamrepro.study.studies.study_config` (params, world, the study's overrides,
    ``train.seed = seed`` if given) with ``overrides`` laid over it.
    """
    import yaml

    from aamrepro.study.studies import study_config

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
    cfg = study_config(path, study or None, seed if study else None, section=section,
                       overrides=extra)
    return cfg, pipeline


def _run_from_repository_root() -> None:
    """A notebook opened in JupyterLab from ``notebooks/`` runs in that folder; its relative
    default paths (``runs/smoke/...``, ``params.yaml``) are the repository root's, so change
    to the root (the folder above that holds ``dvc.yaml``) once, with a note. The pipeline
    (papermill from the root) and tests (a scratch folder) are unaffected."""
    import os

    cwd = Path.cwd()
    if cwd.name == "notebooks" and (cwd.parent / "dvc.yaml").is_file() \
            and (cwd.parent / "aamrepro").is_dir():
        os.chdir(cwd.parent)
        print(f"aamrepro: running from the repository root {cwd.parent} (relative paths of "
              "the notebook's parameters are the root's)")


#: Subpackages a stage depends on as a whole, as one DVC directory dependency, as soon as it
#: loads any module of theirs (:func:`stage_module_deps`): the simulator and the learner are
#: small and cohesive, and a change anywhere in the world (or the learner) should re-run what
#: simulates (or trains). The study modules and the top-level ones stay per-module deps, so
#: that restyling a figure re-runs only the stages that draw it, not the evaluation.
DIRECTORY_DEPS: tuple[str, ...] = ("aamrepro/sim", "aamrepro/learn")
#: Modules a notebook may import without its stage listing them as deps (see
#: :func:`stage_module_deps`): the PettingZoo wrapper, which no notebook steps through (it is
#: covered anyway wherever the stage lists ``aamrepro/sim``).
OPTIONAL_MODULES: frozenset[str] = frozenset({"aamrepro/sim/env.py"})
#: Per-stage exceptions: stage ``train`` runs ``02_train`` with
#: ``draw=False``, so the drawing cells (and with them ``aamrepro/study/plots.py``) never run there;
#: restyling a figure must not retrain.
STAGE_EXCEPTIONS: dict[str, frozenset[str]] = {
    "train": frozenset({"aamrepro/study/plots.py"}),
}


def module_imports(path: str | Path, root: str | Path) -> set[str]:
    """The aamrepro module files (paths relative to ``root``) that the Python source at
    ``path`` imports (``import aamrepro.x``, ``from aamrepro import x``,
    ``from aamrepro.x import y``; relative imports inside the package too)."""
    import ast

    root = Path(root)
    path = Path(path)
    tree = ast.parse(path.read_text())
    pkg = None
    try:
        rel = path.resolve().relative_to(root.resolve())
        if rel.parts and rel.parts[0] == "aamrepro":
            pkg = ".".join(rel.parts[:-1])
    except ValueError:
        pass
    mods: set[str] = set()
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.ImportFrom):
            module = node.module or ""
            if node.level and pkg:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                module = ".".join(base + ([module] if module else []))
            if module == "aamrepro":
                names = [f"aamrepro.{a.name}" for a in node.names]
            elif module.startswith("aamrepro."):
                names = [module] + [f"{module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names if a.name.split(".")[0] == "aamrepro"]
        for name in names:
            parts = Path(*name.split("."))
            for cand in (parts.with_suffix(".py"), parts / "__init__.py"):
                if (root / cand).is_file():
                    mods.add(cand.as_posix())
    return mods


def module_closure(paths: set[str] | list[str], root: str | Path) -> set[str]:
    """Every aamrepro module file that importing the sources ``paths`` (relative to ``root``)
    loads: their imports, transitively, plus the package ``__init__.py`` (which any import of
    an aamrepro module runs first) and what it imports."""
    root = Path(root)
    direct: set[str] = set()
    for p in paths:
        direct |= module_imports(root / p, root)
    seen: set[str] = set()
    todo = sorted(direct) + (["aamrepro/__init__.py"] if direct else [])
    while todo:
        p = todo.pop()
        if p in seen:
            continue
        seen.add(p)
        todo += sorted(module_imports(root / p, root) - seen)
    return seen


def dep_covers(dep: str, module: str) -> bool:
    """Whether the dvc.yaml dependency ``dep`` (a file, or a directory without a trailing
    slash) covers the module file ``module``: the same path, or a directory above it."""
    dep = dep.rstrip("/")
    return module == dep or module.startswith(dep + "/")


def stage_module_deps(stage: str, notebooks: list[str], root: str | Path) -> list[str]:
    """The aamrepro deps a dvc.yaml stage that runs ``notebooks`` must list: the
    :data:`DIRECTORY_DEPS` it loads any module of (as the directory), then every other module
    it loads (``aamrepro/study/*.py`` and the top level) one by one."""
    # every stage runs through scripts/run_notebook.sh, which applies aamrepro.numerics
    need = ((module_closure(notebooks, root) | {"aamrepro/numerics.py"}) - OPTIONAL_MODULES
            - STAGE_EXCEPTIONS.get(stage, frozenset()))
    deps = {next((d for d in DIRECTORY_DEPS if dep_covers(d, m)), m) for m in need}
    return sorted(deps)


def study_seeds(params_file: str | Path, study: str) -> tuple[int, ...]:
    """The training seeds of ``study`` in the params file's ``studies:`` block."""
    from aamrepro.study.studies import load_studies

    studies = load_studies(params_file)
    if study not in studies:
        raise ConfigError(f"unknown study {study!r}; allowed: {sorted(studies)}")
    return tuple(studies[study].seeds)


def study_run_dir(runs_dir: str | Path, params_file: str | Path, study: str, seed: int) -> Path:
    """The folder of the training run of (``study``, ``seed``): ``runs_dir/<run key>``, the key
    computed from the study's config (:func:`aamrepro.study.studies.run_key`), so a study reads
    exactly the run its config and seed define, never another study's."""
    from aamrepro.study.studies import run_key, study_config

    return Path(runs_dir) / run_key(study_config(params_file, study, seed))
