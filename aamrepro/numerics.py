"""Portable numerics: the same seed gives the same bits on any x86-64 machine with AVX2 + FMA
(issue 18, docs/reproducibility.md "Portable numerics", docs/deviations.md D54-D55).

numpy, numpy's OpenBLAS and torch (ATen's vector kernels and MKL's BLAS) each pick their SIMD
kernels at run time from the CPU they find. Kernels of different vector widths add in different
orders (reductions, matrix products) and approximate transcendental functions differently, so
the same seed gave other bits on an AVX-512 host than on an AVX2 host (the simulator alone:
``benchmarks/sim_fingerprint.py`` 677f6883... against 07ce91ee...). Portable mode pins every
library that was *measured* to matter to the AVX2 + FMA level (x86-64-v3), which nearly every
x86-64 machine of the last decade has, through the libraries' own switches
(:data:`PORTABLE_ENV`). The switches are environment variables read once when a library loads,
so :func:`apply` must run before numpy or torch is imported: it is called by the pipeline's
entry points only (``python -m aamrepro`` / the ``aamrepro`` script, ``scripts/run_notebook.sh``
for the papermill kernels, the Ray workers' ``runtime_env``, ``tests/conftest.py``, the
benchmarks). ``import aamrepro`` changes no environment variable (issue 21).

Portable mode is on unless ``AAMREPRO_PORTABLE=0`` (:data:`MODE_VAR`); off, every library uses
the fastest kernels of the host (faster only on hosts above AVX2; the cost is measured by
``benchmarks/bench_portable.py``). :func:`provenance` says what is in use (CPU model, numpy's
dispatched SIMD groups, OpenBLAS's kernel, torch's CPU capability, the settings); training runs
and evaluations record it and :func:`check_same` warns when a run made under other numerics is
loaded.

This module imports neither numpy nor torch at load time.
"""

from __future__ import annotations

import os
import platform
import sys
import warnings
from collections.abc import Mapping, MutableMapping
from typing import Any

__all__ = ["MODE_VAR", "PORTABLE_ENV", "THREAD_ENV", "LEVEL", "PortableNumericsWarning",
           "portable_requested", "host_has_level", "settings", "apply", "simd_in_use",
           "signature", "provenance", "describe", "check_same", "evaluation_record",
           "report_summary", "cpu_model", "main"]

#: The switch: ``1`` (default) portable mode on, ``0`` off (the fastest kernels of the host).
MODE_VAR = "AAMREPRO_PORTABLE"

#: The instruction-set level portable mode pins (x86-64-v3: AVX, AVX2, FMA, BMI1/2, F16C).
LEVEL = "x86-64-v3 (AVX2 + FMA)"

#: The libraries' own switches, each measured to change the digests of
#: ``benchmarks/portable_digests.py`` when it selects another level on this AVX2 host (and to
#: leave them unchanged when it selects AVX2, this host's best); docs/reproducibility.md has the
#: table. The ones measured to change nothing (oneDNN's ``ONEDNN_MAX_CPU_ISA``: the pipeline
#: runs no oneDNN primitive) are not set.
PORTABLE_ENV: dict[str, str] = {
    # numpy >= 2.4's dispatch groups above X86_V3 (an absent group is ignored; disabling rather
    # than NPY_ENABLE_CPU_FEATURES=X86_V3, which makes numpy refuse to load on a CPU without it)
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    # numpy's bundled OpenBLAS (the DQN policy's forward pass in evaluation): Haswell kernels
    "OPENBLAS_CORETYPE": "Haswell",
    # ATen's vectorised CPU kernels (reductions, Adam's element-wise updates, activations)
    "ATEN_CPU_CAPABILITY": "avx2",
    # MKL's conditional numerical reproducibility (torch's matrix products). Not "AVX2": MKL
    # applies a named branch on Intel CPUs only and runs its AUTO branch elsewhere (Intel's
    # CNR guide; measured here on an AMD EPYC: MKL_VERBOSE prints "CNR:AUTO" and the digests
    # equal those without the variable), so only COMPATIBLE (SSE2 without rcpps/rsqrtps) is
    # the same code on Intel and AMD CPUs (D54)
    "MKL_CBWR": "COMPATIBLE",
}

#: One thread for every BLAS / OpenMP pool: the networks and arrays here are tiny, so a
#: multi-threaded BLAS spends more time spinning than computing (measured 5-50x slower under
#: load), and a run's numbers must not depend on the threads. Set with ``setdefault`` (a
#: user's own thread count is kept) in portable mode and out of it.
THREAD_ENV: dict[str, str] = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                              "OPENBLAS_NUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1",
                              "VECLIB_MAXIMUM_THREADS": "1"}

#: CPU flags (as /proc/cpuinfo spells them) the pinned level needs
_LEVEL_FLAGS = ("avx", "avx2", "fma", "f16c", "bmi1", "bmi2")


class PortableNumericsWarning(UserWarning):
    """Portable mode could not hold (a library loaded first, a CPU below the level), or a run
    made under other numerics was loaded."""


def portable_requested(environ: Mapping[str, str] | None = None) -> bool:
    """Whether :data:`MODE_VAR` asks for portable mode (unset or ``1``: yes; ``0``: no)."""
    env = os.environ if environ is None else environ
    value = env.get(MODE_VAR, "1").strip()
    if value not in ("0", "1", ""):
        raise ValueError(f"{MODE_VAR} = {value!r} is not allowed; allowed values: 0 (off) "
                         "or 1 (on, the default)")
    return value != "0"


def _cpuinfo() -> dict[str, str]:
    """The first processor's fields of /proc/cpuinfo (empty where there is none)."""
    out: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if not line.strip():
                    break
                key, _, value = line.partition(":")
                out[key.strip()] = value.strip()
    except OSError:
        pass
    return out


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo, else :func:`platform.processor`)."""
    return _cpuinfo().get("model name") or platform.processor() or platform.machine()


def host_has_level() -> bool | None:
    """Whether this CPU has the pinned level (None: not an x86-64 CPU or not known without
    loading numpy; /proc/cpuinfo is read where there is one)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return None
    flags = _cpuinfo().get("flags")
    if flags is None:
        return None
    have = set(flags.split())
    return all(f in have for f in _LEVEL_FLAGS)


def settings(environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """The variables :func:`apply` sets: :data:`THREAD_ENV`, plus :data:`PORTABLE_ENV` in
    portable mode on a CPU that has the level (pinning a level the CPU lacks would make the
    libraries refuse to load or fault)."""
    out = dict(THREAD_ENV)
    if portable_requested(environ) and host_has_level() is not False:
        out.update(PORTABLE_ENV)
    return out


def apply(environ: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """Set :func:`settings` in ``environ`` (default ``os.environ``) and return them; call it
    before numpy or torch is imported (entry points only, never at ``import aamrepro``).

    The thread counts are set only where unset. In portable mode the switches of
    :data:`PORTABLE_ENV` are set whatever they held (a different value is reported, since it
    would break portability; ``AAMREPRO_PORTABLE=0`` leaves them to the user). Warns
    (:class:`PortableNumericsWarning`) if numpy or torch is already loaded and dispatches above
    the level, and if the CPU lacks the level.
    """
    env = os.environ if environ is None else environ
    chosen = settings(env)
    for key, value in THREAD_ENV.items():
        env.setdefault(key, value)
    if not portable_requested(env):
        return chosen
    if host_has_level() is False:
        warnings.warn(f"this CPU ({cpu_model()}) lacks {LEVEL}: portable mode cannot pin that "
                      "level here, so results will differ from the recorded digests "
                      "(docs/reproducibility.md)", PortableNumericsWarning, stacklevel=2)
        return chosen
    for key, value in PORTABLE_ENV.items():
        old = env.get(key)
        if old is not None and old != value:
            warnings.warn(f"portable mode sets {key}={value!r} (it held {old!r}); set "
                          f"{MODE_VAR}=0 to keep your own value", PortableNumericsWarning,
                          stacklevel=2)
        env[key] = value
    if env is os.environ:
        late = _late_libraries()
        if late:
            warnings.warn("portable mode was applied after " + "; ".join(late) + ", so those "
                          "kernels are not pinned in this process: start it through an entry "
                          "point (python -m aamrepro, scripts/run_notebook.sh) or call "
                          "aamrepro.numerics.apply() before importing numpy or torch",
                          PortableNumericsWarning, stacklevel=2)
    return chosen


def _late_libraries() -> list[str]:
    """The libraries already loaded whose kernels dispatch above the level."""
    use = simd_in_use(load=False)
    late = []
    if use.get("numpy_dispatch") and set(use["numpy_dispatch"]) - {"X86_V3"}:
        late.append(f"numpy was imported (dispatching {', '.join(use['numpy_dispatch'])})")
    core = use.get("openblas_core")
    if core and core != PORTABLE_ENV["OPENBLAS_CORETYPE"]:
        late.append(f"numpy's OpenBLAS uses {core} kernels")
    cap = use.get("torch_capability")
    if cap and cap.lower() != PORTABLE_ENV["ATEN_CPU_CAPABILITY"]:
        late.append(f"torch was imported (CPU capability {cap})")
    return late


def _openblas_core() -> str | None:
    """The kernel family numpy's bundled OpenBLAS runs (Linux: found via /proc/self/maps)."""
    import ctypes

    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({ln.split()[-1] for ln in fh
                            if "openblas" in ln.lower() and ".so" in ln and "/" in ln})
    except OSError:
        return None
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename",
                     "openblas_get_corename64_", "openblas_get_corename"):
            fn = getattr(lib, name, None)
            if fn is not None:
                fn.restype = ctypes.c_char_p
                return fn().decode()
    return None


def simd_in_use(load: bool = True) -> dict[str, Any]:
    """The SIMD levels in use in this process: numpy's baseline and the dispatch groups it
    runs, OpenBLAS's kernel family, torch's ATen CPU capability and its MKL version. With
    ``load=False`` a library not yet imported is left out (its entries are None)."""
    out: dict[str, Any] = {"numpy_baseline": None, "numpy_dispatch": None,
                           "openblas_core": None, "torch_capability": None, "mkl": None}
    if load or "numpy" in sys.modules:
        from numpy._core import _multiarray_umath as mu  # numpy >= 2: the dispatch tables

        feats = mu.__cpu_features__
        out["numpy_baseline"] = list(mu.__cpu_baseline__)
        out["numpy_dispatch"] = [g for g in mu.__cpu_dispatch__ if feats.get(g)]
        out["openblas_core"] = _openblas_core()
    if "torch" in sys.modules:  # never loaded for this (evaluation workers run without torch)
        torch = sys.modules["torch"]
        out["torch_capability"] = torch.backends.cpu.get_cpu_capability()
        out["mkl"] = bool(torch.backends.mkl.is_available())
    return out


def signature() -> dict[str, Any]:
    """What fixes the bits of a run besides its config and seed, and nothing else: portable
    mode and its switches (then the same on every host that has the level, so a policy file
    that records it stays byte-identical across such hosts), else the CPU and the levels its
    libraries picked. Recorded in policy files and checkpoints."""
    use = simd_in_use(load=False)
    portable = (portable_requested() and not _late_libraries()
                and all(os.environ.get(k) == v for k, v in PORTABLE_ENV.items()))
    rec: dict[str, Any] = {"portable": portable, "level": LEVEL if portable else None,
                           "numpy_dispatch": use["numpy_dispatch"],
                           "openblas_core": use["openblas_core"],
                           "torch_capability": use["torch_capability"],
                           "settings": {k: os.environ[k] for k in PORTABLE_ENV
                                        if k in os.environ}}
    if not portable:
        rec["cpu"] = cpu_model()
    return rec


def provenance() -> dict[str, Any]:
    """:func:`signature` and the host: CPU model, machine, whether it has the level, numpy's
    baseline, the library versions and the thread settings (recorded in a training run's
    ``metrics.json`` and an evaluation's ``meta.json``)."""
    import numpy as np

    use = simd_in_use()
    return {**signature(), "cpu": cpu_model(), "machine": platform.machine(),
            "host_has_level": host_has_level(), "numpy_baseline": use["numpy_baseline"],
            "numpy": np.__version__,
            "torch": getattr(sys.modules.get("torch"), "__version__", None),
            "threads": {k: os.environ[k] for k in THREAD_ENV if k in os.environ}}


def _mode_of(rec: Any) -> tuple[Any, ...] | None:
    """What must agree for two runs to share their numerics."""
    if not isinstance(rec, Mapping):
        return None
    if rec.get("portable"):  # the same pinned level and switches on any host that has it
        return (True, tuple(sorted((rec.get("settings") or {}).items())))
    return (False, rec.get("cpu"), tuple(rec.get("numpy_dispatch") or ()),
            rec.get("openblas_core"))


def describe(rec: Any) -> str:
    """One line naming the numerics of a :func:`signature` record."""
    if not isinstance(rec, Mapping):
        return "not recorded (made before issue 18)"
    if rec.get("portable"):  # the switches say it all, whichever libraries were loaded
        return f"portable, {LEVEL}: " + ", ".join(
            f"{k}={v}" for k, v in sorted((rec.get("settings") or {}).items()))
    parts = [f"numpy {'+'.join(rec.get('numpy_dispatch') or []) or 'baseline'}",
             f"OpenBLAS {rec.get('openblas_core')}"]
    if rec.get("torch_capability"):
        parts.append(f"torch {rec['torch_capability']}")
    return f"native on {rec.get('cpu')} ({', '.join(parts)})"


def check_same(recorded: Any, what: str, now: Mapping[str, Any] | None = None) -> str | None:
    """Warn (:class:`PortableNumericsWarning`, never refuse) when ``recorded`` (a
    :func:`signature` record loaded from a run; None, for one made before the record existed,
    is not compared) was made under other numerics than ``now`` (default: this process);
    returns the message, or None when they agree."""
    now = signature() if now is None else now
    if recorded is None or _mode_of(recorded) == _mode_of(now):
        return None  # nothing recorded (made before issue 18): nothing to compare
    msg = (f"{what} was made with numerics {describe(recorded)}; this process runs "
           f"{describe(now)}: the same seed may give other bits")
    warnings.warn(msg, PortableNumericsWarning, stacklevel=2)
    return msg


def evaluation_record(policies: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """An evaluation's ``meta.json`` record: :func:`provenance`, after warning
    (:func:`check_same`) for each policy of ``policies``
    (:func:`aamrepro.evaluation.provenance.policy_provenance`: slot -> record with ``path`` and
    the ``numerics`` its file holds) trained under other numerics."""
    now = signature()
    for slot, rec in sorted((policies or {}).items()):
        if isinstance(rec, Mapping):
            check_same(rec.get("numerics"), f"the {slot} policy {rec.get('path')}", now)
    return provenance()


def _records(studies: Mapping[str, Any]) -> tuple[list[Any], list[Any]]:
    """The evaluations' and their trained policies' records of report studies (duck-typed
    ``StudyData``: ``dqn``, ``dqn_ideal``, ``baselines`` map to tables with a ``meta``)."""
    evals: list[Any] = []
    trained: list[Any] = []
    for sd in studies.values():
        for group in ("dqn", "dqn_ideal", "shielded", "baselines"):
            for tables in (getattr(sd, group, None) or {}).values():
                meta = getattr(tables, "meta", None) or {}
                evals.append(meta.get("numerics"))
                for pol in (meta.get("policies") or {}).values():
                    if isinstance(pol, Mapping):
                        trained.append(pol.get("numerics"))
    return evals, trained


def report_summary(studies: Mapping[str, Any]) -> dict[str, Any]:
    """The report's numerics section: each distinct numerics (:func:`describe`) of the
    evaluations and of the training runs of their policies, with counts. Host-independent in
    portable mode (the CPU models stay in ``meta.json`` / ``metrics.json``). Warns when the
    studies mix numerics."""
    evals, trained = _records(studies)
    seen: dict[str, dict[str, Any]] = {}
    for kind, recs in (("evaluations", evals), ("training_runs", trained)):
        for rec in recs:
            sig = {k: v for k, v in rec.items() if k in _SIGNATURE_KEYS} \
                if isinstance(rec, Mapping) else None
            row = seen.setdefault(describe(sig), {"numerics": describe(sig),
                                                  "evaluations": 0, "training_runs": 0})
            row[kind] += 1
    rows = list(seen.values())
    if len(rows) > 1:
        warnings.warn("the report's tables were made under different numerics: "
                      + "; ".join(r["numerics"] for r in rows), PortableNumericsWarning,
                      stacklevel=2)
    return {"portable": bool(rows) and all(r["numerics"].startswith("portable")
                                           for r in rows),
            "mixed": len(rows) > 1, "by_numerics": rows}


_SIGNATURE_KEYS = ("portable", "level", "numpy_dispatch", "openblas_core", "torch_capability",
                   "settings", "cpu")


def main(argv: list[str] | None = None) -> int:
    """``python -m aamrepro.numerics [--shell | --show]``: print the variables portable mode
    sets as ``export`` lines (for shell entry points: ``eval "$(python -m aamrepro.numerics
    --shell)"``), or the provenance of this process."""
    import argparse
    import json
    import shlex

    ap = argparse.ArgumentParser(prog="python -m aamrepro.numerics",
                                 description=main.__doc__.splitlines()[0] if main.__doc__
                                 else None)
    ap.add_argument("--show", action="store_true", help="apply, load numpy and torch, print "
                    "the provenance record as JSON")
    args = ap.parse_args(argv)
    if args.show:
        apply()
        import torch  # noqa: F401 - loaded so that its capability is reported

        print(json.dumps(provenance(), indent=1))
        return 0
    env = dict(os.environ)
    chosen = apply(env)
    for key in chosen:
        print(f"export {key}={shlex.quote(env[key])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

