"""The LSTM's recurrence, forward and backward, compiled (numba) for the fast engine.

The network's LSTM is tiny (16 hidden units) and runs on 128-step
sequences, so PyTorch spends its time dispatching ~10 small operations per
time step, forward and again backward, rather than computing. Only the
recurrence itself must be sequential: the input projection ``x W_ih^T + b``
and every weight gradient (``dW_hh = sum_t dgates_t h_{t-1}^T``, ``dW_ih``,
the biases) are whole-sequence matrix products done in torch outside. These
two kernels are what is left: per time step a 64x16 matrix-vector product
and the gate non-linearities, in PyTorch's gate order (input, forget, cell,
output) and from a zero state, as ``nn.LSTM`` does for an unbatched input.
The forward's 80 exponentials per step are taken eight at a time by
:mod:`driftlib.vector_exp`, with libm's bits. For 16 hidden units with
contiguous rows (the network's case) each time step runs as one vector
intrinsic of :mod:`driftlib.lstm_vector_step`, with the same arithmetic in
the same order; the loops below serve every other case.

Sequences of one call may have different lengths (a recording's last
minibatch is shorter); rows past a sequence's length are left untouched
forward and must carry a zero gradient backward.

Example
-------
>>> import numpy as np
>>> xg = np.zeros((1, 3, 8), np.float32); w_hh = np.zeros((8, 2), np.float32)
>>> h, c, acts, tc = (np.zeros((1, 3, 2), np.float32), np.zeros((1, 3, 2), np.float32),
...                   np.zeros((1, 3, 8), np.float32), np.zeros((1, 3, 2), np.float32))
>>> lstm_forward(xg, w_hh, np.array([3]), h, c, acts, tc)
>>> float(acts[0, 0, 0])  # sigmoid(0)
0.5
"""
from __future__ import annotations

from pathlib import Path

import numba
import numpy as np

from .kernel_cache import drop_stale_cache
from .lstm_vector_step import HIDDEN, backward_step16, forward_step16
from .vector_exp import EXP_TABLE, exp_into

__all__ = ["lstm_forward", "lstm_backward"]

# The kernels inline the vector step and its exp: numba's cache must follow those files too.
drop_stale_cache(__file__, *(Path(__file__).with_name(name) for name in ("vector_exp.py", "lstm_vector_step.py")))


@numba.njit(cache=True, nogil=True)
def _rows_contiguous(a, b, c, d, e):
    """Whether the last axis of every array is contiguous float32 (what the vector step loads)."""
    return a.strides[-1] == 4 and b.strides[-1] == 4 and c.strides[-1] == 4 and d.strides[-1] == 4 \
        and e.strides[-1] == 4


@numba.njit(cache=True, nogil=True, error_model="numpy")
def lstm_forward(xg, w_hh, lengths, h, c, acts, tc):
    """Run the recurrence; fill ``h``, ``c``, ``acts`` (gates after activation) and ``tc = tanh(c)``.

    xg : (B, T, 4H) float32, the input projection plus both biases.
    w_hh : (4H, H) float32. lengths : (B,) steps of each sequence.
    """
    n_seq, _, four_h = xg.shape
    hidden = four_h // 4
    w_t = np.ascontiguousarray(w_hh.T)  # (H, 4H): the inner loop below runs along a row
    if hidden == HIDDEN and _rows_contiguous(xg, h, c, acts, tc):
        # The network's size: the same arithmetic with the step's values in registers (lstm_vector_step).
        h_state = np.empty(hidden, np.float32)
        c_state = np.empty(hidden, np.float32)
        for b in range(n_seq):
            h_state[:] = np.float32(0.0)
            c_state[:] = np.float32(0.0)
            for t in range(lengths[b]):
                forward_step16(xg, w_t, b, t, h_state, c_state, acts, c, tc, h, EXP_TABLE)
        return
    one, two = np.float32(1.0), np.float32(2.0)
    gates = np.empty(four_h, np.float32)
    # The exponentials of a step are taken together, eight at a time (vector_exp: libm's bits).
    # sigmoid(x) = 1 / (1 + exp(-x)); tanh(x) = 2 sigmoid(2x) - 1, within 2e-7 of libm's tanhf
    # (absolute; |tanh| <= 1) at a quarter of its cost.
    exp_arg = np.empty(four_h, np.float32)
    exp_val = np.empty(four_h, np.float32)
    cell_arg = np.empty(hidden, np.float32)
    cell_val = np.empty(hidden, np.float32)
    for b in range(n_seq):
        h_prev = np.zeros(hidden, np.float32)
        c_prev = np.zeros(hidden, np.float32)
        for t in range(lengths[b]):
            gates[:] = xg[b, t]
            for k in range(hidden):
                for j in range(four_h):
                    gates[j] += w_t[k, j] * h_prev[k]
            for j in range(four_h):
                if hidden * 2 <= j < hidden * 3:
                    exp_arg[j] = -(two * gates[j])
                else:
                    exp_arg[j] = -gates[j]
            exp_into(exp_arg, exp_val)
            for j in range(four_h):
                sig = one / (one + exp_val[j])
                acts[b, t, j] = two * sig - one if hidden * 2 <= j < hidden * 3 else sig
            for k in range(hidden):
                i, f = acts[b, t, k], acts[b, t, hidden + k]
                g = acts[b, t, 2 * hidden + k]
                cell = f * c_prev[k] + i * g
                c[b, t, k] = cell
                c_prev[k] = cell
                cell_arg[k] = -(two * cell)
            exp_into(cell_arg, cell_val)
            for k in range(hidden):
                tanh_c = two * (one / (one + cell_val[k])) - one
                tc[b, t, k] = tanh_c
                h[b, t, k] = acts[b, t, 3 * hidden + k] * tanh_c
                h_prev[k] = h[b, t, k]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def lstm_backward(dh, w_hh, lengths, c, acts, tc, dgates):
    """Back-propagate through time; fill ``dgates`` (B, T, 4H), the gradient at the gates' inputs.

    dh : (B, T, H) the loss's gradient at every output h_t (from above).
    The caller turns ``dgates`` into the weight gradients with matrix products.
    """
    n_seq, _, four_h = acts.shape
    hidden = four_h // 4
    one, zero = np.float32(1.0), np.float32(0.0)
    if hidden == HIDDEN and _rows_contiguous(dh, c, acts, tc, dgates):
        w_rows = np.ascontiguousarray(w_hh)
        dh_state = np.empty(hidden, np.float32)
        dc_state = np.empty(hidden, np.float32)
        for b in range(n_seq):
            dh_state[:] = zero
            dc_state[:] = zero
            for t in range(lengths[b] - 1, -1, -1):
                backward_step16(dh, w_rows, b, t, c, acts, tc, dh_state, dc_state, dgates)
        return
    for b in range(n_seq):
        dh_next = np.zeros(hidden, np.float32)
        dc_next = np.zeros(hidden, np.float32)
        for t in range(lengths[b] - 1, -1, -1):
            for k in range(hidden):
                i, f = acts[b, t, k], acts[b, t, hidden + k]
                g, o = acts[b, t, 2 * hidden + k], acts[b, t, 3 * hidden + k]
                tanh_c = tc[b, t, k]
                grad_h = dh[b, t, k] + dh_next[k]
                grad_c = dc_next[k] + grad_h * o * (one - tanh_c * tanh_c)
                c_before = c[b, t - 1, k] if t > 0 else zero
                dgates[b, t, k] = grad_c * g * i * (one - i)
                dgates[b, t, hidden + k] = grad_c * c_before * f * (one - f)
                dgates[b, t, 2 * hidden + k] = grad_c * i * (one - g * g)
                dgates[b, t, 3 * hidden + k] = grad_h * tanh_c * o * (one - o)
                dc_next[k] = grad_c * f
            # dh_next[k] = sum_j w_hh[j, k] dgates[j], summed over j in order, eight k at a time in
            # local sums: summed into the array, every add waited on the store before it (20 % slower).
            row = dgates[b, t]
            k0 = 0
            while k0 + 8 <= hidden:
                s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = zero
                for j in range(four_h):
                    d, w = row[j], w_hh[j]
                    s0 += w[k0] * d
                    s1 += w[k0 + 1] * d
                    s2 += w[k0 + 2] * d
                    s3 += w[k0 + 3] * d
                    s4 += w[k0 + 4] * d
                    s5 += w[k0 + 5] * d
                    s6 += w[k0 + 6] * d
                    s7 += w[k0 + 7] * d
                dh_next[k0], dh_next[k0 + 1], dh_next[k0 + 2], dh_next[k0 + 3] = s0, s1, s2, s3
                dh_next[k0 + 4], dh_next[k0 + 5], dh_next[k0 + 6], dh_next[k0 + 7] = s4, s5, s6, s7
                k0 += 8
            for k in range(k0, hidden):
                total = zero
                for j in range(four_h):
                    total += w_hh[j, k] * row[j]
                dh_next[k] = total
