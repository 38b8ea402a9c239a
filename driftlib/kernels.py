"""The CPU kernels of the matrix library, pinned so that a seed gives the same numbers on any x86-64 machine.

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

What this does not pin: torch's own kernels (MKL and oneDNN, used by the
plain loop, for predictions and for the static part's features in the
dynamic-only phases), which differ between CPUs in the last bits (1.5e-8
deg in a prediction here with ``MKL_CBWR=AVX2``), and numba's code, compiled
for the host CPU (its loops do not reorder sums, so only the math library's
functions could differ).

Example
-------
>>> PINNED_CORETYPE
'Haswell'
>>> import os
>>> pin_blas_kernels() == os.environ.get("OPENBLAS_CORETYPE")  # what driftlib's import set, or the user's
True
"""
from __future__ import annotations

import os
import platform
import sys

__all__ = ["PINNED_CORETYPE", "pin_blas_kernels", "blas_kernels", "cpu_name"]

PINNED_CORETYPE = "Haswell"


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


def pin_blas_kernels() -> str | None:
    """Set ``OPENBLAS_CORETYPE`` to :data:`PINNED_CORETYPE` where it applies; return the setting in force.

    Returns the variable's value (the user's, if set), or None where
    nothing is pinned.
    """
    if "OPENBLAS_CORETYPE" in os.environ or os.environ.get("DRIFTLIB_NATIVE_KERNELS") == "1":
        return os.environ.get("OPENBLAS_CORETYPE")
    if platform.machine().lower() not in ("x86_64", "amd64") or not {"avx2", "fma"} <= _cpu_flags():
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
