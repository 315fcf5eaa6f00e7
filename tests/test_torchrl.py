"""The corridor env through TorchRL's ``PettingZooWrapper`` (issue 14 item 4): specs, action
masks, dead-agent masks, and the independent-DQN example of ``examples/torchrl_idqn.py`` run
tiny. Skipped where torchrl is not installed (the ``marl`` extra of pyproject.toml)."""

from __future__ import annotations

import importlib.util
import math
import warnings
from pathlib import Path
from types import ModuleType

import pytest

torchrl = pytest.importorskip(
    "torchrl", reason="torchrl is not installed: pip install -c constraints.txt -e '.[marl]'")
pytest.importorskip("tensordict", reason="tensordict is not installed (extra 'marl')")

import torch  # noqa: E402
from torchrl.envs import PettingZooWrapper  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

from aamrepro import make_env  # noqa: E402
from aamrepro.config import EnvConfig  # noqa: E402
from aamrepro.sim.env import STATUS_NAMES  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NO_LANDING = [a for a in range(14) if a not in (4, 5)]


def _example() -> ModuleType:
    path = ROOT / "examples" / "torchrl_idqn.py"
    spec = importlib.util.spec_from_file_location("torchrl_idqn_example", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _wrap(**kw: object) -> PettingZooWrapper:
    cfg = EnvConfig().replace(horizon=12)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested")
        return PettingZooWrapper(make_env(2, 3, seed=0, config=cfg, **kw), use_mask=True,
                                 done_on_any=False, seed=0)


def test_wrapper_specs_and_masks() -> None:
    env = _wrap(normalize_obs=True, allowed_actions=NO_LANDING)
    assert env.group_map == {"evtol": ["evtol_0", "evtol_1"], "uav": ["uav_0", "uav_1", "uav_2"]}
    check_env_specs(env)  # infos are numeric: every key became a tensor spec
    td = env.reset()
    allowed = torch.tensor([a in NO_LANDING for a in range(14)])
    for g, n in (("evtol", 2), ("uav", 3)):
        assert td[g, "observation"].shape == (n, 28)
        assert torch.equal(td[g, "action_mask"], allowed.expand(n, 14))
        assert td[g, "mask"].all()
        assert (td[g, "info", "status"] == STATUS_NAMES.index("active")).all()
        assert (td[g, "observation"].abs() <= 10).all()
    # random actions drawn from the masked action spec never pick a landing for a live agent
    roll = env.rollout(40, break_when_any_done=False)
    for g in env.group_map:
        live = roll[g, "mask"]
        assert live.any()
        assert set(roll[g, "action"][live].tolist()) <= set(NO_LANDING)
    env.close()


def test_dead_agents_are_masked_and_episode_ends_when_all_are_done() -> None:
    env = _wrap()  # all 14 actions: random landings end agents early
    torch.manual_seed(0)
    roll = env.rollout(60, break_when_any_done=False)
    done = roll["next", "done"].squeeze(-1)
    assert done.any()
    first = int(done.nonzero()[0])
    for g in env.group_map:
        # an agent that finished is masked out from the next step until the episode ends
        mask = roll[g, "mask"][: first + 1]
        assert (mask[:-1] >= mask[1:]).all()
        assert roll["next", g, "done"][first].all()
    # the step after the end starts a new episode with everyone flying again
    if first + 1 < roll.shape[0]:
        assert all(roll[g, "mask"][first + 1].all() for g in env.group_map)
    env.close()


def test_idqn_example_runs_tiny() -> None:
    ex = _example()
    kw = dict(steps=60, n_evtol=1, n_uav=2, seed=3, allowed_actions=NO_LANDING, horizon=10,
              hidden=16, batch_size=16, learning_starts=16, target_every=10)
    out = ex.run(**kw)
    assert out["steps"] == 60 and out["episodes"] >= 4
    assert set(out["updates"]) == {"evtol", "uav"}
    assert all(n > 0 for n in out["updates"].values())
    assert all(math.isfinite(v) for v in out["loss"].values())
    assert all(math.isfinite(v) for v in out["return"].values())
    assert out["actions"] and set(out["actions"]) <= set(NO_LANDING)
    assert ex.run(**kw) == out  # seeded: the same run twice
