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
