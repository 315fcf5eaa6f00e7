"""Rewrite the aamrepro module deps of every dvc.yaml stage from its notebook's imports.

    python scripts/sync_dvc_deps.py          # rewrite dvc.yaml in place
    python scripts/sync_dvc_deps.py --check  # exit 1 and list the differences instead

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
    path = ROOT / "dvc.yaml"
    new, changes = sync(path.read_text())
    if "--check" in sys.argv[1:]:
        for c in changes:
            print(c)
        return 1 if changes else 0
    path.write_text(new)
    for c in changes:
        print(c)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
