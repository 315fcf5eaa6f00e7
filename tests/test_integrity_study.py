"""Integrity and provenance of the study side (issue 11 items 2, 3, 5, 7, 8).

- an evaluation folder is one unit: written into a sibling temporary folder and swapped in,
  ``meta.json`` holds a SHA-256 of every table (and of itself), ``load_tables`` refuses a
  folder whose files do not match, naming the file (a property test corrupts random bytes);
- provenance: ``meta.json`` records both policy files (hash, kind, allowed actions, training
  config); ``make_policy`` / ``evaluate`` refuse swapped files and policies trained under
  another observation, action or world config unless ``allow_mismatch=True``; the report
  loader refuses an evaluation that does not belong to its study or run;
- cross-field config rules at load time (lane capacity, counts, buffer, epsilon, grids,
  airframe power);
- one-line CLI errors, ``Simulator.reset`` argument checks, notebook bool parameters;
- killing the parent ``evaluate`` process ends its workers.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aamrepro.config import Config, ConfigError
from aamrepro.evaluation.baselines import MaintainPolicy
from aamrepro.evaluation.evaluate import evaluate
from aamrepro.evaluation.tables import TABLES, load_tables
from aamrepro.params import load_config

ROOT = Path(__file__).resolve().parents[1]


def tiny(**evaluate_changes: object) -> Config:
    """The package defaults with a one-scenario grid of two episodes, one worker."""
    cfg = Config()
    ev = {"densities": (4,), "separations_m": (150.0,), "episodes": 2, "workers": 1,
          **evaluate_changes}
    return cfg.replace(evaluate=cfg.evaluate.replace(**ev))


def _run(out: Path, seed: int = 1) -> object:
    return evaluate(MaintainPolicy(), tiny(seed=seed), record_steps=None, progress=False,
                    out_dir=out)


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One evaluated folder (read-only use: copy it before changing anything)."""
    out = tmp_path_factory.mktemp("eval") / "run"
    _run(out)
    return out


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


# --------------------------------------------------------------------------------------------
# 1. the evaluation folder is one unit
# --------------------------------------------------------------------------------------------
def test_meta_records_every_table_hash(folder: Path) -> None:
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["table_sha256"] == {f"{t}.parquet": _sha(folder / f"{t}.parquet")
                                    for t in TABLES}


def test_table_from_another_run_is_refused(tmp_path: Path, folder: Path) -> None:
    other = tmp_path / "other"
    _run(other, seed=2)
    mixed = tmp_path / "mixed"
    shutil.copytree(folder, mixed)
    shutil.copy2(other / "scenarios.parquet", mixed / "scenarios.parquet")
    with pytest.raises(ValueError, match=r"scenarios\.parquet"):
        load_tables(mixed)


@pytest.mark.parametrize("name", ["meta.json", "events.parquet"])
def test_corrupt_file_is_one_line_error_naming_it(tmp_path: Path, folder: Path,
                                                  name: str) -> None:
    bad = tmp_path / "bad"
    shutil.copytree(folder, bad)
    (bad / name).write_bytes(b"\x00garbage\xff" * 3)
    with pytest.raises(ValueError, match=name.replace(".", r"\.")) as info:
        load_tables(bad)
    assert "\n" not in str(info.value)


def test_kill_between_files_leaves_the_previous_folder(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "run"
    first = _run(out, seed=1)
    real = pd.DataFrame.to_parquet
    calls = {"n": 0}

    def dies_on_third(self: pd.DataFrame, *args: object, **kwargs: object) -> object:
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError(28, "No space left on device")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(pd.DataFrame, "to_parquet", dies_on_third)
    with pytest.raises(OSError):
        _run(out, seed=2)
    monkeypatch.undo()
    back = load_tables(out)  # the previous run, whole
    pd.testing.assert_frame_equal(back.scenarios, first.scenarios)
    pd.testing.assert_frame_equal(back.episodes, first.episodes)
    # no temporary folder left; the OS lock's file stays (issue 20, D64)
    assert sorted(p.name for p in tmp_path.iterdir()) == [".run.lock", "run"]


def test_folder_with_foreign_files_is_not_replaced(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="notes.txt"):
        _run(out)
    assert (out / "notes.txt").read_text() == "mine"


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(which=st.sampled_from(["meta.json", *(f"{t}.parquet" for t in TABLES)]),
       start=st.floats(0.0, 1.0, exclude_max=True), length=st.integers(1, 64),
       xor=st.integers(1, 255))
def test_any_corrupted_byte_range_is_refused(tmp_path_factory: pytest.TempPathFactory,
                                             folder: Path, which: str, start: float,
                                             length: int, xor: int) -> None:
    d = tmp_path_factory.mktemp("corrupt") / "run"
    shutil.copytree(folder, d)
    data = bytearray((d / which).read_bytes())
    i = int(start * len(data))
    for k in range(i, min(i + length, len(data))):
        data[k] ^= xor
    (d / which).write_bytes(bytes(data))
    with pytest.raises(ValueError) as info:
        load_tables(d)
    assert "\n" not in str(info.value)


# --------------------------------------------------------------------------------------------
# 2. provenance of the policies
# --------------------------------------------------------------------------------------------
def _policies(d: Path, cfg: Config, kinds: tuple[str, str] = ("uav", "evtol")) -> tuple[Path,
                                                                                       Path]:
    from aamrepro.learn.dqn import QNetwork, save_policy
    from aamrepro.sim.core import Simulator

    sim = Simulator(cfg.env)
    paths = []
    for idx, kind in enumerate(kinds):
        net = QNetwork(sim.obs_scale(idx), obs_dim=sim.obs_dim, hidden=(8,),
                       allowed_actions=cfg.dqn.allowed_actions)
        p = d / f"policy_{('uav', 'evtol')[idx]}.pt"
        save_policy(p, net, kind=kind, config=cfg.to_dict(), seed=0, episodes=1)
        paths.append(p)
    return paths[0], paths[1]


def test_swapped_policy_files_are_refused(tmp_path: Path) -> None:
    from aamrepro.evaluation.factory import make_policy

    cfg = tiny()
    uav, evtol = _policies(tmp_path, cfg)
    with pytest.raises(ValueError, match="evtol"):
        make_policy("dqn", cfg.env, uav_path=evtol, evtol_path=uav)


def test_policies_of_another_world_are_refused_unless_allowed(tmp_path: Path) -> None:
    from aamrepro.evaluation.factory import make_policy

    cfg = tiny()
    trained = cfg.replace(env=cfg.env.replace(corridor=cfg.env.corridor.replace(lane_gap_m=0.0)))
    uav, evtol = _policies(tmp_path, trained)
    with pytest.raises(ValueError, match=r"env\.corridor\.lane_gap_m"):
        pol = make_policy("dqn", cfg.env, uav_path=uav, evtol_path=evtol)
        evaluate(pol, cfg, record_steps=None, progress=False)
    pol = make_policy("dqn", cfg.env, uav_path=uav, evtol_path=evtol, allow_mismatch=True)
    res = evaluate(pol, cfg, record_steps=None, progress=False, allow_mismatch=True,
                   out_dir=tmp_path / "ev")
    assert any("lane_gap_m" in m for m in res.meta["provenance_mismatches"])


def test_policies_of_other_allowed_actions_or_sensing_are_refused(tmp_path: Path) -> None:
    from aamrepro.evaluation.factory import make_policy

    cfg = tiny()
    no_landing = cfg.replace(dqn=cfg.dqn.replace(allowed_actions=(0, 1, 2, 3, *range(6, 14))))
    uav, evtol = _policies(tmp_path, no_landing)
    pol = make_policy("dqn", cfg.env, uav_path=uav, evtol_path=evtol)
    with pytest.raises(ValueError, match=r"dqn\.allowed_actions"):
        evaluate(pol, cfg, record_steps=None, progress=False)
    sensing = cfg.replace(env=cfg.env.replace(sensing=cfg.env.sensing.replace(r_local_m=900.0)))
    (tmp_path / "s").mkdir()
    uav, evtol = _policies(tmp_path / "s", sensing)
    with pytest.raises(ValueError, match=r"env\.sensing"):
        make_policy("dqn", cfg.env, uav_path=uav, evtol_path=evtol)


def test_meta_records_policy_provenance(tmp_path: Path) -> None:
    from aamrepro.evaluation.factory import make_policy

    cfg = tiny()
    uav, evtol = _policies(tmp_path, cfg)
    pol = make_policy("dqn", cfg.env, uav_path=uav, evtol_path=evtol)
    res = evaluate(pol, cfg, record_steps=None, progress=False, out_dir=tmp_path / "ev")
    meta = load_tables(tmp_path / "ev").meta
    assert meta == res.meta
    pols = meta["policies"]
    assert pols["uav"]["sha256"] == _sha(uav) and pols["evtol"]["sha256"] == _sha(evtol)
    assert pols["uav"]["kind"] == "uav" and pols["evtol"]["kind"] == "evtol"
    assert pols["uav"]["allowed_actions"] == list(range(14))
    assert pols["uav"]["config"]["env"]["corridor"]["lane_gap_m"] == 350.0


def _study(tmp_path: Path) -> tuple[Path, Path, Path]:
    params = tmp_path / "params.yaml"
    params.write_text("studies:\n  primary: {title: P, world: v2, overrides: {}, seeds: [42]}\n")
    data, runs = tmp_path / "data", tmp_path / "data" / "runs"
    return params, data, runs


def test_report_refuses_an_evaluation_of_another_config(tmp_path: Path) -> None:
    from aamrepro.orchestration.study_data import load_study_data

    params, data, runs = _study(tmp_path)
    cfg = tiny(seed=5)
    other = cfg.replace(env=cfg.env.replace(horizon=20))
    evaluate(MaintainPolicy(), other, record_steps=None, progress=False, policy_name="dqn",
             out_dir=data / "primary" / "eval" / "dqn_s42")
    with pytest.raises(ValueError, match=r"env\.horizon"):
        load_study_data(params, data, runs)


def test_report_reads_an_evaluation_recorded_before_a_later_field(tmp_path: Path) -> None:
    """An evaluation whose meta.json predates a config.LATER_FIELDS field (here
    env.reward.progress, D80) ran at its default: it belongs to a study at that default and not
    to one that turns the field on."""
    import json

    from aamrepro.evaluation.tables import ProvenanceError, check_belongs, load_tables

    cfg = tiny(seed=5)
    out = tmp_path / "primary" / "eval" / "dqn_s42"
    evaluate(MaintainPolicy(), cfg, record_steps=None, progress=False, policy_name="dqn",
             out_dir=out)
    meta = json.loads((out / "meta.json").read_text())
    del meta["env"]["reward"]["progress"]  # as written by the code before D80
    tables = load_tables(out)
    tables.meta = meta
    check_belongs(tables, cfg, out)  # no error: recorded without it = at its default
    on = cfg.replace(env=cfg.env.replace(reward=cfg.env.reward.replace(progress=True)))
    with pytest.raises(ProvenanceError, match=r"env\.reward\.progress: False vs True"):
        check_belongs(tables, on, out)


def test_report_refuses_an_evaluation_of_other_policy_files(tmp_path: Path) -> None:
    from aamrepro.evaluation.factory import make_policy
    from aamrepro.orchestration.study_data import load_study_data

    params, data, runs = _study(tmp_path)
    cfg = Config()
    run = runs / "k1"
    run.mkdir(parents=True)
    uav, evtol = _policies(run, cfg)
    pd.DataFrame({"episode": [0, 1], "total_reward": [1.0, 2.0]}).to_csv(
        run / "train_log.csv", index=False)
    (runs / "index.json").write_text(json.dumps({"primary": {"42": "k1"}}))
    pol = make_policy("dqn", cfg.env, uav_path=uav, evtol_path=evtol)
    ev_cfg = cfg.replace(evaluate=tiny().evaluate)
    evaluate(pol, ev_cfg, record_steps=None, progress=False,
             out_dir=data / "primary" / "eval" / "dqn_s42")
    # the report reads the study's config from params.yaml: make its grid the evaluated one
    params.write_text(params.read_text() + "evaluate: {densities: [4], separations_m: [150.0], "
                      "episodes: 2, workers: 1}\n")
    assert list(load_study_data(params, data, runs)) == ["primary"]
    from aamrepro.learn.dqn import QNetwork, save_policy

    net = QNetwork(np.ones(28, dtype=np.float32), hidden=(4,))  # the run was retrained
    save_policy(run / "policy_uav.pt", net, kind="uav", config=cfg.to_dict())
    with pytest.raises(ValueError, match="policy_uav.pt"):
        load_study_data(params, data, runs)


# --------------------------------------------------------------------------------------------
# 3. cross-field config rules
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("data", "needles"), [
    ({"env": {"traffic": {"train_count_max": 100}}}, ["train_count_max", "24"]),
    ({"evaluate": {"densities": [4, 60]}}, ["densities", "48"]),
    ({"env": {"traffic": {"train_count_min": 0}}}, ["train_count_min", ">= 1"]),
    ({"dqn": {"buffer_capacity": 10}}, ["buffer_capacity", "batch_size"]),
    ({"dqn": {"learning_starts": 10}}, ["learning_starts", "batch_size"]),
    ({"dqn": {"eps_min": 0.5, "eps_start": 0.1}}, ["eps_min", "eps_start"]),
    ({"evaluate": {"densities": []}}, ["densities", "empty"]),
    ({"evaluate": {"separations_m": [150.0, 150.0]}}, ["separations_m", "150"]),
    ({"evaluate": {"densities": [4, 6, 4]}}, ["densities", "repeats"]),
    ({"env": {"uav": {"s_fp_perp_m2": 10.0}}}, ["uav", "descent power", "s_fp_perp_m2"]),
    ({"env": {"evtol": {"s_fp_perp_m2": 30.0}}}, ["evtol", "descent power"]),
], ids=["capacity", "density_capacity", "count_min", "buffer", "learning_starts", "eps",
        "empty_grid", "dup_sep", "dup_density", "uav_power", "evtol_power"])
def test_cross_field_rules(tmp_path: Path, data: dict, needles: list[str]) -> None:
    import yaml

    p = tmp_path / "params.yaml"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as info:
        load_config(p)
    for needle in needles:
        assert needle in str(info.value), (needle, str(info.value))


def test_capacity_bound_is_the_placement_rule() -> None:
    """The largest admissible count places; one more does not (model §3)."""
    from aamrepro.sim.core import Simulator

    cfg = Config()
    env = cfg.env.replace(traffic=cfg.env.traffic.replace(train_count_max=24))
    sim = Simulator(env)
    sim.reset(np.random.default_rng(0), 24, 24)
    with pytest.raises(ConfigError):
        cfg.env.replace(traffic=cfg.env.traffic.replace(train_count_max=25))


def test_power_rule_agrees_with_the_power_model() -> None:
    """The config's admissibility check and aamrepro.sim.power agree on the descent power."""
    from aamrepro.sim import power as pw

    cfg = Config()
    for area in (0.0056, 0.5, 2.0, 5.0, 6.0, 6.5, 8.0, 10.0):
        af = cfg.env.uav.replace(s_fp_perp_m2=area)
        dyn = cfg.env.dynamics
        vz = np.linspace(0.0, dyn.speed_max_factor * af.nominal_speed_mps
                         * np.sin(np.radians(af.gamma_max_deg)), 257)
        with np.errstate(invalid="ignore"):
            p = pw.descent_power(af, vz)
        bad = bool(np.any(~np.isfinite(p)) or np.any(p < 0))
        try:
            cfg.env.replace(uav=af)
            refused = False
        except ConfigError:
            refused = True
        assert refused == bad, area


# --------------------------------------------------------------------------------------------
# 4. one-line errors
# --------------------------------------------------------------------------------------------
def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "aamrepro", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=120)


def test_cli_corrupt_table_is_one_line(tmp_path: Path, folder: Path) -> None:
    bad = tmp_path / "bad"
    shutil.copytree(folder, bad)
    (bad / "scenarios.parquet").write_bytes(b"PAR1 not really")
    out = _cli(["report", "--eval", str(bad), "--md", str(tmp_path / "r.md"), "--json",
                str(tmp_path / "r.json")], tmp_path)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("aamrepro: error:"), out.stderr
    assert "scenarios.parquet" in lines[0]
    debug = _cli(["--debug", "report", "--eval", str(bad), "--md", str(tmp_path / "r.md"),
                  "--json", str(tmp_path / "r.json")], tmp_path)
    assert debug.returncode != 0 and "Traceback" in debug.stderr


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux /proc")
def test_cli_os_error_is_one_line(tmp_path: Path) -> None:
    """A folder that cannot be written (here /proc, which refuses new folders even to root)
    gives one line, not a traceback."""
    out = _cli(["evaluate", "--policy", "maintain", "--out", "/proc/aamrepro-ev", "--scenarios",
                "4:150", "--episodes", "1", "--workers", "1", "--record-steps", "none",
                "--no-progress"], tmp_path)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("aamrepro: error:"), out.stderr
    assert "Traceback" not in out.stderr and "/proc" in lines[0]


def test_cli_md_equal_to_json_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                         folder: Path) -> None:
    from aamrepro.orchestration.cli import main

    same = str(tmp_path / "r.out")
    assert main(["report", "--eval", str(folder), "--md", same, "--json", same]) == 2
    err = capsys.readouterr().err
    assert "--md" in err and "--json" in err and not Path(same).exists()


def test_reset_refuses_wrong_argument_types() -> None:
    from aamrepro.sim.core import Simulator

    sim = Simulator(Config().env)
    rng = np.random.default_rng(0)
    with pytest.raises(TypeError, match="n_evtol"):
        sim.reset(rng, 2.5, 3)
    with pytest.raises(TypeError, match="rng"):
        sim.reset(0, 2, 3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="separation_m"):
        sim.reset(rng, np.array([2, 2]), np.array([3, 3]), np.array([150.0, 160.0, 170.0]))
    with pytest.raises(ValueError, match="n_uav"):
        sim.reset(rng, 2, -1)
    with pytest.raises(TypeError, match="n_uav"):
        sim.reset(rng, 2, True)
    sim.reset(rng, np.int64(2), 3)  # numpy ints are fine
    sim.reset(rng, np.array([2, 1]), np.array([1, 2]), np.array([150.0, 160.0]))


def test_notebook_bool_parameters_given_as_strings_are_refused() -> None:
    from aamrepro.orchestration.prologue import check_params

    check_params(sweep=False, progress=True)
    with pytest.raises(TypeError, match="sweep"):
        check_params(sweep="False", progress=True)


@pytest.mark.parametrize("nb", ["02_train.py", "03_evaluate_grid.py"])  # bool parameters
def test_notebooks_check_their_bool_parameters(nb: str) -> None:
    text = (ROOT / "notebooks" / nb).read_text()
    assert "check_params(" in text


# --------------------------------------------------------------------------------------------
# 5. killing the parent evaluate process ends its workers
# --------------------------------------------------------------------------------------------
def _children(pid: int) -> set[int]:
    out = set()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            out.add(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = (Path("/proc") / str(pid) / "stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_killing_the_parent_ends_the_workers(tmp_path: Path) -> None:
    script = tmp_path / "ev.py"
    script.write_text(textwrap.dedent("""
        from aamrepro.config import Config
        from aamrepro.evaluation.baselines import RandomPolicy
        from aamrepro.evaluation.evaluate import evaluate
        cfg = Config()
        cfg = cfg.replace(evaluate=cfg.evaluate.replace(episodes=50, workers=2))
        evaluate(RandomPolicy(), cfg, record_steps=None, progress=False)
    """))
    proc = subprocess.Popen([sys.executable, str(script)], cwd=ROOT,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    workers: set[int] = set()
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(workers) < 2:
            workers = _children(proc.pid)
            time.sleep(0.05)
        assert len(workers) >= 2, "the evaluation did not start its workers"
        time.sleep(0.5)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.05)
        alive = [w for w in workers if _alive(w)]
        assert not alive, f"workers {alive} outlived their parent"
    finally:
        for w in workers:
            if _alive(w):
                os.kill(w, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
