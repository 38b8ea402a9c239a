"""The eight-lane expf and the LSTM forward that uses it give libm's bits (driftlib.vector_exp)."""
from __future__ import annotations

import platform
from pathlib import Path

import numba
import numpy as np
import pytest

from driftlib.lstm_kernel import lstm_forward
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
    ulp = np.spacing(np.abs(fast)).astype(np.float64)
    assert np.max(np.abs(fast - exact) / ulp) < 0.502
    specials = np.array([np.inf, -np.inf, np.nan, 200.0, -200.0], np.float32)
    out = np.empty(8, np.float32)
    exp_into(np.concatenate([specials, np.zeros(3, np.float32)]), out)
    assert out[0] == np.inf and out[1] == 0.0 and np.isnan(out[2]) and out[3] == np.inf and out[4] == 0.0


@numba.njit(cache=True)
def _scalar_lstm_forward(xg, w_hh, lengths, h, c, acts, tc):
    """The recurrence with one libm expf per gate and cell: the kernel before vector_exp."""
    n_seq, _, four_h = xg.shape
    hidden = four_h // 4
    one, two = np.float32(1.0), np.float32(2.0)
    for b in range(n_seq):
        h_prev = np.zeros(hidden, np.float32)
        c_prev = np.zeros(hidden, np.float32)
        for t in range(lengths[b]):
            gates = xg[b, t].copy()
            for k in range(hidden):
                for j in range(four_h):
                    gates[j] += w_hh.T[k, j] * h_prev[k]
            for j in range(four_h):
                if hidden * 2 <= j < hidden * 3:
                    acts[b, t, j] = two * (one / (one + np.exp(-(two * gates[j])))) - one
                else:
                    acts[b, t, j] = one / (one + np.exp(-gates[j]))
            for k in range(hidden):
                cell = acts[b, t, hidden + k] * c_prev[k] + acts[b, t, k] * acts[b, t, 2 * hidden + k]
                c[b, t, k] = cell
                tc[b, t, k] = two * (one / (one + np.exp(-(two * cell)))) - one
                h[b, t, k] = acts[b, t, 3 * hidden + k] * tc[b, t, k]
                c_prev[k] = cell
                h_prev[k] = h[b, t, k]


@pytest.mark.parametrize("hidden", [16, 3])  # 3: 12 gates and 3 cells, so libm takes each step's remainder
def test_lstm_forward_gives_the_scalar_recurrence_s_bits(hidden):
    rng = np.random.default_rng(hidden)
    lengths = np.array([128, 57, 1])
    xg = rng.normal(0, 3.0, (3, 128, 4 * hidden)).astype(np.float32)
    w_hh = rng.normal(0, 1.0, (4 * hidden, hidden)).astype(np.float32)
    runs = []
    for forward in (lstm_forward, _scalar_lstm_forward):
        bufs = [np.zeros((3, 128, n), np.float32) for n in (hidden, hidden, 4 * hidden, hidden)]
        forward(xg, w_hh, lengths, *bufs)
        runs.append(bufs)
    for fast, scalar in zip(*runs):
        if _glibc_with_fma():
            assert np.array_equal(fast.view(np.uint32), scalar.view(np.uint32))
        else:
            np.testing.assert_allclose(fast, scalar, rtol=1e-5, atol=1e-6)
