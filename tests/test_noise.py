"""The arm's counter-based sensor-noise stream (curiotorch/envs/noise.py)."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
import torch

from curiotorch.envs.noise import NoiseStream, fresh_seed, normals

M = (1 << 64) - 1


def _mix(z: int) -> int:
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & M
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & M
    return z ^ (z >> 31)


def _uniform(seed: int, c: int) -> float:
    """Pure-Python SplitMix64 reference, written out independently of the module."""
    g = 0x9E3779B97F4A7C15
    key = _mix((seed + g) & M)
    return (_mix((key + c * g) & M) >> 11) * 2.0**-53


def _normal(seed: int, n: int) -> float:
    u1, u2 = _uniform(seed, 2 * n), _uniform(seed, 2 * n + 1)
    return math.sqrt(-2.0 * math.log1p(-u1)) * math.cos(2.0 * math.pi * u2)


def test_matches_pure_python_reference():
    seeds = [0, 7, 2**40 + 3]
    s = NoiseStream(seeds, block=4)
    got = np.concatenate([s.normal(3), s.normal(1), s.normal(5)], axis=1)  # crosses block boundaries
    want = np.array([[_normal(sd, n) for n in range(9)] for sd in seeds])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert s.counter == 9


def test_batch_equals_singles_and_block_independent():
    seeds = [10, 11, 12, 13]
    ks = [3, 5, 1, 7, 2, 4] * 20
    batch = NoiseStream(seeds, block=16)
    got = np.concatenate([batch.normal(k) for k in ks], axis=1)
    for b, sd in enumerate(seeds):
        for block in (1, 5, 512):
            one = NoiseStream([sd], block=block)
            np.testing.assert_array_equal(np.concatenate([one.normal(k) for k in ks], axis=1)[0], got[b])


def test_moments():
    z = normals(np.array([[123456789]], dtype=np.uint64), 0, 200_000)[0]
    assert abs(z.mean()) < 0.01
    assert abs(z.std() - 1.0) < 0.01
    assert abs(np.mean(z**4) - 3.0) < 0.06  # Gaussian kurtosis
    assert np.isfinite(z).all()


def test_seeds_differ_and_fresh_seeds():
    a, b = NoiseStream([1]).normal(8), NoiseStream([2]).normal(8)
    assert not np.array_equal(a, b)
    assert fresh_seed() != fresh_seed()
    assert 0 <= fresh_seed() < 2**63


def test_state_round_trip_weights_only():
    s = NoiseStream([3, 4], block=8)
    s.normal(5)
    buf = io.BytesIO()
    torch.save(s.state_dict(), buf)
    buf.seek(0)
    sd = torch.load(buf, weights_only=True)
    assert sd == {"seeds": [3, 4], "counter": 5}
    ahead = s.normal(6).copy()
    r = NoiseStream([0, 0], block=3)
    r.load_state_dict(sd)
    np.testing.assert_array_equal(r.normal(6), ahead)
    with pytest.raises(ValueError, match="2 robots"):
        NoiseStream([0, 0]).load_state_dict({"seeds": [1], "counter": 0})
    with pytest.raises(ValueError, match=">= 1"):
        NoiseStream([0], block=0)
