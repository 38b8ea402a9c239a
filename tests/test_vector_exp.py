"""The eight-lane expf gives libm's bits (driftlib.vector_exp)."""
from __future__ import annotations

import platform
from pathlib import Path

import numba
import numpy as np
import pytest

from driftlib.vector_exp import exp_into


def _glibc_with_fma() -> bool:
    """Whether numba's np.exp here is glibc's expf as its x86-64 FMA build computes it (what exp_into copies)."""
    name, version = platform.libc_ver()
    if name != "glibc" or tuple(int(v) for v in version.split(".")[:2]) < (2, 27):
        return False
    cpuinfo = Path("/proc/cpuinfo")
    return platform.machine() == "x86_64" and cpuinfo.exists() and " fma " in cpuinfo.read_text()


same_libm = pytest.mark.skipif(not _glibc_with_fma(), reason="numba's np.exp here is not glibc >= 2.27's "
                               "expf on an x86-64 FMA CPU, whose bits exp_into reproduces")


@numba.njit(cache=True)
def _libm_exp(x, out):
    for i in range(x.shape[0]):
        out[i] = np.exp(x[i])


def _inputs():
    """A million float32 bit patterns of every sign and exponent, and the edges of the normal range."""
    rng = np.random.default_rng(0)
    bits = rng.integers(0, 2 ** 32, 1_000_000, dtype=np.uint64).astype(np.uint32)
    hi, lo = np.float32(float.fromhex("0x1.62e42ep6")), np.float32(-float.fromhex("0x1.9fe368p6"))
    edges = [np.inf, -np.inf, np.nan, 0.0, -0.0, 1e-45, -1e-45, hi, lo, 88.0, -88.0, -103.0, 1.0, -1.0]
    edges += [np.nextafter(hi, np.float32(np.inf)), np.nextafter(lo, np.float32(-np.inf))]
    # The only two of the 2^32 float32 inputs where glibc's build without FMA rounds differently
    # (32.56 and -63.1; found by scanning them all against this kernel with the five fusions undone).
    fused = np.array([0x4202422F, 0xC27C65D9], np.uint32).view(np.float32)
    near = rng.uniform(-110.0, 95.0, 1_000_003).astype(np.float32)  # odd length: libm does the last 3
    return np.concatenate([bits.view(np.float32), np.array(edges, np.float32), fused, near])


@same_libm
def test_exp_into_gives_libm_s_bits():
    x = _inputs()
    fast, libm = np.empty_like(x), np.empty_like(x)
    exp_into(x, fast)
    _libm_exp(x, libm)
    differ = np.flatnonzero(fast.view(np.uint32) != libm.view(np.uint32))
    assert differ.size == 0, f"{differ.size} inputs differ, e.g. x={x[differ[:5]]}"


def test_exp_into_is_within_half_an_ulp_on_any_platform():
    x = _inputs()
    x = x[np.isfinite(x) & (x > -87.0) & (x < 88.0)]  # normal float32 results
    fast = np.empty_like(x)
    exp_into(x, fast)
    exact = np.exp(x.astype(np.float64))
    # A float32 ulp, in float64: np.spacing(float32) of a result near 1e-38 is subnormal, and zero
    # when another test of this process has turned on flush-to-zero (configure_torch).
    ulp = np.ldexp(1.0, np.frexp(fast.astype(np.float64))[1] - 24)
    assert np.max(np.abs(fast - exact) / ulp) < 0.502
    specials = np.array([np.inf, -np.inf, np.nan, 200.0, -200.0], np.float32)
    out = np.empty(8, np.float32)
    exp_into(np.concatenate([specials, np.zeros(3, np.float32)]), out)
    assert out[0] == np.inf and out[1] == 0.0 and np.isnan(out[2]) and out[3] == np.inf and out[4] == 0.0
