"""Portable numerics (issue 18): the recorded digests of benchmarks/portable_digests.py, checked
on whatever machine runs the suite, and the behaviour of aamrepro.numerics."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path
from types import SimpleNamespace

import pytest
from hypothesis import given
from hypothesis import strategies as st

from aamrepro import numerics
from aamrepro.presentation.report import numerics_markdown

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks import portable_digests as pd_  # noqa: E402


# --------------------------------------------------------------------------------------------
# The digests a second machine checks
# --------------------------------------------------------------------------------------------
def test_digests_match_the_recorded_ones() -> None:
    """Simulator (both worlds), 200 training episodes, evaluation: every digest of
    tests/data/digests.json, recomputed here (about 15 s on one idle core). A mismatch on
    another machine means its numerics differ from the recording host's in portable mode."""
    sig = numerics.signature()
    if not sig["portable"]:
        pytest.skip("portable mode is off (AAMREPRO_PORTABLE=0 or a CPU without AVX2 + FMA): "
                    "the recorded digests are portable-mode ones")
    recorded = pd_.load_recorded()
    now = pd_.compute()
    assert set(now) == set(pd_.NAMES) == set(recorded["digests"])
    bad = pd_.mismatches(now, recorded["digests"])
    assert not bad, ("digests differ from tests/data/digests.json (recorded on "
                     f"{recorded['recorded_on']['cpu']}; here {numerics.describe(sig)} on "
                     f"{numerics.cpu_model()}): " + "; ".join(bad) + ". After an intended "
                     "change of the simulator or learner, regenerate them with "
                     "`python benchmarks/portable_digests.py --write`")


def test_recorded_digests_are_complete() -> None:
    rec = json.loads(pd_.DIGESTS_FILE.read_text())
    assert set(rec["digests"]) == set(pd_.NAMES)
    assert all(len(v) == 64 and int(v, 16) >= 0 for v in rec["digests"].values())
    assert rec["recorded_on"]["settings"] == numerics.PORTABLE_ENV


def test_frame_digest_sees_one_bit() -> None:
    import numpy as np
    import pandas as pd

    df = pd.DataFrame({"a": np.array([0.1, 0.2]), "s": ["x", "y"]})
    d0 = pd_.frames_digest({"t": df})
    df2 = df.copy()
    df2.loc[1, "a"] = np.nextafter(0.2, 1.0)
    assert pd_.frames_digest({"t": df2}) != d0
    assert pd_.frames_digest({"t": df.copy()}) == d0


# --------------------------------------------------------------------------------------------
# aamrepro.numerics
# --------------------------------------------------------------------------------------------
def test_import_aamrepro_sets_no_environment_variable() -> None:
    code = ("import os; before = dict(os.environ); import aamrepro, aamrepro.numerics, "
            "aamrepro.orchestration.runner; assert dict(os.environ) == before, "
            "set(os.environ.items()) ^ set(before.items())")
    env = {k: v for k, v in os.environ.items()
           if k not in {**numerics.PORTABLE_ENV, **numerics.THREAD_ENV}}
    env["PYTHONPATH"] = str(ROOT)
    subprocess.run([sys.executable, "-c", code], check=True, env=env, cwd=ROOT)


def test_apply_sets_the_switches_and_keeps_user_threads() -> None:
    env = {"OMP_NUM_THREADS": "3"}
    chosen = numerics.apply(env)
    assert env["OMP_NUM_THREADS"] == "3"  # a user's thread count is kept
    assert env["MKL_NUM_THREADS"] == "1"
    if numerics.host_has_level() is not False:
        assert all(env[k] == v for k, v in numerics.PORTABLE_ENV.items())
        assert set(chosen) == {*numerics.THREAD_ENV, *numerics.PORTABLE_ENV}


def test_apply_overrides_a_conflicting_switch_with_a_warning() -> None:
    if numerics.host_has_level() is False:
        pytest.skip("this CPU lacks AVX2 + FMA")
    env = {"ATEN_CPU_CAPABILITY": "avx512"}
    with pytest.warns(numerics.PortableNumericsWarning, match="ATEN_CPU_CAPABILITY"):
        numerics.apply(env)
    assert env["ATEN_CPU_CAPABILITY"] == "avx2"


def test_opt_out_leaves_the_switches_alone() -> None:
    env = {numerics.MODE_VAR: "0", "ATEN_CPU_CAPABILITY": "avx512"}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        chosen = numerics.apply(env)
    assert env["ATEN_CPU_CAPABILITY"] == "avx512"
    assert "NPY_DISABLE_CPU_FEATURES" not in env
    assert set(chosen) == set(numerics.THREAD_ENV)


def test_bad_mode_value_names_the_variable_and_the_allowed_values() -> None:
    with pytest.raises(ValueError, match=r"AAMREPRO_PORTABLE = 'yes'.*allowed values: 0"):
        numerics.apply({numerics.MODE_VAR: "yes"})


@given(st.dictionaries(st.sampled_from(sorted({*numerics.THREAD_ENV, "PATH", "HOME"})),
                       st.text("0123456789", min_size=1, max_size=3)))
def test_apply_only_adds_or_pins(env: dict[str, str]) -> None:
    """apply never drops a variable, keeps every thread count it finds and sets every one it
    chose."""
    before = dict(env)
    chosen = numerics.apply(env)
    assert set(before) <= set(env)
    assert all(env[k] == v for k, v in before.items() if k in numerics.THREAD_ENV
               or k not in chosen)
    assert all(k in env for k in chosen)


def test_this_process_is_pinned() -> None:
    """conftest.py applied portable mode before numpy and torch loaded: numpy dispatches no
    group above X86_V3, OpenBLAS runs its Haswell kernels, torch its AVX2 ones."""
    if not numerics.portable_requested() or numerics.host_has_level() is False:
        pytest.skip("portable mode is off here")
    import torch  # noqa: F401

    use = numerics.simd_in_use()
    assert set(use["numpy_dispatch"]) <= {"X86_V3"}
    assert use["openblas_core"] in (None, "Haswell")
    assert use["torch_capability"] == "AVX2"
    assert numerics.signature()["portable"] is True


def test_shell_exports_are_the_settings() -> None:
    env = {k: v for k, v in os.environ.items() if k not in numerics.PORTABLE_ENV}
    env["PYTHONPATH"] = str(ROOT)
    out = subprocess.run([sys.executable, "-m", "aamrepro.numerics"], check=True, env=env,
                         capture_output=True, text=True, cwd=ROOT).stdout
    exported = dict(line.removeprefix("export ").split("=", 1) for line in out.splitlines())
    assert set(exported) == set(numerics.settings(env))
    assert exported["MKL_CBWR"] == numerics.PORTABLE_ENV["MKL_CBWR"]


def _sig(portable: bool, cpu: str = "Intel Xeon", dispatch: tuple[str, ...] = ("X86_V3",)
         ) -> dict[str, object]:
    return {"portable": portable, "settings": dict(numerics.PORTABLE_ENV) if portable else {},
            "numpy_dispatch": list(dispatch), "openblas_core": "Haswell", "cpu": cpu,
            "torch_capability": "AVX2"}


def test_check_same_warns_only_across_numerics() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert numerics.check_same(_sig(True, "AMD EPYC"), "run", _sig(True, "Intel")) is None
        assert numerics.check_same(None, "old run", _sig(True)) is None
        assert numerics.check_same(_sig(False), "run", _sig(False)) is None
    with pytest.warns(numerics.PortableNumericsWarning, match="native on Intel Xeon"):
        assert numerics.check_same(_sig(False, dispatch=("X86_V3", "X86_V4")), "the run",
                                   _sig(True))
    with pytest.warns(numerics.PortableNumericsWarning):
        numerics.check_same(_sig(False, "AMD EPYC"), "run", _sig(False, "Intel Xeon"))


def test_report_summary_is_host_independent_and_flags_a_mix() -> None:
    def study(*metas: dict[str, object]) -> SimpleNamespace:
        tables = [SimpleNamespace(meta=m) for m in metas]
        return SimpleNamespace(dqn={i: t for i, t in enumerate(tables)}, dqn_ideal={},
                               baselines={})

    meta = {"numerics": {**_sig(True, "AMD EPYC"), "threads": {}},
            "policies": {"uav": {"numerics": _sig(True, "Intel Xeon")}}}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        one = numerics.report_summary({"a": study(meta, meta)})
    assert one["portable"] and not one["mixed"]
    assert one["by_numerics"][0]["evaluations"] == 2
    assert one["by_numerics"][0]["training_runs"] == 2
    md = "\n".join(numerics_markdown(one))
    assert "AMD" not in md and "Intel" not in md  # the same text on every AVX2 host
    native = {"numerics": _sig(False, "Intel Xeon", ("X86_V3", "X86_V4"))}
    with pytest.warns(numerics.PortableNumericsWarning, match="different numerics"):
        mixed = numerics.report_summary({"a": study(meta), "b": study(native)})
    assert mixed["mixed"] and not mixed["portable"]
    assert "mix numerics" in "\n".join(numerics_markdown(mixed))


def test_evaluation_records_numerics_and_warns_on_foreign_policies(tmp_path: Path) -> None:
    """meta.json holds this process's provenance; DQN policy files trained under other
    numerics are evaluated with a warning, not refused (issue 18)."""
    from aamrepro.config import Config
    from aamrepro.evaluation.evaluate import evaluate
    from aamrepro.evaluation.factory import make_policy
    from aamrepro.learn import dqn
    from aamrepro.sim.core import Simulator

    cfg = Config()
    sim = Simulator(cfg.env)
    foreign = _sig(False, "Some Other CPU", ("X86_V3", "X86_V4"))
    paths = {}
    for k, kind in ((0, "uav"), (1, "evtol")):
        paths[kind] = tmp_path / f"policy_{kind}.pt"
        dqn.save_policy(paths[kind], dqn.QNetwork(sim.obs_scale(k)), kind=kind,
                        config=cfg.to_dict(), numerics=foreign)
    pol = make_policy("dqn", cfg.env, uav_path=paths["uav"], evtol_path=paths["evtol"])
    with pytest.warns(numerics.PortableNumericsWarning, match="Some Other CPU"):
        res = evaluate(pol, cfg, scenarios=[(4, 150.0)], record_steps=None, workers=1,
                       progress=False)
    rec = res.meta["numerics"]
    assert rec["cpu"] == numerics.cpu_model()
    assert rec["portable"] == numerics.signature()["portable"]
    assert res.meta["policies"]["uav"]["numerics"] == foreign
