"""OpenBLAS's kernels, oneDNN's ISA and numpy's code path are pinned when driftlib is imported (driftlib.kernels)."""
import pytest

from driftlib.kernels import NUMPY_AVX512_TARGETS, PINNED_CORETYPE, PINNED_ONEDNN_ISA, _cpu_flags
from tests.conftest import python_output

# The pins apply on x86-64 CPUs with AVX2 and FMA only (driftlib.kernels._pinned_here).
pinned_cpus_only = pytest.mark.skipif(not {"avx2", "fma"} <= _cpu_flags(),
                                      reason="pinned only on x86-64 CPUs with AVX2 and FMA")

PROBE = "import driftlib, os; from driftlib.kernels import blas_kernels; " \
        "print(os.environ.get('OPENBLAS_CORETYPE', '-'), blas_kernels())"


def _probe(**env):
    return python_output(PROBE, ("OPENBLAS_CORETYPE",), **env).split()


@pinned_cpus_only
def test_importing_driftlib_pins_openblas_to_one_kernel_set_and_respects_the_users_choice():
    assert _probe() == [PINNED_CORETYPE, PINNED_CORETYPE]
    assert _probe(OPENBLAS_CORETYPE="Sandybridge") == ["Sandybridge", "Sandybridge"]
    native = _probe(DRIFTLIB_NATIVE_KERNELS="1")
    assert native[0] == "-" and native[1] != "unknown"


ONEDNN_PROBE = ("import driftlib, os, torch; print(os.environ.get('ONEDNN_MAX_CPU_ISA', '-')); "
                "torch.nn.LSTM(1, 4)(torch.zeros(3, 1))")


def _onednn_probe(**env):
    """The cap driftlib's import leaves in force, and the ISA oneDNN says it runs (its verbose line)."""
    out = python_output(ONEDNN_PROBE, ("ONEDNN_MAX_CPU_ISA", "DNNL_MAX_CPU_ISA"), ONEDNN_VERBOSE="1", **env)
    # oneDNN's verbose lines come through C's stdio, so their order against Python's line is not fixed.
    ours = [line for line in out.splitlines() if not line.startswith("onednn_verbose")]
    isa = [line.split("isa:", 1)[1] for line in out.splitlines() if ",cpu,isa:" in line]
    return ours[0], isa[0] if isa else None


@pinned_cpus_only
def test_importing_driftlib_caps_onednn_at_avx2_and_respects_the_users_choice():
    """torch's CPU LSTM runs on oneDNN, whose AVX-512 kernels round otherwise (driftlib.kernels)."""
    assert _onednn_probe() == (PINNED_ONEDNN_ISA, "Intel AVX2")
    assert _onednn_probe(ONEDNN_MAX_CPU_ISA="SSE41") == ("SSE41", "Intel SSE4.1")
    assert _onednn_probe(DRIFTLIB_NATIVE_KERNELS="1")[0] == "-"


NUMPY_PROBE = ("import driftlib, os; from driftlib.kernels import numpy_simd; "
               "print(os.environ.get('NPY_DISABLE_CPU_FEATURES', '-').replace(' ', '+'), numpy_simd())")


def _numpy_probe(**env):
    return python_output(NUMPY_PROBE, ("NPY_DISABLE_CPU_FEATURES", "NPY_ENABLE_CPU_FEATURES"), **env).split()


@pinned_cpus_only
def test_importing_driftlib_keeps_numpy_on_its_avx2_code_and_respects_the_users_choice():
    """numpy's AVX-512 sorts and float64 log/exp differ from its AVX2 code (driftlib.kernels)."""
    assert _numpy_probe() == [NUMPY_AVX512_TARGETS.replace(" ", "+"), "X86_V3"]
    mine = "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"
    assert _numpy_probe(NPY_DISABLE_CPU_FEATURES=mine) == [mine.replace(" ", "+"), "X86_V2"]
    native = _numpy_probe(DRIFTLIB_NATIVE_KERNELS="1")
    assert native[0] == "-"
    assert native[1] in (("X86_V4", "AVX512_ICL", "AVX512_SPR") if "avx512f" in _cpu_flags() else ("X86_V3",))


LATE_PROBE = ("import warnings\n"
              "with warnings.catch_warnings(record=True) as caught:\n"
              "    warnings.simplefilter('always')\n"
              "    import numpy, driftlib\n"
              "print('|'.join(str(w.message) for w in caught))")


@pytest.mark.skipif("avx512f" not in _cpu_flags(), reason="numpy runs AVX-512 code only on CPUs that have it")
def test_numpy_imported_before_driftlib_is_told_what_its_code_path_changes():
    said = [m for m in python_output(LATE_PROBE, ("NPY_DISABLE_CPU_FEATURES", "NPY_ENABLE_CPU_FEATURES")).split("|")
            if m.startswith("numpy was imported before driftlib, so it runs")]
    assert len(said) == 1
    assert "log and exp" in said[0] and "sorts" in said[0] and NUMPY_AVX512_TARGETS in said[0]
