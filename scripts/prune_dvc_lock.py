"""Remove the dvc.lock entries of stages that dvc.yaml no longer defines.

    python scripts/prune_dvc_lock.py          # rewrite dvc.lock in place
    python scripts/prune_dvc_lock.py --check  # exit 1 and list the stale entries instead

`dvc repro` records every stage it runs in dvc.lock but never drops the entry of a stage that
was renamed or removed from dvc.yaml (the `*_no_landing` stages and the pre-study names of
2026-12-15 lingered until 2026-12-24). A `foreach` stage's entries are `<name>@<study>` for
the studies of params.yaml (`policies@<study>`: those of its `publish:` list); after issue 31
it removes the entries `train` and `policies` (now `train@<study>`, `policies@<study>`). Only
whole stale entries are deleted (with ruamel.yaml, as DVC writes the file), so `dvc status`
reads the rest unchanged.
"""

from __future__ import annotations

import io
import sys
from pathlib import Path

import yaml
from ruamel.yaml import YAML

ROOT = Path(__file__).resolve().parents[1]


def stage_names(dvc_yaml: Path, params_yaml: Path) -> set[str]:
    """The stage names dvc.yaml defines, `foreach` stages expanded over the params block they
    name (``${studies}``: the studies, ``${publish}``: the published studies)."""
    spec = yaml.safe_load(dvc_yaml.read_text())
    params = yaml.safe_load(params_yaml.read_text()) or {}
    names = set()
    for name, body in spec["stages"].items():
        if "foreach" in body:
            block = str(body["foreach"]).removeprefix("${").removesuffix("}")
            names |= {f"{name}@{s}" for s in params.get(block) or {}}
        else:
            names.add(name)
    return names


def stale_entries(lock_text: str, names: set[str]) -> list[str]:
    return [k for k in (yaml.safe_load(lock_text) or {}).get("stages", {}) if k not in names]


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    lock_path = ROOT / "dvc.lock"
    text = lock_path.read_text()
    stale = stale_entries(text, stage_names(ROOT / "dvc.yaml", ROOT / "params.yaml"))
    if "--check" in args:
        for k in stale:
            print(f"dvc.lock: stage {k!r} is not defined in dvc.yaml")
        return 1 if stale else 0
    y = YAML()
    lock = y.load(text)
    for k in stale:
        del lock["stages"][k]
    buf = io.StringIO()
    y.dump(lock, buf)
    lock_path.write_text(buf.getvalue())
    names = f": {', '.join(stale)}" if stale else ""
    print(f"dvc.lock: removed {len(stale)} stale entries{names}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
