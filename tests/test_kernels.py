"""The matrix library's CPU kernels are pinned when driftlib is imported (driftlib.kernels)."""
import os
import subprocess
import sys

import pytest

from driftlib.kernels import PINNED_CORETYPE, _cpu_flags
from tests.conftest import ROOT

PROBE = "import driftlib, os; from driftlib.kernels import blas_kernels; " \
        "print(os.environ.get('OPENBLAS_CORETYPE', '-'), blas_kernels())"


def _probe(**env):
    clean = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "DRIFTLIB_NATIVE_KERNELS")}
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, env={**clean, **env},
                         capture_output=True, text=True, check=True)
    return out.stdout.split()


@pytest.mark.skipif(not {"avx2", "fma"} <= _cpu_flags(), reason="pinned only on x86-64 CPUs with AVX2 and FMA")
def test_importing_driftlib_pins_openblas_to_one_kernel_set_and_respects_the_users_choice():
    assert _probe() == [PINNED_CORETYPE, PINNED_CORETYPE]
    assert _probe(OPENBLAS_CORETYPE="Sandybridge") == ["Sandybridge", "Sandybridge"]
    native = _probe(DRIFTLIB_NATIVE_KERNELS="1")
    assert native[0] == "-" and native[1] != "unknown"
