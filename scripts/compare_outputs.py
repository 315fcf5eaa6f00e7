"""Compare two output trees of the pipeline (e.g. two `scripts/fast_profile.sh DEST` folders).

    python scripts/compare_outputs.py BEFORE AFTER [--ignore KEY ...]

Every file of BEFORE is compared with AFTER byte for byte. A JSON file that differs is compared
again as data with the fields named by ``--ignore`` removed at any depth (timestamps,
durations, absolute paths: things that differ between two runs of the same code); the script
prints each differing file and, for JSON, each differing field. Executed notebooks
(``*.ipynb``) and figures (``*.png``, ``*.pdf``) are listed apart: they embed run times and
renderer metadata. Exit status 1 when a table, policy, report or metric differs.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path
from typing import Any

#: Files that record how a run went rather than what it computed.
LOOSE_SUFFIXES = (".ipynb", ".png", ".pdf")


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _strip(value: Any, ignore: set[str]) -> Any:
    if isinstance(value, dict):
        return {k: _strip(v, ignore) for k, v in value.items() if k not in ignore}
    if isinstance(value, list):
        return [_strip(v, ignore) for v in value]
    return value


def _json_diff(a: Any, b: Any, where: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            if k not in a or k not in b:
                out.append(f"{where}.{k}: only in {'after' if k not in a else 'before'}")
            else:
                out += _json_diff(a[k], b[k], f"{where}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _json_diff(x, y, f"{where}[{i}]")]
    return [] if a == b else [f"{where}: {a!r} != {b!r}"[:300]]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    ap.add_argument("--ignore", nargs="*", default=[], help="JSON keys to drop before comparing")
    args = ap.parse_args(argv)
    ignore = set(args.ignore)
    strict_bad, loose_bad, same, ignored_only = [], [], 0, []
    for f in sorted(p for p in args.before.rglob("*") if p.is_file()):
        rel = f.relative_to(args.before)
        g = args.after / rel
        if not g.is_file():
            (loose_bad if f.suffix in LOOSE_SUFFIXES else strict_bad).append(f"{rel}: missing")
            continue
        if _digest(f) == _digest(g):
            same += 1
            continue
        if f.suffix == ".json":
            diff = _json_diff(_strip(json.loads(f.read_text()), ignore),
                              _strip(json.loads(g.read_text()), ignore))
            if not diff:
                ignored_only.append(str(rel))
                continue
            strict_bad.append(f"{rel}: " + "; ".join(diff[:6]))
        elif f.suffix in LOOSE_SUFFIXES:
            loose_bad.append(str(rel))
        else:
            strict_bad.append(f"{rel}: bytes differ")
    extra = sorted(str(p.relative_to(args.after)) for p in args.after.rglob("*")
                   if p.is_file() and not (args.before / p.relative_to(args.after)).exists())
    print(f"identical files: {same}")
    for title, rows in ((f"JSON equal once {sorted(ignore)} are ignored", ignored_only),
                        ("notebooks/figures that differ (run times, renderer metadata)",
                         loose_bad),
                        ("only in after", extra),
                        ("DIFFERENT tables/policies/report/metrics", strict_bad)):
        print(f"{title}: {len(rows)}")
        for r in rows:
            print(f"  {r}")
    return 1 if strict_bad else 0


if __name__ == "__main__":
    sys.exit(main())
