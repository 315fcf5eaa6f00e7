#!/usr/bin/env bash
# The fast profile of the DVC pipeline: the stages of one or more reports of dvc.yaml, at small
# size, in a scratch copy of this repository, so the workspace, its paper-scale outputs and
# its committed dvc.lock stay untouched (the fast numbers must never reach them).
#
#   bash scripts/fast_profile.sh [DEST]        # or: make reproduce-fast
#   FAST_REPORTS="learner" bash scripts/fast_profile.sh runs/learner-fast   # make learner-fast
#
# 1. copies the repository's files (tracked and untracked-but-not-ignored: your uncommitted
#    edits are included; .venv, data/, figures/ and the DVC cache are not) to a scratch folder;
# 2. lays params-fast.yaml over params.yaml there (a deep merge), rewrites the report stages
#    of dvc.yaml from the merged `reports:` block (scripts/sync_dvc_deps.py) and removes the
#    copied dvc.lock (the scratch lock holds the stages this run ran, and only those);
# 3. trains every run of the reports' studies in one sweep (python -m aamrepro sweep
#    --report ...), runs `dvc repro` on the reports' targets (scripts/report_targets.py),
#    orders dvc.lock's entries as dvc.yaml defines them (scripts/prune_dvc_lock.py --sort),
#    checks `dvc status --with-deps` on them (exit 1 if not clean) and prints
#    `dvc metrics show`;
# 4. copies the outputs (data/, figures/, policies/, notebooks/executed/, the reports,
#    dvc.yaml, dvc.lock, params.yaml) to DEST (default: runs/fast) and removes the scratch
#    folder.
#
# Environment:
#   FAST_WORKDIR  run in this folder instead of a temporary one, and keep it (it must be empty
#                 or absent). tests/test_pipeline.py uses this to inspect every declared output.
#   FAST_PARAMS   the overrides file(s), space-separated, laid over params.yaml in order
#                 (default: params-fast.yaml of this repository).
#   FAST_REPORTS  space-separated reports of the merged `reports:` block (default:
#                 replication); their targets are reproduced and checked.
#   FAST_TARGET   space-separated dvc.yaml targets reproduced instead of the reports' targets
#                 (the sweep still covers FAST_REPORTS' studies).
#   FAST_STUDIES  space-separated study names: keep only these (and `primary`, always) of the
#                 merged `studies:` block and of the reports (scripts/layer_params.py).
#   FAST_RUNS     a run store (data/runs of a finished pipeline) copied into the scratch copy
#                 first: its finished runs are keyed by config and seed, so only new runs train.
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

# the report stages follow the merged reports: block (a no-op when it is params.yaml's)
"$PYTHON" scripts/sync_dvc_deps.py >/dev/null
# the scratch lock describes this run only: no paper-scale entry of a stage it does not run
rm -f dvc.lock

reports=()
for r in ${FAST_REPORTS:-replication}; do reports+=("--report" "$r"); done
targets=()
if [ -n "${FAST_TARGET:-}" ]; then
    for t in $FAST_TARGET; do targets+=("$t"); done
else
    for r in ${FAST_REPORTS:-replication}; do
        for t in $("$PYTHON" scripts/report_targets.py "$r"); do
            case " ${targets[*]-} " in *" $t "*) ;; *) targets+=("$t") ;; esac
        done
    done
fi
echo "fast_profile: targets ${targets[*]}"

start=$(date +%s)
"$PYTHON" -m aamrepro sweep --params params.yaml "${reports[@]}" --no-progress
dvc repro "${targets[@]}"
# DVC appends a stage's lock entry in the order the stages ran, which `dvc repro <targets>`
# varies from run to run: the entries in dvc.yaml's order make the lock reproducible
"$PYTHON" scripts/prune_dvc_lock.py --sort >/dev/null
elapsed=$(( $(date +%s) - start ))
echo "fast_profile: sweep and dvc repro took ${elapsed} s"
dvc status --with-deps "${targets[@]}"
dvc status -q --with-deps "${targets[@]}" \
    || { echo "fast_profile: dvc status --with-deps ${targets[*]} is not clean" >&2; exit 1; }
dvc metrics show || true

mkdir -p "$dest"
outputs=(data figures policies notebooks/executed dvc.yaml dvc.lock params.yaml)
for r in ${FAST_REPORTS:-replication}; do
    for p in $("$PYTHON" scripts/report_targets.py "$r" --paths); do outputs+=("$p"); done
done
for p in "${outputs[@]}"; do
    if [ -e "$p" ]; then
        mkdir -p "$dest/$(dirname "$p")"
        rm -rf "${dest:?}/$p"
        cp -r "$p" "$dest/$p"
    fi
done
echo "$elapsed" > "$dest/fast_profile_seconds.txt"
echo "fast_profile: outputs copied to $dest (dvc repro: ${elapsed} s)"
