"""The dynamic part's compiled backward gives the bits of its plain loops (driftlib.network_kernel).

The reference is the backward as it was before its loops were written
without branches on the data: one branch per element on the ReLU, every
unit's rows gathered and scattered through the list of live units. The
compiled one must give the same gradients bit for bit, with every unit live
(its shortcut), some live, and none.
"""
from __future__ import annotations

import numba
import numpy as np
import pytest

from driftlib.network_kernel import _dynamic_backward


@numba.njit(cache=True)
def _branchy_backward(dout, feats, hid, w1, w2, g_w1, g_b1, g_w2, g_b2, train_dynamic):
    n_rows, width = hid.shape
    live = np.zeros(width, np.bool_)
    for r in range(n_rows):
        for j in range(width):
            if hid[r, j] > 0:
                live[j] = True
    units = np.flatnonzero(live)
    n_live = units.shape[0]
    dhid = np.empty((n_rows, n_live), np.float32)
    if train_dynamic:
        g_b1[:] = np.float32(0.0)
    for r in range(n_rows):
        for q in range(n_live):
            j = units[q]
            d = dout[r] * w2[j] if hid[r, j] > 0 else np.float32(0.0)
            dhid[r, q] = d
            if train_dynamic:
                g_b1[j] += d
    if train_dynamic:
        g_w2[:] = np.dot(hid.T, dout)
        g_b2[0] = np.sum(dout)
        g_w1[:, :] = np.float32(0.0)
        if n_live:
            live_grad = np.dot(dhid.T, feats)
            for q in range(n_live):
                g_w1[units[q]] = live_grad[q]
    if n_live == 0:
        return np.zeros((n_rows, feats.shape[1]), np.float32)
    w_live = np.empty((n_live, feats.shape[1]), np.float32)
    for q in range(n_live):
        w_live[q] = w1[units[q]]
    return np.dot(dhid, w_live)


@pytest.mark.parametrize("pattern", ["all live", "some live", "none live"])
@pytest.mark.parametrize("train_dynamic", [True, False])
def test_backward_gives_the_branchy_loops_bits(pattern, train_dynamic):
    rng = np.random.default_rng(3)
    n_rows, features, width = 144, 64, 256
    feats = np.maximum(rng.normal(0, 1, (n_rows, features)), 0).astype(np.float32)
    hid = np.maximum(rng.normal(0, 1, (n_rows, width)), 0).astype(np.float32)  # about half on, row by row
    if pattern == "some live":
        hid[:, rng.random(width) < 0.45] = 0.0
    elif pattern == "none live":
        hid[:] = 0.0
    dout = rng.normal(0, 1, n_rows).astype(np.float32)
    w1 = rng.normal(0, 0.1, (width, features)).astype(np.float32)
    w2 = rng.normal(0, 0.1, width).astype(np.float32)
    runs = []
    for backward in (_dynamic_backward, _branchy_backward):
        grads = [np.full((width, features), 7.0, np.float32), np.full(width, 7.0, np.float32),
                 np.full(width, 7.0, np.float32), np.full(1, 7.0, np.float32)]
        args = (dout, feats, hid, w1, w2, *grads, train_dynamic)
        dfeats = backward(*args, True) if backward is _dynamic_backward else backward(*args)
        runs.append([dfeats] + grads)
    for name, fast, plain in zip(("dfeats", "g_w1", "g_b1", "g_w2", "g_b2"), *runs):
        assert fast.tobytes() == plain.tobytes(), name
