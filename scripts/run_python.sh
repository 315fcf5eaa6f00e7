#!/usr/bin/env bash
# Run a pipeline script with the interpreter the notebook stages use (scripts/run_notebook.sh):
# $PYTHON, else the project venv of this checkout, else python on PATH; the repository first
# on PYTHONPATH, so the script imports this checkout's aamrepro.
#
#   bash scripts/run_python.sh scripts/publish_policies.py --study primary ...
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
py="${PYTHON:-}"
if [ -z "$py" ]; then
    if [ -x "$root/.venv/bin/python" ]; then py="$root/.venv/bin/python"; else py=python; fi
fi
export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}"
exec "$py" "$@"
