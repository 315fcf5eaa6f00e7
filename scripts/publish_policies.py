"""Copy a study's trained policy files out of the run store into a folder that git tracks.

    python scripts/publish_policies.py --params params.yaml --study primary --dest policies/primary

The run store (``data/runs/<key>/``, the train stage's output) lives in the DVC cache; this
copies each seed's sealed ``policy_uav.pt`` / ``policy_evtol.pt`` byte for byte to
``<dest>/seed<seed>/`` (checked against its seal first), plus ``runs.json`` (seed -> run key),
so that a clone can load a trained policy without training (make demo, docs/demo.md). The
DVC stage ``policies`` runs it; its output is declared ``cache: false`` (committed with git).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from aamrepro.files import atomic_write_bytes, atomic_write_text, read_sealed
from aamrepro.orchestration.layout import POLICY_FILES, policy_files
from aamrepro.orchestration.studies import load_studies, study_runs


def publish(params: Path, study: str, dest: Path, runs: Path) -> list[Path]:
    """The files written under ``dest`` (previous contents replaced)."""
    studies = load_studies(params)
    if study not in studies:
        raise SystemExit(f"publish_policies: --study {study!r} is not a study of {params} "
                         f"(its studies: {', '.join(sorted(studies))})")
    specs = study_runs(params, {study: studies[study]})
    out: list[Path] = []
    data: dict[Path, bytes] = {}
    for spec in specs:  # read (and check) everything before replacing anything
        for src, name in zip(policy_files(runs / spec.key), POLICY_FILES, strict=True):
            if not src.is_file():
                raise SystemExit(f"publish_policies: {src} does not exist (train stage first)")
            _, sealed = read_sealed(src)
            if not sealed:
                raise SystemExit(f"publish_policies: {src} carries no integrity seal")
            data[dest / f"seed{spec.seed}" / name] = src.read_bytes()
    if dest.exists():
        shutil.rmtree(dest)
    for path, body in data.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        out.append(atomic_write_bytes(path, body))
    index = {str(s.seed): s.key for s in specs}
    out.append(atomic_write_text(dest / "runs.json", json.dumps(
        {"study": study, "params": str(params), "runs": index}, indent=1) + "\n"))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--params", type=Path, default=Path("params.yaml"))
    ap.add_argument("--study", default="primary")
    ap.add_argument("--dest", type=Path, default=Path("policies/primary"))
    ap.add_argument("--runs", type=Path, default=Path("data/runs"),
                    help="the run store (default: data/runs)")
    a = ap.parse_args(argv)
    for p in publish(a.params, a.study, a.dest, a.runs):
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
