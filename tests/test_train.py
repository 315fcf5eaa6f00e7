"""aamrepro.learn.train and the ``train`` CLI: protocol, outputs, determinism, resume, bad input.

Every run here is tiny (a few episodes of 2-4 aircraft per type, 8 steps, learning after 16
transitions) so the whole file takes seconds.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
import yaml

from aamrepro.config import Config, ConfigError
from aamrepro.learn.dqn import epsilon, load_policy
from aamrepro.learn.train import (
    CHECKPOINT_NAME,
    LOG_COLUMNS,
    TIMING_KEYS,
    CheckpointMismatch,
    PhaseTimer,
    train,
)
from aamrepro.orchestration.cli import load_params, main

ROOT = Path(__file__).resolve().parents[1]


pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py


def tiny_config(**train_changes: object) -> Config:
    cfg = Config()
    env = cfg.env.replace(horizon=8, traffic=cfg.env.traffic.replace(train_count_min=2,
                                                                     train_count_max=4))
    dqn = cfg.dqn.replace(learning_starts=16, buffer_capacity=300, batch_size=16,
                          target_sync_episodes=2)
    tr = cfg.train.replace(**{"episodes": 6, "checkpoint_every": 3, "convergence_window": 2,
                              "convergence_lag": 1, **train_changes})
    return cfg.replace(env=env, dqn=dqn, train=tr)


def run(tmp: Path, name: str, cfg: Config | None = None, seed: int = 0, **kw: object):  # noqa: ANN201
    return train(cfg or tiny_config(), seed, tmp / name, progress=False, **kw)


def policy_tensors(out: Path) -> dict[str, torch.Tensor]:
    tensors = {}
    for kind in ("uav", "evtol"):
        sd = torch.load(out / f"policy_{kind}.pt", weights_only=True)["state_dict"]
        tensors.update({f"{kind}.{k}": v for k, v in sd.items()})
    return tensors


# ------------------------------------------------------------------------ protocol, outputs
def test_train_writes_every_output(tmp_path: Path) -> None:
    timer = PhaseTimer()
    res = run(tmp_path, "a", profiler=timer)
    out = tmp_path / "a"
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["policy_uav.pt", "policy_evtol.pt", "train_log.csv",
                            "metrics.json", CHECKPOINT_NAME, "timing.json",
                            ".lock"])  # no temp file; the OS lock stays (D64)
    log = pd.read_csv(out / "train_log.csv")
    assert tuple(log.columns) == LOG_COLUMNS
    assert log["episode"].tolist() == [1, 2, 3, 4, 5, 6]
    np.testing.assert_allclose(log["epsilon"], epsilon(np.arange(1, 7), Config().dqn))
    np.testing.assert_allclose(log["total_reward"], log["reward_uav"] + log["reward_evtol"])
    assert (log["n_agents"] == log["n_uav"] + log["n_evtol"]).all()
    assert log["n_uav"].between(2, 4).all() and log["n_evtol"].between(2, 4).all()
    assert log["steps"].between(1, 8).all()
    assert (log["updates_uav"] > 0).any() and (log["updates_evtol"] > 0).any()
    # one gradient step per policy per environment step once the buffer holds 16 transitions
    assert (log["updates_uav"] <= log["steps"]).all()
    assert log["updates_uav"].sum() == res.learner.n_updates[0]
    metrics = json.loads((out / "metrics.json").read_text())
    # the session facts live in timing.json (D98), the rest as returned
    timing = json.loads((out / "timing.json").read_text())
    assert {k: v for k, v in res.metrics.items() if k not in TIMING_KEYS} == metrics
    assert all(timing[k] == res.metrics[k] for k in TIMING_KEYS)
    assert timing["checkpoint_episode"] == 6 and "wall_time_s" not in metrics
    assert "wall_time_s" not in torch.load(out / CHECKPOINT_NAME, weights_only=True)
    assert metrics["episodes"] == 6 and metrics["converged"] in (True, False)
    ma = log["total_reward"].rolling(2).mean()
    assert metrics["final_moving_average"] == pytest.approx(ma.iloc[-1])
    assert metrics["relative_change"] == pytest.approx(
        abs(ma.iloc[-1] - ma.iloc[-2]) / abs(ma.iloc[-2]))
    for kind, k in (("uav", 0), ("evtol", 1)):
        payload = torch.load(out / f"policy_{kind}.pt", weights_only=True)
        assert payload["kind"] == kind and payload["config"]["dqn"]["batch_size"] == 16
        net = load_policy(out / f"policy_{kind}.pt")
        obs = np.random.default_rng(0).standard_normal((4, 28)).astype(np.float32)
        with torch.no_grad():
            np.testing.assert_allclose(net(torch.from_numpy(obs)).numpy(),
                                       res.learner.q_values(k, obs), rtol=1e-5, atol=1e-5)
    assert set(timer.seconds) >= {"reset", "observe", "act", "env_step", "learn"}
    assert sum(timer.shares().values()) == pytest.approx(1.0)


def test_transitions_terminal_vs_truncated(tmp_path: Path) -> None:
    """Agents that left store S' = 0 and d = True; at the horizon T, d = False (bootstrap)."""
    cfg = tiny_config(episodes=3)
    cfg = cfg.replace(dqn=cfg.dqn.replace(buffer_capacity=5000, learning_starts=10_000))
    res = run(tmp_path, "t", cfg)
    ck = torch.load(res.paths["checkpoint"], weights_only=True)
    log = res.read_log()
    for k, buf in enumerate(ck["buffers"]):
        term = buf["terminal"].numpy()
        zero_next = (buf["next_obs"].numpy() == 0).all(axis=1)
        assert term.any() and (~term).any()
        np.testing.assert_array_equal(zero_next, term)  # S' = 0 exactly for terminal ones
        n_agents = log["n_uav" if k == 0 else "n_evtol"].sum()
        assert len(term) >= n_agents  # every aircraft wrote at least one transition
    assert (res.learner.n_updates == 0).all()  # below learning_starts nothing learns


def test_target_sync_cadence(tmp_path: Path) -> None:
    seen = []

    def check(info: dict) -> None:
        lrn = info["learner"]
        seen.append((info["episode"], torch.equal(lrn.target, lrn.params),
                     int(lrn.n_updates.sum())))

    run(tmp_path, "s", on_episode=check)
    for episode, synced, updates in seen:
        if episode % 2 == 0:
            assert synced, episode  # theta^- <- theta after every 2nd episode
        elif updates > 0 and episode > 1:
            assert not synced, episode  # between syncs the online network moves away


def test_train_every_thins_gradient_steps(tmp_path: Path) -> None:
    """dqn.train_every = 2: gradient steps only on episode steps _t with _t % 2 == 0."""
    counts = {}
    for te in (1, 2):
        cfg = tiny_config()
        cfg = cfg.replace(dqn=cfg.dqn.replace(train_every=te))
        res = run(tmp_path, f"te{te}", cfg)
        log = res.read_log()
        for kind, k in (("uav", 0), ("evtol", 1)):
            assert log[f"updates_{kind}"].sum() == res.metrics["gradient_steps"][kind]
            assert res.metrics["gradient_steps"][kind] == res.learner.n_updates[k]
            # at most one per train_every-th step of the episode: ceil(steps / te)
            assert (log[f"updates_{kind}"] <= -(-log["steps"] // te)).all()
        counts[te] = np.array([res.metrics["gradient_steps"][kind] for kind in ("uav", "evtol")])
    assert (counts[1] > 0).all() and (counts[2] > 0).all()
    ratio = counts[2] / counts[1]
    assert ((ratio > 0.4) & (ratio < 0.6)).all(), counts  # about half


@pytest.mark.parametrize("preset, sigma", [("paper", 20.0), ("ideal", 0.0)])
def test_surveillance_preset_meaning_is_shared(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                               preset: str, sigma: float) -> None:
    """D33: 'paper' keeps the configured env.surveillance, 'ideal' zeroes it, everywhere."""
    import aamrepro.learn.train as train_mod
    from aamrepro.config import apply_surveillance
    from aamrepro.evaluation.grid import simulator_for
    from aamrepro.sim.core import Simulator
    from aamrepro.sim.env import make_env

    cfg = tiny_config(episodes=1, surveillance=preset)
    cfg = cfg.replace(env=cfg.env.replace(
        surveillance=cfg.env.surveillance.replace(sigma_pos_self_m=20.0)))
    assert apply_surveillance(cfg.env, preset).surveillance.sigma_pos_self_m == sigma
    assert simulator_for(cfg, preset).cfg.surveillance.sigma_pos_self_m == sigma
    assert simulator_for(cfg.env, preset).cfg.surveillance.sigma_pos_self_m == sigma
    env = make_env(2, 2, surveillance=preset, config=cfg)
    assert env.sim.cfg.surveillance.sigma_pos_self_m == sigma
    built: list[Simulator] = []

    class Recording(Simulator):
        def __init__(self, *a: object, **kw: object) -> None:
            super().__init__(*a, **kw)
            built.append(self)

    monkeypatch.setattr(train_mod, "Simulator", Recording)
    run(tmp_path, preset, cfg)
    assert built and all(s.cfg.surveillance.sigma_pos_self_m == sigma for s in built)
    with pytest.raises(ConfigError, match="'ideal'.*'paper'"):
        apply_surveillance(cfg.env, "foggy")


def test_parallel_episodes_departure(tmp_path: Path) -> None:
    cfg = tiny_config(episodes=5, parallel_episodes=2)
    res = run(tmp_path, "p", cfg)
    log = res.read_log()
    assert log["episode"].tolist() == [1, 2, 3, 4, 5]
    # per_episode: 2 gradient steps per policy per batched step (1 in the last, single batch)
    per_batch = log.groupby((log["episode"] - 1) // 2)["updates_uav"].first()
    steps = log.groupby((log["episode"] - 1) // 2)["steps"].max()
    assert (per_batch <= 2 * steps).all() and per_batch.max() > steps.max()
    one = run(tmp_path, "p1", tiny_config(episodes=4, parallel_episodes=2,
                                          parallel_grad_steps="per_batch"))
    lg = one.read_log()
    assert (lg["updates_uav"] <= lg.groupby((lg["episode"] - 1) // 2)["steps"]
            .transform("max")).all()


def test_no_landing_ablation_never_lands(tmp_path: Path) -> None:
    """dqn.allowed_actions without 4 and 5 (docs/deviations.md D13): no aircraft ever lands,
    no landing enters a buffer, and the saved policies carry the set; the default run, with
    nearly random actions early on, does land."""
    no_landing = [a for a in range(14) if a not in (4, 5)]
    base = tiny_config(episodes=6, parallel_episodes=2)
    cfg = base.replace(dqn=base.dqn.replace(allowed_actions=no_landing))
    res = run(tmp_path, "nl", cfg, seed=2)
    log = res.read_log()
    assert (log["landings"] == 0).all()
    assert (log["updates_uav"] > 0).any()  # it did learn
    ck = torch.load(res.paths["checkpoint"], weights_only=True)
    for buf in ck["buffers"]:
        assert len(buf["action"]) > 0 and not np.isin(buf["action"].numpy(), (4, 5)).any()
    for kind in ("uav", "evtol"):
        payload = torch.load(tmp_path / "nl" / f"policy_{kind}.pt", weights_only=True)
        assert payload["allowed_actions"] == no_landing
        assert payload["config"]["dqn"]["allowed_actions"] == no_landing
        assert load_policy(tmp_path / "nl" / f"policy_{kind}.pt").allowed_actions == tuple(
            no_landing)
    default = run(tmp_path, "all", base, seed=2).read_log()
    assert default["landings"].sum() > 0


# ------------------------------------------------------------------------ determinism, resume
def test_same_seed_same_run(tmp_path: Path) -> None:
    a, b = run(tmp_path, "a", seed=5), run(tmp_path, "b", seed=5)
    c = run(tmp_path, "c", seed=6)
    assert (tmp_path / "a/train_log.csv").read_bytes() == (tmp_path / "b/train_log.csv"
                                                           ).read_bytes()
    ta, tb = policy_tensors(tmp_path / "a"), policy_tensors(tmp_path / "b")
    assert all(torch.equal(ta[k], tb[k]) for k in ta)
    assert torch.equal(a.learner.rows, b.learner.rows)
    assert (tmp_path / "a/train_log.csv").read_bytes() != (tmp_path / "c/train_log.csv"
                                                           ).read_bytes()
    assert not torch.equal(a.learner.params, c.learner.params)


class Killed(RuntimeError):
    pass


def test_resume_after_kill_is_bit_identical(tmp_path: Path) -> None:
    cfg = tiny_config(episodes=8, checkpoint_every=3)
    full = run(tmp_path, "full", cfg, seed=1)

    def kill(info: dict) -> None:
        if info["episode"] == 5:  # after the checkpoint at 3, mid-way to the next one
            raise Killed

    with pytest.raises(Killed):
        run(tmp_path, "cut", cfg, seed=1, on_episode=kill)
    cut = tmp_path / "cut"
    assert not (cut / "train_log.csv").exists()  # final outputs appear only at the end
    assert len(pd.read_csv(cut / "train_log.partial.csv")) == 5
    assert torch.load(cut / CHECKPOINT_NAME, weights_only=True)["episode"] == 3
    resumed = train(cfg, 1, cut, resume=True, progress=False)
    assert resumed.metrics["resumed_from_episode"] == 3
    assert (cut / "train_log.csv").read_bytes() == (tmp_path / "full/train_log.csv"
                                                    ).read_bytes()
    tf, tc = policy_tensors(tmp_path / "full"), policy_tensors(cut)
    assert all(torch.equal(tf[k], tc[k]) for k in tf)
    assert torch.equal(full.learner.rows, resumed.learner.rows)
    assert torch.equal(full.learner.exp_avg_sq, resumed.learner.exp_avg_sq)
    ck_full = torch.load(tmp_path / "full" / CHECKPOINT_NAME, weights_only=True)
    ck_cut = torch.load(cut / CHECKPOINT_NAME, weights_only=True)
    for name in ("scenario", "flight", "explore", "replay"):
        assert ck_full["rng"][name] == ck_cut["rng"][name]
    assert torch.equal(ck_full["rng"]["torch"], ck_cut["rng"]["torch"])
    for bf, bc in zip(ck_full["buffers"], ck_cut["buffers"]):
        assert all(torch.equal(bf[k], bc[k]) for k in ("obs", "next_obs", "action", "reward",
                                                          "terminal"))
    skip = {"wall_time_s", "episodes_per_s", "resumed_from_episode"}
    assert ({k: v for k, v in full.metrics.items() if k not in skip}
            == {k: v for k, v in resumed.metrics.items() if k not in skip})
    # extending a finished run: resume with more episodes continues from its last checkpoint
    longer = train(tiny_config(episodes=10, checkpoint_every=3), 1, cut, resume=True,
                   progress=False)
    assert longer.read_log()["episode"].tolist() == list(range(1, 11))


def test_resume_rejects_a_different_config(tmp_path: Path) -> None:
    run(tmp_path, "r", tiny_config(episodes=3))
    other = tiny_config(episodes=3)
    other = other.replace(dqn=other.dqn.replace(lr=1e-3))
    with pytest.raises(ConfigError, match="dqn.lr"):
        train(other, 0, tmp_path / "r", resume=True, progress=False)
    with pytest.raises(ValueError, match="seed"):
        train(tiny_config(episodes=3), 9, tmp_path / "r", resume=True, progress=False)


def test_resume_mismatch_raises_checkpoint_mismatch(tmp_path: Path) -> None:
    """Only a checkpoint that cannot be continued raises CheckpointMismatch (a ConfigError, so
    a ValueError): 02_train retrains afresh on it and on nothing else."""
    run(tmp_path, "m", tiny_config(episodes=3))
    with pytest.raises(CheckpointMismatch, match="seed") as info:
        train(tiny_config(episodes=3), 9, tmp_path / "m", resume=True, progress=False)
    assert isinstance(info.value, ConfigError) and isinstance(info.value, ValueError)
    other = tiny_config(episodes=3)
    with pytest.raises(CheckpointMismatch, match="dqn.lr"):
        train(other.replace(dqn=other.dqn.replace(lr=1e-3)), 0, tmp_path / "m", resume=True,
              progress=False)
    with pytest.raises(CheckpointMismatch, match="below"):
        train(tiny_config(episodes=2), 0, tmp_path / "m", resume=True, progress=False)
    assert (tmp_path / "m" / CHECKPOINT_NAME).exists()  # nothing was deleted


def test_resume_without_checkpoint_starts_afresh(tmp_path: Path) -> None:
    a = run(tmp_path, "x", tiny_config(episodes=3), resume=True)
    assert a.metrics["resumed_from_episode"] == 0 and a.metrics["episodes"] == 3


def test_missing_parent_directory(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="parent directory"):
        train(tiny_config(), 0, tmp_path / "nope" / "out", progress=False)


# ------------------------------------------------------------------------ CLI
def write_params(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data))
    return path


def tiny_params() -> dict:
    d = tiny_config().to_dict()
    return {k: d[k] for k in ("env", "dqn", "train")}


def test_cli_train_runs_with_overrides(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    params = write_params(tmp_path / "params.yaml", {**tiny_params(),
                                                     "pipeline": {"anything": 1}})
    rc = main(["train", "--params", str(params), "--out", str(tmp_path / "o"),
               "--episodes", "3", "--seed", "4", "--no-progress"])
    assert rc == 0
    assert "trained 3 episodes" in capsys.readouterr().out
    assert pd.read_csv(tmp_path / "o/train_log.csv")["episode"].tolist() == [1, 2, 3]
    payload = torch.load(tmp_path / "o/policy_uav.pt", weights_only=True)
    assert payload["seed"] == 4 and payload["config"]["train"]["episodes"] == 3
    # the same sections under a top-level key (--section)
    nested = write_params(tmp_path / "nested.yaml", {"profile": tiny_params()})
    assert main(["train", "--params", str(nested), "--section", "profile", "--out",
                 str(tmp_path / "n"), "--episodes", "2", "--no-progress"]) == 0
    rc = main(["train", "--params", str(params), "--out", str(tmp_path / "o"), "--resume",
               "--episodes", "4", "--seed", "4", "--no-progress"])
    assert rc == 0 and len(pd.read_csv(tmp_path / "o/train_log.csv")) == 4


@pytest.mark.parametrize("data, args, message", [
    ({"train": {"episodez": 3}}, [], r"unknown key\(s\) \['episodez'\] in .*train"),
    ({"dqn": {"lr": -1.0}}, [], r"DQNConfig.lr = -1.0 is out of range"),
    ({}, ["--episodes", "-5"], r"TrainConfig.episodes = -5 is out of range; allowed range "
                               r"\[1, inf\)"),
    ({}, ["--section", "nope"], r"no top-level section 'nope'"),
])
def test_cli_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture, data: dict, args: list,
                       message: str) -> None:
    params = write_params(tmp_path / "p.yaml", data)
    rc = main(["train", "--params", str(params), "--out", str(tmp_path / "o"), *args])
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith("aamrepro: error: ")
    import re
    assert re.search(message, err), err
    assert not (tmp_path / "o").exists()  # nothing was started


def test_cli_missing_paths(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["train", "--out", str(tmp_path / "no" / "such" / "dir")]) == 2
    assert "parent directory" in capsys.readouterr().err
    assert main(["train", "--params", str(tmp_path / "missing.yaml"), "--out",
                 str(tmp_path / "o")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_load_params_reads_the_pipeline_params_file() -> None:
    cfg = load_params(ROOT / "params.yaml")  # config sections + an ignored 'pipeline:' key
    assert cfg.train.episodes == 20_000 and cfg.dqn.batch_size == 64
    assert load_params(None) == Config()


def test_cli_help_explains_every_option() -> None:
    out = subprocess.run([sys.executable, "-m", "aamrepro", "train", "--help"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    for opt in ("--params", "--section", "--out", "--episodes", "--seed", "--checkpoint-every",
                "--parallel-episodes", "--threads", "--resume", "--no-progress"):
        assert opt in out
    top = subprocess.run([sys.executable, "-m", "aamrepro", "--help"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    assert "train" in top


def test_sweep_help_calls_params_required_and_names_no_default() -> None:
    """Issue 21 item 8: `sweep --help` called --params both required and defaulted."""
    out = subprocess.run([sys.executable, "-m", "aamrepro", "sweep", "--help"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    opts = out.split("options:", 1)[1]  # the usage line names --params too
    params = " ".join(opts.split("--params FILE", 1)[1].split("--section", 1)[0].split())
    assert "required" in params and "default" not in params
    train_out = subprocess.run([sys.executable, "-m", "aamrepro", "train", "--help"], cwd=ROOT,
                               capture_output=True, text=True, check=True).stdout
    train_opts = train_out.split("options:", 1)[1]
    assert "required" not in train_opts.split("--params FILE", 1)[1].split("--section", 1)[0]


def test_no_sub_command_help_prints_an_escaped_percent() -> None:
    """Issue 21 item 8: `report --help` printed "95 %%" (a description is not %-formatted)."""
    import argparse

    from aamrepro.orchestration.cli import build_parser

    parser = build_parser()
    subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert {"train", "evaluate", "report", "sweep"} <= set(subs.choices)
    for name, sub in subs.choices.items():
        text = sub.format_help()
        assert "%%" not in text, f"{name} --help prints '%%'"


def test_logs_a_person_can_read(tmp_path: Path, capsys: pytest.CaptureFixture,
                                monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 14 item 7: the progress bar honours TQDM_MININTERVAL (the pipeline sets 10 s), a
    resumed run says so, and the moving average is not shown before its window is full."""
    import aamrepro.learn.train as train_mod

    monkeypatch.setenv("TQDM_MININTERVAL", "7.5")
    bar = train_mod._progress_bar(10, 0, True)
    try:
        assert bar.mininterval == 7.5
    finally:
        bar.close()
    out = tmp_path / "run"
    train(tiny_config(episodes=4, checkpoint_every=2, convergence_window=3), 0, out,
          progress=True)
    first = capsys.readouterr()
    text = first.out + first.err
    assert "resuming" not in text
    assert "MA(1 of 3 episodes)" in text or "MA(2 of 3 episodes)" in text or "MA3=" in text
    train(tiny_config(episodes=6, checkpoint_every=2, convergence_window=3), 0, out,
          resume=True, progress=True)
    again = capsys.readouterr()
    assert "resuming" in again.out and "at episode 4 of 6" in again.out
