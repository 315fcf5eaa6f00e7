"""Every evaluation grid of one study (notebook 03, model §13 and §18), fanned out as tasks of
the Ray runner into the study's data layout.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from aamrepro.config import (
    Config,
)
from aamrepro.evaluation.evaluate import evaluate
from aamrepro.evaluation.tables import (
    CorruptFileError,
    ProvenanceError,
    check_belongs,
    load_tables,
)
from aamrepro.orchestration import layout
from aamrepro.orchestration.prologue import SHIELD_DETECTORS


# --------------------------------------------------------------------------------------------
# Every grid of one study (notebook 03)
# --------------------------------------------------------------------------------------------
def run_dqn_policy(cfg: Config, run_dir: Path) -> Any:
    """The trained DQNs of the training run in ``run_dir``; their saved actions must be
    ``cfg``'s (notebook 03's grids, notebook 10's degradation curve)."""
    from aamrepro.evaluation.factory import make_policy

    uav_path, evtol_path = layout.policy_files(run_dir)
    pol = make_policy("dqn", cfg.env, uav_path=uav_path, evtol_path=evtol_path)
    saved, want = tuple(pol.allowed_actions), tuple(cfg.dqn.allowed_actions)
    if saved != want:
        raise ValueError(f"the policies in {run_dir} allow actions {list(saved)}, this run's "
                         f"config {list(want)}: train them with the same config first")
    return pol


def evaluate_study(cfg: Config, run_dirs: Mapping[int, Path], eval_root: str | Path, *,
                   baselines: Sequence[str] = (), dqn_ideal: bool = True,
                   shielded: bool = False, shield_detector: str = "geometric",
                   recompute: bool = True,
                   address: str | None = None, local: bool = False,
                   progress: bool = False) -> dict[str, Any]:
    """Every grid of one study (model §13, §18): each seed's DQNs of ``run_dirs`` (seed ->
    run folder) under the paper's degraded surveillance and, with ``dqn_ideal``, under ideal
    surveillance, with ``shielded`` the same DQNs behind a shield (``shield_detector``:
    ``geometric``, the geometric resolver's detector and action, or ``mvp``, the tuned MVP's,
    D93; folder ``dqn_shielded_s<seed>``, under paper surveillance; its resolver is built from
    ``cfg.env``, so where the study lets the DQN observe the threshold the shield reads it too:
    the fair resolver, D59), then the ``baselines``; each into ``eval_root/<name>/`` (names by
    :func:`aamrepro.orchestration.layout.dqn_eval_name`, a baseline by its registry name), all on
    the same test seeds. Returns name -> :class:`~aamrepro.evaluation.tables.EvalResult`.

    Every grid is one task (:func:`aamrepro.orchestration.runner.evaluate_tasks`, one process each);
    a grid's numbers do not depend on how many run at once (each scenario has its own seeds,
    D25). With
    ``recompute=False`` a folder that already holds the grid of this config and these
    policies (:func:`aamrepro.evaluation.tables.check_belongs`) is read instead of evaluated again.
    """
    from aamrepro.evaluation.factory import make_policy
    from aamrepro.orchestration.runner import evaluate_tasks  # Ray only where grids run as tasks

    if shield_detector not in SHIELD_DETECTORS:
        raise ValueError(f"shield_detector = {shield_detector!r} (pipeline.shield_detector); "
                         f"allowed: {', '.join(SHIELD_DETECTORS)}")
    shield = SHIELD_DETECTORS[shield_detector]

    jobs: list[tuple[str, Any, str, Path | None]] = []  # (name, policy, surveillance, run)
    for seed, run in run_dirs.items():
        pol = run_dqn_policy(cfg, Path(run))
        for surv in ("paper", "ideal") if dqn_ideal else ("paper",):
            jobs.append((layout.dqn_eval_name(seed, surv), pol, surv, Path(run)))
        if shielded:
            uav_path, evtol_path = layout.policy_files(run)
            jobs.append((layout.dqn_eval_name(seed, policy="dqn_shielded"),
                         make_policy(shield, cfg.env, uav_path=uav_path,
                                     evtol_path=evtol_path), "paper", Path(run)))
    jobs += [(name, make_policy(name, cfg.env), "paper", None) for name in baselines]
    done: dict[str, Any] = {}
    for name, _, _, run in jobs if not recompute else ():
        out = Path(eval_root) / name
        try:
            done[name] = load_tables(out)
            check_belongs(done[name], cfg, out, run)
            made_by = done[name].meta.get("policy_object") or "dqn_shielded"
            if name.startswith("dqn_shielded") and made_by != shield:  # the other shield's grid
                raise ProvenanceError(f"{out} holds the grid of {made_by}, not {shield}")
        except (FileNotFoundError, CorruptFileError, ProvenanceError):
            done.pop(name, None)
    todo = [j for j in jobs if j[0] not in done]
    calls = [(evaluate, (pol, cfg), dict(surveillance=surv, record_steps="pareto", workers=1,
                                         progress=False, policy_name=name,
                                         out_dir=str(Path(eval_root) / name)))
             for name, pol, surv, _ in todo]
    results = evaluate_tasks(calls, address=address, max_parallel=cfg.evaluate.workers,
                             progress=progress, desc="grids", local=local)
    done.update({job[0]: r for job, r in zip(todo, results)})
    return {name: done[name] for name, *_ in jobs}
