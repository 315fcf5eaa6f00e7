"""Seeds as an axis (D81, aamrepro.learn.stack): a seed trained in a stack of S is bit for bit
the seed trained alone, at any S and position; a killed stack resumes bit-identically; the
learner seam trains a run with the textbook learner too.

Runs are tiny (tests/test_train.py's config: a few episodes of 2-4 aircraft per type, 8
steps) with two episodes at once, so that seeds differ in their number of gradient steps per
environment step (``per_episode``) and in when their buffers become ready.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from aamrepro.config import ConfigError
from aamrepro.learn.dqn import DQNLearner
from aamrepro.learn.reference import ReferenceLearner
from aamrepro.learn.seam import Learner
from aamrepro.learn.stack import StackedLearner
from aamrepro.learn.train import CHECKPOINT_NAME, train, train_stack
from tests.test_train import policy_tensors, tiny_config

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py

SEEDS = (3, 4, 5)
#: metrics that are wall-clock facts, not results
CLOCK = {"wall_time_s", "episodes_per_s"}


def cfg(**kw: object):  # noqa: ANN201
    return tiny_config(**{"episodes": 6, "parallel_episodes": 2, **kw})


@pytest.fixture(scope="module")
def alone(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    """Each seed trained alone by train()."""
    root = tmp_path_factory.mktemp("alone")
    for s in SEEDS:
        train(cfg(), s, root / str(s), progress=False)
    return {s: root / str(s) for s in SEEDS}


def assert_same_run(a: Path, b: Path, *, files: bool = True) -> None:
    """Log, policies, metrics and checkpoint of run folders a and b agree bit for bit."""
    assert (a / "train_log.csv").read_bytes() == (b / "train_log.csv").read_bytes()
    ta, tb = policy_tensors(a), policy_tensors(b)
    assert ta.keys() == tb.keys() and all(torch.equal(ta[k], tb[k]) for k in ta)
    ca = torch.load(a / CHECKPOINT_NAME, weights_only=True)
    cb = torch.load(b / CHECKPOINT_NAME, weights_only=True)
    for name in ("params", "target", "exp_avg", "exp_avg_sq", "adam_steps", "n_updates"):
        assert torch.equal(ca["learner"][name], cb["learner"][name]), name
    for name in ("scenario", "flight", "explore", "replay"):
        assert ca["rng"][name] == cb["rng"][name]
    for ba, bb in zip(ca["buffers"], cb["buffers"]):
        assert all(torch.equal(ba[k], bb[k]) for k in ("obs", "next_obs", "action", "reward"))
    if files:  # byte-identical files but for the wall-clock facts
        import json

        ma, mb = (json.loads((p / "metrics.json").read_text()) for p in (a, b))
        assert {k: v for k, v in ma.items() if k not in CLOCK | {"resumed_from_episode"}} == \
            {k: v for k, v in mb.items() if k not in CLOCK | {"resumed_from_episode"}}
        for name in ("policy_uav.pt", "policy_evtol.pt"):
            assert (a / name).read_bytes() == (b / name).read_bytes()


@pytest.mark.parametrize("seeds", [(4,), (5, 3), (3, 4, 5)])
def test_a_seed_in_a_stack_is_the_seed_alone(alone: dict[int, Path], tmp_path: Path,
                                             seeds: tuple[int, ...]) -> None:
    outs = [tmp_path / f"s{s}" for s in seeds]
    results = train_stack(cfg(), seeds, outs, progress=False)
    assert [r.metrics["seed"] for r in results] == list(seeds)
    for s, out in zip(seeds, outs):
        assert_same_run(alone[s], out)
    # the seeds did learn, and differently: the test compares runs that differ
    logs = [(o / "train_log.csv").read_bytes() for o in outs]
    assert len(set(logs)) == len(seeds)
    assert all(r.metrics["gradient_steps"]["uav"] > 0 for r in results)


def test_two_intra_op_threads_change_no_bit(alone: dict[int, Path], tmp_path: Path) -> None:
    """train.torch_threads = 2 for the stacked update (both cores): same numbers (the policy
    files differ only in the config they record)."""
    outs = [tmp_path / "a", tmp_path / "b"]
    train_stack(cfg(torch_threads=2), (3, 5), outs, progress=False)
    for s, out in zip((3, 5), outs):
        assert_same_run(alone[s], out, files=False)


class Killed(RuntimeError):
    pass


def test_a_killed_stack_resumes_bit_identically(alone: dict[int, Path], tmp_path: Path) -> None:
    """Kill seed 3 after episode 5 (checkpoint at 4) and seed 4 after 3 (checkpoint at 2)
    while seed 5 finishes: the stack resumes each from its own episode."""
    c = cfg(checkpoint_every=2)
    ref = tmp_path / "ref"
    train(c, 3, ref, progress=False)
    kill_at = {3: 5, 4: 3}

    def kill(info: dict) -> None:
        if kill_at.get(info["seed"]) == info["episode"]:
            raise Killed

    outs = [tmp_path / str(s) for s in SEEDS]
    with pytest.raises(Killed):
        train_stack(c, SEEDS, outs, progress=False, on_episode=kill)
    assert not (outs[0] / "train_log.csv").exists() and (outs[2] / "train_log.csv").exists()
    episodes = [torch.load(o / CHECKPOINT_NAME, weights_only=True)["episode"] for o in outs]
    assert episodes == [4, 2, 6]
    resumed = train_stack(c, SEEDS, outs, resume=True, progress=False)
    assert [r.metrics["resumed_from_episode"] for r in resumed] == [4, 2, 6]
    assert_same_run(ref, outs[0])
    for s, out in zip(SEEDS[1:], outs[1:]):  # checkpoint_every differs from the alone runs
        assert_same_run(alone[s], out, files=False)


def test_a_stack_resumes_a_checkpoint_written_alone(tmp_path: Path) -> None:
    c = cfg(episodes=8, checkpoint_every=4)
    train(c, 4, tmp_path / "ref", progress=False)
    train(cfg(episodes=4, checkpoint_every=4), 4, tmp_path / "x", progress=False)
    train_stack(c, (4,), [tmp_path / "x"], resume=True, progress=False)
    assert_same_run(tmp_path / "ref", tmp_path / "x")


def test_bad_stacks_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="one folder per seed"):
        train_stack(cfg(), (1, 2), [tmp_path / "a"], progress=False)
    with pytest.raises(ConfigError, match="repeat a folder"):
        train_stack(cfg(), (1, 2), [tmp_path / "a", tmp_path / "a"], progress=False)
    with pytest.raises(ValueError, match="at least one seed"):
        StackedLearner([], cfg().dqn)


def test_the_seam_trains_a_run_with_the_textbook_learner(tmp_path: Path) -> None:
    """Same initial weights and draws; float rounding differs (nn.Linear vs batched rows,
    autograd vs the hand-written backward): on this run every action, reward and count of
    the log is equal, losses agree to 1e-6 relative and weights to 1e-6 (measured: 2e-8
    and 1.5e-8)."""
    c = cfg(parallel_episodes=1)
    fused = train(c, 0, tmp_path / "fused", progress=False)
    ref = train(c, 0, tmp_path / "ref", progress=False, learner=ReferenceLearner)
    assert isinstance(ref.learner, Learner) and isinstance(fused.learner, Learner)
    la, lb = fused.read_log(), ref.read_log()
    counts = [col for col in la.columns if not col.startswith("loss")]
    assert la[counts].equals(lb[counts])
    assert la["updates_uav"].sum() > 0
    for col in ("loss_uav", "loss_evtol"):
        np.testing.assert_allclose(lb[col], la[col], rtol=1e-6)
    ta, tb = policy_tensors(tmp_path / "fused"), policy_tensors(tmp_path / "ref")
    assert any(not torch.equal(ta[k], tb[k]) for k in ta)  # two different computations
    for k in ta:
        torch.testing.assert_close(tb[k], ta[k], rtol=0, atol=1e-6)
    # the reference learner's checkpoint resumes it
    more = train(cfg(parallel_episodes=1, episodes=8), 0, tmp_path / "ref", resume=True,
                 progress=False, learner=ReferenceLearner)
    assert more.metrics["resumed_from_episode"] == 6
    assert isinstance(DQNLearner(np.ones((2, 28)), c.dqn), Learner)
