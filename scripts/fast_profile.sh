#!/usr/bin/env bash
# The fast profile of the DVC pipeline: every stage of dvc.yaml, at small size, in a scratch
# copy of this repository, so the workspace and its paper-scale outputs stay untouched. The
# same script runs the sensitivity atlas (`make atlas`: params-atlas.yaml's studies laid over
# params.yaml at paper scale).
#
#   bash scripts/fast_profile.sh [DEST]        # or: make reproduce-fast
#   FAST_PARAMS="params-atlas.yaml" FAST_RUNS=data/runs bash scripts/fast_profile.sh runs/atlas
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
#   FAST_PARAMS   the overrides file(s), space-separated, laid over params.yaml in order
#                 (default: params-fast.yaml of this repository).
#   FAST_STUDIES  space-separated study names: keep only these (and `primary`, always) of the
#                 merged `studies:` block (scripts/layer_params.py; e.g. "resolvable" runs one
#                 learner study at paper scale beside the reference; `make learner STUDIES=...`).
#   FAST_RUNS     a run store (data/runs of a finished pipeline) copied into the scratch copy
#                 before `dvc repro`: its finished runs are keyed by config and seed, so the
#                 train stage skips them (model §18) and only new studies' runs are trained.
#   PYTHON        the interpreter (default: .venv/bin/python of this repository, else python).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dest="${1:-$root/runs/fast}"
case "$dest" in /*) ;; *) dest="$PWD/$dest" ;; esac
overrides=()
for f in ${FAST_PARAMS:-$root/params-fast.yaml}; do
    case "$f" in /*) ;; *) f="$PWD/$f" ;; esac
    [ -f "$f" ] || { echo "fast_profile: no overrides file $f" >&2; exit 2; }
    overrides+=("$f")
done
runs_src=""
if [ -n "${FAST_RUNS:-}" ]; then
    runs_src="$FAST_RUNS"
    case "$runs_src" in /*) ;; *) runs_src="$PWD/$runs_src" ;; esac
    [ -d "$runs_src" ] || { echo "fast_profile: FAST_RUNS $runs_src is not a folder" >&2; exit 2; }
fi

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

studies=()
for s in ${FAST_STUDIES:-}; do studies+=("$s"); done
"$PYTHON" "$root/scripts/layer_params.py" params.yaml "${overrides[@]}" \
    ${studies[@]+--studies "${studies[@]}"}
if [ -n "$runs_src" ]; then
    mkdir -p data
    cp -r "$runs_src" data/runs
    echo "fast_profile: finished runs copied from $runs_src"
fi

start=$(date +%s)
dvc repro
elapsed=$(( $(date +%s) - start ))
echo "fast_profile: dvc repro took ${elapsed} s"
dvc metrics show || true

mkdir -p "$dest"
for p in data figures notebooks/executed docs/replication_report.md docs/replication_report \
         docs/replication_report.json \
         dvc.lock params.yaml; do
    if [ -e "$p" ]; then
        mkdir -p "$dest/$(dirname "$p")"
        rm -rf "${dest:?}/$p"
        cp -r "$p" "$dest/$p"
    fi
done
echo "$elapsed" > "$dest/fast_profile_seconds.txt"
echo "fast_profile: outputs copied to $dest (dvc repro: ${elapsed} s)"
