"""The "same bits" tests under every CPU capability torch can be forced to (docs/native.md).

torch picks its CPU kernels at start-up (the generic code, AVX2, AVX-512: ``torch.backends.cpu.
get_cpu_capability()``), and ``ATEN_CPU_CAPABILITY`` forces a lower one. The test run itself covers the
capability torch picked on this machine; this module re-runs the bit-exactness tests in a subprocess under
each of the others the CPU can run, so that `python -m pytest` on one machine checks what users' machines
compute. (Forcing ``avx512`` on a CPU without it would run illegal instructions: it is skipped there.)
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
#: ATEN_CPU_CAPABILITY value -> what torch.backends.cpu.get_cpu_capability() then reports
CAPABILITIES = {"default": "DEFAULT", "avx2": "AVX2", "avx512": "AVX512"}
#: the tests that compare bits between two computations (torch vs C, batch vs single, recorded values)
BIT_TESTS = ["tests/test_portable.py", "tests/test_native.py"]


def capability_skip(name: str) -> str | None:
    """Why ``ATEN_CPU_CAPABILITY=name`` cannot be tested here (None: it can)."""
    if name != "default" and platform.machine().lower() not in ("x86_64", "amd64"):
        return f"{name} is an x86-64 capability; this is {platform.machine()}"
    supported = {"avx2": "_is_avx2_supported", "avx512": "_is_avx512_supported"}.get(name)
    if supported is not None and not getattr(torch.cpu, supported, lambda: False)():
        return f"this CPU has no {name.upper()} (torch.cpu.{supported}() is False)"
    return None


def forced_env(name: str) -> dict[str, str]:
    return {**os.environ, "ATEN_CPU_CAPABILITY": name, "PYTHONPATH": str(ROOT)}


def check_forced(name: str) -> None:
    """Skip unless ``name`` can run here, and make sure that torch really runs it when forced."""
    why = capability_skip(name)
    if why:
        pytest.skip(why)
    code = "import torch; print(torch.backends.cpu.get_cpu_capability())"
    got = subprocess.run([sys.executable, "-c", code], env=forced_env(name), capture_output=True, text=True,
                         check=True).stdout.strip()
    assert got == CAPABILITIES[name], f"ATEN_CPU_CAPABILITY={name} ran torch's {got} kernels"


@pytest.mark.parametrize("name", list(CAPABILITIES))
def test_same_bits_under_every_cpu_capability(name):
    own = torch.backends.cpu.get_cpu_capability()
    if own == CAPABILITIES[name]:
        pytest.skip(f"{own} is this run's own capability: the tests ran under it already")
    check_forced(name)
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *BIT_TESTS]
    res = subprocess.run(cmd, cwd=ROOT, env=forced_env(name), capture_output=True, text=True, timeout=1200,
                         check=False)
    assert res.returncode == 0, f"ATEN_CPU_CAPABILITY={name}:\n{res.stdout[-4000:]}\n{res.stderr[-2000:]}"
