"""curiotorch/rng.py: the SplitMix64 streams agree in Python, numpy, torch and C (csrc/splitmix.h)."""

from __future__ import annotations

import ctypes
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

from curiotorch import native, rng

SEEDS = [0, 1, 7, 2**40 + 3, -5]


def test_reference_values():
    # SplitMix64's published first outputs for state 0 (x += GOLDEN; mix): the stream key of seed 0
    assert rng.stream_key(0) == 0xE220A8397B1DCDAF
    assert rng.mix64(0x9E3779B97F4A7C15 * 2) == 0x6E789E6AA1B965F4
    assert rng.uniform_reference(0, 0) == (rng.mix64(rng.stream_key(0)) >> 11) * 2.0**-53
    assert rng.splitmix64_reference(3, 2, 5) == rng.uniform_reference(3, 2 * rng.DRAWS_PER_STEP + 5)


def test_numpy_and_torch_equal_the_reference():
    keys = np.array([rng.stream_key(s) for s in SEEDS], dtype=np.uint64)[:, None]
    counters = np.array([0, 1, 2, 2**20 + 3, 2**40], dtype=np.uint64)
    u = rng.uniforms(keys, counters)
    ref = [[rng.uniform_reference(s, int(c)) for c in counters] for s in SEEDS]
    assert u.tolist() == ref
    g = rng.CounterRNG(SEEDS, block=3)
    for t in (0, 2, 3, 9):
        ref = [[rng.splitmix64_reference(s, t, j) for j in range(4)] for s in SEEDS]
        assert g.uniform(t, 4).tolist() == ref
    assert ((u >= 0) & (u < 1)).all()


def test_activation_keeps_exporting_the_agent_stream():
    from curiotorch.rng import CounterRNG, splitmix64_reference

    assert CounterRNG is rng.CounterRNG and splitmix64_reference is rng.splitmix64_reference


def test_c_header_equals_the_reference(tmp_path: Path):
    cc = native._compiler()
    if cc is None:
        pytest.skip("no C compiler")
    src = tmp_path / "u.c"
    src.write_text(
        '#include "splitmix.h"\ndouble u(uint64_t key, uint64_t c) { return splitmix64_uniform(key, c); }\n'
    )
    lib = tmp_path / "u.so"
    header_dir = Path(native.__file__).parent / "csrc"
    subprocess.run([cc, *native.CFLAGS, "-I", str(header_dir), "-o", str(lib), str(src)], check=True)
    u = ctypes.CDLL(str(lib)).u
    u.argtypes, u.restype = [ctypes.c_uint64, ctypes.c_uint64], ctypes.c_double
    for s in SEEDS:
        for c in (0, 5, 2**20 * 7 + 1, 2**63 + 11):
            assert u(rng.stream_key(s), c) == rng.uniform_reference(s, c), (s, c)
    assert native.HEADERS[0] == header_dir / "splitmix.h"  # part of the kernels' cache key


def test_counter_rng_keys_are_the_int64_bits_of_the_stream_keys():
    g = rng.CounterRNG(SEEDS)
    bits = g.keys.view(-1).numpy().view(np.uint64).tolist()
    assert bits == [rng.stream_key(s) for s in SEEDS]
    assert g.keys.dtype == torch.int64
