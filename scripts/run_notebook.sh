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
base="$(dirname "$out")/.$(basename "$out" .ipynb)"
tmp="$base.$$.tmp.ipynb"
src="$base.$$.src.ipynb"
failed="${out%.ipynb}.failed.ipynb"
# A run killed by SIGKILL cannot clean up: remove the temporary notebooks of dead runs (D66).
for old in "$base".*.tmp.ipynb "$base".*.src.ipynb; do
    [ -e "$old" ] || continue
    pid="${old#"$base".}"; pid="${pid%%.*}"
    if [[ "$pid" =~ ^[0-9]+$ ]] && ! kill -0 "$pid" 2>/dev/null; then rm -f "$old"; fi
done
job=""
watch=""
cleanup() { rm -f "$tmp" "$src"; [ -z "$watch" ] || kill "$watch" 2>/dev/null || true; }
# Killed (or our parent, e.g. dvc, killed): stop papermill, whose kernel then exits with it
# (ipykernel watches its parent), remove the temporary notebooks, exit 128+signal.
on_signal() {
    trap - TERM INT HUP
    [ -z "$job" ] || kill -TERM "$job" 2>/dev/null || true
    [ -z "$job" ] || wait "$job" 2>/dev/null || true
    cleanup
    echo "run_notebook: $nb stopped by a signal; no output written" >&2
    exit "$1"
}
trap cleanup EXIT
trap 'on_signal 143' TERM
trap 'on_signal 130' INT
trap 'on_signal 129' HUP
rm -f "$failed"

export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}"
# Portable numerics and one BLAS/OpenMP thread (aamrepro.numerics, issue 18), exported before
# the kernel starts and loads numpy and torch; AAMREPRO_PORTABLE=0 opts out.
numerics_env="$("$py" -m aamrepro.numerics)"
eval "$numerics_env"
export MPLBACKEND="${MPLBACKEND:-Agg}"
# Notebooks run headless; keep tqdm bars from flooding the executed notebooks.
export TQDM_MININTERVAL="${TQDM_MININTERVAL:-10}"

# If the process that started us dies (a SIGKILLed `dvc repro`), we are re-parented: stop
# then, rather than run on as an orphan (D66).
parent=$PPID
self=$$
( while kill -0 "$self" 2>/dev/null; do
      now="$(ps -o ppid= -p "$self" 2>/dev/null | tr -d ' ')"
      if [ -n "$now" ] && [ "$now" != "$parent" ]; then kill -TERM "$self" 2>/dev/null; exit 0; fi
      sleep 1
  done ) &
watch=$!

start=$(date +%s)
"$py" -m jupytext --quiet --set-kernel python3 --to ipynb --output "$src" "$nb"
"$py" -m papermill "$src" "$tmp" -k python3 --cwd "$root" --no-progress-bar "$@" \
    2> >(grep -v -E "the file is not specified with any extension|warnings.warn\(f\"the file|Kernel is running over TCP|^Input Notebook|^Output Notebook|^Working directory|^Executing notebook with kernel" >&2) &
job=$!
rc=0
wait "$job" || rc=$?
job=""
if [ "$rc" -eq 0 ]; then
    # An executed notebook is a hashed DVC output: drop what differs between two runs of the
    # same inputs (issue 30, D101): jupytext's random cell ids (numbered instead), papermill's
    # and nbclient's timings, papermill's temporary paths (they carry this script's PID), the
    # timestamps of log lines, and the intermediate frames and timing part of progress
    # bars; consecutive stream outputs are merged, since
    # how a stream is split into outputs depends on timing.
    "$py" - "$tmp" <<'PY'
import json, re, sys

path = sys.argv[1]
with open(path, encoding="utf-8") as fh:
    nb = json.load(fh)
VOLATILE = ("start_time", "end_time", "duration", "input_path", "output_path")
for key in VOLATILE:
    nb.get("metadata", {}).get("papermill", {}).pop(key, None)
STAMP = re.compile(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}\t", re.M)
FRAME = re.compile(r"\|\s*(\d+)/(\d+) \[")
DONE = re.compile(r"\|\s*(\d+)/\1\s*$")  # a last frame, its timing part removed
TIMING = re.compile(r"\s*\[\d+:\d\d(:\d\d)?<[^\]]*\]")


def clean(text):
    lines = []
    for line in text.replace("\r\n", "\n").split("\n"):
        line = line.rstrip("\r").rsplit("\r", 1)[-1]  # what a terminal shows of the line
        m = FRAME.search(line)
        if m and m.group(1) != m.group(2):
            continue  # an intermediate progress frame: how many appear depends on timing
        lines.append(TIMING.sub("", STAMP.sub("", line)) if m else STAMP.sub("", line))
    return "\n".join(lines).strip("\n") + "\n" if any(lines) else ""


for i, cell in enumerate(nb.get("cells", [])):
    if "id" in cell:  # jupytext draws random cell ids: number them instead
        cell["id"] = f"cell-{i}"
    meta = cell.get("metadata", {})
    meta.pop("execution", None)
    for key in VOLATILE:
        meta.get("papermill", {}).pop(key, None)
    if "outputs" not in cell:
        continue
    outs = []
    for o in cell["outputs"]:
        if o.get("output_type") == "stream":
            text = clean("".join(o.get("text", "")))
            if not text:
                continue
            if outs and outs[-1].get("output_type") == "stream" \
                    and outs[-1].get("name") == o.get("name"):
                outs[-1]["text"] += text
                continue
            o = {**o, "text": text}
        outs.append(o)
    for o in outs:  # tqdm may print its last frame twice (on the last update and on close)
        if o.get("output_type") == "stream":
            kept = []
            for line in o["text"].split("\n"):
                if not (kept and line == kept[-1] and DONE.search(line)):
                    kept.append(line)
            o["text"] = "\n".join(kept)
    cell["outputs"] = outs
with open(path, "w", encoding="utf-8") as fh:
    json.dump(nb, fh, indent=1, ensure_ascii=False)
    fh.write("\n")
PY
    mv -f "$tmp" "$out"
    echo "run_notebook: $nb -> $out ($(( $(date +%s) - start )) s)"
else
    [ -f "$tmp" ] && mv -f "$tmp" "$failed"
    echo "run_notebook: $nb FAILED (exit $rc); partial notebook in $failed" >&2
    exit "$rc"
fi
