"""Sweep the MVP resolver's lookahead and zone margin on training traffic (issue 29, D95).

    python scripts/tune_mvp.py [--episodes 8] [--out docs/mvp_tuning]

Writes ``<out>.csv`` (one row per setting) and ``<out>.json`` (the rows and the choice), and
prints both. Deterministic: the episodes come from the training master seed + a fixed offset
(``aamrepro.evaluation.tuning``), never from the test grid.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from aamrepro.evaluation.tuning import SWEEP_SEED_OFFSET, choose, sweep_mvp

LOOKAHEADS = (5.0, 10.0, 20.0, 30.0, 45.0)
MARGINS = (1.0, 1.05, 1.2, 1.5)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=24)
    ap.add_argument("--out", default="docs/mvp_tuning")
    args = ap.parse_args()
    rows = sweep_mvp(LOOKAHEADS, MARGINS, episodes=args.episodes)
    best = choose(rows)
    df = pd.DataFrame(rows)
    print(df.to_string(index=False))
    print("chosen:", best)
    out = Path(args.out)
    df.to_csv(out.with_suffix(".csv"), index=False, float_format="%.6g")
    out.with_suffix(".json").write_text(json.dumps(
        {"episodes": args.episodes, "seed_offset": SWEEP_SEED_OFFSET, "lookaheads_s": LOOKAHEADS,
         "margins": MARGINS, "rows": rows, "chosen": best}, indent=1) + "\n")


if __name__ == "__main__":
    main()
