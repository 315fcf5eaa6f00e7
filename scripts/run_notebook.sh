#!/usr/bin/env bash
# Run one pipeline notebook: jupytext .py (percent format) -> .ipynb -> papermill, atomically.
#
#   scripts/run_notebook.sh notebooks/04_pareto.py notebooks/executed/04_pareto.ipynb \
#       -p params_file params.yaml -p data_dir data ...
#
# Everything after the two paths goes to papermill (-p NAME VALUE, -y YAML, ...). The kernel is
# python3 of the current environment, its working directory the repository root, and the
# repository is first on PYTHONPATH, so the notebook imports this checkout's aamrepro.
# The executed notebook appears at OUTPUT only when every cell succeeded; a failed run is kept
# as OUTPUT with the suffix .failed.ipynb for inspection and the script exits non-zero.
set -euo pipefail

if [ "$#" -lt 2 ]; then
    echo "usage: $0 NOTEBOOK.py OUTPUT.ipynb [papermill arguments...]" >&2
    exit 2
fi
nb="$1"
out="$2"
shift 2
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# The interpreter: $PYTHON, else the project venv of this checkout, else python on PATH.
py="${PYTHON:-}"
if [ -z "$py" ]; then
    if [ -x "$root/.venv/bin/python" ]; then py="$root/.venv/bin/python"; else py=python; fi
fi
[ -f "$nb" ] || { echo "run_notebook: no notebook $nb" >&2; exit 2; }

mkdir -p "$(dirname "$out")"
tmp="$(dirname "$out")/.$(basename "$out" .ipynb).$$.tmp.ipynb"
failed="${out%.ipynb}.failed.ipynb"
trap 'rm -f "$tmp"' EXIT
rm -f "$failed"

export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}"
# Portable numerics and one BLAS/OpenMP thread (aamrepro.numerics, issue 18), exported before
# the kernel starts and loads numpy and torch; AAMREPRO_PORTABLE=0 opts out.
numerics_env="$("$py" -m aamrepro.numerics)"
eval "$numerics_env"
export MPLBACKEND="${MPLBACKEND:-Agg}"
# Notebooks run headless; keep tqdm bars from flooding the executed notebooks.
export TQDM_MININTERVAL="${TQDM_MININTERVAL:-10}"

start=$(date +%s)
if "$py" -m jupytext --quiet --set-kernel python3 --to ipynb --output - "$nb" \
    | "$py" -m papermill - "$tmp" -k python3 --cwd "$root" --no-progress-bar "$@" \
        2> >(grep -v -E "the file is not specified with any extension|warnings.warn\(f\"the file|Kernel is running over TCP|^Input Notebook|^Output Notebook|^Working directory|^Executing notebook with kernel" >&2); then
    mv -f "$tmp" "$out"
    echo "run_notebook: $nb -> $out ($(( $(date +%s) - start )) s)"
else
    rc=$?
    [ -f "$tmp" ] && mv -f "$tmp" "$failed"
    echo "run_notebook: $nb FAILED (exit $rc); partial notebook in $failed" >&2
    exit "$rc"
fi
