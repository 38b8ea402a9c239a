"""The CPU kernels of the matrix libraries and numpy, pinned so that a seed gives the same numbers on any x86-64 machine.

OpenBLAS (numpy's and scipy's; the fast engine's matrix products call
scipy's) chooses its kernels for the CPU it is loaded on, and kernels for
different CPUs add in different orders. The trainings here are chaotic (a
550-epoch base training moves by tenths of a degree when its weights move by
one part in 10^7), so from one commit two machines gave two draws of every
table. Measured here: with OpenBLAS's Sandybridge kernels in place of the
Haswell ones it picks on this machine, the naive model's RMSE on the base's
test recording moved from 1.638 to 1.873 deg (trial 0 of seed 0).

:func:`pin_blas_kernels` runs when driftlib is imported. On an x86-64 CPU
with AVX2 and FMA (every Intel and AMD server and desktop CPU since 2013-2015)
it sets ``OPENBLAS_CORETYPE=Haswell``, the kernels OpenBLAS itself picks for
such CPUs unless they have AVX-512 (Intel's SkylakeX and later, AMD's Zen 4
and later). It leaves things alone where the variable is already set, where
``DRIFTLIB_NATIVE_KERNELS=1``, and on other CPUs. OpenBLAS reads the
variable once, when numpy or scipy loads it; so import driftlib before
numpy, or set the variable yourself (it reaches every process started from
this one: papermill's kernels, the grid's workers). :func:`blas_kernels`
says which kernels a process actually uses; ``bench --json`` and every
report's ``summary.md`` print it.

:func:`pin_onednn_isa` does the same for oneDNN, which runs torch's LSTM
on the CPU (the plain loop, predictions, the static part's features in the
dynamic-only phases): it sets ``ONEDNN_MAX_CPU_ISA=AVX2``, the kernels it
runs on a CPU without AVX-512. oneDNN reads it when torch first runs an
LSTM, so it takes effect even after ``import torch``. Measured on an AMD
EPYC with AVX-512: oneDNN's AVX-512 kernels moved a prediction of
``rr_no_adaptive``'s plain loop by 0.012 deg (10 epochs on two tasks), so
the test that the fast engine matches the plain loop passed on AVX2
machines and failed there. The fast engine's predictions did not move.

:func:`pin_numpy_simd` turns off numpy's own AVX-512 code paths
(``NPY_DISABLE_CPU_FEATURES``), so that numpy runs its AVX2 code there as
on any AVX2 CPU. Its sorts differ by path in the order they leave equal
values, and ``scipy.signal.find_peaks`` keeps, of two equal peaks closer
than its ``distance``, the one its ``argsort`` puts last. Measured on that
EPYC: on Berkeley 2.27 (a quantised signal) one training recording has two
equal peaks 4 samples apart, its signature's pulse period came out 648
samples with AVX-512 and 652 without, a later expert started from another
one, and five trials of ``driftlib`` gave 1.90 +- 0.22 deg instead of the
AVX2 machines' 1.90 +- 0.16. driftlib's own peaks no longer depend on the
sort (:mod:`driftlib.peaks` settles ties by position), but the pin stays
for what else runs numpy's sorts on tied values, and for numpy's float64
``log`` and ``exp``, whose AVX-512 code differed from the AVX2 code in
the last bit on 0.4 % of values there. Like OpenBLAS, numpy reads the
variable when it is imported.

What this does not pin: MKL, torch's matrix library (on that CPU its default
and its AVX2 code agree: ``MKL_ENABLE_INSTRUCTIONS=AVX2`` moved nothing),
and numba's code, compiled for the host CPU (its loops do not reorder sums;
``NUMBA_CPU_NAME=haswell`` moved nothing either).

Example
-------
>>> PINNED_CORETYPE
'Haswell'
>>> import os
>>> pin_blas_kernels() == os.environ.get("OPENBLAS_CORETYPE")  # what driftlib's import set, or the user's
True
>>> pin_onednn_isa() == os.environ.get("ONEDNN_MAX_CPU_ISA")
True
>>> pin_numpy_simd() == os.environ.get("NPY_DISABLE_CPU_FEATURES")
True
"""
from __future__ import annotations

import os
import platform
import sys

__all__ = ["PINNED_CORETYPE", "PINNED_ONEDNN_ISA", "NUMPY_AVX512_TARGETS", "pin_blas_kernels", "pin_onednn_isa",
           "pin_numpy_simd", "numpy_simd", "blas_kernels", "cpu_name"]

PINNED_CORETYPE = "Haswell"
PINNED_ONEDNN_ISA = "AVX2"
# numpy 2's dispatch targets above AVX2 on x86-64 (numpy.show_runtime() lists those a CPU has);
# numpy ignores a name the CPU lacks, so the same value serves every machine.
NUMPY_AVX512_TARGETS = "X86_V4 AVX512_ICL AVX512_SPR"


def _cpuinfo(field: str) -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.split(":", 1)[0].strip() == field:
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return ""


def _cpu_flags() -> set:
    return set(_cpuinfo("flags").split())


def cpu_name() -> str:
    """The CPU's model name (Linux), else the machine type, e.g. ``"x86_64"``."""
    return _cpuinfo("model name") or platform.machine()


def _pinned_here() -> bool:
    """An x86-64 CPU with AVX2 and FMA: where the kernels are pinned."""
    return platform.machine().lower() in ("x86_64", "amd64") and {"avx2", "fma"} <= _cpu_flags()


def pin_onednn_isa() -> str | None:
    """Set ``ONEDNN_MAX_CPU_ISA`` to :data:`PINNED_ONEDNN_ISA` where it applies; return the setting in force.

    As :func:`pin_blas_kernels`: the user's value (or oneDNN's older name
    for it, ``DNNL_MAX_CPU_ISA``) and ``DRIFTLIB_NATIVE_KERNELS=1`` are
    respected, and other CPUs are left alone (None).
    """
    for name in ("ONEDNN_MAX_CPU_ISA", "DNNL_MAX_CPU_ISA"):
        if name in os.environ:
            return os.environ[name]
    if os.environ.get("DRIFTLIB_NATIVE_KERNELS") == "1" or not _pinned_here():
        return None
    os.environ["ONEDNN_MAX_CPU_ISA"] = PINNED_ONEDNN_ISA
    return PINNED_ONEDNN_ISA


def pin_numpy_simd() -> str | None:
    """Set ``NPY_DISABLE_CPU_FEATURES`` to :data:`NUMPY_AVX512_TARGETS` where it applies; return the setting in force.

    As :func:`pin_blas_kernels`: a user's ``NPY_DISABLE_CPU_FEATURES`` or
    ``NPY_ENABLE_CPU_FEATURES`` and ``DRIFTLIB_NATIVE_KERNELS=1`` are
    respected (the user's value, or None, is returned), and other CPUs are
    left alone. Imported after numpy, it warns where numpy already runs its
    AVX-512 code.
    """
    if "NPY_DISABLE_CPU_FEATURES" in os.environ or "NPY_ENABLE_CPU_FEATURES" in os.environ \
            or os.environ.get("DRIFTLIB_NATIVE_KERNELS") == "1":
        return os.environ.get("NPY_DISABLE_CPU_FEATURES")
    if not _pinned_here():
        return None
    os.environ["NPY_DISABLE_CPU_FEATURES"] = NUMPY_AVX512_TARGETS
    if "numpy" in sys.modules and numpy_simd() not in ("X86_V3", "unknown"):
        import warnings

        warnings.warn(f"numpy was imported before driftlib, so it runs its {numpy_simd()} code here, not its "
                      "AVX2 code: its float64 log and exp may differ in the last bit, and its sorts in the order of "
                      "equal values, from other machines (import driftlib "
                      f"first, or set NPY_DISABLE_CPU_FEATURES=\"{NUMPY_AVX512_TARGETS}\")", stacklevel=3)
    return NUMPY_AVX512_TARGETS


def numpy_simd() -> str:
    """The highest of numpy's x86-64 dispatch levels in use here, e.g. ``"X86_V3"`` (AVX2), else "unknown"."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:  # numpy 1 (other names) or another build
        return "unknown"
    levels = [name for name in ("X86_V2", "X86_V3", "X86_V4", "AVX512_ICL", "AVX512_SPR") if features.get(name)]
    return levels[-1] if levels else "unknown"


def pin_blas_kernels() -> str | None:
    """Set ``OPENBLAS_CORETYPE`` to :data:`PINNED_CORETYPE` where it applies; return the setting in force.

    Returns the variable's value (the user's, if set), or None where
    nothing is pinned.
    """
    if "OPENBLAS_CORETYPE" in os.environ or os.environ.get("DRIFTLIB_NATIVE_KERNELS") == "1":
        return os.environ.get("OPENBLAS_CORETYPE")
    if not _pinned_here():
        return None
    os.environ["OPENBLAS_CORETYPE"] = PINNED_CORETYPE
    if "numpy" in sys.modules:  # too late for this process; its children still get it
        import warnings

        in_use = blas_kernels()
        if in_use != PINNED_CORETYPE:
            warnings.warn(f"numpy was imported before driftlib, so OpenBLAS uses its {in_use} kernels "
                          f"here, not {PINNED_CORETYPE}: numbers may differ from other machines' in the last "
                          f"bits (import driftlib first, or set OPENBLAS_CORETYPE={PINNED_CORETYPE})",
                          stacklevel=3)
    return PINNED_CORETYPE


def blas_kernels() -> str:
    """The kernels OpenBLAS uses in this process, e.g. ``"Haswell"`` ("unknown" if it cannot tell)."""
    import numpy  # noqa: F401  (loads OpenBLAS, so that threadpoolctl sees it)
    from threadpoolctl import threadpool_info

    found = {d.get("architecture") for d in threadpool_info() if d.get("internal_api") == "openblas"}
    return ",".join(sorted(a for a in found if a)) or "unknown"
