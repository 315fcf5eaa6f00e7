"""Command-line interface: ``python -m aamrepro COMMAND ...`` (or the ``aamrepro`` script).

Each command registers itself with one small function ``add_<name>_command(subparsers)`` that
adds its sub-parser and sets ``func`` (the handler, ``args -> exit code``); :data:`COMMANDS`
lists them. To add a command (``evaluate``, ``report``, ...), write such a function and append
it to :data:`COMMANDS`. :func:`load_params` is the shared way to read a ``params.yaml``.

Errors in the input (unknown config keys, values out of range, missing files or directories),
OS errors (a full disk, permissions), damaged files (corrupt parquet, pickle, zip, JSON;
:class:`~aamrepro.files.CorruptFileError`) and files that do not belong together
(:class:`~aamrepro.evaluation.tables.ProvenanceError`) are printed as one ``aamrepro: error: ...``
line naming the field or path, with exit code 2; ``--debug`` (before the command) shows the
traceback instead.
"""

from __future__ import annotations

import argparse
import os
import pickle
import sys
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from aamrepro import __version__
from aamrepro.config import Config, ConfigError
from aamrepro.evaluation.registry import POLICIES
from aamrepro.params import load_config

__all__ = ["main", "build_parser", "load_params", "COMMANDS", "add_train_command",
           "add_evaluate_command", "add_report_command", "add_sweep_command", "InputError"]

class InputError(ValueError):
    """A bad command-line input (path, option value) that is not a config field."""


def load_params(path: str | Path | None, section: str | None = None) -> Config:
    """The :class:`Config` of a params file (YAML); ``None`` gives the package defaults.

    See :func:`aamrepro.params.load_config` (a top-level ``pipeline:`` key is ignored; unknown
    keys and out-of-range values raise :class:`~aamrepro.config.ConfigError`).
    """
    if path is None and section is not None:
        raise InputError("--section needs --params")
    if path is not None and not Path(path).is_file():
        raise InputError(f"params file {path} does not exist")
    return load_config(path, section)


def _out_dir(value: str) -> Path:
    out = Path(value)
    if not out.parent.is_dir():
        raise InputError(f"--out {out}: the parent directory {out.parent} does not exist")
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} exists and is not a directory")
    return out


def _replace_section(cfg: Config, section: str, **changes: Any) -> Config:
    """``cfg`` with fields of ``section`` replaced (``None`` = keep); validation names the
    field."""
    changes = {k: v for k, v in changes.items() if v is not None}
    if not changes:
        return cfg
    return cfg.replace(**{section: getattr(cfg, section).replace(**changes)})


# --------------------------------------------------------------------------------------------
# train
# --------------------------------------------------------------------------------------------
def _add_params_options(p: argparse.ArgumentParser, what: str, required: bool = False) -> None:
    """``--params`` and ``--section``, shared by every sub-command that reads a config; a
    command that cannot run without a params file (``sweep``) says so and names no default."""
    tail = "required" if required else "default: the package defaults (the paper's values)"
    p.add_argument("--params", metavar="FILE", default=None,
                   help=f"params YAML ({what}); config sections at top level, unknown keys are "
                        f"errors, a top-level 'pipeline:' key is ignored; {tail}")
    p.add_argument("--section", metavar="KEY", default=None,
                   help="read the config sections from this top-level key of --params "
                        "instead of from the top level")


def add_train_command(sub: Any) -> None:
    """``train``: two-policy DQN training (aamrepro.learn.train.train)."""
    p = sub.add_parser(
        "train", help="train the UAV and eVTOL DQN policies (model §12)",
        description="Train the UAV and eVTOL DQN policies together, as the paper does "
                    "(model §12): per-episode log, both policies, metrics with the convergence "
                    "check, and a checkpoint every train.checkpoint_every episodes.",
        epilog="Outputs in OUT: policy_uav.pt, policy_evtol.pt, train_log.csv, metrics.json, "
               "checkpoint.pt (and train_log.partial.csv while running). Example: "
               "python -m aamrepro train --params params.yaml --out runs/paper")
    _add_params_options(p, "env, dqn, train sections are used")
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
    p.add_argument("--overwrite", action="store_true",
                   help="train afresh over a previous run in OUT, deleting its outputs and "
                        "checkpoint; without --resume or --overwrite a previous run in OUT is "
                        "refused")
    p.add_argument("--no-progress", action="store_true", help="no tqdm progress bar")
    p.set_defaults(func=run_train)


def _check_previous_run(out: Path, resume: bool, overwrite: bool) -> None:
    """C20 (issue 30): a previous run in ``out`` is never replaced silently."""
    from aamrepro.learn.train import CHECKPOINT_NAME, OUTPUT_FILES

    if resume and overwrite:
        raise InputError("--resume and --overwrite exclude each other: --resume continues the "
                         "run in --out, --overwrite replaces it")
    if resume or overwrite or not out.is_dir():
        return
    found = [n for n in (OUTPUT_FILES["metrics"], CHECKPOINT_NAME) if (out / n).is_file()]
    if found:
        what = "a finished run" if found[0] == OUTPUT_FILES["metrics"] else "an unfinished run"
        raise InputError(f"--out {out} already holds {what} ({found[0]}); give --resume to "
                         f"continue it (or extend it with more --episodes) or --overwrite to "
                         f"train afresh and replace it")


def run_train(args: argparse.Namespace) -> int:
    from aamrepro.learn.train import train

    out = _out_dir(args.out)
    _check_previous_run(out, args.resume, args.overwrite)
    cfg = load_params(args.params, args.section)
    cfg = _replace_section(cfg, "train", episodes=args.episodes, seed=args.seed,
                         checkpoint_every=args.checkpoint_every,
                         parallel_episodes=args.parallel_episodes, torch_threads=args.threads)
    result = train(cfg, cfg.train.seed, out, resume=args.resume, overwrite=args.overwrite,
                   progress=not args.no_progress)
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
# evaluate (aamrepro.evaluation.evaluate, issue 4)
# --------------------------------------------------------------------------------------------
def _scenario_pairs(value: str) -> list[tuple[int, float]]:
    """``"4:175,6:150"`` -> [(4, 175.0), (6, 150.0)]."""
    pairs = []
    for item in (v.strip() for v in value.split(",")):
        if not item:
            continue
        try:
            n, s = item.split(":")
            pairs.append((int(n), float(s)))
        except ValueError:
            raise InputError(f"scenario {item!r}: expected N:S, e.g. 4:175") from None
    return pairs


def add_evaluate_command(sub: Any) -> None:
    """``evaluate``: the 90-scenario testing grid (aamrepro.evaluation.evaluate.evaluate)."""
    p = sub.add_parser(
        "evaluate", help="evaluate a policy on the testing grid (model §13)",
        description="Run the testing grid of evaluate.densities x evaluate.separations_m, "
                    "evaluate.episodes episodes each (all stepped as one batch), with frozen "
                    "greedy DQNs or a baseline, under a surveillance preset; scenarios are "
                    "spread over evaluate.workers processes. Writes the tidy tables "
                    "scenarios/episodes/events/steps.parquet and meta.json to OUT "
                    "(schemas: docs/architecture.md).",
        epilog="Examples: python -m aamrepro evaluate --params params.yaml --policy dqn "
               "--train-dir data/train --out data/eval/dqn;  python -m aamrepro evaluate "
               "--policy geometric --out data/baselines/geometric --record-steps none")
    _add_params_options(p, "env, evaluate sections are used")
    p.add_argument("--out", metavar="DIR", required=True,
                   help="output directory for the tables; created if missing, its parent must "
                        "exist")
    p.add_argument("--policy", default="dqn", metavar="NAME|MODULE:ATTR",
                   help="; ".join(f"{s.name}: {s.help}" for s in POLICIES.values())
                        + "; or a policy of your own as an import string package.module:Name "
                          "(docs/policies.md; e.g. examples.user_policy:SlowDownNearby)"
                        + " (default: dqn)")
    p.add_argument("--train-dir", metavar="DIR", default=None,
                   help="folder with policy_uav.pt and policy_evtol.pt (output of 'train')")
    p.add_argument("--uav", metavar="FILE", default=None, help="UAV policy file (instead of "
                                                               "--train-dir)")
    p.add_argument("--evtol", metavar="FILE", default=None, help="eVTOL policy file")
    p.add_argument("--surveillance", default="paper", choices=["paper", "ideal"],
                   help="observation preset: paper (degraded, model §5) or ideal (no "
                        "observation noise, delay or dropout); default paper")
    p.add_argument("--record-steps", default="pareto", metavar="WHICH",
                   help="per-step records: 'pareto' (the Pareto set of this run, found by a "
                        "first pass and re-run with identical seeds; default), 'none', or a "
                        "list N:S,N:S of scenarios")
    p.add_argument("--scenarios", default=None, metavar="N:S,...",
                   help="evaluate only these scenarios of the configured grid (each keeps its "
                        "grid seed)")
    p.add_argument("--episodes", type=int, default=None, metavar="E",
                   help="override evaluate.episodes (paper: 50)")
    p.add_argument("--seed", type=int, default=None, metavar="S",
                   help="override evaluate.seed (must differ from the training seed)")
    p.add_argument("--workers", type=int, default=None, metavar="W",
                   help="override evaluate.workers (processes)")
    p.add_argument("--policy-name", default=None, metavar="NAME",
                   help="label of the 'policy' column (default: the --policy value)")
    p.add_argument("--allow-mismatch", action="store_true",
                   help="evaluate DQN policy files even if they were trained as the other type "
                        "or under another observation, action or world config (recorded in "
                        "meta.json); without it such files are refused")
    p.add_argument("--no-progress", action="store_true", help="no tqdm progress bar")
    p.set_defaults(func=run_evaluate)


def run_evaluate(args: argparse.Namespace) -> int:
    from aamrepro.evaluation.evaluate import evaluate
    from aamrepro.evaluation.factory import load_policy, make_policy

    out = _out_dir(args.out)
    cfg = load_params(args.params, args.section)
    cfg = _replace_section(cfg, "evaluate", episodes=args.episodes, seed=args.seed,
                           workers=args.workers)
    if cfg.evaluate.seed == cfg.train.seed:
        raise InputError(f"--seed / evaluate.seed = {cfg.evaluate.seed} equals train.seed; "
                         "allowed: any seed >= 0 other than the training seed")
    uav, evtol = args.uav, args.evtol
    if ":" not in args.policy and args.policy not in POLICIES:
        raise InputError(f"--policy {args.policy!r}: allowed: {', '.join(POLICIES)}, or an "
                         "import string package.module:Name")
    trained = ":" not in args.policy and POLICIES[args.policy].kind == "trained"
    if trained:
        if args.train_dir is not None:
            from aamrepro.orchestration.layout import policy_files

            files = policy_files(args.train_dir)
            uav, evtol = uav or str(files[0]), evtol or str(files[1])
        if uav is None or evtol is None:
            raise InputError(f"--policy {args.policy} needs --train-dir DIR or both --uav and "
                             "--evtol")
    extra = {"allow_mismatch": True} if args.allow_mismatch and trained else {}
    if ":" in args.policy:  # a user's policy (issue 29)
        try:
            policy = load_policy(args.policy, cfg.env)
        except ValueError as err:
            raise InputError(f"--policy: {err}") from None
    else:
        policy = make_policy(args.policy, cfg.env, uav_path=uav, evtol_path=evtol, **extra)
    rec: Any = args.record_steps.strip().lower()
    if rec == "none":
        rec = None
    elif rec != "pareto":
        rec = _scenario_pairs(args.record_steps)
    scen = _scenario_pairs(args.scenarios) if args.scenarios else None
    try:
        res = evaluate(policy, cfg, surveillance=args.surveillance, scenarios=scen,
                       record_steps=rec, progress=not args.no_progress,
                       policy_name=args.policy_name or (args.policy if ":" not in args.policy
                                                        else getattr(policy, "name", "policy")),
                       out_dir=out,
                       allow_mismatch=bool(args.allow_mismatch))
    except ValueError as err:
        if isinstance(err, (ConfigError, *_file_errors())):
            raise
        raise InputError(str(err)) from None
    allr = res.scenarios[res.scenarios["type"] == "all"]
    print(f"evaluated {len(allr)} scenarios x {cfg.evaluate.episodes} episodes "
          f"({args.policy}, {args.surveillance}): {int(allr['los_events'].sum())} LOS events, "
          f"{int(allr['collisions'].sum())} collisions; Pareto set {res.meta['pareto_set']}; "
          f"steps recorded for {res.meta['steps_recorded_for']}; tables in {out}")
    return 0


# --------------------------------------------------------------------------------------------
# report (aamrepro.presentation.report, issue 4)
# --------------------------------------------------------------------------------------------
def add_report_command(sub: Any) -> None:
    """``report``: docs/replication_report.md + .json over the studies of a params file
    (aamrepro.presentation.report.build_study_report), or of one evaluation folder (make_report)."""
    p = sub.add_parser(
        "report", help="write the replication report (claims C1-C12 with verdicts)",
        description="Set every quantitative claim of the paper (model §16) beside our number "
                    "and compute the verdict from the evaluation tables, for every study of "
                    "the params file (model §18: a verdict matrix, per-seed values with 95 % "
                    "intervals, the baselines, ideal vs degraded surveillance), as the "
                    "pipeline's report stage does. With --eval, one evaluation folder instead.",
        epilog="Examples: python -m aamrepro report --params params.yaml --md /tmp/r.md "
               "--json /tmp/r.json   |   python -m aamrepro report --eval runs/eval "
               "--md /tmp/r.md --json /tmp/r.json")
    _add_params_options(p, "its studies (without --eval), or the analysis thresholds and the "
                           "horizon (with --eval)")
    p.add_argument("--data-dir", metavar="DIR", default="data",
                   help="without --eval: the pipeline's data folder, DIR/<study>/eval/... "
                        "(default data)")
    p.add_argument("--runs-dir", metavar="DIR", default="data/runs",
                   help="without --eval: the keyed run store (default data/runs)")
    p.add_argument("--eval", metavar="DIR", default=None, dest="eval_dir",
                   help="one evaluation folder (the trained DQNs, paper surveillance) instead "
                        "of the params file's studies")
    p.add_argument("--others", metavar="DIR", nargs="*", default=[],
                   help="with --eval: further runs for the comparison table (baselines, dqn "
                        "under ideal), one per policy, none given twice")
    p.add_argument("--baselines-dir", metavar="DIR", default=None,
                   help="with --eval: add every sub-folder of DIR that holds a "
                        "scenarios.parquet")
    p.add_argument("--train-dir", metavar="DIR", default=None,
                   help="with --eval: training output with train_log.csv (claim C10); "
                        "omitted: C10 is 'not comparable'")
    p.add_argument("--deviations", metavar="FILE", default="docs/deviations.md",
                   help="deviations file linked from the report (default docs/deviations.md)")
    p.add_argument("--md", metavar="FILE", required=True,
                   help="Markdown output (e.g. docs/replication_report.md; required, so that "
                        "no example overwrites the committed report)")
    p.add_argument("--json", metavar="FILE", required=True,
                   help="JSON output (required, e.g. docs/replication_report.json)")
    p.set_defaults(func=run_report)


def run_report(args: argparse.Namespace) -> int:
    from aamrepro.orchestration.study_data import load_study_data
    from aamrepro.presentation import report as rp

    for f in (args.md, args.json):
        if not Path(f).resolve().parent.is_dir():
            raise InputError(f"output {f}: the parent directory does not exist")
    if Path(args.md).resolve() == Path(args.json).resolve():
        raise InputError(f"--md and --json are the same file {args.md}: the JSON would "
                         "overwrite the Markdown; give two different files")
    dev = args.deviations if Path(args.deviations).is_file() else None
    if args.eval_dir is None:  # the studies of the params file, as the pipeline's report
        if args.params is None:
            raise InputError("give --params (a params.yaml with a studies: block) or --eval")
        if args.others:
            raise InputError("--others needs --eval")
        studies = load_study_data(args.params, args.data_dir, args.runs_dir)
        report = rp.build_study_report(studies)
        rp.write_report(report, args.md, args.json, deviations=dev)
    else:
        report = _report_one_run(args, dev)
    counts = ", ".join(f"{k}: {v}" for k, v in report["verdict_counts"].items())
    print(f"report written to {args.md} and {args.json} ({counts})")
    return 0


def _report_one_run(args: argparse.Namespace, dev: str | None) -> dict[str, Any]:
    from aamrepro.presentation.report import make_report

    cfg = load_params(args.params, args.section)
    others = [Path(d) for d in args.others]  # make_report's load_tables names missing files
    if args.baselines_dir is not None:
        root = Path(args.baselines_dir)
        if not root.is_dir():
            raise InputError(f"--baselines-dir {root} is not a directory")
        others += sorted(d for d in root.iterdir() if (d / "scenarios.parquet").is_file())
    if args.train_dir is not None and not Path(args.train_dir).is_dir():
        raise InputError(f"--train-dir {args.train_dir} is not a directory")
    if args.train_dir is not None:
        _check_train_log(Path(args.train_dir))
    return make_report(args.eval_dir, cfg, other_dirs=others, train_dir=args.train_dir,
                       deviations_path=dev, md_path=args.md, json_path=args.json)


def _check_train_log(train_dir: Path) -> None:
    """C47b/C55b (issue 30): a --train-dir whose training log is missing or unreadable is one
    line, not a silent 'not comparable' for claim C10."""
    from aamrepro.evaluation.tables import LOG_NAMES, load_training_rewards

    if not any((train_dir / n).is_file() for n in LOG_NAMES):
        raise InputError(f"--train-dir {train_dir} holds no training log ({', '.join(LOG_NAMES)})"
                         f"; claim C10 needs the folder 'train' wrote, or omit --train-dir (C10 "
                         f"is then 'not comparable')")
    try:
        rewards = load_training_rewards(train_dir)
    except Exception as err:  # noqa: BLE001 - pandas/pyarrow parse errors of every kind
        raise InputError(f"--train-dir {train_dir}: its training log is malformed "
                         f"({_one_line(err)[:160]}); write it again with 'train'") from None
    if rewards is None or rewards.size == 0:
        raise InputError(f"--train-dir {train_dir}: its training log has no reward column or "
                         f"no rows; allowed: the train_log.csv that 'train' writes")


# --------------------------------------------------------------------------------------------
# sweep (aamrepro.orchestration.studies + aamrepro.orchestration.runner, model §18, issue 13)
# --------------------------------------------------------------------------------------------
def add_sweep_command(sub: Any) -> None:
    """``sweep``: train every run of every study of a params block on Ray (model §18)."""
    p = sub.add_parser(
        "sweep", help="train every run of every study on Ray (model §18)",
        description="Train every (study, seed) run of a params file's studies block as Ray "
                    "tasks: an embedded local Ray on this machine's cores by default, a running "
                    "cluster with --address or RAY_ADDRESS. Runs are keyed by their config and "
                    "seed: a run shared by several studies trains once, a finished run is never "
                    "recomputed, an unfinished one resumes from its checkpoint.",
        epilog="Outputs: RUNS_DIR/<key>/ (what 'train' writes, plus run.json) and "
               "RUNS_DIR/index.json (study -> seed -> key). Example: python -m aamrepro sweep "
               "--params params.yaml --report learner (every run of the learner report's "
               "studies, before `dvc repro learner_report`)")
    _add_params_options(p, "the studies block and the env, dqn, train sections are used",
                        required=True)
    p.add_argument("--runs-dir", metavar="DIR", default=None,
                   help="folder of the keyed runs; created if missing, its parent must exist "
                        "(default: data/runs, the pipeline's, created with its parent)")
    p.add_argument("--block", metavar="KEY", default="studies",
                   help="top-level key of --params holding the studies (default: studies)")
    p.add_argument("--study", metavar="NAME", action="append", default=None,
                   help="train only this study's runs (repeatable; default: every study)")
    p.add_argument("--report", metavar="NAME", action="append", default=None,
                   help="train every run of this report's studies (the reports: block of "
                        "--params; repeatable, joined with --study; issue 31)")
    p.add_argument("--address", metavar="ADDR", default=None,
                   help="address of a running Ray cluster (default: $RAY_ADDRESS, else an "
                        "embedded local Ray)")
    p.add_argument("--num-cpus", type=int, default=None, metavar="N",
                   help="CPUs of the embedded local Ray (default: all cores)")
    p.add_argument("--max-parallel", type=int, default=None, metavar="N",
                   help="at most N runs in flight (default: one per CPU Ray offers)")
    p.add_argument("--stack-seeds", type=int, default=None, metavar="N",
                   help="at most N seeds of one config train together as one stack (D81; "
                        "default: all of them, split for idle workers; 1: every run alone)")
    p.add_argument("--no-progress", action="store_true", help="no tqdm progress bar")
    p.set_defaults(func=run_sweep)


def _report_studies(params: str, names: list[str]) -> list[str]:
    """The studies of the reports ``names`` of ``params``'s ``reports:`` block (``--report``)."""
    if not names:
        return []
    from aamrepro.orchestration.reports import load_reports

    reports = load_reports(params)
    unknown = sorted(set(names) - set(reports))
    if unknown:
        raise InputError(f"--report {unknown}: not in the reports: block of {params}; allowed: "
                         f"{', '.join(reports) or 'none'}")
    return [s for n in names for s in reports[n].studies]


def run_sweep(args: argparse.Namespace) -> int:
    from aamrepro.orchestration.runner import run_finished, train_runs
    from aamrepro.orchestration.studies import (
        load_studies,
        study_runs,
        training_config,
        unique_runs,
    )

    if args.params is None:
        raise InputError("sweep needs --params FILE (the studies block is read from it)")
    load_params(args.params, args.section)  # the shared checks of --params / --section
    for name, value in (("--num-cpus", args.num_cpus), ("--max-parallel", args.max_parallel),
                        ("--stack-seeds", args.stack_seeds)):
        if value is not None and value < 1:
            raise InputError(f"{name} {value} must be >= 1")
    from aamrepro.orchestration.runner import resolve_address

    # a malformed or dead address fails here, in seconds, naming its source (issue 30)
    address, _ = resolve_address(args.address, "--address")
    runs_dir = Path(args.runs_dir or "data/runs")
    # the pipeline's store is made with its parent (a fresh clone has no data/ yet)
    if args.runs_dir is not None and not runs_dir.parent.is_dir():
        raise InputError(f"--runs-dir {runs_dir}: the parent directory {runs_dir.parent} does "
                         "not exist")
    studies = load_studies(args.params, args.block)
    wanted = list(args.study or []) + _report_studies(args.params, args.report or [])
    if wanted:
        unknown = sorted(set(wanted) - set(studies))
        if unknown:
            raise InputError(f"--study {unknown}: not in block {args.block!r}; allowed: "
                             f"{sorted(studies)}")
        studies = {k: v for k, v in studies.items() if k in wanted}
    specs = study_runs(args.params, studies, section=args.section)
    groups = unique_runs(specs)
    before = sum(run_finished(runs_dir / k, k, training_config(g[0].cfg).to_dict())
                 for k, g in groups.items())
    _runner_notices()
    train_runs(specs, runs_dir, address=address, num_cpus=args.num_cpus,
               max_parallel=args.max_parallel, progress=not args.no_progress,
               stack_seeds=args.stack_seeds)
    print(f"swept {len(studies)} studies, {len(specs)} (study, seed) pairs -> {len(groups)} "
          f"runs ({before} finished before, {len(groups) - before} trained or resumed); runs in "
          f"{runs_dir}, index {runs_dir / 'index.json'}")
    return 0


def _runner_notices() -> None:
    """The sweep's scheduling notices (a stack split for an idle worker, D113) on stderr; the
    runner only logs them, so that no notebook output depends on timing."""
    import logging

    log = logging.getLogger("aamrepro.orchestration.runner")
    if not log.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("aamrepro: %(message)s"))
        log.addHandler(handler)
        log.setLevel(logging.INFO)


# --------------------------------------------------------------------------------------------
# parser and entry point
# --------------------------------------------------------------------------------------------
#: One registration function per sub-command (see the module docstring).
COMMANDS: list[Callable[[Any], None]] = [add_train_command, add_evaluate_command,
                                              add_report_command, add_sweep_command]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m aamrepro",
        description="Replication of multi-agent DQN conflict resolution for UAVs and eVTOLs "
                    "in a structured air corridor. Run 'python -m aamrepro COMMAND --help' "
                    "for a command's options.")
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an error instead of one line")
    parser.add_argument("--version", action="version", version=f"aamrepro {__version__}",
                        help="print the package version (aamrepro.__version__) and exit")
    parser.add_argument("--allow-unsealed", action="store_true",
                        help="read policy files and checkpoints written before integrity seals "
                        "existed (sets AAMREPRO_ALLOW_UNSEALED=1; D63)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for register in COMMANDS:
        register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default: ``sys.argv[1:]``), run the command, return its exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.allow_unsealed:  # through the environment, so that Ray workers inherit it
        from aamrepro.files import ALLOW_UNSEALED_ENV

        os.environ[ALLOW_UNSEALED_ENV] = "1"
    try:
        return int(args.func(args) or 0)
    except Exception as err:
        diverged = _training_diverged()
        if diverged is not None and isinstance(err, diverged) and not args.debug:
            # a run that diverged is a result, not a usage error: its own exit code
            print(f"aamrepro: training diverged: {_one_line(err)}", file=sys.stderr)
            return 3
        if args.debug or not isinstance(err, (ConfigError, InputError, OSError,
                                              *_file_errors())):
            raise
        print(f"aamrepro: error: {_one_line(err)}", file=sys.stderr)
        return 2


def _training_diverged() -> type[BaseException] | None:
    """``aamrepro.learn.train.TrainingDiverged`` if the learner was loaded (a divergence can
    only come from it; not importing it otherwise keeps torch out of other commands)."""
    mod = sys.modules.get("aamrepro.learn.train")
    return getattr(mod, "TrainingDiverged", None) if mod is not None else None


def _one_line(err: BaseException) -> str:
    """The error as one line (an OSError with its file name and reason)."""
    if isinstance(err, OSError) and not isinstance(err, FileNotFoundError) and err.strerror:
        text = f"{err.filename}: {err.strerror}" if err.filename else err.strerror
        text = f"{text} ({type(err).__name__})"
    else:
        text = str(err) or type(err).__name__
    return " ".join(text.split())


def _file_errors() -> tuple[type[BaseException], ...]:
    """The exceptions of a damaged or mismatched file, printed as one line (imported when
    needed, so that ``--help`` loads no pandas)."""
    from aamrepro.evaluation.tables import CorruptFileError, ProvenanceError

    errors: list[type[BaseException]] = [CorruptFileError, ProvenanceError,
                                         pickle.UnpicklingError, zipfile.BadZipFile, EOFError]
    try:
        import pyarrow

        errors.append(pyarrow.ArrowInvalid)
    except ImportError:  # pragma: no cover - pyarrow is a dependency of the tables
        pass
    return tuple(errors)

