"""Rewrite dvc.yaml's report stages from params.yaml's ``reports:`` block, and the aamrepro
module deps of every stage from its notebook's imports.

    python scripts/sync_dvc_deps.py          # rewrite dvc.yaml in place
    python scripts/sync_dvc_deps.py --check  # exit 1 and list the differences instead
    python scripts/sync_dvc_deps.py --params other.yaml   # the reports of another params file

The report stages (issue 31) sit between the two marker lines :data:`BEGIN` and :data:`END`:
one stage per report (:func:`aamrepro.orchestration.reports.stage_name`), running notebook 09
with ``-p report <name>``, with deps ``data/<study>`` for each of its studies (so every
per-study stage of those studies is upstream of it: the report's make target regenerates
their figures and tables too) and params ``reports.<name>`` and ``studies.<study>``; a
``foreach`` cannot give each report its own list of deps (docs/pipeline.md).

A stage's deps must cover every aamrepro module its notebook loads (transitively), so that
changing one re-runs the stage (tests/test_pipeline.py checks this): the subpackages
``aamrepro/sim`` and ``aamrepro/learn`` as directory deps when the stage loads any module of
theirs, the study and top-level modules one by one
(:func:`aamrepro.orchestration.dvcdeps.stage_module_deps`). Only the ``aamrepro/...`` entries of
each ``deps:`` list are rewritten; the list is written back as the other entries (notebooks,
scripts), then the modules and directories, then the ``data/`` and ``docs/`` entries.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from aamrepro.orchestration.dvcdeps import stage_module_deps  # noqa: E402
from aamrepro.orchestration.reports import (  # noqa: E402
    Report,
    executed_notebook,
    load_reports,
    stage_name,
)

#: The marker lines around the report stages in dvc.yaml.
BEGIN = ("  # --- report stages: written by scripts/sync_dvc_deps.py from params.yaml's reports: "
         "block ---")
END = "  # --- end of the report stages ---"
#: The config sections every report reads (each study's config, the claims' thresholds).
REPORT_PARAMS = ("analysis", "env", "train")


def report_stage(rep: Report, params: str = "params.yaml") -> list[str]:
    """The dvc.yaml lines of ``rep``'s stage (its module deps are filled in by :func:`sync`)."""
    outs = [rep.md.as_posix(), rep.json.as_posix(), rep.details.as_posix(),
            (rep.figures / "verdict_matrix.png").as_posix(),
            (rep.figures / "verdict_matrix.pdf").as_posix()]
    lines = [f"  {stage_name(rep.name)}:",
             f'    desc: "{rep.md.as_posix()} (+ .json): claims C1-C12 over the studies '
             f'{", ".join(rep.studies)} (reference {rep.studies[0]})"',
             "    cmd: >-",
             f"      bash scripts/run_notebook.sh notebooks/09_report.py "
             f"{executed_notebook(rep.name).as_posix()}",
             f'      -p params_file {params} -y "overrides: {{}}" -p report {rep.name}',
             "      -p deviations_file docs/deviations.md",
             "    deps:", "      - notebooks/09_report.py", "      - scripts/run_notebook.sh",
             *(f"      - data/{s}" for s in rep.studies), "      - docs/deviations.md",
             "    params:", *(f"      - {k}" for k in REPORT_PARAMS),
             f"      - reports.{rep.name}", *(f"      - studies.{s}" for s in rep.studies),
             "    outs:"]
    for o in outs:
        lines += [f"      - {o}:", "          cache: false"]
    lines.append(f"      - {executed_notebook(rep.name).as_posix()}")
    lines += ["    metrics:", f"      - {rep.metrics.as_posix()}:", "          cache: false"]
    return lines


def with_report_stages(text: str, params_path: Path) -> str:
    """``text`` with the lines between :data:`BEGIN` and :data:`END` replaced by one stage per
    report of ``params_path`` (unchanged if dvc.yaml has no markers)."""
    lines = text.split("\n")
    if BEGIN not in lines or END not in lines:
        return text
    i, j = lines.index(BEGIN), lines.index(END)
    body = [ln for rep in load_reports(params_path).values() for ln in report_stage(rep)]
    return "\n".join(lines[: i + 1] + body + lines[j:])


def sync(text: str) -> tuple[str, list[str]]:
    """The new dvc.yaml text and a list of human-readable changes."""
    lines = text.split("\n")
    out: list[str] = []
    changes: list[str] = []
    stage = None
    i = 0
    while i < len(lines):
        line = lines[i]
        m = re.match(r"^  ([\w-]+):\s*$", line)
        if m:
            stage = m.group(1)
        dm = re.match(r"^( {4}| {6})deps:$", line)  # a plain stage, or foreach's `do:`
        if dm and stage is not None:
            item = dm.group(1) + "  - "
            j = i + 1
            items: list[str] = []
            while j < len(lines) and lines[j].startswith(item):
                items.append(lines[j][len(item):].strip())
                j += 1
            notebooks = [d for d in items if d.startswith("notebooks/")]
            modules = stage_module_deps(stage, notebooks, ROOT)
            old = [d for d in items if d.startswith("aamrepro/")]
            if old != modules:
                added = sorted(set(modules) - set(old))
                removed = sorted(set(old) - set(modules))
                changes.append(f"{stage}: +{added} -{removed}")
            head = [d for d in items if not d.startswith(("aamrepro/", "data/", "docs/"))]
            tail = [d for d in items if d.startswith(("data/", "docs/"))]
            out.append(line)
            out += [f"{item}{d}" for d in head + modules + tail]
            i = j
            continue
        out.append(line)
        i += 1
    return "\n".join(out), changes


def main() -> int:
    args = sys.argv[1:]
    params = Path(args[args.index("--params") + 1]) if "--params" in args else ROOT / "params.yaml"
    path = ROOT / "dvc.yaml"
    old = path.read_text()
    new, _ = sync(with_report_stages(old, params))
    _, changes = sync(old)  # the module deps that change in the stages dvc.yaml has now
    if _report_part(old) != _report_part(new):
        changes.insert(0, f"report stages rewritten from {params.name}'s reports: block")
    if "--check" in args:
        for c in changes:
            print(c)
        return 1 if new != old else 0
    path.write_text(new)
    for c in changes:
        print(c)
    return 0


def _report_part(text: str) -> str:
    """The lines between the markers (empty without them)."""
    lines = text.split("\n")
    if BEGIN not in lines or END not in lines:
        return ""
    return "\n".join(lines[lines.index(BEGIN):lines.index(END)])


if __name__ == "__main__":
    raise SystemExit(main())
