#!/usr/bin/env bash
# The fast profile of the DVC pipeline: every stage of dvc.yaml, at small size, in a scratch
# copy of this repository, so the workspace and its paper-scale outputs stay untouched.
#
#   bash scripts/fast_profile.sh [DEST]        # or: make reproduce-fast
#
# 1. copies the repository's files (tracked and untracked-but-not-ignored: your uncommitted
#    edits are included; .venv, data/, figures/ and the DVC cache are not) to a scratch folder;
# 2. lays params-fast.yaml over params.yaml there (a deep merge);
# 3. runs `dvc repro` (all stages) and prints `dvc metrics show`;
# 4. copies the outputs (data/, figures/, notebooks/executed/, the report, dvc.lock,
#    params.yaml) to DEST (default: runs/fast) and removes the scratch folder.
#
# Environment:
#   FAST_WORKDIR  run in this folder instead of a temporary one, and keep it (it must be empty
#                 or absent). tests/test_pipeline.py uses this to inspect every declared output.
#   FAST_PARAMS   the overrides file (default: params-fast.yaml of this repository).
#   PYTHON        the interpreter (default: .venv/bin/python of this repository, else python).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dest="${1:-$root/runs/fast}"
case "$dest" in /*) ;; *) dest="$PWD/$dest" ;; esac
overrides="${FAST_PARAMS:-$root/params-fast.yaml}"
case "$overrides" in /*) ;; *) overrides="$PWD/$overrides" ;; esac
[ -f "$overrides" ] || { echo "fast_profile: no overrides file $overrides" >&2; exit 2; }

# The project venv comes first on PATH, so dvc, python, jupytext and papermill are its own.
if [ -d "$root/.venv/bin" ]; then
    export PATH="$root/.venv/bin:$PATH"
fi
export PYTHON="${PYTHON:-$(command -v python)}"
command -v dvc >/dev/null || { echo "fast_profile: dvc not found (run: make venv)" >&2; exit 2; }

if [ -n "${FAST_WORKDIR:-}" ]; then
    work="$FAST_WORKDIR"
    mkdir -p "$work"
    if [ -n "$(ls -A "$work")" ]; then
        echo "fast_profile: FAST_WORKDIR $work is not empty" >&2
        exit 2
    fi
    keep=1
else
    work="$(mktemp -d "${TMPDIR:-/tmp}/aamrepro-fast.XXXXXX")"
    keep=0
fi
cleanup() { if [ "$keep" -eq 0 ]; then rm -rf "$work"; fi; }
trap cleanup EXIT

echo "fast_profile: scratch copy in $work"
# Tracked + untracked files that git does not ignore; deleted-but-tracked files are skipped.
(cd "$root" && git ls-files -z --cached --others --exclude-standard) \
    | (cd "$root" && while IFS= read -r -d '' f; do [ -f "$f" ] && printf '%s\0' "$f"; done) \
    | (cd "$root" && tar --null -T - -cf -) \
    | (cd "$work" && tar -xf -)

cd "$work"
git init -q
[ -d .dvc ] || dvc init -q
dvc config core.analytics false

"$PYTHON" - "$overrides" <<'PY'
import sys
from pathlib import Path

import yaml

from aamrepro.config import merge_params as merge

base = yaml.safe_load(Path("params.yaml").read_text()) or {}
extra = yaml.safe_load(Path(sys.argv[1]).read_text()) or {}
Path("params.yaml").write_text(
    "# params.yaml with the fast profile (" + Path(sys.argv[1]).name + ") laid over it\n"
    + yaml.safe_dump(merge(base, extra), sort_keys=False, default_flow_style=None, width=100))
PY

start=$(date +%s)
dvc repro
elapsed=$(( $(date +%s) - start ))
echo "fast_profile: dvc repro took ${elapsed} s"
dvc metrics show || true

mkdir -p "$dest"
for p in data figures notebooks/executed docs/replication_report.md docs/replication_report.json \
         dvc.lock params.yaml; do
    if [ -e "$p" ]; then
        mkdir -p "$dest/$(dirname "$p")"
        rm -rf "${dest:?}/$p"
        cp -r "$p" "$dest/$p"
    fi
done
echo "$elapsed" > "$dest/fast_profile_seconds.txt"
echo "fast_profile: outputs copied to $dest (dvc repro: ${elapsed} s)"
