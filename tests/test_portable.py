"""curiotorch/portable.py: exp, sigmoid and the multiply-add give the same bits on every CPU, at every size
and position in a tensor, as their C twins (csrc/portable.h) and as values recorded once (so a CPU whose
torch takes other code paths cannot pass with other bits). tests/test_capabilities.py runs this file under
each CPU capability torch can be forced to."""

from __future__ import annotations

import ctypes
import hashlib
import math
import re
import struct
from pathlib import Path

import pytest
import torch

from curiotorch import native, portable
from curiotorch.learning import BMM_OWN_LOOP_BELOW, GrowingPerceptronQ

torch.set_num_threads(1)


def f32_sweep() -> torch.Tensor:
    """Floats of every binade that matters: a fine grid over [−110, 100], random ones, and the edges."""
    g = torch.Generator().manual_seed(0)
    grid = (torch.arange(-110_000, 100_001).double() * 1e-3).float()  # not linspace: its bits are the CPU's
    rand = (torch.rand(100_000, generator=g, dtype=torch.float64) * 60 - 30).float()
    tiny = torch.tensor([0.0, -0.0, 1e-30, -1e-30, 1e-7, -1e-7, 88.72, 88.73, -103.97, -104.5, 1e30, -1e30])
    edges = torch.tensor([math.inf, -math.inf])
    return torch.cat([grid, rand, tiny, edges])


def md5(t: torch.Tensor) -> str:
    return hashlib.md5(t.contiguous().numpy().tobytes()).hexdigest()


def c_f32(kind: int, x: torch.Tensor, b: torch.Tensor | None = None, c: torch.Tensor | None = None):
    lib = native.library()
    if lib is None:
        pytest.skip(f"native kernels unavailable: {native.unavailable_reason()}")
    x = x.contiguous()
    b = x if b is None else b.contiguous()
    c = x if c is None else c.contiguous()
    y = torch.empty_like(x)
    lib.portable_f32(kind, x.data_ptr(), b.data_ptr(), c.data_ptr(), y.data_ptr(), x.numel())
    return y


def bits(x: torch.Tensor) -> torch.Tensor:
    return x.view(torch.int32 if x.dtype == torch.float32 else torch.int64)


def test_table_is_two_to_the_i_over_32():
    for i, entry in enumerate(portable.EXP2_TABLE):
        value = struct.unpack("<d", struct.pack("<q", entry + (i << 47)))[0]
        assert value == 2.0 ** (i / 32) or abs(value - 2.0 ** (i / 32)) <= 2.0**-52, i
    header = (Path(native.__file__).parent / "csrc" / "portable.h").read_text()
    block = header.split("PORTABLE_EXP2_TABLE[32] = {", 1)[1].split("};", 1)[0]
    assert tuple(int(v, 16) for v in re.findall(r"0x[0-9a-f]+", block)) == portable.EXP2_TABLE


def test_exp_is_accurate():
    """Within 0.502 ulp (glibc expf's bound) of e^x, computed in float64 by Python's math.exp."""
    x = f32_sweep()
    y = portable.exp(x).double()
    x64 = x.double()
    ref = torch.tensor([math.exp(v) if v < 88.8 else math.inf for v in x64.tolist()], dtype=torch.float64)
    finite = torch.isfinite(ref) & (ref > 2.0**-126) & (ref < 3.4e38)
    ulp = torch.frexp(ref[finite].float())[1].double().sub(24).exp2()
    assert ((y[finite] - ref[finite]).abs() / ulp).max() <= 0.5021
    assert portable.exp(torch.tensor([math.inf, -math.inf, 89.0, -104.0, 0.0])).tolist() == [
        math.inf, 0.0, math.inf, 0.0, 1.0]
    assert math.isnan(portable.exp(torch.tensor([math.nan])).item())
    x64 = torch.arange(-700_000, 700_001, 7).double() * 1e-3
    ref64 = torch.tensor([math.exp(v) for v in x64.tolist()], dtype=torch.float64)
    rel = (portable.exp(x64) / ref64 - 1).abs()
    assert rel.max() <= 4 * 2.0**-53
    assert portable.exp(torch.tensor([-800.0, 800.0], dtype=torch.float64)).tolist() == [0.0, math.inf]


def test_tanh_is_accurate():
    """Within 0.51 ulp of tanh x (Python's math.tanh, in float64), odd, and 1 for large |x|."""
    x = torch.cat([f32_sweep() / 10, torch.tensor([2.0**-13, -(2.0**-13), 2.0**-14, 1e-38, 3e-4])])
    y = portable.tanh(x).double()
    ref = torch.tensor([math.tanh(v) for v in x.double().tolist()], dtype=torch.float64)
    normal = ref.abs() > 2.0**-126
    ulp = torch.frexp(ref[normal].float())[1].double().sub(24).exp2()
    assert ((y[normal] - ref[normal]).abs() / ulp).max() <= 0.51
    assert torch.equal(portable.tanh(-x), -portable.tanh(x))
    assert portable.tanh(torch.tensor([math.inf, -math.inf, 20.0])).tolist() == [1.0, -1.0, 1.0]


def test_the_same_bits_at_every_size_and_position():
    """torch's vector code takes full vectors and its scalar code the tail: the helpers must not care."""
    g = torch.Generator().manual_seed(1)
    x = (torch.rand(67, generator=g) * 40 - 20).float()
    b, c = torch.rand(67, generator=g), torch.rand(67, generator=g)
    one = {  # each value computed alone (torch's scalar code)
        "exp": torch.cat([portable.exp(x[i : i + 1]) for i in range(67)]),
        "sigmoid": torch.cat([portable.sigmoid(x[i : i + 1]) for i in range(67)]),
        "mul_add": torch.cat([portable.mul_add(x[i : i + 1], b[i : i + 1], c[i : i + 1]) for i in range(67)]),
        "tanh": torch.cat([portable.tanh(x[i : i + 1]) for i in range(67)]),
    }
    for n in (1, 2, 3, 5, 7, 8, 9, 15, 16, 17, 31, 33, 67):
        for start in (0, 67 - n):
            s = slice(start, start + n)
            assert torch.equal(bits(portable.exp(x[s])), bits(one["exp"][s])), (n, start)
            assert torch.equal(bits(portable.sigmoid(x[s])), bits(one["sigmoid"][s])), (n, start)
            assert torch.equal(bits(portable.mul_add(x[s], b[s], c[s])), bits(one["mul_add"][s])), (n, start)
            assert torch.equal(bits(portable.tanh(x[s])), bits(one["tanh"][s])), (n, start)
    grid = x[:60].reshape(3, 20).t()  # non-contiguous
    assert torch.equal(bits(portable.sigmoid(grid)), bits(one["sigmoid"][:60].reshape(3, 20).t()))


# md5 of the helpers' float32 bits over f32_sweep(), recorded once: every CPU must give these.
RECORDED = {
    "tanh": "3d1a7c39459dfa061749430f8e238743",
    "exp": "7959c2991aa413116b968aceb8733500",
    "sigmoid": "fdc86f73ba1e53727650967737f4d26a",
    "mul_add": "e8dafb88096c2b6f8c7fa10757a811ca",
    "exp64": "80399eab9da455f9d60697cc34dce247",
}
INPUTS_MD5 = ("8980d1c4a2658d86e4e54c4739bd76fb", "43d8d84613c1db4fdaf6bf91b2cfc14a")  # x, a: the inputs too


def recorded_inputs():
    x = f32_sweep()
    g = torch.Generator().manual_seed(2)
    b = (torch.rand(x.shape, generator=g) * 2 - 1).float()
    c = (torch.rand(x.shape, generator=g) * 2 - 1).float() * 1e-3
    a = (torch.rand(x.shape, generator=g) * 2 - 1).float()
    x64 = torch.arange(-720_000, 720_001, 5).double() * 1e-3
    return x, a, b, c, x64


def test_helpers_give_the_recorded_bits_and_the_c_ones():
    x, a, b, c, x64 = recorded_inputs()
    assert (md5(x), md5(a)) == INPUTS_MD5
    got = {
        "tanh": portable.tanh(x),
        "exp": portable.exp(x),
        "sigmoid": portable.sigmoid(x),
        "mul_add": portable.mul_add(a, b, c),
        "exp64": portable.exp(x64),
    }
    c_side = {"tanh": c_f32(3, x), "exp": c_f32(0, x), "sigmoid": c_f32(1, x), "mul_add": c_f32(2, a, b, c)}
    y64 = torch.empty_like(x64)
    native.library().portable_f64(x64.data_ptr(), y64.data_ptr(), x64.numel())
    c_side["exp64"] = y64
    for k in got:
        assert torch.equal(bits(got[k]), bits(c_side[k])), k
        assert md5(got[k]) == RECORDED[k], (k, md5(got[k]))


def test_mul_add_is_a_fused_multiply_add_but_for_double_rounding():
    """Against the C library's fmaf (one rounding): equal on (nearly) all of a million random triples."""
    lib = ctypes.CDLL(None)
    fmaf = lib.fmaf
    fmaf.argtypes, fmaf.restype = [ctypes.c_float] * 3, ctypes.c_float
    g = torch.Generator().manual_seed(3)
    a, b, c = (torch.randn(3, 20_000, generator=g) * torch.tensor([[1.0], [0.3], [1e-2]])).unbind(0)
    got = portable.mul_add(a, b, c)
    ref = torch.tensor([fmaf(x, y, z) for x, y, z in zip(a.tolist(), b.tolist(), c.tolist(), strict=True)])
    assert (bits(got) != bits(ref)).sum() <= 1


@pytest.mark.parametrize("n_in, n_out", [(6, 6), (13, 6), (66, 6), (7, 57), (67, 6), (80, 9)])
def test_net_input_sums_in_label_order(n_in, n_out):
    """in_a = Σ s_n w_na from 0 in label order in float32, below and above torch's own-bmm-loop size."""
    net = GrowingPerceptronQ(3)
    net.grow(n_in, n_out)
    g = torch.Generator().manual_seed(n_in)
    net.weight.copy_(torch.randn(net.weight.shape, generator=g))
    s = torch.rand(3, n_in, generator=g)
    ref = torch.zeros(3, n_out)
    for n in range(n_in):
        ref = ref + s[:, n : n + 1] * net.weight[:, n]
    assert (n_in * n_out < BMM_OWN_LOOP_BELOW) == (n_in * n_out < 400)
    assert torch.equal(bits(net.net_input(s)), bits(ref))
