"""Issue 20 (integrity, second round): the cases of the issue as tables a later round extends.

* :data:`BAD_INPUTS`: (case id, a callable that must raise, the exception type, a fragment the
  one-line message must hold). Add a row per new silent input.
* :data:`NOTICES`: inputs that are accepted with a one-line notice (a warning).
* seals (unsealed files refused by default, an opt-in, the zip CRC), the folder publish
  (never absent, a half-swapped state repaired, one OS lock, a read-only target refused
  before any work), the energy floor, and two real kills (a driver with a local Ray; a
  notebook whose parent dies), each well under 60 s.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import zipfile
from collections.abc import Callable
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
import torch

from aamrepro import files
from aamrepro.config import Config, ConfigError, DQNConfig, EnvConfig
from aamrepro.params import ParamsNotice, load_config, load_yaml
from aamrepro.sim.core import Simulator

ROOT = Path(__file__).resolve().parents[1]


def _params(tmp: Path, text: str) -> Path:
    p = tmp / "params.yaml"
    p.write_text(textwrap.dedent(text))
    return p


def _sim_state() -> tuple[Simulator, object]:
    sim = Simulator(EnvConfig())
    return sim, sim.reset(np.random.default_rng(0), 2, 2, separation_m=200.0)


def _step_float_actions() -> None:
    sim, st = _sim_state()
    sim.step(st, np.zeros(st.shape, dtype=float), np.random.default_rng(1))


def _step_nan_positions() -> None:
    sim, st = _sim_state()
    pos = st.pos.copy()
    pos[0, 1, 2] = np.nan
    sim.step(st.__class__(**{**{f: getattr(st, f) for f in st.__dataclass_fields__},
                             "pos": pos}), np.zeros(st.shape, dtype=int),
             np.random.default_rng(1))


def _reset_huge_separation() -> None:
    sim = Simulator(EnvConfig())
    sim.reset(np.random.default_rng(0), 2, 2, separation_m=1e9)


def _env_action_for_finished_agent() -> None:
    from aamrepro.sim.env import CorridorParallelEnv

    env = CorridorParallelEnv(n_uav=1, n_evtol=1)
    env.reset(seed=0)
    first = env.agents[0]
    env.step({a: (4 if a == first else 0) for a in env.agents})  # first one lands
    assert first not in env.agents
    env.step({**{a: 0 for a in env.agents}, first: 999})


def _policy_folder(tmp: Path) -> None:
    from aamrepro.learn.dqn import load_policy

    (tmp / "pol").mkdir()
    load_policy(tmp / "pol")


def _dup_key(tmp: Path) -> None:
    load_config(_params(tmp, """\
        env:
          horizon: 40
          horizon: 60
        """))


# --- study side (issue 20, part 2): the report, the notebooks' library calls, provenance ---
def _tiny(**changes: object) -> Config:
    """The package defaults on a one-scenario grid of two episodes, one worker."""
    cfg = Config(**changes)  # type: ignore[arg-type]
    return cfg.replace(evaluate=cfg.evaluate.replace(densities=(4,), separations_m=(150.0,),
                                                     episodes=2, workers=1))


def _eval(tmp: Path, name: str, label: str = "maintain", cfg: Config | None = None,
          surveillance: str = "paper") -> Path:
    """An evaluation folder of the maintain policy, labelled ``label`` (``dqn``: a stand-in for
    the trained DQNs, as in test_integrity_study)."""
    from aamrepro.evaluation.baselines import MaintainPolicy
    from aamrepro.evaluation.evaluate import evaluate

    out = tmp / name
    evaluate(MaintainPolicy(), cfg or _tiny(), surveillance=surveillance, record_steps=None,
             progress=False, policy_name=label, out_dir=out)
    return out


def _report(tmp: Path, main: Path, others: list[Path] = (), cfg: Config | None = None,
            **kw: object) -> object:
    from aamrepro.presentation.report import make_report

    return make_report(main, cfg or _tiny(), other_dirs=others, deviations_path=None,
                       md_path=tmp / "r.md", json_path=tmp / "r.json", **kw)


def _report_main_is_a_baseline(tmp: Path) -> None:
    _report(tmp, _eval(tmp, "maintain"))


def _report_main_under_ideal(tmp: Path) -> None:
    _report(tmp, _eval(tmp, "dqn_ideal", "dqn", surveillance="ideal"))


def _report_same_folder_twice(tmp: Path) -> None:
    m = _eval(tmp, "maintain")
    _report(tmp, _eval(tmp, "dqn", "dqn"), [m, tmp / "." / "maintain"])


def _report_main_again_in_others(tmp: Path) -> None:
    d = _eval(tmp, "dqn", "dqn")
    _report(tmp, d, [d])


def _report_two_runs_of_one_policy(tmp: Path) -> None:
    import shutil

    m = _eval(tmp, "maintain")
    shutil.copytree(m, tmp / "maintain_copy")
    _report(tmp, _eval(tmp, "dqn", "dqn"), [m, tmp / "maintain_copy"])


def _report_other_collision_weight(tmp: Path) -> None:
    d = _eval(tmp, "dqn", "dqn")
    cfg = _tiny()
    _report(tmp, d, cfg=cfg.replace(analysis=cfg.analysis.replace(collision_weight=3.0)))


def _pareto_csv_missing(tmp: Path) -> None:
    from aamrepro.analysis.metrics import read_pareto

    read_pareto(tmp / "analysis")


def _notebook04_other_world(tmp: Path) -> None:
    from aamrepro.config import world_config
    from aamrepro.evaluation.tables import load_tables

    load_tables(_eval(tmp, "dqn", "dqn"), cfg=world_config("literal", base=_tiny()))


def _override(text: str) -> Callable[[Path], object]:
    def call(tmp: Path) -> object:
        from aamrepro.orchestration.prologue import notebook_config

        return notebook_config("", text)
    return call


def _policies_trained_under(tmp: Path, **env_changes: object) -> tuple[Path, Path]:
    from aamrepro.learn.dqn import QNetwork, save_policy

    trained = Config().replace(env=Config().env.replace(**env_changes))
    sim = Simulator(trained.env)
    paths = []
    for idx, kind in enumerate(("uav", "evtol")):
        net = QNetwork(sim.obs_scale(idx), obs_dim=sim.obs_dim, hidden=(8,))
        paths.append(tmp / f"policy_{kind}.pt")
        save_policy(paths[-1], net, kind=kind, config=trained.to_dict(), seed=0, episodes=1)
    return paths[0], paths[1]


def _evaluate_policies_trained_under(**env_changes: object) -> Callable[[Path], object]:
    def call(tmp: Path) -> object:
        from aamrepro.evaluation.factory import make_policy

        uav, evtol = _policies_trained_under(tmp, **env_changes)
        return make_policy("dqn", Config().env, uav_path=uav, evtol_path=evtol)
    return call


# --- round 3 (issue 30): the CLI's refusals, the pipeline: block, a Generator, Ray addresses -
def _cli(argv: list[str]) -> object:
    """A command's handler as ``main`` runs it, the exception left to the table (``main``
    prints it as one ``aamrepro: error:`` line)."""
    from aamrepro.orchestration.cli import build_parser

    args = build_parser().parse_args(argv)
    return args.func(args)


def _train_over_finished(tmp: Path) -> object:
    (tmp / "run").mkdir()
    (tmp / "run" / "metrics.json").write_text("{}\n")
    return _cli(["train", "--out", str(tmp / "run"), "--no-progress"])


def _pipeline(tmp: Path, text: str) -> object:
    from aamrepro.orchestration.prologue import notebook_config

    return notebook_config(_params(tmp, f"pipeline:\n{text}\n"))


def _report_train_dir(tmp: Path, log: str | None) -> object:
    (tmp / "train").mkdir()
    if log is not None:
        (tmp / "train" / "train_log.csv").write_text(log)
    return _cli(["report", "--eval", str(tmp / "eval"), "--train-dir", str(tmp / "train"),
                 "--md", str(tmp / "r.md"), "--json", str(tmp / "r.json")])


def _evaluate_folder_as_policy(tmp: Path) -> object:
    (tmp / "pol").mkdir()
    return _cli(["evaluate", "--policy", "dqn", "--uav", str(tmp / "pol"), "--evtol",
                 str(tmp / "pol"), "--out", str(tmp / "out"), "--no-progress"])


def _unsealed_checkpoint(tmp: Path) -> object:
    from aamrepro.learn.train import load_checkpoint

    buf = io.BytesIO()
    torch.save({"log": torch.zeros(1, 3)}, buf)
    (tmp / "checkpoint.pt").write_bytes(buf.getvalue())
    with _env(**{files.ALLOW_UNSEALED_ENV: None}):
        return load_checkpoint(tmp / "checkpoint.pt")


def _eval_folder_locked(tmp: Path) -> object:
    import fcntl

    out = tmp / "eval" / "dqn"
    out.parent.mkdir()
    with open(out.parent / ".dqn.lock", "w") as fh:  # another holder of the OS lock
        fcntl.flock(fh, fcntl.LOCK_EX)
        with files.publish_lock(out):
            return None


@contextlib.contextmanager
def _env(**values: str | None) -> object:
    """os.environ with ``values`` set (None: removed), restored on exit (mock.patch.dict)."""
    with mock.patch.dict(os.environ):
        for k, v in values.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        yield


def _sweep(tmp: Path, *extra: str) -> object:
    params = _params(tmp, "train:\n  episodes: 2\nstudies:\n  primary:\n    world: v2\n"
                          "    seeds: [1]\n")
    return _cli(["sweep", "--params", str(params), "--runs-dir", str(tmp / "runs"),
                 "--no-progress", *extra])


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _sweep_dead_address(tmp: Path) -> object:
    t0 = time.monotonic()
    try:
        return _sweep(tmp, "--address", f"127.0.0.1:{_free_port()}")
    finally:
        assert time.monotonic() - t0 < 30


def _sweep_malformed_ray_address(tmp: Path) -> object:
    with _env(RAY_ADDRESS="head-node-without-port"):
        return _sweep(tmp)


ROUND3: list[tuple[str, Callable[[Path], object], type[BaseException], str]] = [
    ("train_over_a_finished_run", _train_over_finished, ValueError,
     "already holds a finished run (metrics.json); give --resume"),
    ("train_resume_and_overwrite",
     lambda t: _cli(["train", "--out", str(t / "r"), "--resume", "--overwrite"]), ValueError,
     "--resume and --overwrite exclude each other"),
    ("pipeline_surveillance_read_by_nothing", lambda t: _pipeline(t, "  surveillance: paper"),
     ConfigError, "pipeline.surveillance is an unknown key (read by nothing)"),
    ("pipeline_dqn_ideal_string_false", lambda t: _pipeline(t, '  dqn_ideal: "false"'),
     ConfigError, "pipeline.dqn_ideal = 'false' (str); allowed: true or false"),
    ("pipeline_shielded_int", lambda t: _pipeline(t, "  shielded: 1"), ConfigError,
     "pipeline.shielded = 1 (int)"),
    ("pipeline_shield_detector_unknown", lambda t: _pipeline(t, "  shield_detector: ssd"),
     ConfigError, "pipeline.shield_detector = 'ssd' (str); allowed: geometric or mvp"),
    ("pipeline_margin_negative", lambda t: _pipeline(t, "  encounter_margin_s: -1"),
     ConfigError, "pipeline.encounter_margin_s = -1"),
    ("report_train_dir_without_log", lambda t: _report_train_dir(t, None), ValueError,
     "holds no training log"),
    ("report_train_dir_malformed_log", lambda t: _report_train_dir(t, "a,b\n\x00\x01,\n"),
     ValueError, "its training log has no reward column"),
    ("evaluate_folder_as_policy_file", _evaluate_folder_as_policy, IsADirectoryError,
     "is a folder, not a policy file"),
    ("reset_int_for_generator", lambda t: Simulator(EnvConfig()).reset(0, 2, 2), TypeError,
     "Simulator.reset: rng = 0 (int) must be a numpy.random.Generator"),
    ("step_int_for_generator",
     lambda t: _sim_state()[0].step(_sim_state()[1], np.zeros(_sim_state()[1].shape, int), 7),
     TypeError, "Simulator.step: rng = 7 (int)"),
    ("observe_int_for_generator", lambda t: _sim_state()[0].observe(_sim_state()[1], 3),
     TypeError, "Simulator.observe: rng = 3 (int)"),
    ("unsealed_checkpoint_names_the_opt_in", _unsealed_checkpoint, ValueError,
     "--allow-unsealed"),
    ("eval_lock_names_the_folder_itself", _eval_folder_locked, OSError,
     os.sep.join(("eval", "dqn")) + " is in use by another process"),
    ("sweep_dead_address", _sweep_dead_address, ConnectionError,
     "(from --address) does not answer"),
    ("sweep_malformed_RAY_ADDRESS", _sweep_malformed_ray_address, ConnectionError,
     "Ray address 'head-node-without-port' (from RAY_ADDRESS) is malformed"),
]


#: (id, f(tmp_path) that must raise, exception type, fragment of the one-line message)
BAD_INPUTS: list[tuple[str, Callable[[Path], object], type[BaseException], str]] = [
    ("dt_s_1000", lambda t: Config.from_dict({"env": {"dynamics": {"dt_s": 1000}}}),
     ConfigError, "dt_s"),
    ("energy_max_j_1", lambda t: Config.from_dict({"env": {"uav": {"energy_max_j": 1}}}),
     ConfigError, "energy_max_j"),
    ("sigma_pos_self_1e9",
     lambda t: Config.from_dict({"env": {"surveillance": {"sigma_pos_self_m": 1e9}}}),
     ConfigError, "sigma_pos_self_m"),
    ("hidden_empty", lambda t: DQNConfig(hidden=()), ConfigError, "hidden"),
    ("separations_1e9", lambda t: Config.from_dict({"evaluate": {"separations_m": [1e9]}}),
     ConfigError, "separations_m"),
    ("duplicate_yaml_key", _dup_key, ConfigError, "duplicate key 'horizon'"),
    ("simulator_given_config", lambda t: Simulator(Config()), TypeError, "config.env"),
    ("float_actions", lambda t: _step_float_actions(), ValueError, "integers"),
    ("nan_positions", lambda t: _step_nan_positions(), ValueError, "state.pos"),
    ("separation_1e9", lambda t: _reset_huge_separation(), ValueError, "separation_m"),
    ("action_999_finished_agent", lambda t: _env_action_for_finished_agent(), ValueError,
     "999"),
    ("policy_is_a_folder", _policy_folder, IsADirectoryError, "folder"),
    # study side (issue 20, part 2)
    ("report_main_is_a_baseline", _report_main_is_a_baseline, ValueError, "policy 'maintain'"),
    ("report_main_under_ideal", _report_main_under_ideal, ValueError, "surveillance 'ideal'"),
    ("report_same_folder_twice", _report_same_folder_twice, ValueError, "twice"),
    ("report_main_again_in_others", _report_main_again_in_others, ValueError, "twice"),
    ("report_two_runs_of_one_policy", _report_two_runs_of_one_policy, ValueError,
     "two evaluations of policy 'maintain'"),
    ("report_other_collision_weight", _report_other_collision_weight, ValueError,
     "analysis.collision_weight"),
    ("pareto_csv_missing", _pareto_csv_missing, FileNotFoundError, "04_pareto"),
    ("notebook04_other_world", _notebook04_other_world, ValueError, "env.corridor.lane_gap_m"),
    ("notebook_override_bad_yaml", _override("train: {episodes: 3"), ConfigError,
     "notebook parameter overrides"),
    ("notebook_override_not_a_mapping", _override("train.episodes=3"), ConfigError,
     "notebook parameter overrides"),
    ("trained_under_another_horizon", _evaluate_policies_trained_under(horizon=20), ValueError,
     "env.horizon"),
    ("trained_under_another_reward",
     _evaluate_policies_trained_under(reward=Config().env.reward.replace(los_penalty=1.0)),
     ValueError, "env.reward.los_penalty"),
    ("trained_with_another_exit_rule",
     _evaluate_policies_trained_under(
         reward=Config().env.reward.replace(valid_exit_in_lane=False)),
     ValueError, "env.reward.valid_exit_in_lane"),
    *ROUND3,
]


@pytest.mark.parametrize(("case", "call", "exc", "fragment"), BAD_INPUTS,
                         ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_is_one_line_error(tmp_path: Path, case: str,
                                     call: Callable[[Path], object], exc: type[BaseException],
                                     fragment: str) -> None:
    with pytest.raises(exc) as info:
        call(tmp_path)
    msg = str(info.value)
    assert fragment in msg and "\n" not in msg, msg


def test_duplicate_key_loader_keeps_ordinary_yaml() -> None:
    assert load_yaml("a: 1\nb: {c: 2}\n") == {"a": 1, "b": {"c": 2}}


NOTICES: list[tuple[str, str, str]] = [
    ("empty_params_file", "", "empty"),
    ("only_train_section", "train:\n  episodes: 20000\n", "sets only \\['train'\\]"),
]


@pytest.mark.parametrize(("case", "text", "fragment"), NOTICES, ids=[c[0] for c in NOTICES])
def test_accepted_input_gives_one_line_notice(tmp_path: Path, case: str, text: str,
                                              fragment: str) -> None:
    with pytest.warns(ParamsNotice, match=fragment) as rec:
        cfg = load_config(_params(tmp_path, text))
    assert cfg == Config() and all("\n" not in str(w.message) for w in rec)


def _report_other_cv_threshold(tmp: Path) -> object:
    cfg = _tiny()
    return _report(tmp, _eval(tmp, "dqn", "dqn"),
                   cfg=cfg.replace(analysis=cfg.analysis.replace(cv_threshold=0.2)))


#: inputs of the study side that are accepted with a one-line notice: (id, f(tmp_path),
#: fragment of the notice)
STUDY_NOTICES: list[tuple[str, Callable[[Path], object], str]] = [
    # (report --study NAME EVAL_DIR, and with it the unknown-name notice, was removed with the
    # one-folder ablation route in issue 17; test_report checks that the option is refused)
    ("report_other_analysis_threshold", _report_other_cv_threshold, "analysis.cv_threshold"),
]


@pytest.mark.parametrize(("case", "call", "fragment"), STUDY_NOTICES,
                         ids=[c[0] for c in STUDY_NOTICES])
def test_accepted_study_input_gives_one_line_notice(tmp_path: Path, case: str,
                                                    call: Callable[[Path], object],
                                                    fragment: str) -> None:
    with pytest.warns(ParamsNotice, match=fragment) as rec:
        out = call(tmp_path)
    assert out != 2 and (tmp_path / "r.json").is_file()
    assert all("\n" not in str(w.message) for w in rec if issubclass(w.category, ParamsNotice))


def test_a_mismatched_horizon_is_evaluated_with_allow_mismatch(tmp_path: Path) -> None:
    from aamrepro.evaluation.evaluate import evaluate
    from aamrepro.evaluation.factory import make_policy

    uav, evtol = _policies_trained_under(tmp_path, horizon=20)
    pol = make_policy("dqn", Config().env, uav_path=uav, evtol_path=evtol, allow_mismatch=True)
    res = evaluate(pol, _tiny(), record_steps=None, progress=False, allow_mismatch=True)
    assert any("env.horizon" in m for m in res.meta["provenance_mismatches"])


def test_read_pareto_reads_what_notebook_04_writes(tmp_path: Path) -> None:
    from aamrepro.analysis import metrics as analysis
    from aamrepro.evaluation.tables import load_tables
    from aamrepro.presentation import plots

    res = load_tables(_eval(tmp_path, "dqn", "dqn"), cfg=_tiny())
    scores = analysis.pareto_scores(res.scenarios, _tiny().analysis.collision_weight)
    plots.write_table(scores, tmp_path / "analysis" / "pareto", title="t")
    assert analysis.pareto_set(analysis.read_pareto(tmp_path / "analysis")) == \
        analysis.pareto_set(scores)


def test_evaluate_seed_equal_to_training_seed_is_refused(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture) -> None:
    from aamrepro.orchestration.cli import main

    rc = main(["evaluate", "--out", str(tmp_path / "e"), "--policy", "maintain",
               "--seed", str(Config().train.seed), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and "evaluate.seed" in err and "train.seed" in err
    assert not (tmp_path / "e").exists()


# --------------------------------------------------------------------------------------------
# Seals
# --------------------------------------------------------------------------------------------
def _unsealed_policy(tmp: Path) -> Path:
    from aamrepro.learn.dqn import QNetwork, save_policy

    save_policy(tmp / "sealed.pt", QNetwork())
    buf = io.BytesIO()
    torch.save(torch.load(tmp / "sealed.pt", weights_only=True), buf)  # no seal
    (tmp / "old.pt").write_bytes(buf.getvalue())
    return tmp / "old.pt"


def test_unsealed_policy_refused_by_default_and_read_with_the_opt_in(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from aamrepro.learn.dqn import load_policy

    monkeypatch.delenv(files.ALLOW_UNSEALED_ENV, raising=False)
    path = _unsealed_policy(tmp_path)
    with pytest.raises(files.CorruptFileError, match="no integrity seal.*--allow-unsealed"):
        load_policy(path)
    with pytest.warns(files.UnsealedFileWarning):
        load_policy(path, allow_unsealed=True)
    monkeypatch.setenv(files.ALLOW_UNSEALED_ENV, "1")
    with pytest.warns(files.UnsealedFileWarning):
        load_policy(path)


def test_unsealed_file_with_flipped_bytes_fails_its_crc_even_with_the_opt_in(
        tmp_path: Path) -> None:
    path = _unsealed_policy(tmp_path)
    data = bytearray(path.read_bytes())
    info = max(zipfile.ZipFile(io.BytesIO(bytes(data))).infolist(), key=lambda i: i.file_size)
    start = info.header_offset + 30 + len(info.filename) + len(info.extra) + 8
    for i in range(start, start + 64):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(files.CorruptFileError, match="CRC"):
        files.read_sealed(path, allow_unsealed=True)


def test_checkpoint_without_seal_is_refused_by_default(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    from aamrepro.learn.train import CorruptCheckpoint, load_checkpoint

    monkeypatch.delenv(files.ALLOW_UNSEALED_ENV, raising=False)
    buf = io.BytesIO()
    torch.save({"log": torch.zeros(1, 3)}, buf)
    (tmp_path / "checkpoint.pt").write_bytes(buf.getvalue())
    with pytest.raises(CorruptCheckpoint, match="no integrity seal"):
        load_checkpoint(tmp_path / "checkpoint.pt")


# --------------------------------------------------------------------------------------------
# Folders published as one unit; the OS lock; writes that name their file
# --------------------------------------------------------------------------------------------
def _set(folder: Path, tag: str) -> Path:
    folder.mkdir(parents=True)
    (folder / "meta.json").write_text(tag)
    return folder


@pytest.mark.parametrize("exchange", [True, False], ids=["renameat2", "two_renames"])
def test_publish_replaces_the_folder_and_leaves_no_sibling(tmp_path: Path, exchange: bool,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    if not exchange:
        monkeypatch.setattr(files, "_exchange", lambda a, b: False)
    out = _set(tmp_path / "eval", "old")
    with files.publish_lock(out):  # (the lock's repair removes unpublished sets made before)
        new = _set(tmp_path / ".eval.tmp-1-x", "new")
        files.publish_folder(new, out)
    assert (out / "meta.json").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == [".eval.lock", "eval"]


#: kill points of the fallback swap: (id, what the folder holds after the kill)
KILL_POINTS = [("between_renames", False), ("after_both_renames", True)]


@pytest.mark.parametrize(("point", "new_visible"), KILL_POINTS, ids=[k[0] for k in KILL_POINTS])
def test_a_killed_swap_is_repaired_not_deleted(tmp_path: Path, point: str,
                                               new_visible: bool) -> None:
    out = tmp_path / "eval"
    _set(tmp_path / ".eval.old-999999-x", "old")  # the previous set, hidden by the kill
    if new_visible:
        _set(out, "new")
    else:
        _set(tmp_path / ".eval.tmp-999999-x", "new")  # the new set, never published
    with files.publish_lock(out):
        pass
    assert (out / "meta.json").read_text() == ("new" if new_visible else "old")
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".eval.") and p.is_dir()]


def test_a_reader_in_the_two_rename_window_reads_a_complete_set(tmp_path: Path) -> None:
    """Without renameat2, a reader that comes between the two renames of the swap (``out``
    gone, the previous set hidden as ``.<name>.old-*``) waits for ``out`` or reads the hidden
    set: never "run the evaluation first" while a complete set exists (issue 30)."""
    from aamrepro.evaluation.tables import load_tables

    out = _eval(tmp_path, "maintain")
    want = load_tables(out)
    os.rename(out, tmp_path / ".maintain.old-1-x")
    t0 = time.monotonic()
    got = load_tables(out)  # the writer "died" between the renames: the hidden set is read
    assert time.monotonic() - t0 < 5
    assert got.scenarios.equals(want.scenarios) and got.meta == want.meta
    os.rename(tmp_path / ".maintain.old-1-x", out)
    shutil.rmtree(out)
    with pytest.raises(FileNotFoundError, match="run the evaluation first"):
        load_tables(out)  # no set anywhere: the old message


def test_eval_folder_never_absent_during_an_exchange(tmp_path: Path) -> None:
    out = _set(tmp_path / "eval", "0")
    stop = time.monotonic() + 1.0
    seen_absent = 0
    pid = os.fork()
    if pid == 0:  # a child publishes again and again
        try:
            i = 0
            while time.monotonic() < stop:
                i += 1
                new = _set(tmp_path / f".eval.tmp-{os.getpid()}-{i}", str(i))
                files.publish_folder(new, out)
        finally:
            os._exit(0)
    while time.monotonic() < stop:
        seen_absent += not out.is_dir()
    os.waitpid(pid, 0)
    if not files._exchange(_set(tmp_path / "a", "a"), _set(tmp_path / "b", "b")):
        pytest.skip("no renameat2(RENAME_EXCHANGE) here: the fallback relies on repair")
    assert seen_absent == 0


_HOLD = """
import sys, time
from aamrepro import files
with files.publish_lock(sys.argv[1]):
    print("held", flush=True)
    time.sleep(30)
"""


def test_eval_folder_lock_is_an_os_lock_held_by_another_process(tmp_path: Path) -> None:
    out = tmp_path / "eval"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", _HOLD, str(out)], stdout=subprocess.PIPE,
                            text=True, env=env)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
        with pytest.raises(files.FolderLocked, match=f"process {proc.pid}") as info:
            with files.publish_lock(out):
                pass
        assert "\n" not in str(info.value)
        proc.kill()  # a killed holder: the OS releases its lock at once
        proc.wait()
        with files.publish_lock(out):
            pass
    finally:
        proc.kill()
        proc.wait()


def test_evaluate_into_a_busy_or_read_only_folder_fails_before_computing(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from aamrepro.evaluation import evaluate as ev

    calls: list[object] = []
    monkeypatch.setattr(ev, "run_scenarios", lambda *a, **k: calls.append(a) or {})
    out = tmp_path / "eval"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", _HOLD, str(out)], stdout=subprocess.PIPE,
                            text=True, env=env)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
        with pytest.raises(files.FolderLocked):
            ev.evaluate(object(), Config(), out_dir=out, progress=False)
    finally:
        proc.kill()
        proc.wait()
    assert calls == []
    parent = tmp_path / "ro"
    parent.mkdir()
    from test_integrity_train import read_only

    with read_only(parent), pytest.raises(files.FolderNotWritable):
        ev.evaluate(object(), Config(), out_dir=parent / "eval", progress=False)
    assert calls == []


def test_a_full_disk_names_the_file(tmp_path: Path) -> None:
    def full(tmp: Path) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OSError, match="No space left") as info:
        files.atomic_write(tmp_path / "meta.json", full)
    assert info.value.filename == str(tmp_path / "meta.json")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(OSError) as info, files.naming_errors(tmp_path / "scenarios.parquet"):
        raise OSError(errno.ENOSPC, "No space left on device")  # as pyarrow raises it
    assert info.value.filename == str(tmp_path / "scenarios.parquet")


# --------------------------------------------------------------------------------------------
# Energy floors at zero
# --------------------------------------------------------------------------------------------
def test_energy_never_negative_after_depletion() -> None:
    sim = Simulator(EnvConfig())
    rng = np.random.default_rng(3)
    st = sim.reset(rng, 3, 3, separation_m=200.0)
    st = st.__class__(**{**{f: getattr(st, f) for f in st.__dataclass_fields__},
                         "energy": np.full(st.shape, 1.0)})  # 1 J left: depleted this step
    st2, res = sim.step(st, np.full(st.shape, 3, dtype=int), rng)
    assert (st2.energy >= 0).all() and (st2.energy == 0).all()
    assert res.done.all()


# --------------------------------------------------------------------------------------------
# Real kills (each < 60 s)
# --------------------------------------------------------------------------------------------
_DRIVER = """
import time
import ray
from aamrepro.orchestration.runner import ray_session
with ray_session(num_cpus=1):
    @ray.remote
    def f():
        time.sleep(120)
    ref = f.remote()
    time.sleep(3)
    print("ready", flush=True)
    ray.get(ref)
"""


def test_killing_the_driver_kills_its_local_ray() -> None:
    psutil = pytest.importorskip("psutil")
    pytest.importorskip("ray")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "RAY_USAGE_STATS_ENABLED": "0"}
    proc = subprocess.Popen([sys.executable, "-c", _DRIVER], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True, env=env)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        children = psutil.Process(proc.pid).children(recursive=True)
        names = " ".join(" ".join(c.cmdline()) for c in children)
        assert "ray::" in names or "raylet" in names
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        _gone, alive = psutil.wait_procs(children, timeout=20)
        assert not alive, [" ".join(p.cmdline())[:80] for p in alive]
    finally:
        proc.kill()


_NOTEBOOK = """\
# %% tags=["parameters"]
secs = 60
# %%
import time
time.sleep(secs)
"""


def test_a_notebook_whose_parent_is_killed_stops_and_leaves_no_temporary(
        tmp_path: Path) -> None:
    psutil = pytest.importorskip("psutil")
    nb = tmp_path / "sleep.py"
    nb.write_text(_NOTEBOOK)
    out = tmp_path / "executed" / "sleep.ipynb"
    parent = subprocess.Popen(
        [sys.executable, "-c", "import subprocess, sys; subprocess.run(sys.argv[1:])",
         "bash", str(ROOT / "scripts" / "run_notebook.sh"), str(nb), str(out)],
        env={**os.environ, "PYTHON": sys.executable}, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 40
    kernel = None
    while time.monotonic() < deadline and kernel is None:
        for c in psutil.Process(parent.pid).children(recursive=True):
            with contextlib.suppress(psutil.Error):
                if "ipykernel" in " ".join(c.cmdline()):
                    kernel = c
        time.sleep(0.5)
    assert kernel is not None, "the kernel did not start"
    tree = psutil.Process(parent.pid).children(recursive=True)
    assert list(out.parent.glob(".*.tmp.ipynb"))  # the run is under way
    parent.kill()
    parent.wait()
    _gone, alive = psutil.wait_procs(tree, timeout=20)
    assert not alive, [" ".join(p.cmdline())[:80] for p in alive]
    assert not list(out.parent.glob(".*.ipynb")) and not out.exists()


_VOLATILE_NOTEBOOK = """\
# %% tags=["parameters"]
n = 3
# %%
import sys, time
print("2026-12-24 21:14:32,687\\tWARNING x.py:1 -- a log line", file=sys.stderr)
for i in range(n + 1):
    print(f"\\rruns: {100 * i // n}%|#| {i}/{n} [00:0{i}<00:00, 1.{i}s/task]", end="",
          file=sys.stderr, flush=True)
    time.sleep(0.01)
print(file=sys.stderr)
print(f"runs: 100%|#| {n}/{n} [00:03<00:00, 1.1s/task]", file=sys.stderr,
      flush=True)  # tqdm's close() may print the last frame again
print("done")
"""


def test_executed_notebook_carries_no_volatile_metadata(tmp_path: Path) -> None:
    """D101: what scripts/run_notebook.sh writes holds no timing, PID or random id: numbered
    cell ids, no papermill/nbclient times or temporary paths, log lines without their
    timestamps, only the last progress frame and without its timing part."""
    import json

    nb = tmp_path / "vol.py"
    nb.write_text(_VOLATILE_NOTEBOOK)
    out = tmp_path / "executed" / "vol.ipynb"
    proc = subprocess.run(["bash", str(ROOT / "scripts" / "run_notebook.sh"), str(nb), str(out)],
                          env={**os.environ, "PYTHON": sys.executable}, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    data = json.loads(out.read_text())
    assert [c["id"] for c in data["cells"]] == [f"cell-{i}" for i in range(len(data["cells"]))]
    pm = data["metadata"]["papermill"]
    assert not {"start_time", "end_time", "duration", "input_path", "output_path"} & set(pm)
    for cell in data["cells"]:
        assert "execution" not in cell["metadata"]
        assert not {"start_time", "end_time", "duration"} & set(cell["metadata"].get(
            "papermill", {}))
    streams = {o["name"]: o["text"] for o in data["cells"][-1]["outputs"]
               if o["output_type"] == "stream"}
    assert streams["stderr"] == "WARNING x.py:1 -- a log line\nruns: 100%|#| 3/3\n", streams
    assert streams["stdout"] == "done\n"
