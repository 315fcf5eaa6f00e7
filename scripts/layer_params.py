"""Lay override files over a params.yaml, optionally keeping only some studies.

scripts/fast_profile.sh calls this in its scratch copy (``make reproduce-fast``,
``make learner-fast``, ``make atlas-fast``); it rewrites the params file in place:

    python scripts/layer_params.py params.yaml params-fast.yaml --studies primary resolvable

Each override file is deep-merged over the params in order (``aamrepro.params.merge_params``).
``--studies`` keeps only the named studies of the merged ``studies:`` block (and of each
report's list and of ``publish:``; a report left without studies is dropped), so that a few
studies can run beside the reference. ``primary`` is always kept: ``policies@primary``
publishes its policies and the reports compare every study with it. A name the merged params
do not define is an error that lists the names they do.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import yaml

# The checkout's own package, also where the interpreter has none installed (as
# scripts/sync_dvc_deps.py does); the fast profile runs this from its scratch copy.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from aamrepro.params import merge_params  # noqa: E402

#: The study every run keeps (dvc.yaml's `policies@primary` and the reports' reference).
REFERENCE = "primary"


def layer(base: dict[str, Any], overrides: list[dict[str, Any]],
          studies: list[str] | None = None) -> dict[str, Any]:
    """Return ``base`` with every override merged over it, studies filtered to ``studies``
    (and :data:`REFERENCE`)."""
    data = dict(base)
    for over in overrides:
        data = merge_params(data, over or {})
    if studies:
        known = list(data.get("studies") or {})
        unknown = [s for s in studies if s not in known]
        if unknown:
            raise ValueError(f"studies: {unknown} not defined; the merged params define {known}")
        keep = {*studies, REFERENCE}
        data["studies"] = {k: v for k, v in data["studies"].items() if k in keep}
        _keep_in_reports(data, keep)
    return data


def _keep_in_reports(data: dict[str, Any], keep: set[str]) -> None:
    """Drop from ``reports:`` and ``publish:`` the studies that are not kept (in place)."""
    if isinstance(data.get("reports"), dict):
        reports = {}
        for name, body in data["reports"].items():
            left = [s for s in (body or {}).get("studies") or [] if s in keep]
            if left:
                reports[name] = {**body, "studies": left}
        data["reports"] = reports
    if isinstance(data.get("publish"), list):
        data["publish"] = [s for s in data["publish"] if s in keep]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("params", type=Path, help="the params file, rewritten in place")
    ap.add_argument("overrides", type=Path, nargs="*", help="override files, laid over in order")
    ap.add_argument("--studies", nargs="*", default=None,
                    help="keep only these studies of the merged studies: block")
    args = ap.parse_args(argv)
    for f in [args.params, *args.overrides]:
        if not f.is_file():
            print(f"layer_params: no params file {f}", file=sys.stderr)
            return 2
    base = yaml.safe_load(args.params.read_text()) or {}
    try:
        data = layer(base, [yaml.safe_load(f.read_text()) for f in args.overrides], args.studies)
    except ValueError as exc:
        print(f"layer_params: {exc}", file=sys.stderr)
        return 2
    names = ", ".join(f.name for f in args.overrides)
    if args.studies:
        names += " (studies: " + ", ".join(data["studies"]) + ")"
    args.params.write_text(
        "# params.yaml with " + names + " laid over it\n"
        + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
