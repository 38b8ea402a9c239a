"""The matrix library's CPU kernels are pinned when driftlib is imported (driftlib.kernels)."""
import os
import subprocess
import sys

import pytest

from driftlib.kernels import PINNED_CORETYPE, PINNED_ONEDNN_ISA, _cpu_flags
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


ONEDNN_PROBE = ("import driftlib, os, torch; print(os.environ.get('ONEDNN_MAX_CPU_ISA', '-')); "
                "torch.nn.LSTM(1, 4)(torch.zeros(3, 1))")


def _onednn_probe(**env):
    """The cap driftlib's import leaves in force, and the ISA oneDNN says it runs (its verbose line)."""
    clean = {k: v for k, v in os.environ.items()
             if k not in ("ONEDNN_MAX_CPU_ISA", "DNNL_MAX_CPU_ISA", "DRIFTLIB_NATIVE_KERNELS")}
    out = subprocess.run([sys.executable, "-c", ONEDNN_PROBE], cwd=ROOT, env={**clean, "ONEDNN_VERBOSE": "1", **env},
                         capture_output=True, text=True, check=True).stdout
    # oneDNN's verbose lines come through C's stdio, so their order against Python's line is not fixed.
    ours = [line for line in out.splitlines() if not line.startswith("onednn_verbose")]
    isa = [line.split("isa:", 1)[1] for line in out.splitlines() if ",cpu,isa:" in line]
    return ours[0], isa[0] if isa else None


@pytest.mark.skipif(not {"avx2", "fma"} <= _cpu_flags(), reason="pinned only on x86-64 CPUs with AVX2 and FMA")
def test_importing_driftlib_caps_onednn_at_avx2_and_respects_the_users_choice():
    """torch's CPU LSTM runs on oneDNN, whose AVX-512 kernels round otherwise (driftlib.kernels)."""
    assert _onednn_probe() == (PINNED_ONEDNN_ISA, "Intel AVX2")
    assert _onednn_probe(ONEDNN_MAX_CPU_ISA="SSE41") == ("SSE41", "Intel SSE4.1")
    assert _onednn_probe(DRIFTLIB_NATIVE_KERNELS="1")[0] == "-"
