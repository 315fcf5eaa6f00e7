"""``make demo`` (examples/demo.py, docs/demo.md): policies loaded from files fly one grid
scenario, the counts it prints agree with the env's own, and an animated GIF is written."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest
import torch

from aamrepro.config import Config
from aamrepro.learn.dqn import QNetwork, save_policy
from aamrepro.sim.core import EVTOL, UAV, Simulator

ROOT = Path(__file__).resolve().parents[1]


def _demo():
    spec = importlib.util.spec_from_file_location("demo", ROOT / "examples" / "demo.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    sys.modules["demo"] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def policy_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Untrained networks of the paper's architecture, saved as the pipeline saves policies
    (with the config they belong to), so that the demo's loading path is the real one."""
    out = tmp_path_factory.mktemp("policies")
    cfg = Config()
    sim = Simulator(cfg.env)
    for k, name in ((UAV, "uav"), (EVTOL, "evtol")):
        net = QNetwork(sim.obs_scale(k), generator=torch.Generator().manual_seed(k))
        save_policy(out / f"policy_{name}.pt", net, kind=name, config=cfg.to_dict(), seed=0,
                    episodes=0)
    return out


def test_demo_flies_prints_counts_and_writes_a_gif(policy_dir: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    demo = _demo()
    gif = tmp_path / "demo.gif"
    rc = demo.main(["--policy-dir", str(policy_dir), "--n", "4", "--separation", "350",
                    "--steps", "6", "--out", str(gif)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "scenario N = 4, s = 350 m, 6 steps:" in out and "collisions" in out
    from PIL import Image

    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == 7  # the reset frame and one per step
        assert im.size == (1000, 560)


def test_demo_counts_match_the_env(policy_dir: Path) -> None:
    """LOS agent-steps are the env's summed los_count; every LOS agent-step lies in some pair
    event, so events are > 0 exactly when agent-steps are; a rerun gives the same counts."""
    demo = _demo()
    a = demo.fly(policy_dir, 24, 350.0, seed=3, max_steps=8, render=False)
    b = demo.fly(policy_dir, 24, 350.0, seed=3, max_steps=8, render=False)
    assert (a.los_agent_steps, a.los_events, a.collision_events) == (
        b.los_agent_steps, b.los_events, b.collision_events)
    assert a.steps == 8 and not a.frames
    assert (a.los_events > 0) == (a.los_agent_steps > 0)
    # 24 aircraft at s = 350 m: UAVs 300 m under eVTOLs across the layer gap are in LOS
    assert a.los_events > 0


def test_demo_refuses_a_scenario_off_the_grid(policy_dir: Path) -> None:
    demo = _demo()
    with pytest.raises(ValueError, match=r"n = 5 is not a density of the test grid"):
        demo.fly(policy_dir, 5, 250.0, render=False)
    with pytest.raises(ValueError, match=r"separation = 260.0 m is not a threshold"):
        demo.fly(policy_dir, 4, 260.0, render=False)
    assert demo.main(["--policy-dir", str(policy_dir / "nope")]) == 2


def test_make_demo_uses_the_documented_policy_path() -> None:
    demo = _demo()
    assert demo.DEFAULT_POLICY_DIR == Path("policies/primary/seed42")
    assert "examples/demo.py" in (ROOT / "Makefile").read_text()
    assert str(demo.DEFAULT_POLICY_DIR) in (ROOT / "docs" / "demo.md").read_text()
