"""Keyed training runs as Ray tasks (model §18): sharing, caching, resume, worker-independence."""

from __future__ import annotations

import json
import operator
from collections.abc import Iterator
from pathlib import Path

import pytest
import torch
import yaml

from aamrepro.config import Config
from aamrepro.learn.train import CHECKPOINT_NAME, train
from aamrepro.orchestration.cli import main
from aamrepro.orchestration.runner import evaluate_tasks, ray_session, run_finished, train_runs
from aamrepro.orchestration.studies import study_runs, training_config, unique_runs

ray = pytest.importorskip("ray")

TINY = {"env": {"horizon": 8, "traffic": {"train_count_min": 2, "train_count_max": 4}},
        "dqn": {"learning_starts": 16, "buffer_capacity": 300, "batch_size": 16,
                "target_sync_episodes": 2},
        "train": {"episodes": 6, "checkpoint_every": 3, "convergence_window": 2,
                  "convergence_lag": 1}}
STUDIES = {"primary": {"title": "Primary", "world": "v2", "seeds": [1, 2]},
           "twin": {"title": "Twin", "world": "v2", "seeds": [2],
                    "overrides": {"train": {"checkpoint_every": 2}}},
           "literal": {"title": "Literal", "world": "literal", "seeds": [1]}}
OUTPUTS = ("policy_uav.pt", "policy_evtol.pt", "train_log.csv")


@pytest.fixture(scope="module")
def ray_2cpu() -> Iterator[None]:
    with ray_session(num_cpus=2) as s:
        assert s.started and s.num_cpus == 2
        yield


@pytest.fixture
def params(tmp_path: Path) -> Path:
    p = tmp_path / "params.yaml"
    p.write_text(yaml.safe_dump({**TINY, "studies": STUDIES}, sort_keys=False))
    return p


def same_payload(a: object, b: object) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same_payload(a[k], b[k]) for k in a)
    if isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor):
        return torch.equal(a, b)
    return a == b


def files(run_dir: Path) -> dict[str, bytes]:
    return {n: (run_dir / n).read_bytes() for n in OUTPUTS}


def test_one_and_two_workers_give_identical_runs(ray_2cpu: None, params: Path,
                                                 tmp_path: Path) -> None:
    specs = study_runs(params)
    one = train_runs(specs, tmp_path / "w1", max_parallel=1, progress=False)
    two = train_runs(specs, tmp_path / "w2", max_parallel=2, progress=False)
    assert list(one) == list(two) and len(one) == 3  # 4 (study, seed) pairs, 3 runs
    for key in one:
        assert files(one[key]) == files(two[key]), key
        m1, m2 = (json.loads((d[key] / "metrics.json").read_text()) for d in (one, two))
        skip = {"wall_time_s", "episodes_per_s"}
        assert {k: v for k, v in m1.items() if k not in skip} == \
               {k: v for k, v in m2.items() if k not in skip}
    # ... and identical to the run trained in this process, without Ray
    key = specs[0].key
    local = train(training_config(specs[0].cfg), specs[0].seed, tmp_path / "local",
                  progress=False)
    # (the same tensors and entries; the pickled bytes may differ in memo layout, since the
    # worker rebuilds its config from a dict)
    assert (local.out_dir / "train_log.csv").read_bytes() == (one[key] / "train_log.csv"
                                                              ).read_bytes()
    for name in OUTPUTS[:2]:
        assert same_payload(torch.load(local.out_dir / name, weights_only=True),
                            torch.load(one[key] / name, weights_only=True))
    index = json.loads((tmp_path / "w2" / "index.json").read_text())
    assert index["twin"]["2"] == index["primary"]["2"]
    meta = json.loads((two[index["twin"]["2"]] / "run.json").read_text())
    assert meta["studies"] == ["primary", "twin"] and meta["seed"] == 2
    assert meta["config"]["train"]["seed"] == 2 and meta["finished"] is True


def test_finished_runs_are_not_recomputed(ray_2cpu: None, params: Path, tmp_path: Path) -> None:
    specs = study_runs(params)
    runs = train_runs(specs, tmp_path / "r", progress=False)
    stamps = {k: {n: (d / n).stat().st_mtime_ns for n in (*OUTPUTS, "metrics.json")}
              for k, d in runs.items()}
    again = train_runs(specs, tmp_path / "r", progress=False)
    assert again == runs
    assert stamps == {k: {n: (d / n).stat().st_mtime_ns for n in (*OUTPUTS, "metrics.json")}
                      for k, d in again.items()}
    # a run whose run.json names another config is not "finished"
    k = specs[0].key
    assert run_finished(runs[k], k) and not run_finished(runs[k], k, {"other": 1})
    assert not run_finished(runs[k], "0" * 12)
    # a run.json written before a later config field existed (D61, here D80's
    # env.reward.progress) is finished for that field's default, not for another value
    meta = json.loads((runs[k] / "run.json").read_text())
    cfg = json.loads(json.dumps(meta["config"]))  # the config as the code writes it now
    assert cfg["env"]["reward"]["progress"] is False
    del meta["config"]["env"]["reward"]["progress"]
    (runs[k] / "run.json").write_text(json.dumps(meta))
    assert run_finished(runs[k], k, cfg)
    on = json.loads(json.dumps(cfg))
    on["env"]["reward"]["progress"] = True
    assert not run_finished(runs[k], k, on)


def test_a_killed_run_resumes_from_its_checkpoint(ray_2cpu: None, params: Path,
                                                  tmp_path: Path) -> None:
    specs = study_runs(params, section=None)
    first = unique_runs(specs)[specs[0].key][0]
    full = train_runs([first], tmp_path / "full", progress=False)[first.key]

    class Killed(RuntimeError):
        pass

    def kill(info: dict) -> None:
        if info["episode"] == 5:  # after the checkpoint at episode 3
            raise Killed

    cut = tmp_path / "cut" / first.key
    cut.parent.mkdir()
    with pytest.raises(Killed):
        train(training_config(first.cfg), first.seed, cut, progress=False, on_episode=kill)
    assert (cut / CHECKPOINT_NAME).is_file() and not (cut / "metrics.json").exists()
    resumed = train_runs([first], tmp_path / "cut", progress=False)[first.key]
    # the session facts are in timing.json (left out of the DVC hash, D98); metrics.json and
    # run.json are those of the uninterrupted run
    assert json.loads((resumed / "timing.json").read_text())["resumed_from_episode"] == 3
    assert "resumed_from_episode" not in json.loads((resumed / "metrics.json").read_text())
    assert (resumed / "metrics.json").read_bytes() == (full / "metrics.json").read_bytes()
    assert (resumed / "run.json").read_bytes() == (full / "run.json").read_bytes()
    assert files(resumed) == files(full)


def test_evaluate_tasks_keeps_input_order(ray_2cpu: None) -> None:
    calls = [(operator.pow, (i, 2)) for i in range(6)]
    calls.append((sorted, ([3, 1, 2],), {"reverse": True}))
    calls.append(lambda: "zero-arg")
    assert evaluate_tasks(calls, progress=False) == [0, 1, 4, 9, 16, 25, [3, 2, 1], "zero-arg"]
    assert evaluate_tasks([], progress=False) == []
    with pytest.raises(RuntimeError, match="1 of 2 .* failed"):
        evaluate_tasks([(operator.truediv, (1, 0)), (operator.add, (1, 1))], progress=False)
    with pytest.raises(TypeError, match="a call must be"):
        evaluate_tasks([42], progress=False)  # type: ignore[list-item]


def test_sweep_command(ray_2cpu: None, params: Path, tmp_path: Path,
                       capsys: pytest.CaptureFixture[str]) -> None:
    runs = tmp_path / "runs"
    argv = ["sweep", "--params", str(params), "--runs-dir", str(runs), "--no-progress"]
    assert main([*argv, "--study", "literal"]) == 0
    assert "1 studies, 1 (study, seed) pairs -> 1 runs (0 finished before" in \
        capsys.readouterr().out
    assert main(argv) == 0
    assert "3 studies, 4 (study, seed) pairs -> 3 runs (1 finished before" in \
        capsys.readouterr().out
    index = json.loads((runs / "index.json").read_text())
    assert sorted(index) == ["literal", "primary", "twin"]
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"studies": {"x": {"world": "v9", "seeds": [1]}}}))
    assert main(["sweep", "--params", str(bad), "--runs-dir", str(runs)]) == 2
    assert "study 'x': world = 'v9' is not allowed" in capsys.readouterr().err
    assert main(["sweep", "--runs-dir", str(runs)]) == 2
    assert "sweep needs --params" in capsys.readouterr().err


def test_evaluation_grids_on_ray_equal_the_in_process_ones(ray_2cpu: None) -> None:
    """The grids of a study as Ray tasks (notebook 03, one process each, two at once) give the
    same tables as evaluated in this process (each scenario has its own seeds, D25)."""
    import pandas as pd

    from aamrepro.config import Config
    from aamrepro.evaluation.evaluate import evaluate
    from aamrepro.evaluation.factory import make_policy

    cfg = Config.from_dict({"evaluate": {"densities": [4, 8], "separations_m": [150.0, 350.0],
                                         "episodes": 2}})
    names = ("maintain", "geometric", "random")
    calls = [(evaluate, (make_policy(n, cfg.env), cfg),
              dict(workers=1, progress=False, policy_name=n, record_steps=None)) for n in names]
    on_ray = evaluate_tasks(calls, max_parallel=2, progress=False)
    for name, got in zip(names, on_ray):
        want = evaluate(make_policy(name, cfg.env), cfg, workers=1, progress=False,
                        policy_name=name, record_steps=None)
        for table in ("scenarios", "episodes", "events"):
            pd.testing.assert_frame_equal(getattr(got, table), getattr(want, table))


def _task(seed: int, **train: object) -> tuple:
    cfg = {"env": {"horizon": 8}, "train": {"seed": seed, "episodes": 6, **train}}
    return (cfg, seed, f"runs/{seed}", f"k{seed}", ["s"])


def test_stacks_are_a_config_s_seeds_split_for_idle_workers() -> None:
    from aamrepro.orchestration.runner import plan_stacks

    todo = [_task(1), _task(2), _task(3), _task(9, parallel_episodes=1)]
    seeds = [[t[1] for t in st] for st in plan_stacks(todo, 1)]
    assert seeds == [[1, 2, 3], [9]]  # one stack per config, input order
    # two workers: no worker gets more than ceil(4 / 2) = 2 of the 4 runs
    assert [[t[1] for t in st] for st in plan_stacks(todo, 2)] == [[1, 2], [3], [9]]
    six = [_task(s) for s in range(1, 7)] + [_task(9, parallel_episodes=1)]
    assert [[t[1] for t in st] for st in plan_stacks(six, 2)] == [[1, 2, 3], [4, 5, 6], [9]]
    assert [[t[1] for t in st] for st in plan_stacks(todo, 3)] == [[1, 2], [3], [9]]
    assert [[t[1] for t in st] for st in plan_stacks(todo, 8)] == [[1], [2], [3], [9]]
    assert [[t[1] for t in st] for st in plan_stacks(todo[:3], 2)] == [[1, 2], [3]]
    assert [[t[1] for t in st] for st in plan_stacks(todo, 1, stack_seeds=1)] == \
        [[1], [2], [3], [9]]
    assert [[t[1] for t in st] for st in plan_stacks(todo, 1, stack_seeds=2)] == \
        [[1, 2], [3], [9]]
    assert plan_stacks([], 2) == []
    with pytest.raises(ValueError, match="stack_seeds = 0"):
        plan_stacks(todo, 1, stack_seeds=0)


class _FakeRay:
    """Just enough of ray for :func:`runner._run_stacks`: a lone run finishes at once; a stack
    finishes only once it has been asked to split, with the facts _train_stack_task returns."""

    def __init__(self) -> None:
        self.submitted: list[list[int]] = []

    class Ref:  # an object reference: hashed by identity, as Ray's
        def __init__(self, stack: list) -> None:
            self.stack = stack

    def remote(self, stack: list) -> Ref:
        self.submitted.append([t[1] for t in stack])
        return self.Ref(stack)

    def _ready(self, ref: Ref) -> bool:
        from aamrepro.orchestration.runner import SPLIT_FLAG

        return len(ref.stack) == 1 or all((Path(t[2]) / SPLIT_FLAG).exists() for t in ref.stack)

    def wait(self, refs: list, num_returns: int) -> tuple[list, list]:
        ready = [r for r in refs if self._ready(r)]
        assert ready, "every task in flight waits: the scheduler left a worker idle"
        return ready[:1], [r for r in refs if r is not ready[0]]

    def get(self, ref: Ref) -> list[dict]:
        stack = ref.stack
        if len(stack) == 1:
            return [{"key": stack[0][3], "episodes": 6}]
        seeds = [t[1] for t in stack]
        return [{"key": t[3], "split": True, "stack_seeds": seeds, "after_episode": 4}
                for t in stack]

    def cancel(self, ref: Ref, force: bool = False) -> None:
        pass


def test_a_stack_splits_when_a_worker_would_idle(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """D113: on 2 workers, [1, 2] and [9]: while both run, nothing is split; once [9] is done
    and nothing waits, the stack is asked to split (a flag in each of its folders), and its
    seeds go on alone, each on a worker; their timing.json says so."""
    import sys

    from aamrepro.orchestration import runner

    fake = _FakeRay()
    monkeypatch.setitem(sys.modules, "ray", fake)
    todo = [(*_task(s)[:2], str(tmp_path / f"r{s}"), f"k{s}", ["s"]) for s in (1, 2)]
    todo.append((*_task(9, parallel_episodes=1)[:2], str(tmp_path / "r9"), "k9", ["s"]))
    for t in todo:
        Path(t[2]).mkdir()
    stacks = runner.plan_stacks(todo, 2)
    assert [[t[1] for t in st] for st in stacks] == [[1, 2], [9]]
    runner._run_stacks(fake, stacks, workers=2, progress=False, desc="runs")
    assert fake.submitted == [[1, 2], [9], [1], [2]]
    for s in (1, 2):
        timing = json.loads((tmp_path / f"r{s}" / "timing.json").read_text())
        assert timing == {"split_from_stack": [1, 2], "split_after_episode": 4}
    assert not (tmp_path / "r9" / "timing.json").exists()
    assert not any((Path(t[2]) / runner.SPLIT_FLAG).exists() for t in todo)  # none left
    # one worker: the stack is never split (no worker idles while it runs)
    fake = _FakeRay()
    monkeypatch.setitem(sys.modules, "ray", fake)
    for t in todo:
        (Path(t[2]) / runner.SPLIT_FLAG).unlink(missing_ok=True)
    with pytest.raises(AssertionError, match="left a worker idle"):
        runner._run_stacks(fake, [todo[:2]], workers=1, progress=False, desc="runs")
    # split=False (benchmarks/bench_split.py's "no split"): the idle worker stays idle
    with pytest.raises(AssertionError, match="left a worker idle"):
        runner._run_stacks(_FakeRay(), stacks, workers=2, progress=False, desc="runs",
                           split=False)
    assert not any((Path(t[2]) / runner.SPLIT_FLAG).exists() for t in todo)


def test_a_split_stack_stops_at_a_checkpoint_and_each_seed_goes_on_alone(
        params: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """D113 with real training: each seed of a 2-seed stack sees its split flag at episode 3
    and stops right after its checkpoint at episode 2 (batches of 2); _train_task then resumes
    each alone, and every run equals the seed trained alone from the start."""
    from aamrepro.orchestration import runner

    over = yaml.safe_load(params.read_text())
    over["train"].update(parallel_episodes=2, checkpoint_every=2)
    params.write_text(yaml.safe_dump(over, sort_keys=False))
    specs = [s for s in study_runs(params) if s.study == "primary"]
    stack = [(training_config(s.cfg).to_dict(), s.seed, str(tmp_path / s.key), s.key,
              ["primary"]) for s in specs]
    real = runner._split_watch

    def watch(c: Config, seeds: list[int], dirs: list[str]):  # noqa: ANN202
        inner = real(c, seeds, dirs)
        by_seed = dict(zip(seeds, dirs))

        def on_episode(info: dict) -> None:
            if info["episode"] == 3:  # the sweep asks while the seed flies episodes 3-4
                (Path(by_seed[info["seed"]]) / runner.SPLIT_FLAG).write_text("split\n")
            inner(info)
        return on_episode

    monkeypatch.setattr(runner, "_split_watch", watch)
    facts = runner._train_stack_task(stack)
    assert [(f["split"], f["after_episode"]) for f in facts] == [(True, 2), (True, 2)]
    assert not any((Path(t[2]) / runner.SPLIT_FLAG).exists() for t in stack)
    assert not any((Path(t[2]) / "run.json").exists() for t in stack)
    for task, s in zip(stack, specs):
        done = runner._train_task(*task)
        assert done["resumed_from_episode"] == 2
        alone = train(training_config(s.cfg), s.seed, tmp_path / f"alone{s.seed}",
                      progress=False)
        assert files(Path(task[2])) == files(alone.out_dir), s.seed


def test_a_killed_stack_resumes_through_the_runner(params: Path, tmp_path: Path) -> None:
    """The primary study's two seeds train as one stack (local: no Ray); a stack killed after
    its checkpoints resumes in train_runs, and every run equals the run trained alone."""
    from aamrepro.learn.train import train_stack

    specs = [s for s in study_runs(params) if s.study == "primary"]
    cfg = training_config(specs[0].cfg)
    store = tmp_path / "runs"
    store.mkdir()

    class Killed(RuntimeError):
        pass

    def kill(info: dict) -> None:
        if info["episode"] == 5:
            raise Killed

    with pytest.raises(Killed):
        train_stack(cfg, [s.seed for s in specs], [store / s.key for s in specs],
                    progress=False, on_episode=kill)
    done = train_runs(specs, store, progress=False, local=True)
    for s in specs:
        meta = json.loads((done[s.key] / "run.json").read_text())
        assert set(meta["training"]) == {"episodes"}  # session facts live in timing.json
        timing = json.loads((done[s.key] / "timing.json").read_text())
        assert timing["resumed_from_episode"] == 3
        assert timing["stack_seeds"] == [1, 2]
        alone = train(training_config(s.cfg), s.seed, tmp_path / f"alone{s.seed}",
                      progress=False)
        assert files(done[s.key]) == files(alone.out_dir)


def test_a_diverged_seed_does_not_strand_its_stack(monkeypatch: pytest.MonkeyPatch) -> None:
    """A seed that diverges inside a stack: every run of the stack is then trained alone (a
    finished one resumes from its checkpoint and gets its run.json), and the divergence is
    raised after the others, as for lone runs."""
    from aamrepro.learn.train import TrainingDiverged
    from aamrepro.orchestration import runner

    def diverge(*_a: object, **_k: object) -> None:
        raise TrainingDiverged("seed 2 diverged", {})

    alone: list[int] = []

    def one(cfg: dict, seed: int, out: str, key: str, studies: list) -> dict:
        alone.append(seed)
        if seed == 2:
            raise TrainingDiverged("seed 2 diverged", {})
        return {"key": key}

    cfg = training_config(Config()).to_dict()
    stack = [(cfg, s, f"/nonexistent/{s}", runner.run_key(Config.from_dict(cfg)), ["p"])
             for s in (1, 2, 3)]
    monkeypatch.setattr(runner, "_train_stack_when_free", diverge)
    monkeypatch.setattr(runner, "_train_task", one)
    with pytest.raises(TrainingDiverged, match="seed 2"):
        runner._train_stack_task(stack)
    assert alone == [1, 2, 3]
