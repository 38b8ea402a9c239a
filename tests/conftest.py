from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared"


@pytest.fixture(scope="session")
def small_study(tmp_path_factory):
    """A short twin study (3 experiments x 400 samples), written once per session."""
    from driftlib.twin import SCENARIOS, simulate_study

    folder = tmp_path_factory.mktemp("small_study")
    simulate_study(SCENARIOS["small"], seed=7, out=folder)
    return folder
