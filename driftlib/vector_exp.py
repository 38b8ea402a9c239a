"""``expf`` eight lanes at a time, with the same bits as glibc's: the LSTM's gates without a libm call each.

The forward recurrence (:mod:`driftlib.lstm_kernel`) takes 80 exponentials
per time step (64 gates, 16 cell values), and numba compiles each ``np.exp``
of a float32 to a call of libm's ``expf``: half of the forward's time.
LLVM does not vectorise those calls, nor a
scalar copy of the algorithm (its table look-up is a gather).
:func:`exp8_into` is that algorithm written as eight-lane LLVM vector
instructions. Since the paper's training is chaotic (README, "Speed"), any
other rounding would redraw every trained number, so it reproduces glibc's
``expf`` (2.27 and later, ``sysdeps/ieee754/flt-32/e_expf.c``, as its x86-64
build with FMA runs it) operation for operation:

    exp(x) = 2^(k/32) 2^(r/32),  x 32/ln 2 = k + r,  |r| <= 1/2, k an integer,
    2^(k/32) = 2^(k mod 32 / 32) 2^floor(k/32)  (a 32-entry table, the exponent's bits),
    2^(r/32) ~ 1 + C2 r + C1 r^2 + C0 r^3       (in double, then rounded to float once).

k is rounded by adding 1.5 * 2^52 (ties to even), and the x86-64 FMA build
fuses five of the products with their sums (the two of ``x 32/ln 2`` and
the three of the polynomial); so do we. The table holds 2^(i/32) rounded to
the nearest double, computed here, and the polynomial's three coefficients
are glibc's (numbers, not code). Beyond the normal range the result is
glibc's too: ``inf`` above 0x1.62e42ep6 (88.72), ``0`` below -0x1.9fe368p6
(-103.97), NaN for NaN.

On the machine it was written on (glibc 2.36, an FMA CPU) a scan of all
2^32 float32 inputs found libm's bits for every one;
``tests/test_vector_exp.py`` checks two million of them, the range's edges
and the two inputs where glibc's build without FMA rounds differently
against numba's ``np.exp`` (the platform's libm). With another libm (macOS,
musl, an old glibc or a CPU without FMA) the kernel still gives these bits,
within 0.502 ulp of the exact value, and so the same numbers on every CPU;
they may then differ from that platform's ``np.exp`` in the last bit. (On
a CPU without FMA, LLVM computes the fused operations in software: the same
bits, slowly.)

The LSTM's and the network's kernels inline this one; their numba caches
are dropped when this file changes (:mod:`driftlib.kernel_cache`).

Example
-------
>>> import numpy as np
>>> from numba import njit
>>> @njit
... def exp_all(x, out):
...     exp8_into(x, 0, out, 0)
>>> x = np.arange(8, dtype=np.float32); out = np.empty(8, np.float32)
>>> exp_all(x, out)
>>> float(np.max(np.abs(out / np.exp(x.astype(np.float64)) - 1))) < 6e-8  # half a float32 ulp
True
"""
from __future__ import annotations

import struct
from decimal import Decimal, localcontext

import numba
import numpy as np
from llvmlite import ir
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["EXP_TABLE", "LANES", "exp8_into", "exp8_values", "exp_into"]

LANES = 8
_TABLE_BITS = 5  # 32 entries


def _two_to_the_32nds() -> np.ndarray:
    """asuint64(2^(i/32)) - i * 2^47: adding k * 2^47 then raises 2^(i/32) by 2^floor(k/32) (k mod 32 = i)."""
    rows = []
    with localcontext() as ctx:
        ctx.prec = 60
        for i in range(1 << _TABLE_BITS):
            nearest = float(Decimal(2) ** (Decimal(i) / (1 << _TABLE_BITS)))  # Decimal -> float rounds to nearest
            bits = struct.unpack("<q", struct.pack("<d", nearest))[0]
            rows.append(bits - (i << (52 - _TABLE_BITS)))
    return np.array(rows, dtype=np.int64)


_TABLE = _two_to_the_32nds()
EXP_TABLE = _TABLE  # the table exp8_values reads, for intrinsics that call it
_N = float(1 << _TABLE_BITS)
_INV_LN2_N = float.fromhex("0x1.71547652b82fep+0") * _N
_SHIFT = float.fromhex("0x1.8p+52")
# 2^(r/32) - 1 on |r| <= 1/2, lowest order last (glibc's poly_scaled)
_C0 = float.fromhex("0x1.c6af84b912394p-5") / _N ** 3
_C1 = float.fromhex("0x1.ebfce50fac4f3p-3") / _N ** 2
_C2 = float.fromhex("0x1.62e42ff0c52d6p-1") / _N
_OVERFLOW_ABOVE = float.fromhex("0x1.62e42ep6")  # float32: exp(x) > FLT_MAX
_UNDERFLOW_BELOW = -float.fromhex("0x1.9fe368p6")  # float32: exp(x) rounds to 0


def _vector_fma(builder, a, b, c):
    fnty = ir.FunctionType(a.type, [a.type, a.type, a.type])
    fn = cgutils.get_or_insert_function(builder.module, fnty, f"llvm.fma.v{LANES}f64")
    return builder.call(fn, [a, b, c])


def _splat(vector_type, value):
    return ir.Constant(vector_type, [value] * vector_type.count)


def exp8_values(builder, x, table_data):
    """Emit ``expf`` of an eight-lane float32 vector ``x``; ``table_data`` points at :data:`_TABLE`'s int64s.

    For other intrinsics that hold their values in registers
    (:mod:`driftlib.lstm_vector_step`); :func:`exp8_into` is this between arrays.
    """
    f32, f64, i64 = ir.FloatType(), ir.DoubleType(), ir.IntType(64)
    v_f32, v_f64, v_i64 = ir.VectorType(f32, LANES), ir.VectorType(f64, LANES), ir.VectorType(i64, LANES)
    xd = builder.fpext(x, v_f64)
    # The normal path runs on every lane; lanes outside it compute exp(0) and are replaced at the end.
    normal = builder.and_(builder.fcmp_ordered(">=", xd, _splat(v_f64, _UNDERFLOW_BELOW)),
                          builder.fcmp_ordered("<=", xd, _splat(v_f64, _OVERFLOW_ABOVE)))
    xs = builder.select(normal, xd, _splat(v_f64, 0.0))
    kd = _vector_fma(builder, _splat(v_f64, _INV_LN2_N), xs, _splat(v_f64, _SHIFT))
    ki = builder.bitcast(kd, v_i64)  # k in the low bits of 1.5 * 2^52 + k
    kd = builder.fsub(kd, _splat(v_f64, _SHIFT))
    r = _vector_fma(builder, _splat(v_f64, _INV_LN2_N), xs, builder.fsub(_splat(v_f64, -0.0), kd))
    index = builder.and_(ki, _splat(v_i64, (1 << _TABLE_BITS) - 1))
    entries = ir.Constant(v_i64, ir.Undefined)
    for lane in range(LANES):
        slot = builder.gep(table_data, [builder.extract_element(index, ir.Constant(ir.IntType(32), lane))])
        entries = builder.insert_element(entries, builder.load(slot), ir.Constant(ir.IntType(32), lane))
    scale = builder.bitcast(builder.add(entries, builder.shl(ki, _splat(v_i64, 52 - _TABLE_BITS))), v_f64)
    z = _vector_fma(builder, _splat(v_f64, _C0), r, _splat(v_f64, _C1))
    r2 = builder.fmul(r, r)
    y = _vector_fma(builder, _splat(v_f64, _C2), r, _splat(v_f64, 1.0))
    y = _vector_fma(builder, z, r2, y)
    result = builder.fptrunc(builder.fmul(y, scale), v_f32)
    # Outside: +inf above, 0 below (-inf included), NaN stays NaN (glibc returns x + x).
    outside = builder.select(builder.fcmp_ordered(">", x, _splat(v_f32, _OVERFLOW_ABOVE)), _splat(v_f32, np.inf),
                             builder.select(builder.fcmp_ordered("<", x, _splat(v_f32, _UNDERFLOW_BELOW)),
                                            _splat(v_f32, 0.0), builder.fadd(x, x)))
    return builder.select(normal, result, outside)


@intrinsic
def _exp8(typingctx, src, src_start, dst, dst_start, table):
    sig = numba.types.void(src, src_start, dst, dst_start, table)

    def codegen(context, builder, signature, args):
        src_ary = context.make_array(signature.args[0])(context, builder, args[0])
        dst_ary = context.make_array(signature.args[2])(context, builder, args[2])
        table_ary = context.make_array(signature.args[4])(context, builder, args[4])
        i64, v_f32 = ir.IntType(64), ir.VectorType(ir.FloatType(), LANES)
        start = builder.sext(args[1], i64) if args[1].type.width < 64 else args[1]
        src_ptr = builder.bitcast(builder.gep(src_ary.data, [start]), v_f32.as_pointer())
        result = exp8_values(builder, builder.load(src_ptr, align=4), table_ary.data)
        start = builder.sext(args[3], i64) if args[3].type.width < 64 else args[3]
        dst_ptr = builder.bitcast(builder.gep(dst_ary.data, [start]), v_f32.as_pointer())
        builder.store(result, dst_ptr, align=4)
        return context.get_dummy_value()

    return sig, codegen


@numba.njit(cache=True, nogil=True, inline="always")
def exp8_into(src, src_start, dst, dst_start):
    """dst[dst_start:dst_start + 8] = expf(src[src_start:src_start + 8]) (float32, 1-D, contiguous; not checked)."""
    _exp8(src, src_start, dst, dst_start, _TABLE)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def exp_into(src, dst):
    """dst[:] = expf(src) for float32 arrays of any length: eight at a time, the rest by libm (the same bits)."""
    n = src.shape[0]
    whole = n - n % LANES
    for j in range(0, whole, LANES):
        exp8_into(src, j, dst, j)
    for j in range(whole, n):
        dst[j] = np.exp(src[j])
