import os
import subprocess
import sys
from pathlib import Path

# Before any test module imports numpy: driftlib pins the matrix kernels numpy's OpenBLAS loads
# (driftlib.kernels), so the tests run the kernels a user's session does.
import driftlib  # noqa: F401
import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared"

#: ``python -c CLI_TELLING_TORCH <command> ...`` runs the command line and prints at exit whether
#: torch was imported: a mistake that needs no model should not wait for torch's import (about 4 s).
CLI_TELLING_TORCH = ("import atexit, sys\n"
                     "atexit.register(lambda: print('torch imported' if 'torch' in sys.modules else 'no torch'))\n"
                     "from driftlib.__main__ import main\n"
                     "sys.exit(main(sys.argv[1:]))\n")


def python_output(code: str, unset: tuple = (), **env) -> str:
    """The standard output of ``python -c code`` in a fresh process, without the variables ``unset``, with ``env``.

    ``DRIFTLIB_NATIVE_KERNELS`` is always removed, so the process pins its kernels unless ``env`` says otherwise.
    """
    clean = {k: v for k, v in os.environ.items() if k not in unset + ("DRIFTLIB_NATIVE_KERNELS",)}
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, env={**clean, **env},
                          capture_output=True, text=True, check=True).stdout


@pytest.fixture(scope="session")
def small_study(tmp_path_factory):
    """A short twin study (3 experiments x 400 samples), written once per session."""
    from driftlib.twin import SCENARIOS, simulate_study

    folder = tmp_path_factory.mktemp("small_study")
    simulate_study(SCENARIOS["small"], seed=7, out=folder)
    return folder
