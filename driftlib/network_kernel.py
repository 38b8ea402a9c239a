"""One training step of the whole network, compiled: loss and gradient in a single call.

A step of the fast engine's whole-network phase (:mod:`driftlib.training`)
is about fifty small tensor operations; on a 2x128-sample step PyTorch
spends more time dispatching them than computing. Here the step is one
numba call: the LSTM (:mod:`driftlib.lstm_kernel`), the linear layer, the
dynamic part, the weighted MSE and LwF terms, and the backward pass, with
the three large matrix products done by BLAS (``np.dot``). An epoch's steps,
with EWC's anchor and Adam's update, run in one call too
(:func:`network_epoch`, :func:`dynamic_epoch`).

Two shortcuts keep the arithmetic: with tied hidden units (the authors'
all-ones dynamic part, whose units stay equal) one unit is computed and
counted 256 times; otherwise the backward products skip the units that are
off on every row of the step (:func:`_dynamic_backward`).

Parameters live in one flat float32 vector in ``DriftNet.named_parameters()``
order (LSTM ``weight_ih, weight_hh, bias_ih, bias_hh``, linear ``weight,
bias``, dynamic ``hidden.weight, hidden.bias, out.weight, out.bias``); the
gradient is written into a vector of the same layout. When only the static
part trains the dynamic part's gradient is not computed (its slots are left
as they were).

Example
-------
>>> from driftlib.network import DriftNet
>>> sizes = parameter_sizes(DriftNet.create(seed=0))
>>> [int(n) for n in sizes]
[64, 1024, 64, 64, 1024, 64, 16384, 256, 256, 1]
"""
from __future__ import annotations

from pathlib import Path

import numba
import numpy as np

from .kernel_cache import drop_stale_cache
from .lstm_kernel import lstm_backward, lstm_forward

__all__ = ["parameter_sizes", "network_forward", "network_step", "dynamic_step", "adam_update", "anchor_gradient",
           "dynamic_offset", "all_segments", "tied_segments", "is_tied", "untie", "dynamic_epoch", "network_epoch"]

# The steps inline the LSTM's kernels and their exponentials.
drop_stale_cache(__file__, *(Path(__file__).with_name(name)
                             for name in ("lstm_kernel.py", "lstm_vector_step.py", "vector_exp.py")))


def parameter_sizes(net) -> np.ndarray:
    """Number of elements of each parameter, in the flat vector's order."""
    return np.array([p.numel() for _, p in net.named_parameters()], dtype=np.int64)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _split(flat, sizes, hidden, n_in, features, width):
    """The ten parameter tensors as views into ``flat``."""
    ends = np.cumsum(sizes)
    starts = ends - sizes
    four = 4 * hidden
    return (flat[starts[0]:ends[0]].reshape((four, n_in)), flat[starts[1]:ends[1]].reshape((four, hidden)),
            flat[starts[2]:ends[2]], flat[starts[3]:ends[3]],
            flat[starts[4]:ends[4]].reshape((features, hidden)), flat[starts[5]:ends[5]],
            flat[starts[6]:ends[6]].reshape((width, features)), flat[starts[7]:ends[7]],
            flat[starts[8]:ends[8]], flat[starts[9]:ends[9]])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _add_bias_relu(z, bias):
    """z <- max(z + bias, 0), in place, row by row."""
    for r in range(z.shape[0]):
        for j in range(z.shape[1]):
            v = z[r, j] + bias[j]
            z[r, j] = v if v > 0 else np.float32(0.0)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _static_forward(x, lengths, rows, w_ih, w_hh, b_ih, b_hh, w_lin, b_lin, h, c, acts, tanh_c):
    """The LSTM over the padded sequences and Linear(16, 64) + ReLU on the ``rows``: (h_rows, features)."""
    hidden, n_in = w_hh.shape[1], w_ih.shape[1]
    n_seq, steps = x.shape[0], x.shape[1]
    xg = np.empty((n_seq, steps, 4 * hidden), np.float32)
    bias = b_ih + b_hh
    w_in = np.ascontiguousarray(w_ih.T)  # (C, 4H): the inner loop runs along a row
    for b in range(n_seq):
        for t in range(lengths[b]):
            row = xg[b, t]
            row[:] = bias
            for k in range(n_in):
                xk = x[b, t, k]
                for j in range(4 * hidden):
                    row[j] += w_in[k, j] * xk
    lstm_forward(xg, w_hh, lengths, h, c, acts, tanh_c)
    n_rows = rows.shape[0]
    h_flat = h.reshape((n_seq * steps, hidden))
    h_rows = np.empty((n_rows, hidden), np.float32)
    for r in range(n_rows):
        h_rows[r] = h_flat[rows[r]]
    feats = np.dot(h_rows, w_lin.T)
    _add_bias_relu(feats, b_lin)
    return h_rows, feats


@numba.njit(cache=True, nogil=True, error_model="numpy")
def network_forward(x, lengths, rows, flat, sizes, dims, h, c, acts, tanh_c):
    """Angles (deg) of the ``rows`` of the padded sequences ``x`` (B, T, C); fills the LSTM's buffers.

    Returns ``(h_rows, features, hidden, out)``: the activations a backward pass needs.
    """
    hidden, n_in, features, width = dims[0], dims[1], dims[2], dims[3]
    w_ih, w_hh, b_ih, b_hh, w_lin, b_lin, w1, b1, w2, b2 = _split(flat, sizes, hidden, n_in, features, width)
    h_rows, feats = _static_forward(x, lengths, rows, w_ih, w_hh, b_ih, b_hh, w_lin, b_lin, h, c, acts, tanh_c)
    hid = np.dot(feats, w1.T)
    _add_bias_relu(hid, b1)
    out = np.dot(hid, w2) + b2[0]
    return h_rows, feats, hid, out


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _output_gradient(out, y, grad_scale, n_current, previous_out, lwf):
    """The loss (sum of its weighted terms) and its gradient at every row's output.

    MSE terms: ``grad_scale`` is ``2 w / n`` per row. LwF: ``lwf`` times the
    mean L1 distance of the first ``n_current`` rows to ``previous_out``
    (its gradient at a zero distance is zero, as autograd's ``abs``).
    """
    err = out - y
    dout = err * grad_scale
    loss = 0.5 * np.sum(err * err * grad_scale)
    if lwf != 0.0:
        scale = np.float32(lwf / n_current)
        for r in range(n_current):
            diff = out[r] - previous_out[r]
            if diff > 0:
                dout[r] += scale
            elif diff < 0:
                dout[r] -= scale
            loss += abs(diff) * scale
    return dout, loss


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _dynamic_backward(dout, feats, hid, w1, w2, g_w1, g_b1, g_w2, g_b2, train_dynamic, need_dfeats):
    """Back through Linear(256, 1), the ReLU and Linear(64, 256): d(loss)/d(feats), or (0, 0) without ``need_dfeats``.

    With ``train_dynamic`` also the dynamic part's weight gradients. A unit
    whose ReLU is off on every row of the step passes no gradient (its row
    of ``g_w1`` is zero, its column adds nothing to d(feats)), so the two
    backward products run over the live units only: in a trained network
    about 60 % of the 256 are off over a whole 128-sample batch. The sums
    over units then skip exact zeros, which changes only the order of
    float32 rounding.
    """
    n_rows, width = hid.shape
    features = feats.shape[1]
    # The loops below are written without branches on the data (selects, the flags tested outside the
    # loops, every unit's row at once when all are live): a ReLU pattern that changes from row to row
    # mispredicted, and a fresh network's step took 3-4x longer. The sums keep their order (r ascending).
    zero = np.float32(0.0)
    live = np.zeros(width, np.bool_)
    for r in range(n_rows):
        for j in range(width):
            live[j] |= hid[r, j] > 0
    units = np.flatnonzero(live)
    n_live = units.shape[0]
    dhid = np.empty((n_rows, n_live), np.float32)
    if train_dynamic:
        g_b1[:] = zero
    # (numba's np.sum(axis=0) is ~6x slower than summing in the loop that makes the rows)
    if n_live == width:
        for r in range(n_rows):
            dout_r, hid_r, dhid_r = dout[r], hid[r], dhid[r]
            for j in range(width):
                dhid_r[j] = dout_r * w2[j] if hid_r[j] > 0 else zero
            if train_dynamic:
                for j in range(width):
                    g_b1[j] += dhid_r[j]
    else:
        for r in range(n_rows):
            dout_r = dout[r]
            for q in range(n_live):
                j = units[q]
                dhid[r, q] = dout_r * w2[j] if hid[r, j] > 0 else zero
            if train_dynamic:
                for q in range(n_live):
                    g_b1[units[q]] += dhid[r, q]
    if train_dynamic:
        g_w2[:] = np.dot(hid.T, dout)
        g_b2[0] = np.sum(dout)
        if n_live == width:
            g_w1[:, :] = np.dot(dhid.T, feats)
        else:
            g_w1[:, :] = np.float32(0.0)
            if n_live:
                live_grad = np.dot(dhid.T, feats)
                for q in range(n_live):
                    g_w1[units[q]] = live_grad[q]
    if not need_dfeats:
        return np.empty((0, 0), np.float32)
    if n_live == 0:
        return np.zeros((n_rows, features), np.float32)
    if n_live == width:
        return np.dot(dhid, w1)
    w_live = np.empty((n_live, features), np.float32)
    for q in range(n_live):
        w_live[q] = w1[units[q]]
    return np.dot(dhid, w_live)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _dynamic_loss_gradient(feats, y, grad_scale, n_current, previous_out, lwf, w1, b1, w2, b2,
                           g_w1, g_b1, g_w2, g_b2, train_dynamic, need_dfeats, tied):
    """The dynamic part on ``feats`` (N, 64): the loss, its gradient into ``g_*``, and d(loss)/d(feats).

    ``tied``: every hidden unit has the same weights (equal rows of ``w1``,
    equal entries of ``b1`` and ``w2``), as from the authors' all-ones start.
    Units that start equal get equal gradients and equal Adam updates, so
    they stay equal (exactly, in float32, in either engine); the step then
    computes one unit and counts it ``width`` times, instead of three
    (N x 64 x 256) matrix products. Only unit 0's gradient slots are written
    (row 0 of ``g_w1``, ``g_b1[0]``, ``g_w2[0]``): the update covers only
    those (:func:`tied_segments`) and :func:`untie` copies them out after the
    phase. Sums of ``width`` equal terms become one product, the only
    difference from the untied arithmetic (float32 rounding).
    ``dfeats`` is (0, 0) unless ``need_dfeats``.
    """
    n_rows, features = feats.shape
    width = w1.shape[0]
    if not tied:
        hid = np.dot(feats, w1.T)
        _add_bias_relu(hid, b1)
        out = np.dot(hid, w2) + b2[0]
        dout, loss = _output_gradient(out, y, grad_scale, n_current, previous_out, lwf)
        return loss, _dynamic_backward(dout, feats, hid, w1, w2, g_w1, g_b1, g_w2, g_b2, train_dynamic, need_dfeats)
    count = np.float32(width)
    unit = np.empty(n_rows, np.float32)
    out = np.empty(n_rows, np.float32)
    for r in range(n_rows):
        z = b1[0]
        for k in range(features):
            z += feats[r, k] * w1[0, k]
        unit[r] = z if z > 0 else np.float32(0.0)
        out[r] = count * (unit[r] * w2[0]) + b2[0]
    dout, loss = _output_gradient(out, y, grad_scale, n_current, previous_out, lwf)
    dunit = np.empty(n_rows, np.float32)
    for r in range(n_rows):
        dunit[r] = dout[r] * w2[0] if unit[r] > 0 else np.float32(0.0)
    if train_dynamic:
        g_b1[0] = np.sum(dunit)
        g_w2[0] = np.dot(unit, dout)
        g_b2[0] = np.sum(dout)
        g_w1[0, :] = np.dot(dunit, feats)
    if not need_dfeats:
        return loss, np.empty((0, 0), np.float32)
    dfeats = np.empty((n_rows, features), np.float32)
    for r in range(n_rows):
        d = count * dunit[r]
        for k in range(features):
            dfeats[r, k] = d * w1[0, k]
    return loss, dfeats


@numba.njit(cache=True, nogil=True, error_model="numpy")
def dynamic_step(feats, y, grad_scale, n_current, previous_out, lwf, flat, grad, features, width, tied):
    """Loss and gradient of the dynamic part alone, on fixed static features (N, 64).

    ``flat``/``grad`` hold the dynamic part's parameters only (``hidden.weight,
    hidden.bias, out.weight, out.bias``). ``tied``: see :func:`_dynamic_loss_gradient`.
    """
    w1 = flat[:width * features].reshape((width, features))
    b1, w2, b2 = flat[width * features:width * (features + 1)], flat[width * (features + 1):-1], flat[-1:]
    g_w1 = grad[:width * features].reshape((width, features))
    g_b1, g_w2, g_b2 = grad[width * features:width * (features + 1)], grad[width * (features + 1):-1], grad[-1:]
    return _dynamic_loss_gradient(feats, y, grad_scale, n_current, previous_out, lwf, w1, b1, w2, b2,
                                  g_w1, g_b1, g_w2, g_b2, True, False, tied)[0]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def network_step(x, lengths, rows, y, grad_scale, n_current, previous_out, lwf, flat, grad, sizes, dims,
                 train_dynamic, tied, h, c, acts, tanh_c, dh, dgates):
    """Loss of one step (the sum of its weighted terms) and its gradient into ``grad``.

    y, grad_scale : (N,) targets and ``2 w / n`` of each row's MSE term.
    previous_out : (n_current,) the previous model's outputs for the LwF
        term on the current rows (ignored when ``lwf`` is 0).
    tied : the dynamic part's hidden units are equal (:func:`_dynamic_loss_gradient`).
    """
    hidden, n_in, features, width = dims[0], dims[1], dims[2], dims[3]
    w_ih, w_hh, b_ih, b_hh, w_lin, b_lin, w1, b1, w2, b2 = _split(flat, sizes, hidden, n_in, features, width)
    g_ih, g_hh, g_bih, g_bhh, g_lin, g_blin, g_w1, g_b1, g_w2, g_b2 = _split(grad, sizes, hidden, n_in,
                                                                            features, width)
    h_rows, feats = _static_forward(x, lengths, rows, w_ih, w_hh, b_ih, b_hh, w_lin, b_lin, h, c, acts, tanh_c)
    loss, dfeats = _dynamic_loss_gradient(feats, y, grad_scale, n_current, previous_out, lwf, w1, b1, w2, b2,
                                          g_w1, g_b1, g_w2, g_b2, train_dynamic, True, tied)
    # Linear(16, 64) and its ReLU.
    n_rows = rows.shape[0]
    g_blin[:] = np.float32(0.0)
    for r in range(n_rows):
        for j in range(features):
            d = np.float32(0.0) if feats[r, j] <= 0 else dfeats[r, j]  # a select, as above
            dfeats[r, j] = d
            g_blin[j] += d
    g_lin[:, :] = np.dot(dfeats.T, h_rows)
    # Through time.
    dh_rows = np.dot(dfeats, w_lin)
    n_seq, steps = x.shape[0], x.shape[1]
    dh_flat = dh.reshape((n_seq * steps, hidden))
    dh_flat[:, :] = np.float32(0.0)
    for r in range(n_rows):
        dh_flat[rows[r]] = dh_rows[r]
    lstm_backward(dh, w_hh, lengths, c, acts, tanh_c, dgates)
    g_ih[:, :] = np.float32(0.0)
    g_hh[:, :] = np.float32(0.0)
    g_bih[:] = np.float32(0.0)
    for b in range(n_seq):
        length = lengths[b]
        # dW_hh = sum_t dgates_t h_{t-1}^T (h_{-1} = 0): one product per sequence.
        g_hh += np.dot(dgates[b, 1:length].T, h[b, :length - 1])
        g_ih += np.dot(dgates[b, :length].T, x[b, :length])
        for t in range(length):
            g_bih += dgates[b, t]
    g_bhh[:] = g_bih
    return loss


def dynamic_offset(sizes) -> int:
    """Where the dynamic part starts in the whole network's flat vector (after the static part's six tensors)."""
    return int(np.sum(sizes[:6]))


def all_segments(n: int) -> np.ndarray:
    """The segments (:func:`tied_segments`) of a whole flat vector of ``n`` entries: one, counted once."""
    return np.array([[0, n, 1]], dtype=np.int64)


def tied_segments(offset: int, features: int, width: int) -> np.ndarray:
    """(start, end, copies) of the entries an update of tied units touches, in a flat vector.

    The vector's dynamic part starts at ``offset`` (0 for the dynamic part
    alone; the static part's entries before it are one segment, counted
    once). With tied units (:func:`_dynamic_loss_gradient`) only unit 0's
    entries are updated: row 0 of ``hidden.weight``, ``hidden.bias[0]`` and
    ``out.weight[0]``, each standing for ``width`` copies, and ``out.bias``.
    """
    w1_end = offset + width * features
    rows = [[offset, offset + features, width], [w1_end, w1_end + 1, width],
            [w1_end + width, w1_end + width + 1, width], [w1_end + 2 * width, w1_end + 2 * width + 1, 1]]
    if offset:
        rows.insert(0, [0, offset, 1])
    return np.array(rows, dtype=np.int64)


def _dynamic_views(vector, offset, features, width):
    w1_end = offset + width * features
    return (vector[offset:w1_end].reshape(width, features), vector[w1_end:w1_end + width],
            vector[w1_end + width:w1_end + 2 * width])


def is_tied(vector, offset: int, features: int, width: int) -> bool:
    """Whether every hidden unit of the dynamic part in ``vector`` (flat, numpy) has unit 0's values, exactly."""
    w1, b1, w2 = _dynamic_views(vector, offset, features, width)
    return bool((w1 == w1[0]).all() and (b1 == b1[0]).all() and (w2 == w2[0]).all())


def untie(vector, offset: int, features: int, width: int) -> None:
    """Copy unit 0's entries to every hidden unit, in place: what the update of tied units leaves to do."""
    w1, b1, w2 = _dynamic_views(vector, offset, features, width)
    w1[1:] = w1[0]
    b1[1:] = b1[0]
    w2[1:] = w2[0]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _adam_entries(param, grad, m, v, step_size, correction, keep_m, keep_v, b2, decay, eps32):
    # Contiguous 1-D slices, so that LLVM vectorises the loop (indexing the whole
    # vectors through segment bounds made the update four times slower).
    for k in range(param.shape[0]):
        g = grad[k] + decay * param[k]
        m[k] += (g - m[k]) * keep_m
        v[k] = v[k] * b2 + keep_v * g * g
        param[k] -= step_size * (m[k] / (np.sqrt(v[k]) / correction + eps32))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def adam_update(param, grad, m, v, step, lr, beta1, beta2, eps, weight_decay, segments):
    """One step of ``torch.optim.Adam`` (L2 weight decay, no amsgrad) over flat vectors, in place.

    Only the entries in ``segments`` ((K, 3) start, end, copies) are updated.
    ``step`` counts from 1 (the bias corrections). The arithmetic is torch's,
    in its order: g += wd * p; m += (g - m)(1 - b1); v = b2 v + (1 - b2) g^2;
    p -= lr / (1 - b1^t) * m / (sqrt(v) / sqrt(1 - b2^t) + eps).
    """
    step_size = np.float32(lr / (1.0 - beta1 ** step))
    correction = np.float32(np.sqrt(1.0 - beta2 ** step))
    keep_m, keep_v = np.float32(1.0 - beta1), np.float32(1.0 - beta2)
    b2, decay, eps32 = np.float32(beta2), np.float32(weight_decay), np.float32(eps)
    for s in range(segments.shape[0]):
        a, b = segments[s, 0], segments[s, 1]
        _adam_entries(param[a:b], grad[a:b], m[a:b], v[a:b], step_size, correction, keep_m, keep_v, b2, decay,
                      eps32)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def anchor_gradient(param, grad, scale, anchor, segments):
    """Add EWC's anchor gradient ``scale * (param - anchor)`` to ``grad`` over ``segments``; return its penalty.

    The penalty is ``0.5 * sum scale (param - anchor)^2`` over the same
    entries, each counted as many times as its segment's ``copies``.
    """
    total = 0.0
    for s in range(segments.shape[0]):
        part = 0.0
        for k in range(segments[s, 0], segments[s, 1]):
            offset = param[k] - anchor[k]
            term = scale[k] * offset
            grad[k] += term
            part += term * offset
        total += part * segments[s, 2]
    return 0.5 * total


@numba.njit(cache=True, nogil=True, error_model="numpy")
def dynamic_epoch(pair_ids, feats, n_rows, y, grad_scale, n_current, previous_out, lwf, flat, grad, features,
                  width, tied, m, v, first_step, lr, beta1, beta2, eps, weight_decay, segments):
    """One epoch of the dynamic-only phase: for each pair in ``pair_ids``, :func:`dynamic_step` and Adam.

    Pair ``p``'s rows are ``feats[p, :n_rows[p]]`` (with ``y``, ``grad_scale``
    alike) and its LwF targets ``previous_out[p, :n_current[p]]``. Adam's
    step counts on from ``first_step``. Returns the sum of the steps' losses.
    The same calls in the same order as one Python call per step, without
    the ~20 us a call costs to dispatch.
    """
    total = 0.0
    for s in range(pair_ids.shape[0]):
        p = pair_ids[s]
        n, n_cur = n_rows[p], n_current[p]
        total += dynamic_step(feats[p, :n], y[p, :n], grad_scale[p, :n], n_cur, previous_out[p, :n_cur], lwf,
                              flat, grad, features, width, tied)
        adam_update(flat, grad, m, v, first_step + s, lr, beta1, beta2, eps, weight_decay, segments)
    return total


@numba.njit(cache=True, nogil=True, error_model="numpy")
def network_epoch(pair_ids, x, lengths, rows, n_rows, y, grad_scale, n_current, previous_out, lwf, flat, grad,
                  sizes, dims, train_dynamic, tied, h, c, acts, tanh_c, dh, dgates, n_train, anchor_scale,
                  anchored, m, v, first_step, lr, beta1, beta2, eps, weight_decay, segments):
    """One epoch of a static or whole-network phase: per pair, :func:`network_step`, the anchor, Adam.

    Pair ``p`` is the padded sequences ``x[p]`` (S, T, C) with ``lengths[p]``
    and its rows ``rows[p, :n_rows[p]]`` (indices into S*T); ``y``,
    ``grad_scale`` and ``previous_out`` as in :func:`dynamic_epoch`. The
    LSTM's buffers are shared by every pair (a step reads nothing past a
    sequence's length). Adam updates the first ``n_train`` entries.
    ``anchor_scale`` of length 0 means no anchor. Returns the sum of the
    steps' losses.
    """
    param, train_grad = flat[:n_train], grad[:n_train]
    total = 0.0
    for s in range(pair_ids.shape[0]):
        p = pair_ids[s]
        n, n_cur = n_rows[p], n_current[p]
        total += network_step(x[p], lengths[p], rows[p, :n], y[p, :n], grad_scale[p, :n], n_cur,
                              previous_out[p, :n_cur], lwf, flat, grad, sizes, dims, train_dynamic, tied,
                              h, c, acts, tanh_c, dh, dgates)
        if anchor_scale.shape[0]:
            total += anchor_gradient(param, train_grad, anchor_scale, anchored, segments)
        adam_update(param, train_grad, m, v, first_step + s, lr, beta1, beta2, eps, weight_decay, segments)
    return total
