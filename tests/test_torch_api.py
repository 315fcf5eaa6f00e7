"""The torch API that the fast learner (aamrepro.learn.dqn.DQNLearner) relies on.

The learner uses public torch only: tensor ops with ``out=`` for the forward and the
hand-written backward, and ``torch.optim.adam.adam(fused=True)`` -- the functional Adam that
``torch.optim.Adam(fused=True).step()`` runs, in ``torch.optim.adam.__all__`` -- for the update
(:func:`aamrepro.learn.dqn.functional_adam` checks it once per process). Where that function
is missing or takes other arguments, the learner warns and steps a ``torch.optim.Adam(fused=True)``
over the same rows instead. These tests fail loudly when

* this torch no longer offers the functional Adam as the learner calls it (the learner would
  still be right, through the fallback, but slower: update ``DQNLearner._adam``);
* the learner's source takes up a private torch API (``torch._*``, ``torch.ops``) again;
* the installed torch lies outside the range ``pyproject.toml`` declares;
* the fallback stops matching the main path bit for bit (weights, moments, step counts),
  also across a checkpoint (``state_dict`` / ``load_state_dict``).

That the fast learner equals the textbook update :class:`aamrepro.learn.reference.PlainDQN`
(nn.Module, autograd, ``torch.optim.Adam``) after N updates, batch by batch and through the
replay buffers, is tested in tests/test_learn_reference.py; since the fallback is bit-identical
to the main path here, that test covers both.
"""

from __future__ import annotations

import inspect
import re
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from aamrepro.config import DQNConfig
from aamrepro.learn import dqn
from aamrepro.learn.dqn import OBS_DIM, DQNLearner, ReplayBuffer

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py

ROOT = Path(__file__).resolve().parents[1]


def make_learner(**cfg: object) -> DQNLearner:
    scales = np.linspace(0.5, 2.0, 2 * OBS_DIM, dtype=np.float32).reshape(2, OBS_DIM)
    return DQNLearner(scales, DQNConfig(**cfg), torch.Generator().manual_seed(3))


def fallback_learner(monkeypatch: pytest.MonkeyPatch, **cfg: object) -> DQNLearner:
    """A learner built as on a torch without a usable functional Adam."""
    with monkeypatch.context() as m:
        m.setattr(dqn, "functional_adam", lambda: None)
        with pytest.warns(RuntimeWarning, match=r"torch\.optim\.Adam\(fused=True\) instead"):
            lrn = make_learner(**cfg)
    assert lrn._optimizer is not None
    return lrn


def filled_buffers(n: tuple[int, int] = (600, 600)) -> list[ReplayBuffer]:
    rng = np.random.default_rng(2)
    bufs = []
    for size in n:
        b = ReplayBuffer(1000)
        b.add_batch(rng.standard_normal((size, OBS_DIM)), rng.integers(0, 14, size),
                    rng.standard_normal(size), rng.standard_normal((size, OBS_DIM)),
                    rng.random(size) < 0.2)
        bufs.append(b)
    return bufs


def state_bits(lrn: DQNLearner) -> dict[str, torch.Tensor]:
    """Weights, targets, moments and step counts as raw bits (torch.equal would take
    -0.0 == 0.0)."""
    return {"rows": lrn.rows.view(torch.int32).clone(),
            "exp_avg": lrn.exp_avg.view(torch.int32).clone(),
            "exp_avg_sq": lrn.exp_avg_sq.view(torch.int32).clone(),
            "steps": torch.stack(lrn.adam_steps).clone()}


def assert_same_bits(a: DQNLearner, b: DQNLearner) -> None:
    for (name, x), y in zip(state_bits(a).items(), state_bits(b).values()):
        assert torch.equal(x, y), f"{name} differs between the two Adam paths"


def test_functional_adam_is_usable_on_this_torch() -> None:
    fn = dqn.functional_adam()
    if fn is None:
        pytest.fail(f"torch {torch.__version__}: torch.optim.adam.adam is missing, lacks one of "
                    f"{sorted(dqn._ADAM_ARGS)} or does not run fused=True on the CPU. The "
                    "learner falls back to torch.optim.Adam(fused=True) (same numbers, about "
                    "15-20 % slower per update): adapt DQNLearner._adam to this torch.")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the fast path warns about nothing
        lrn = make_learner()
    assert lrn._optimizer is None and lrn._adam_fn is fn


def test_learner_uses_no_private_torch_api() -> None:
    """DQNLearner's code names no ``torch._*`` function and no ``torch.ops`` operator (they are
    not covered by torch's compatibility promises; the package once called
    ``torch._fused_adam_`` and ``aten.threshold_backward`` directly, which tied it to one
    release)."""
    src = inspect.getsource(DQNLearner) + inspect.getsource(dqn.functional_adam)
    code = "\n".join(line.split("#", 1)[0] for line in src.splitlines())
    found = sorted(set(re.findall(r"\btorch\.(?:_(?!_)\w+|ops\b)", code)))
    assert not found, f"private torch API in DQNLearner: {found}"


def test_installed_torch_is_in_the_declared_range() -> None:
    requirement = pytest.importorskip("packaging.requirements").Requirement
    version = pytest.importorskip("packaging.version").Version
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    (torch_req,) = [requirement(d) for d in deps if requirement(d).name == "torch"]
    installed = version(torch.__version__).base_version  # 2.13.0+cpu -> 2.13.0
    assert torch_req.specifier.contains(installed), (
        f"torch {torch.__version__} is outside pyproject.toml's {torch_req}; the learner's API "
        "use was checked only inside it")
    lock = (ROOT / "constraints.txt").read_text()
    pinned = re.search(r"^torch==(\S+)", lock, re.MULTILINE)
    assert pinned and torch_req.specifier.contains(pinned.group(1)), \
        "constraints.txt's torch lies outside pyproject.toml's range"


@pytest.mark.parametrize("cfg", [{}, {"grad_clip": 0.05}], ids=["plain", "grad-clip"])
def test_fallback_optimizer_is_bit_identical_to_functional_adam(
        monkeypatch: pytest.MonkeyPatch, cfg: dict) -> None:
    """The fallback ``torch.optim.Adam(fused=True)`` and the functional Adam give the same bits,
    also while one policy is not learning yet (its row and Adam state must not move)."""
    fast, slow = make_learner(learning_starts=300, **cfg), fallback_learner(
        monkeypatch, learning_starts=300, **cfg)
    bufs = filled_buffers((600, 100))  # policy 1 below learning_starts at first
    rng_fast, rng_slow = np.random.default_rng(5), np.random.default_rng(5)
    for step in range(30):
        if step == 10:  # policy 1 becomes ready
            data = np.random.default_rng(3)
            bufs[1].add_batch(data.standard_normal((400, OBS_DIM)), data.integers(0, 14, 400),
                              data.standard_normal(400), data.standard_normal((400, OBS_DIM)),
                              data.random(400) < 0.2)
        if step == 20:
            fast.sync_target()
            slow.sync_target()
        np.testing.assert_array_equal(fast.update(bufs, rng_fast), slow.update(bufs, rng_slow))
        if step == 5:
            assert fast.n_updates.tolist() == [6, 0]
            assert float(slow.adam_steps[1]) == 0.0 and not slow.exp_avg[1].any()
    assert fast.n_updates.tolist() == slow.n_updates.tolist() == [30, 20]
    assert_same_bits(fast, slow)


def test_fallback_optimizer_resumes_from_a_checkpoint(monkeypatch: pytest.MonkeyPatch) -> None:
    """``load_state_dict`` copies into the tensors the fallback optimiser's state is a view of:
    a resumed fallback learner continues exactly as an uninterrupted fast one."""
    bufs = filled_buffers()
    fast, first = make_learner(), fallback_learner(monkeypatch)
    rng_fast, rng_slow = np.random.default_rng(7), np.random.default_rng(7)
    for _ in range(8):
        fast.update(bufs, rng_fast)
        first.update(bufs, rng_slow)
    resumed = fallback_learner(monkeypatch)
    resumed.load_state_dict(first.state_dict())
    for _ in range(8):
        fast.update(bufs, rng_fast)
        resumed.update(bufs, rng_slow)
    assert_same_bits(fast, resumed)
