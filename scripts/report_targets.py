"""Print the dvc.yaml targets of one report of params.yaml's ``reports:`` block (issue 31).

    python scripts/report_targets.py learner     # policies@primary policies@... learner_report
    python scripts/report_targets.py learner --paths   # the files and folders it writes

The Makefile's report targets (``make reproduce``, ``learner``, ``atlas``, ``answer``) run
``dvc repro`` and ``dvc status --with-deps`` on these
(:func:`aamrepro.orchestration.reports.dvc_targets`): the report's ``targets``, the
``policies@<study>`` of its studies in ``publish:``, its stage.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

# The checkout's own package, also where the interpreter has none installed (as
# scripts/sync_dvc_deps.py does).
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aamrepro.config import ConfigError  # noqa: E402
from aamrepro.orchestration.reports import dvc_targets, load_reports  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("report", help="a report of the reports: block")
    ap.add_argument("--params", type=Path, default=Path("params.yaml"))
    ap.add_argument("--paths", action="store_true",
                    help="print the report's outputs (md, json, details, metrics) instead")
    args = ap.parse_args(argv)
    try:
        targets = dvc_targets(args.params, args.report)
        rep = load_reports(args.params)[args.report]
        paths = [rep.md, rep.json, rep.details, rep.metrics]
        print(" ".join(p.as_posix() for p in paths) if args.paths else " ".join(targets))
    except ConfigError as exc:
        print(f"report_targets: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
