"""Guards for the simulator's vectorised fast paths (issue 2, Performance).

The hot path has a few internal forms that must agree with the plain ones: partner-major
distances, the two neighbour-selection regimes (sort for few observers, minimum passes for many),
the float32 draws, and results built without the dataclasses' generated ``__init__``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from aamrepro import workspace
from aamrepro.config import IDEAL_SURVEILLANCE, EnvConfig, SensingConfig, SurveillanceConfig
from aamrepro.sim import draws, safety, sensing
from aamrepro.sim.core import SimState, Simulator, StepResult


@pytest.mark.parametrize("b,n", [(1, 1), (1, 36), (3, 5), (8, 36), (50, 24)])
def test_distance_jmajor_is_pairwise_distance(b, n):
    pos = np.random.default_rng(b * 100 + n).uniform(-1000, 1000, (b, n, 3))
    d = safety.distance_jmajor(pos.reshape(b * n, 3).T, b, n)
    assert d.shape == (n, b, n) and d.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(d.transpose(1, 0, 2), safety.pairwise_distance(pos))


def test_count_partners():
    flags = np.random.default_rng(0).random((24, 100)) < 0.3
    np.testing.assert_array_equal(safety.count_partners(flags), flags.sum(0))
    assert safety.count_partners(flags).dtype == np.intp


def test_draws_are_deterministic_and_distributed():
    a = draws.normals(draws.raw_bits(np.random.default_rng(5), 400_000))
    b = draws.normals(draws.raw_bits(np.random.default_rng(5), 400_000))
    np.testing.assert_array_equal(a, b)
    assert a.dtype == np.float32 and np.all(np.isfinite(a))
    assert abs(a.mean()) < 0.01 and abs(a.std() - 1.0) < 0.01
    assert abs((a**4).mean() - 3.0) < 0.05  # normal kurtosis
    half = a.size // 2  # the cos and sin halves are independent
    assert abs(np.corrcoef(a[:half], a[half:])[0, 1]) < 0.01
    bits = draws.raw_bits(np.random.default_rng(6), 200_000)
    u = draws.uniforms(bits)
    assert u.min() >= 0.0 and u.max() < 1.0 and abs(u.mean() - 0.5) < 0.005
    np.testing.assert_array_equal(draws.below(bits, 0.05), u < np.float32(0.05))
    np.testing.assert_allclose(draws.uniforms(bits, high=0.5), 0.5 * u, rtol=1e-6)
    with pytest.raises(ValueError, match="even"):
        draws.normals(bits[:3])


def test_scratch_reused_per_name_and_shape():
    x = workspace.scratch("t", (3, 4), np.float64)
    assert workspace.scratch("t", (3, 4), np.float64) is x
    assert workspace.scratch("t", (4, 3), np.float64) is not x


@pytest.mark.parametrize("surv", [IDEAL_SURVEILLANCE, SurveillanceConfig()])
def test_small_and_large_selection_agree(monkeypatch, surv):
    """The sort path (few observers) and the minimum-pass path give the same observation."""
    rng = np.random.default_rng(3)
    b, n = 6, 12
    pos = rng.uniform(0, 900, (b, n, 3))
    vel = np.tile([0.0, 7.0, 0.0], (b, n, 1))
    energy = np.full((b, n), 1e6)
    active = rng.random((b, n)) < 0.8
    dmin = np.full((b, n), 200.0)
    sens = SensingConfig()
    out = {}
    for small in (0, 10_000):
        monkeypatch.setattr(sensing, "_SMALL_M", small)
        out[small] = sensing.observe(pos, vel, energy, active, dmin, np.random.default_rng(9),
                                     surv, sens)
    for f in ("obs", "risk", "neighbors"):
        np.testing.assert_array_equal(getattr(out[0], f), getattr(out[10_000], f))


def test_step_results_are_complete_frozen_dataclasses():
    sim = Simulator(EnvConfig())
    rng = np.random.default_rng(0)
    st = sim.reset(rng, np.array([3, 5]), np.array([4, 2]))
    new, res = sim.step(st, rng.integers(0, 14, st.shape), rng)
    assert set(vars(new)) == {f.name for f in dataclasses.fields(SimState)}
    assert set(vars(res)) == {f.name for f in dataclasses.fields(StepResult)}
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.reward = None
    np.testing.assert_array_equal(res.distance, safety.pairwise_distance(new.pos))
    assert new.dist is res.distance
    assert np.array_equal(res.los_pair, np.swapaxes(res.los_pair, 1, 2))
