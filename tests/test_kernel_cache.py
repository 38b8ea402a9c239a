"""A module's cached numba kernels are dropped when a file they inline changes (driftlib.kernel_cache)."""
from __future__ import annotations

from driftlib.kernel_cache import drop_stale_cache


def _tree(tmp_path):
    (tmp_path / "inner.py").write_text("def f(): return 1\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    for name in ("outer.step-10.py311.nbi", "outer.step-10.py311.1.nbc", "outer.cpython-311.pyc",
                 "inner.f-1.py311.nbi"):
        (cache / name).write_bytes(b"x")
    return cache


def test_the_cache_is_dropped_once_after_a_dependency_changes(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    cache = _tree(tmp_path)
    outer, inner = tmp_path / "outer.py", tmp_path / "inner.py"
    assert drop_stale_cache(outer, inner) == 2  # no stamp yet: written by an older driftlib
    assert sorted(p.name for p in cache.iterdir()) == ["inner.f-1.py311.nbi", "outer.cpython-311.pyc", "outer.deps"]
    (cache / "outer.step-10.py311.nbi").write_bytes(b"x")  # numba caches the kernel again
    assert drop_stale_cache(outer, inner) == 0
    inner.write_text("def f(): return 2\n")
    assert drop_stale_cache(outer, inner) == 1
    assert not (cache / "outer.step-10.py311.nbi").exists()
    assert (cache / "inner.f-1.py311.nbi").exists()  # inner's own cache is numba's business


def test_a_separate_numba_cache_dir_is_left_alone(tmp_path, monkeypatch):
    cache = _tree(tmp_path)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert drop_stale_cache(tmp_path / "outer.py", tmp_path / "inner.py") == 0
    assert (cache / "outer.step-10.py311.nbi").exists()
