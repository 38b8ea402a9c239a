"""One time step of the LSTM's recurrence for 16 hidden units, as eight-lane vector instructions.

The network's LSTM has 16 hidden units (the paper's), so a step's 64 gates
are eight float32 vectors and its state two. :mod:`driftlib.lstm_kernel`'s
loops, compiled by numba, keep the gates in memory: each of the 16 terms of
the matrix-vector product waits on the store of the one before, the
backward's ``dh_{t-1}`` runs as scalar sums, and the recurrence, which is
sequential, pays every latency. These intrinsics emit the step with its
values in registers.

They compute exactly what the scalar loops compute, operation for operation
and in the same order: ``gates_j = ((xg_j + w_j0 h_0) + w_j1 h_1) + ...``
(products rounded, then summed, never fused), ``dh_k = ((0 + w_0k d_0) +
w_1k d_1) + ...``, the same exponentials (:func:`driftlib.vector_exp.exp8_values`,
libm's bits). Vectors run across the independent lanes only (gates forward,
hidden units backward), so the bits are the loops' bits;
``tests/test_lstm_kernel.py`` checks that against plain scalar references.

Every row they read or write must be contiguous along its last axis (the
caller checks); ``b`` and ``t`` index the (sequence, step) of 3-D arrays.

Example
-------
>>> import numpy as np
>>> from driftlib.lstm_kernel import lstm_forward
>>> xg = np.zeros((1, 2, 64), np.float32); w_hh = np.zeros((64, 16), np.float32)
>>> h, c, tc = (np.zeros((1, 2, 16), np.float32) for _ in range(3))
>>> acts = np.zeros((1, 2, 64), np.float32)
>>> lstm_forward(xg, w_hh, np.array([2]), h, c, acts, tc)  # runs forward_step16 twice
>>> float(acts[0, 1, 0])  # sigmoid(0)
0.5
"""
from __future__ import annotations

import numba
from llvmlite import ir
from numba.core import cgutils
from numba.extending import intrinsic

from .vector_exp import LANES, exp8_values

__all__ = ["HIDDEN", "forward_step16", "backward_step16"]

HIDDEN = 16
_GATE_VECTORS = 4 * HIDDEN // LANES  # 8
_STATE_VECTORS = HIDDEN // LANES  # 2

_F32 = ir.FloatType()
_V8 = ir.VectorType(_F32, LANES)
_I32, _I64 = ir.IntType(32), ir.IntType(64)


def _const(value):
    return ir.Constant(_V8, [value] * LANES)


def _row_pointer(context, builder, aryty, ary, indices):
    """Pointer to ``ary[indices..., 0]`` as ``<8 x float>*``."""
    pointer = cgutils.get_item_pointer2(context, builder, data=ary.data,
                                        shape=cgutils.unpack_tuple(builder, ary.shape),
                                        strides=cgutils.unpack_tuple(builder, ary.strides),
                                        layout=aryty.layout, inds=list(indices) + [ir.Constant(_I64, 0)])
    return builder.bitcast(pointer, _V8.as_pointer())


def _load(builder, pointer, vector):
    return builder.load(builder.gep(pointer, [ir.Constant(_I64, vector)]), align=4)


def _store(builder, value, pointer, vector):
    builder.store(value, builder.gep(pointer, [ir.Constant(_I64, vector)]), align=4)


def _lane(builder, vectors, index):
    """``vectors`` read as one long vector: its element ``index`` in every lane."""
    mask = ir.Constant(ir.VectorType(_I32, LANES), [index % LANES] * LANES)
    return builder.shuffle_vector(vectors[index // LANES], ir.Constant(_V8, ir.Undefined), mask)


def _sigmoid_of_exp(builder, exp_of_minus):
    return builder.fdiv(_const(1.0), builder.fadd(_const(1.0), exp_of_minus))


def _as_i64(builder, value):
    return builder.sext(value, _I64) if value.type.width < 64 else value


@intrinsic
def forward_step16(typingctx, xg, w_t, b, t, h_state, c_state, acts, c, tanh_c, h, table):
    """Step ``t`` of sequence ``b``: gates from ``xg[b, t]`` and ``h_state``; write the rows, update the state.

    ``w_t`` is W_hh transposed, (16, 64) C-contiguous. ``h_state`` and ``c_state``
    (16,) hold h_{t-1} and c_{t-1} and are overwritten with h_t and c_t.
    """
    sig = numba.types.void(xg, w_t, b, t, h_state, c_state, acts, c, tanh_c, h, table)

    def codegen(context, builder, signature, args):
        types = signature.args
        arrays = {i: context.make_array(types[i])(context, builder, args[i]) for i in (0, 1, 4, 5, 6, 7, 8, 9, 10)}
        bt = [_as_i64(builder, args[2]), _as_i64(builder, args[3])]
        row = {i: _row_pointer(context, builder, types[i], arrays[i], bt) for i in (0, 6, 7, 8, 9)}
        w_rows = builder.bitcast(arrays[1].data, _V8.as_pointer())
        h_ptr = builder.bitcast(arrays[4].data, _V8.as_pointer())
        c_ptr = builder.bitcast(arrays[5].data, _V8.as_pointer())
        table_data = arrays[10].data
        h_prev = [_load(builder, h_ptr, v) for v in range(_STATE_VECTORS)]
        c_prev = [_load(builder, c_ptr, v) for v in range(_STATE_VECTORS)]
        gates = [_load(builder, row[0], v) for v in range(_GATE_VECTORS)]
        for k in range(HIDDEN):
            h_k = _lane(builder, h_prev, k)
            for v in range(_GATE_VECTORS):
                weight = _load(builder, w_rows, k * _GATE_VECTORS + v)
                gates[v] = builder.fadd(gates[v], builder.fmul(weight, h_k))
        # PyTorch's gate order: input, forget, cell (tanh = 2 sigmoid(2x) - 1), output.
        cell_gate = range(2 * _STATE_VECTORS, 3 * _STATE_VECTORS)
        act = []
        for v in range(_GATE_VECTORS):
            if v in cell_gate:
                e = exp8_values(builder, builder.fneg(builder.fmul(_const(2.0), gates[v])), table_data)
                a = builder.fsub(builder.fmul(_const(2.0), _sigmoid_of_exp(builder, e)), _const(1.0))
            else:
                a = _sigmoid_of_exp(builder, exp8_values(builder, builder.fneg(gates[v]), table_data))
            _store(builder, a, row[6], v)
            act.append(a)
        for v in range(_STATE_VECTORS):
            i, f = act[v], act[_STATE_VECTORS + v]
            g, o = act[2 * _STATE_VECTORS + v], act[3 * _STATE_VECTORS + v]
            cell = builder.fadd(builder.fmul(f, c_prev[v]), builder.fmul(i, g))
            e = exp8_values(builder, builder.fneg(builder.fmul(_const(2.0), cell)), table_data)
            tanh_cell = builder.fsub(builder.fmul(_const(2.0), _sigmoid_of_exp(builder, e)), _const(1.0))
            out = builder.fmul(o, tanh_cell)
            _store(builder, cell, row[7], v)
            _store(builder, tanh_cell, row[8], v)
            _store(builder, out, row[9], v)
            _store(builder, cell, c_ptr, v)
            _store(builder, out, h_ptr, v)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def backward_step16(typingctx, dh, w_hh, b, t, c, acts, tanh_c, dh_state, dc_state, dgates):
    """Step ``t`` of sequence ``b`` backward: write ``dgates[b, t]``; ``dh_state``, ``dc_state`` (16,) go to t-1.

    ``w_hh`` is (64, 16) C-contiguous. On entry the states hold the gradient
    arriving from step t+1 (zeros at the last step); ``c[b, t - 1]`` is read
    only when ``t > 0``.
    """
    sig = numba.types.void(dh, w_hh, b, t, c, acts, tanh_c, dh_state, dc_state, dgates)

    def codegen(context, builder, signature, args):
        types = signature.args
        arrays = {i: context.make_array(types[i])(context, builder, args[i]) for i in (0, 1, 4, 5, 6, 7, 8, 9)}
        b_i, t_i = _as_i64(builder, args[2]), _as_i64(builder, args[3])
        row = {i: _row_pointer(context, builder, types[i], arrays[i], [b_i, t_i]) for i in (0, 5, 6, 9)}
        w_rows = builder.bitcast(arrays[1].data, _V8.as_pointer())
        dh_ptr = builder.bitcast(arrays[7].data, _V8.as_pointer())
        dc_ptr = builder.bitcast(arrays[8].data, _V8.as_pointer())
        # c[b, t - 1], or zeros at t = 0 (its row pointer is then never loaded from).
        has_before = builder.icmp_signed(">", t_i, ir.Constant(_I64, 0))
        t_before = builder.select(has_before, builder.sub(t_i, ir.Constant(_I64, 1)), t_i)
        c_before_row = _row_pointer(context, builder, types[4], arrays[4], [b_i, t_before])
        one = _const(1.0)
        dgate = [None] * _GATE_VECTORS
        for v in range(_STATE_VECTORS):
            i, f = _load(builder, row[5], v), _load(builder, row[5], _STATE_VECTORS + v)
            g, o = _load(builder, row[5], 2 * _STATE_VECTORS + v), _load(builder, row[5], 3 * _STATE_VECTORS + v)
            tanh_cell = _load(builder, row[6], v)
            c_before = builder.select(has_before, _load(builder, c_before_row, v), _const(0.0))
            grad_h = builder.fadd(_load(builder, row[0], v), _load(builder, dh_ptr, v))
            dtanh = builder.fsub(one, builder.fmul(tanh_cell, tanh_cell))
            grad_c = builder.fadd(_load(builder, dc_ptr, v), builder.fmul(builder.fmul(grad_h, o), dtanh))
            dgate[v] = builder.fmul(builder.fmul(builder.fmul(grad_c, g), i), builder.fsub(one, i))
            dgate[_STATE_VECTORS + v] = builder.fmul(builder.fmul(builder.fmul(grad_c, c_before), f),
                                                     builder.fsub(one, f))
            dgate[2 * _STATE_VECTORS + v] = builder.fmul(builder.fmul(grad_c, i),
                                                         builder.fsub(one, builder.fmul(g, g)))
            dgate[3 * _STATE_VECTORS + v] = builder.fmul(builder.fmul(builder.fmul(grad_h, tanh_cell), o),
                                                         builder.fsub(one, o))
            _store(builder, builder.fmul(grad_c, f), dc_ptr, v)
        for v in range(_GATE_VECTORS):
            _store(builder, dgate[v], row[9], v)
        # dh_{t-1, k} = sum_j w_hh[j, k] dgates_j, over j in order, the 16 k in two vectors.
        sums = [_const(0.0) for _ in range(_STATE_VECTORS)]
        for j in range(4 * HIDDEN):
            d_j = _lane(builder, dgate, j)
            for v in range(_STATE_VECTORS):
                weight = _load(builder, w_rows, j * _STATE_VECTORS + v)
                sums[v] = builder.fadd(sums[v], builder.fmul(weight, d_j))
        for v in range(_STATE_VECTORS):
            _store(builder, sums[v], dh_ptr, v)
        return context.get_dummy_value()

    return sig, codegen
