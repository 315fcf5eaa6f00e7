"""Write the README's answer block from the replication report's JSON (issue 31 item 4).

    python scripts/readme_answer.py                  # rewrite the block in README.md
    python scripts/readme_answer.py --check          # exit 1 if README.md's block is stale

The block lies between ``aamrepro.presentation.answer.README_BEGIN`` and ``README_END``;
its text is :func:`aamrepro.presentation.report.readme_block` of the report's JSON (the
answer per world, the header's sentences, the claims table), so every number and comparison
word in it comes from the report's data. ``make reproduce`` runs it after ``dvc repro``;
``tests/test_readme_answer.py`` checks the committed pair.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from aamrepro.files import atomic_write_text
from aamrepro.presentation.answer import README_BEGIN, README_END
from aamrepro.presentation.report import readme_block


def rewritten(readme: str, report: dict, source: str) -> str:
    """``readme`` with its answer block replaced; SystemExit naming the markers if it has
    none, or has them out of order."""
    i, j = readme.find(README_BEGIN), readme.find(README_END)
    if i < 0 or j < i:
        raise SystemExit(f"readme_answer: the README has no block between {README_BEGIN!r} "
                         f"and {README_END!r} (both on their own lines, in that order)")
    return readme[:i] + readme_block(report, source) + readme[j + len(README_END):]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--readme", type=Path, default=Path("README.md"))
    ap.add_argument("--report", default="docs/replication_report.json",
                    help="the report's JSON, relative to the README's folder")
    ap.add_argument("--check", action="store_true", help="exit 1 if the block is stale")
    args = ap.parse_args(argv)
    path = args.readme.parent / args.report
    if not path.is_file():
        raise SystemExit(f"readme_answer: no report JSON at {path} (run `dvc repro report`)")
    old = args.readme.read_text()
    new = rewritten(old, json.loads(path.read_text()), args.report)
    if args.check:
        if new != old:
            print(f"readme_answer: {args.readme}'s answer block is not {path}'s; run "
                  "python scripts/readme_answer.py", file=sys.stderr)
            return 1
        return 0
    if new != old:
        atomic_write_text(args.readme, new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
