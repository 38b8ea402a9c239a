"""The compiled LSTM recurrence gives the bits of its plain scalar loops (driftlib.lstm_kernel).

The references below are the kernels as they were before their
optimisations: one libm ``expf`` per gate and cell forward (now eight at a
time, :mod:`driftlib.vector_exp`), and ``dh_{t-1}`` summed into an array
backward (now eight running sums); and for the network's 16 hidden units, a
whole time step in vector registers (:mod:`driftlib.lstm_vector_step`),
which runs when the rows are contiguous (otherwise the loops do). All keep
every operation and its order, so the results must be equal bit for bit
where the platform's libm is the one :mod:`driftlib.vector_exp` reproduces
(:func:`_glibc_with_fma`).
"""
from __future__ import annotations

import numba
import numpy as np
import pytest

from driftlib.lstm_kernel import lstm_backward, lstm_forward
from test_vector_exp import _glibc_with_fma


@numba.njit(cache=True)
def _scalar_lstm_forward(xg, w_hh, lengths, h, c, acts, tc):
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


@numba.njit(cache=True)
def _scalar_lstm_backward(dh, w_hh, lengths, c, acts, tc, dgates):
    n_seq, _, four_h = acts.shape
    hidden = four_h // 4
    one = np.float32(1.0)
    for b in range(n_seq):
        dh_next = np.zeros(hidden, np.float32)
        dc_next = np.zeros(hidden, np.float32)
        for t in range(lengths[b] - 1, -1, -1):
            for k in range(hidden):
                i, f = acts[b, t, k], acts[b, t, hidden + k]
                g, o = acts[b, t, 2 * hidden + k], acts[b, t, 3 * hidden + k]
                grad_h = dh[b, t, k] + dh_next[k]
                grad_c = dc_next[k] + grad_h * o * (one - tc[b, t, k] * tc[b, t, k])
                c_before = c[b, t - 1, k] if t > 0 else np.float32(0.0)
                dgates[b, t, k] = grad_c * g * i * (one - i)
                dgates[b, t, hidden + k] = grad_c * c_before * f * (one - f)
                dgates[b, t, 2 * hidden + k] = grad_c * i * (one - g * g)
                dgates[b, t, 3 * hidden + k] = grad_h * tc[b, t, k] * o * (one - o)
                dc_next[k] = grad_c * f
            dh_next[:] = np.float32(0.0)
            for j in range(four_h):
                for k in range(hidden):
                    dh_next[k] += w_hh[j, k] * dgates[b, t, j]


def _equal(fast, plain):
    if _glibc_with_fma():
        return np.array_equal(fast.view(np.uint32), plain.view(np.uint32))
    return np.allclose(fast, plain, rtol=1e-5, atol=1e-6)


# 16: the network's LSTM (the vector step; "strided" rows take the loops instead); 3: 12 gates, so libm
# takes each step's last four exps; 20: one block of eight running sums backward and four single ones.
@pytest.mark.parametrize("hidden, rows", [(16, "contiguous"), (16, "strided"), (3, "contiguous"),
                                          (20, "contiguous")])
def test_forward_and_backward_give_the_scalar_loops_bits(hidden, rows):
    rng = np.random.default_rng(hidden)
    lengths = np.array([128, 57, 1])
    xg = rng.normal(0, 3.0, (3, 128, 4 * hidden)).astype(np.float32)
    xg[0, 5:9, :] = rng.choice([-300.0, -95.0, 95.0, 300.0], (4, 4 * hidden))  # exp's edges: 0, subnormal, inf
    w_hh = rng.normal(0, 1.0, (4 * hidden, hidden)).astype(np.float32)
    dh = rng.normal(0, 1.0, (3, 128, hidden)).astype(np.float32)

    def buffer(n):
        if rows == "strided":
            return np.full((3, 128, 2 * n), 7.0, np.float32)[:, :, ::2]
        return np.full((3, 128, n), 7.0, np.float32)

    runs = []
    for forward, backward in ((lstm_forward, lstm_backward), (_scalar_lstm_forward, _scalar_lstm_backward)):
        bufs = [buffer(n) for n in (hidden, hidden, 4 * hidden, hidden)]
        forward(xg, w_hh, lengths, *bufs)
        dgates = buffer(4 * hidden)  # rows past a length stay untouched
        backward(dh, w_hh, lengths, bufs[1], bufs[2], bufs[3], dgates)
        runs.append(bufs + [dgates])
    for name, fast, plain in zip(("h", "c", "acts", "tanh_c", "dgates"), *runs):
        assert _equal(np.ascontiguousarray(fast), np.ascontiguousarray(plain)), name
