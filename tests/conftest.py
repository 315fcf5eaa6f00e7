"""Shared test fixtures. Portable numerics (aamrepro.numerics, issue 18) are applied first,
before any test module loads numpy or torch, so that the suite computes the same bits on every
x86-64 CI machine with AVX2 (AAMREPRO_PORTABLE=0 runs it with the host's fastest kernels)."""

from __future__ import annotations

from aamrepro import numerics

numerics.apply()

from collections.abc import Iterator  # noqa: E402

import pytest  # noqa: E402


@pytest.fixture
def one_torch_thread() -> Iterator[None]:
    """Train as the package does (train.torch_threads = 1): torch's default of one thread per
    core spins OpenMP workers that make these tiny updates many times slower on a busy CPU."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def pytest_collection_finish(session: pytest.Session) -> None:
    """Start the two fast-profile runs of tests/test_pipeline.py (tests/fast_runs.py) as soon
    as a selected test needs them, so that they run beside the rest of the suite instead of
    after it (the unit tests are one process; on 2 cores the three share the machine)."""
    if session.config.option.collectonly:
        return
    if any("fast_profiles" in getattr(item, "fixturenames", ()) for item in session.items):
        from tests import fast_runs

        fast_runs.ensure_started()


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """Stop any fast-profile run still running and remove their folders."""
    import sys

    runs = sys.modules.get("tests.fast_runs")
    if runs is not None:
        runs.stop_all()
