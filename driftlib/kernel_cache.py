"""numba's on-disk cache, kept in step with the files a module's kernels inline.

numba (``cache=True``) keys a compiled kernel on its own source file only:
when :mod:`driftlib.lstm_kernel` changes, the cached steps of
:mod:`driftlib.network_kernel`, which inline its recurrence, are still loaded
and keep running the old code. (This happened while measuring
:mod:`driftlib.vector_exp`: the first "after" runs timed the old kernels.)
:func:`drop_stale_cache` closes that gap: a module calls it before its first
kernel runs, with the files its kernels call into, and when their content
has changed since the cache was written, the module's cached kernels are
deleted and numba compiles them again.

It looks after the default cache beside the sources (``__pycache__``); with
``NUMBA_CACHE_DIR`` set numba keeps its files elsewhere and this does
nothing.

Example
-------
>>> import tempfile, pathlib
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> (folder / "inner.py").write_text("x = 1")
5
>>> (folder / "__pycache__").mkdir()
>>> _ = (folder / "__pycache__" / "outer.step-10.py311.nbi").write_bytes(b"")
>>> drop_stale_cache(folder / "outer.py", folder / "inner.py")  # no stamp yet: dropped
1
>>> drop_stale_cache(folder / "outer.py", folder / "inner.py")  # unchanged
0
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = ["drop_stale_cache"]


def drop_stale_cache(module_file, *dependencies) -> int:
    """Delete ``module_file``'s cached numba kernels if any of ``dependencies`` changed since; return how many files.

    The dependencies' content (not their times) is hashed into a stamp file
    beside the cache, ``<module>.deps``. A missing stamp counts as changed.
    Nothing happens when ``NUMBA_CACHE_DIR`` is set or the folder is not
    writable (an installed, read-only copy: numba then caches elsewhere).
    """
    module_file = Path(module_file)
    cache_dir = module_file.parent / "__pycache__"
    if os.environ.get("NUMBA_CACHE_DIR") or not cache_dir.is_dir() or not os.access(cache_dir, os.W_OK):
        return 0
    digest = hashlib.sha256()
    for dep in dependencies:
        digest.update(Path(dep).read_bytes())
    stamp = cache_dir / f"{module_file.stem}.deps"
    if stamp.exists() and stamp.read_text() == digest.hexdigest():
        return 0
    dropped = 0
    for cached in list(cache_dir.glob(f"{module_file.stem}.*.nbi")) + list(cache_dir.glob(f"{module_file.stem}.*.nbc")):
        cached.unlink(missing_ok=True)  # another process may have dropped it first
        dropped += 1
    temporary = stamp.with_suffix(f".deps.{os.getpid()}")
    temporary.write_text(digest.hexdigest())
    temporary.replace(stamp)  # atomic: a process starting beside this one reads an old or a new stamp
    return dropped
