"""Papermill smoke run of the numbered notebooks, on a small twin study."""
import subprocess
import sys

import pandas as pd
import pytest

from driftlib.methods import method_names
from driftlib.reproduce import notebooks
from tests.conftest import CLI_TELLING_TORCH, ROOT, SHARED

BERKELEY = SHARED / "data" / "public" / "berkeley_strain_sensor"


def test_notebooks_have_one_parameters_cell():
    import nbformat

    assert [nb.name[:2] for nb in notebooks()] == sorted(nb.name[:2] for nb in notebooks())
    for path in notebooks():
        nb = nbformat.read(path, as_version=4)
        tagged = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
        assert len(tagged) == 1, path.name
        assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), \
            f"{path.name} is committed with outputs"


def test_every_declared_parameter_is_used():
    import re

    import nbformat

    for path in notebooks():
        nb = nbformat.read(path, as_version=4)
        params = next(c for c in nb.cells if "parameters" in c.metadata.get("tags", []))
        names = re.findall(r"^([A-Z][A-Z0-9_]*)\s*=", params.source, re.M)
        rest = "\n".join(c.source for c in nb.cells if c.cell_type == "code" and c is not params)
        unused = [n for n in names if not re.search(rf"\b{n}\b", rest)]
        assert names and not unused, f"{path.name} declares unused parameters {unused}"


def test_smoke_reproduce_writes_the_report(small_study, tmp_path):
    out = tmp_path / "report"
    run = subprocess.run([sys.executable, "-m", "driftlib", "reproduce", "--smoke", "--trials", "2",
                          "--data", str(small_study), "--out", str(out)], check=True, cwd=ROOT,
                         capture_output=True, text=True)
    summary = (out / "summary.md").read_text()
    assert "status: **complete**" in summary and "peak resident memory" in summary
    assert "matrix kernels: OpenBLAS" in summary and "CPU: " in summary  # which kernels drew these numbers
    # The grids' progress inside the notebooks reaches the terminal, one line per method run.
    grid_lines = [line for line in run.stderr.splitlines() if line.startswith("grid ")]
    assert len(grid_lines) >= 2 * len(method_names()) and "min left" in grid_lines[-1]
    # The comparison notebook reads the benchmark notebook's grid of the default study instead of running it again.
    assert "reusing the grid saved in" in run.stderr
    assert "peak resident memory" in run.stdout
    # The kernels' channels are encrypted (CurveZMQ), so ipykernel does not warn at each notebook's start.
    assert "without encryption" not in run.stderr
    for nb in notebooks():
        assert (out / "notebooks" / nb.name).is_file()
    for name in ("fig2_signal_distribution.png", "fig3_hysteresis_area.png"):
        assert (out / "figures" / name).stat().st_size > 1000
    assert "experiment" in (out / "tables" / "hysteresis.csv").read_text()
    from driftlib.live import CHANGE_DETECTORS

    detectors = pd.read_csv(out / "tables" / "drift_detectors.csv")  # notebook 00: every gate and river detector
    assert list(detectors.detector) == ["signature", "wasserstein", *CHANGE_DETECTORS]
    comparison = pd.read_csv(out / "tables" / "comparison_long.csv")
    assert set(comparison.method) == set(method_names())
    assert "default" in set(comparison.study)
    if (SHARED / "data" / "public").is_dir():
        assert {"berkeley_2.27", "thuruthel"} <= set(comparison.study)
    assert (out / "figures" / "comparison.png").stat().st_size > 1000
    against_cl = pd.read_csv(out / "tables" / "paired_tests_cl.csv")  # notebook 50: every other method against CL
    assert set(against_cl.method) == set(method_names()) - {"cl"}
    paired = pd.read_csv(out / "tables" / "paired_tests_long.csv")  # notebook 55: every other method against driftlib
    assert set(paired.method) == set(method_names()) - {"driftlib"} and set(paired.study) == set(comparison.study)
    # The final model of trial 0 of every method that ends with one network, ready for live.
    from driftlib.methods import get_method
    from driftlib.methods.base import InputCorrection
    from driftlib.saved_model import load_model

    saved = {p.name for p in (out / "models").iterdir()}
    assert {"baseline", "tl", "rr_no_adaptive", "cl"} <= saved
    assert not any(isinstance(get_method(m), InputCorrection) for m in saved)
    assert load_model(out / "models" / "cl", input_channels=1).method == "cl"


@pytest.mark.skipif(not BERKELEY.is_dir(), reason=f"public Berkeley recordings not at {BERKELEY}")
def test_import_then_reproduce_every_method_on_real_recordings(tmp_path):
    files = sorted(BERKELEY.glob("2.27_*.csv"))[:3]
    subprocess.run([sys.executable, "-m", "driftlib", "import", "berkeley", *map(str, files),
                    "--out", str(tmp_path / "study")], check=True, cwd=ROOT)
    out = tmp_path / "report"
    subprocess.run([sys.executable, "-m", "driftlib", "reproduce", "--smoke", "--trials", "1",
                    "--data", str(tmp_path / "study"), "--methods", "all", "--only", "50", "60",
                    "--out", str(out)], check=True, cwd=ROOT)
    results = pd.read_csv(out / "tables" / "results.csv")
    assert set(results.method) == set(method_names()) | {"random_init"}
    assert "status: **complete**" in (out / "summary.md").read_text()


def test_bad_reproduce_arguments_are_one_line(tmp_path):
    """Each mistake is one line, found before the report folder is made; only a method name needs the registry.

    The others are answered before torch is imported (about 4 s): argparse
    ran the string default of ``--methods`` through its type, so ``--only
    99`` took 6.5 s to say that no notebook matches.
    """
    for args, message, needs_registry in (
            (["--methods", "cl,magic"], "unknown method 'magic'", True),
            (["--only", "99"], "no notebook matches --only 99", False),
            (["--data", "/nonexistent", "--only", "99"], "argument --data: /nonexistent is not a folder", False),
            (["--trials", "0"], "argument --trials", False),
            (["--seed", "-1"], "argument --seed", False)):
        result = subprocess.run([sys.executable, "-c", CLI_TELLING_TORCH, "reproduce", "--out", str(tmp_path / "r"),
                                 *args], cwd=ROOT, capture_output=True, text=True)
        assert result.returncode == 2 and message in result.stderr, result.stderr
        assert "Traceback" not in result.stderr and result.stderr.count("\n") == 1
        assert result.stdout.strip() == ("torch imported" if needs_registry else "no torch"), args
    assert not (tmp_path / "r").exists()  # a mistake is found before the report folder is made


def test_failing_notebook_stops_the_run_and_says_so(tmp_path):
    out = tmp_path / "report"
    (tmp_path / "not_a_study").mkdir()
    result = subprocess.run([sys.executable, "-m", "driftlib", "reproduce", "--smoke", "--only", "10",
                             "--data", str(tmp_path / "not_a_study"), "--out", str(out)],
                            cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 1
    summary = (out / "summary.md").read_text()
    assert "status: **failed**" in summary and "StudyFormatError" in summary
    assert "expected a train/ folder" in result.stderr
