"""Remove the dvc.lock entries of stages that dvc.yaml no longer defines.

    python scripts/prune_dvc_lock.py          # rewrite dvc.lock in place
    python scripts/prune_dvc_lock.py --check  # exit 1 and list the stale entries instead
    python scripts/prune_dvc_lock.py --sort   # also order the entries as dvc.yaml defines them

`dvc repro` records every stage it runs in dvc.lock but never drops the entry of a stage that
was renamed or removed from dvc.yaml (the `*_no_landing` stages and the pre-study names of
2026-12-15 lingered until 2026-12-24). A `foreach` stage's entries are `<name>@<study>` for
the studies of params.yaml (`policies@<study>`: those of its `publish:` list); after issue 31
it removes the entries `train` and `policies` (now `train@<study>`, `policies@<study>`). Only
whole stale entries are deleted (with ruamel.yaml, as DVC writes the file), so `dvc status`
reads the rest unchanged.

`--sort` writes the entries in the order dvc.yaml defines the stages (a `foreach` stage's in
its params block's order), with DVC's own YAML writer: DVC appends a stage's entry in the
order the stages ran, and `dvc repro <targets>` runs them in an order that changes from one
run to the next, so two locks made from scratch held the same entries in other orders. DVC
keeps the order of the entries a lock already holds, so a sorted lock stays sorted (the
Makefile's report targets and scripts/fast_profile.sh sort after `dvc repro`).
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


def stage_order(dvc_yaml: Path, params_yaml: Path) -> list[str]:
    """The stage names of :func:`stage_names`, in the order dvc.yaml defines them."""
    spec = yaml.safe_load(dvc_yaml.read_text())
    params = yaml.safe_load(params_yaml.read_text()) or {}
    out: list[str] = []
    for name, body in spec["stages"].items():
        if "foreach" in body:
            block = str(body["foreach"]).removeprefix("${").removesuffix("}")
            out += [f"{name}@{s}" for s in params.get(block) or {}]
        else:
            out.append(name)
    return out


def sort_lock(lock_path: Path, order: list[str]) -> None:
    """Rewrite ``lock_path`` with its (known) entries in ``order``, through DVC's YAML writer
    (what `dvc repro` writes the file with); stale entries are dropped."""
    from dvc.utils.serialize import modify_yaml
    from ruamel.yaml.comments import CommentedMap

    with modify_yaml(lock_path) as data:
        stages = data.get("stages") or {}
        ordered = CommentedMap()
        for name in order:
            if name in stages:
                ordered[name] = stages[name]
        data["stages"] = ordered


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
    if "--sort" in args:
        sort_lock(lock_path, stage_order(ROOT / "dvc.yaml", ROOT / "params.yaml"))
        print("dvc.lock: entries in dvc.yaml's order")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
