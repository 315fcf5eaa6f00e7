"""Command-line interface: ``python -m aamrepro COMMAND ...`` (or the ``aamrepro`` script).

Each command registers itself with one small function ``add_<name>_command(subparsers)`` that
adds its sub-parser and sets ``func`` (the handler, ``args -> exit code``); :data:`COMMANDS`
lists them. To add a command (``evaluate``, ``report``, ...), write such a function and append
it to :data:`COMMANDS`. :func:`load_params` is the shared way to read a ``params.yaml``.

Errors in the input (unknown config keys, values out of range, missing files or directories)
are printed as one ``error: ...`` line naming the field or path, with exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from aamrepro.config import Config, ConfigError

__all__ = ["main", "build_parser", "load_params", "COMMANDS", "add_train_command",
           "InputError"]

#: Top-level keys of a params file that are not config sections and are ignored here
#: (``pipeline:`` holds notebook-only values of the DVC pipeline, see params.yaml).
NON_CONFIG_KEYS = ("pipeline",)


class InputError(ValueError):
    """A bad command-line input (path, option value) that is not a config field."""


def load_params(path: str | Path | None, section: str | None = None) -> Config:
    """The :class:`Config` of a params file (YAML); ``None`` gives the package defaults.

    The file holds the config sections (``env``, ``dqn``, ``train``, ``evaluate``,
    ``analysis``) at top level or under the top-level key ``section``; a top-level
    ``pipeline:`` key is ignored. Unknown keys and out-of-range values raise
    :class:`~aamrepro.config.ConfigError` naming the field.
    """
    if path is None:
        if section is not None:
            raise InputError("--section needs --params")
        return Config()
    import yaml

    p = Path(path)
    if not p.is_file():
        raise InputError(f"params file {p} does not exist")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as err:
        raise ConfigError(f"params file {p} is not valid YAML: {err}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"params file {p} must hold a mapping of config sections")
    if section is not None:
        if section not in data:
            raise ConfigError(f"params file {p} has no top-level section {section!r}; "
                              f"it has {sorted(data)}")
        data = data[section]
        if not isinstance(data, dict):
            raise ConfigError(f"section {section!r} of {p} must be a mapping")
    data = {k: v for k, v in data.items() if k not in NON_CONFIG_KEYS}
    return Config.from_dict(data, path=p.name if section is None else f"{p.name}:{section}")


def _out_dir(value: str) -> Path:
    out = Path(value)
    if not out.parent.is_dir():
        raise InputError(f"--out {out}: the parent directory {out.parent} does not exist")
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a directory")
    return out


def _replace_train(cfg: Config, **changes: Any) -> Config:
    """``cfg`` with ``train`` fields replaced (``None`` = keep); validation names the field."""
    changes = {k: v for k, v in changes.items() if v is not None}
    if not changes:
        return cfg
    return cfg.replace(train=cfg.train.replace(**changes))


# --------------------------------------------------------------------------------------------
# train
# --------------------------------------------------------------------------------------------
def add_train_command(sub: Any) -> None:
    """``train``: two-policy DQN training (aamrepro.train.train)."""
    p = sub.add_parser(
        "train", help="train the UAV and eVTOL DQN policies (SPEC §12)",
        description="Train the UAV and eVTOL DQN policies together, as the paper does "
                    "(SPEC §12): per-episode log, both policies, metrics with the convergence "
                    "check, and a checkpoint every train.checkpoint_every episodes.",
        epilog="Outputs in OUT: policy_uav.pt, policy_evtol.pt, train_log.csv, metrics.json, "
               "checkpoint.pt (and train_log.partial.csv while running). Example: "
               "python -m aamrepro train --params params.yaml --out runs/paper")
    p.add_argument("--params", metavar="FILE", default=None,
                   help="params YAML with the config sections env/dqn/train/evaluate/analysis "
                        "(unknown keys are errors; a top-level 'pipeline:' key is ignored); "
                        "default: the package defaults, i.e. the paper's values")
    p.add_argument("--section", metavar="KEY", default=None,
                   help="read the config sections from this top-level key of --params "
                        "instead of from the top level")
    p.add_argument("--out", metavar="DIR", required=True,
                   help="output directory; created if missing, its parent must exist")
    p.add_argument("--episodes", type=int, default=None, metavar="N",
                   help="override train.episodes (paper: 20000)")
    p.add_argument("--seed", type=int, default=None, metavar="S",
                   help="override train.seed, the master seed (paper: 42)")
    p.add_argument("--checkpoint-every", type=int, default=None, metavar="K",
                   help="override train.checkpoint_every (episodes between checkpoints)")
    p.add_argument("--parallel-episodes", type=int, default=None, metavar="B",
                   help="override train.parallel_episodes; 1 is the paper's protocol, B > 1 "
                        "collects B episodes at once (a documented departure, faster)")
    p.add_argument("--threads", type=int, default=None, metavar="T",
                   help="override train.torch_threads (torch intra-op threads)")
    p.add_argument("--resume", action="store_true",
                   help="continue from OUT/checkpoint.pt (bit-identical to an uninterrupted "
                        "run); without a checkpoint, start afresh")
    p.add_argument("--no-progress", action="store_true", help="no tqdm progress bar")
    p.set_defaults(func=run_train)


def run_train(args: argparse.Namespace) -> int:
    from aamrepro.train import train

    out = _out_dir(args.out)
    cfg = load_params(args.params, args.section)
    cfg = _replace_train(cfg, episodes=args.episodes, seed=args.seed,
                         checkpoint_every=args.checkpoint_every,
                         parallel_episodes=args.parallel_episodes, torch_threads=args.threads)
    result = train(cfg, cfg.train.seed, out, resume=args.resume, progress=not args.no_progress)
    m = result.metrics
    rel = m.get("relative_change")
    print(f"trained {m['episodes']} episodes in {m['wall_time_s']:.1f} s "
          f"({m['episodes_per_s']:.2f} episodes/s); final moving average "
          f"{m['final_moving_average']:.2f}; convergence relative change "
          + (f"{100 * rel:.2f} % (converged: {m['converged']})" if rel is not None
             else "n/a (" + m.get("convergence_note", "") + ")")
          + f"; outputs in {result.out_dir}")
    return 0


# --------------------------------------------------------------------------------------------
# parser and entry point
# --------------------------------------------------------------------------------------------
#: One registration function per sub-command (see the module docstring).
COMMANDS: list[Callable[[Any], None]] = [add_train_command]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m aamrepro",
        description="Replication of multi-agent DQN conflict resolution for UAVs and eVTOLs "
                    "in a structured air corridor. Run 'python -m aamrepro COMMAND --help' "
                    "for a command's options.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for register in COMMANDS:
        register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default: ``sys.argv[1:]``), run the command, return its exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ConfigError, InputError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
