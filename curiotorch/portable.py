"""Arithmetic whose bits do not depend on the CPU (docs/native.md, "Same bits on every CPU").

torch compiles its CPU kernels once per capability (the generic code, AVX2, AVX-512) and picks one at
start-up (``ATEN_CPU_CAPABILITY`` forces one). Basic IEEE operations (+, −, ×, ÷, conversions, comparisons)
round the same way in all of them, but two kinds of result do not:

* **transcendental functions** (``torch.exp``, ``torch.sigmoid``): full vectors go through SLEEF's vector
  code and the leftover tail (fewer elements than the vector width, which depends on the capability)
  through the C library's scalar ``expf``, which rounds differently in the last bit;
* **fused multiply-adds** (``addcmul``, ``add(alpha=)``): a single rounding under AVX2 and AVX-512, two
  under the generic code.

The agent's equations therefore use the helpers below, built from basic operations only. Each is a
handful of torch ops, and ``csrc/agent_step.c`` repeats the same operations in the same order (compiled
with ``-ffp-contract=off``), so the torch modules and the C kernel give the same bits on every CPU, at any
batch size and position in a tensor.

* :func:`exp` for float32 is the algorithm of the GNU C library's ``expf`` (since glibc 2.27; Szabolcs
  Nagy's, from Arm's optimized-routines, MIT licence): x·32/ln 2 = k + r, e^x = 2^(k/32) · 2^(r/32), with
  2^(k/32) built exactly from a 32-entry table and the bits of the exponent, 2^(r/32) a cubic polynomial,
  all in float64, rounded once to float32. It is within 0.502 ulp of e^x, and it gives the same float as
  glibc's ``expf`` — the exp torch's scalar code used on the machines where this project's recorded runs
  were made — on all but a handful of floats (compared once against glibc 2.36: 1 of the 7.5·10⁸ floats
  with |x| ≤ 120 differs, where glibc's FMA evaluation rounds differently), so recorded results keep
  their bits.
* :func:`exp` for float64: the same reduction with natural-unit r and a degree-6 Taylor polynomial
  (about 1 ulp); results below 2^−1022 flush to 0.
* :func:`tanh` for float32: sign(x)·(1 − e)/(1 + e) with e = e^(−2|x|) by the float64 :func:`exp`, and
  |x| − |x|³/3 below |x| = 2^−13 (where 1 − e would cancel), in float64, rounded once (within 0.51 ulp).
* :func:`mul_add` for float32: a·b + c in float64, rounded to float32. The product of two float32 is exact
  in float64, so this is a fused multiply-add except when the float64 rounding of the sum lands exactly
  on a float32 rounding boundary (double rounding, about once in 10⁹ operations).
"""

from __future__ import annotations

import struct
from decimal import Decimal, localcontext

import torch
from torch import Tensor

TABLE_BITS = 5
N = 1 << TABLE_BITS  # 32 steps per octave
SHIFT = float.fromhex("0x1.8p52")  # t + SHIFT − SHIFT rounds t to an integer, ties to even (|t| < 2^51)
SHIFT_BITS = 0x4338000000000000  # bits of SHIFT: bits(t + SHIFT) − SHIFT_BITS is that integer
INV_LN2_N = float.fromhex("0x1.71547652b82fep+0") * N  # 32 / ln 2
LN2_N_HI = float.fromhex("0x1.62e42fee00000p-1") / N  # ln 2 / 32, high part (32 bits: k·HI is exact)
LN2_N_LO = float.fromhex("0x1.a39ef35793c76p-33") / N  # the rest of ln 2 / 32
# glibc expf's polynomial: 2^(r/32) ≈ 1 + C2·r + C1·r² + C0·r³ for |r| ≤ 1/2
EXPF_POLY = (
    float.fromhex("0x1.c6af84b912394p-5") / N**3,
    float.fromhex("0x1.ebfce50fac4f3p-3") / N**2,
    float.fromhex("0x1.62e42ff0c52d6p-1") / N,
)
EXP_TAYLOR = tuple(1.0 / f for f in (720, 120, 24, 6, 2, 1, 1))  # e^r ≈ Σ r^j / j!, j = 6 … 0 (Horner)
FLOAT32_RANGE = (-104.0, 89.0)  # e^x is 0 below (rounds to 0 in float32) and inf above
FLOAT64_RANGE = (-708.0, 709.0)  # e^x below 2^−1022 flushes to 0, above 709.78 is inf


def _exp2_table() -> tuple[int, ...]:
    """bits(2^(i/32)) − i·2^47, i < 32: adding k·2^47 to entry k mod 32 gives the bits of 2^(k/32).

    2^(i/32) correctly rounded to float64, computed in 60-digit decimal (no libm involved).
    """
    with localcontext() as ctx:
        ctx.prec = 60
        values = [float(Decimal(2) ** (Decimal(i) / N)) for i in range(N)]
    as_int = (struct.unpack("<q", struct.pack("<d", v))[0] for v in values)
    return tuple(bits - (i << (52 - TABLE_BITS)) for i, bits in enumerate(as_int))


EXP2_TABLE = _exp2_table()
_TABLE = torch.tensor(EXP2_TABLE, dtype=torch.int64)


def _reduce(xd: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """x·32/ln 2 = k + r: returns (z = x·32/ln 2, k as float64, 2^(k/32) as float64), all float64."""
    z = xd * INV_LN2_N
    shifted = z + SHIFT
    k = shifted.view(torch.int64) - SHIFT_BITS  # round(z), ties to even
    table = _TABLE if _TABLE.device == k.device else _TABLE.to(k.device)
    scale = (torch.take(table, k & (N - 1)) + k * (1 << (52 - TABLE_BITS))).view(torch.float64)  # 2^(k/32)
    return z, shifted - SHIFT, scale


def exp(x: Tensor) -> Tensor:
    """e^x, elementwise, float32 or float64, the same bits on every CPU (see the module docstring)."""
    if x.dtype == torch.float32:
        z, k, scale = _reduce(x.double().clamp(*FLOAT32_RANGE))
        r = z - k  # in [−1/2, 1/2]: e^x = 2^(k/32) · 2^(r/32)
        c0, c1, c2 = EXPF_POLY
        y = (c0 * r + c1) * (r * r) + (c2 * r + 1.0)
        return (y * scale).float()
    if x.dtype == torch.float64:
        xd = x.clamp(*FLOAT64_RANGE)
        _, k, scale = _reduce(xd)
        r = xd - k * LN2_N_HI - k * LN2_N_LO  # x − k·ln 2/32, |r| ≤ ln 2/64
        y = torch.full_like(r, EXP_TAYLOR[0])
        for c in EXP_TAYLOR[1:]:
            y = y * r + c
        y = y * scale
        return y.masked_fill(x < FLOAT64_RANGE[0], 0.0).masked_fill(x > FLOAT64_RANGE[1], float("inf"))
    raise TypeError(f"portable exp: expected float32 or float64, got {x.dtype}")


def sigmoid(x: Tensor) -> Tensor:
    """1 / (1 + e^−x) with :func:`exp` (the sum and the division in x's dtype, as torch's scalar code)."""
    return torch.reciprocal(exp(-x).add_(1.0))


TANH_SMALL = 2.0**-13  # below: tanh(a) = a − a³/3 (the next term is 2a⁵/15, < 2^−54 a)


def tanh(x: Tensor) -> Tensor:
    """tanh x for float32 x, the same bits on every CPU (see the module docstring); float64: torch's."""
    if x.dtype != torch.float32:
        return torch.tanh(x)
    a = x.double().abs()
    e = exp(a * -2.0)
    big = (1.0 - e) / (1.0 + e)
    small = a - a * a * a / 3.0
    return torch.where(a < TANH_SMALL, small, big).copysign(x.double()).float()


def mul_add(a: Tensor, b: Tensor | float, c: Tensor) -> Tensor:
    """a·b + c. float32: product and sum in float64, one rounding to float32 (an FMA but for double
    rounding, about once in 10⁹); float64: product and sum each rounded (never fused). A float ``b`` must
    already be a value of a's dtype (the C kernel holds it as a float32)."""
    if a.dtype == torch.float32:
        return (a.double() * b + c).float()
    return a * b + c
