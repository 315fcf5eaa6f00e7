"""The reports of a params file (issue 31): the ``reports:`` block and the ``publish:`` list.

Every report of the package is the output of one dvc.yaml stage over the studies it names::

    reports:
      replication: {studies: [primary, literal], md: docs/replication_report.md,
                    metrics: docs/replication_metrics.json, figures: figures,
                    targets: [corridor]}
      learner: {studies: [primary, exit_continues, ...], md: docs/learner_report.md}
    publish: [primary, resolvable_progress]

A report's first study is its reference (:func:`aamrepro.presentation.report.build_study_report`).
Its stage is ``report`` for :data:`REPLICATION` (today's name and paths) and
``<name>_report`` otherwise (:func:`stage_name`); ``scripts/sync_dvc_deps.py`` writes the
report stages from this block (a ``foreach`` cannot give each report its own studies' deps,
docs/pipeline.md). ``publish:`` names the studies whose policies stage ``policies@<study>``
commits under ``policies/<study>/``; a report's make target reproduces its stage, the
``policies@`` of its published studies and its ``targets`` (:func:`dvc_targets`).
Standard library (and the params reader) only.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from aamrepro.config import ConfigError
from aamrepro.params import read_params

__all__ = ["Report", "REPLICATION", "REPORT_KEYS", "load_reports", "load_publish", "stage_name",
           "executed_notebook", "dvc_targets"]

#: The report whose stage keeps the name ``report`` and today's paths (the paper's replication).
REPLICATION = "replication"
#: The keys of one report entry (``studies`` and ``md`` required).
REPORT_KEYS: tuple[str, ...] = ("studies", "md", "title", "metrics", "figures", "targets")


@dataclass(frozen=True)
class Report:
    """One report: its studies (the first is the reference) and the paths it writes."""

    name: str
    studies: tuple[str, ...]
    md: Path
    metrics: Path
    figures: Path
    targets: tuple[str, ...] = ()
    #: The report's heading (default: "Replication report" for the replication, else
    #: "<Name> report").
    title: str = ""

    @property
    def json(self) -> Path:
        """The report's machine-readable twin, beside the Markdown file."""
        return self.md.with_suffix(".json")

    @property
    def details(self) -> Path:
        """The folder of its detail files (:func:`aamrepro.presentation.report.write_report`)."""
        return self.md.with_suffix("")


def _names(where: str, value: Any, known: Mapping[str, Any]) -> tuple[str, ...]:
    if not isinstance(value, (list, tuple)) or not value \
            or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{where} = {value!r} must be a non-empty list of study names")
    unknown = [v for v in value if v not in known]
    if unknown:
        raise ConfigError(f"{where}: {unknown} are not studies of the studies: block; allowed: "
                          f"{', '.join(known)}")
    if len(set(value)) != len(value):
        raise ConfigError(f"{where} = {list(value)} names a study twice; each once")
    return tuple(value)


def _report(name: str, body: Any, studies: Mapping[str, Any], where: str) -> Report:
    if not isinstance(body, Mapping):
        raise ConfigError(f"{where}.{name} must be a mapping with keys {list(REPORT_KEYS)}")
    unknown = sorted(set(body) - set(REPORT_KEYS))
    if unknown:
        raise ConfigError(f"{where}.{name}: unknown key(s) {unknown}; allowed: "
                          f"{list(REPORT_KEYS)}")
    md = body.get("md")
    if not isinstance(md, str) or not md.endswith(".md"):
        raise ConfigError(f"{where}.{name}.md = {md!r} must be the path of a .md file")
    title = body.get("title") or ("Replication report" if name == REPLICATION
                                  else f"{name.capitalize()} report")
    if not isinstance(title, str):
        raise ConfigError(f"{where}.{name}.title = {title!r} must be a string")
    targets = body.get("targets") or []
    if not isinstance(targets, list) or not all(isinstance(t, str) for t in targets):
        raise ConfigError(f"{where}.{name}.targets = {targets!r} must be a list of stage names")
    return Report(name=name, studies=_names(f"{where}.{name}.studies", body.get("studies"),
                                            studies),
                  md=Path(md), metrics=Path(body.get("metrics") or f"docs/{name}_metrics.json"),
                  figures=Path(body.get("figures") or f"figures/{name}_report"),
                  targets=tuple(targets), title=title)


def load_reports(params_file: str | Path) -> dict[str, Report]:
    """The reports of ``params_file``'s ``reports:`` block, in file order; ``{}`` if it has
    none. Errors (:class:`~aamrepro.config.ConfigError`) name the report and the field."""
    data = read_params(params_file)
    raw = data.get("reports")
    if raw is None:
        return {}
    where = f"{Path(params_file).name}: reports"
    if not isinstance(raw, Mapping) or not raw:
        raise ConfigError(f"{where} must be a non-empty mapping of report name -> "
                          f"{{{', '.join(REPORT_KEYS)}}}")
    studies = data.get("studies") or {}
    return {str(name): _report(str(name), body, studies, where) for name, body in raw.items()}


def load_publish(params_file: str | Path) -> tuple[str, ...]:
    """The studies of ``params_file``'s ``publish:`` list (``()`` if it has none)."""
    data = read_params(params_file)
    if data.get("publish") is None:
        return ()
    return _names(f"{Path(params_file).name}: publish", data["publish"],
                  data.get("studies") or {})


def stage_name(report: str) -> str:
    """The dvc.yaml stage of ``report``: ``report`` for :data:`REPLICATION`, else
    ``<report>_report``."""
    return "report" if report == REPLICATION else f"{report}_report"


def executed_notebook(report: str) -> Path:
    """The executed notebook 09 of ``report``'s stage: ``notebooks/executed/09_report.ipynb``
    (today's path) for the replication, ``.../09_<report>_report.ipynb`` otherwise."""
    return Path("notebooks/executed") / f"09_{stage_name(report)}.ipynb"


def dvc_targets(params_file: str | Path, report: str) -> list[str]:
    """The dvc.yaml targets ``make <report>`` reproduces: the report's ``targets``, the
    ``policies@<study>`` of its published studies, its stage."""
    reports = load_reports(params_file)
    if report not in reports:
        raise ConfigError(f"unknown report {report!r}; allowed: {', '.join(reports) or 'none'}")
    rep = reports[report]
    publish = [s for s in load_publish(params_file) if s in rep.studies]
    return [*rep.targets, *(f"policies@{s}" for s in publish), stage_name(report)]
