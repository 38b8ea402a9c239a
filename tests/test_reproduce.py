"""Papermill smoke run of the numbered notebooks, on a small twin study."""
import subprocess
import sys

from driftlib.reproduce import notebooks
from tests.conftest import ROOT


def test_notebooks_have_one_parameters_cell():
    import nbformat

    assert [nb.name[:2] for nb in notebooks()] == sorted(nb.name[:2] for nb in notebooks())
    for path in notebooks():
        nb = nbformat.read(path, as_version=4)
        tagged = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
        assert len(tagged) == 1, path.name
        assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), \
            f"{path.name} is committed with outputs"


def test_smoke_reproduce_writes_the_report(small_study, tmp_path):
    out = tmp_path / "report"
    subprocess.run([sys.executable, "-m", "driftlib", "reproduce", "--smoke", "--trials", "2",
                    "--data", str(small_study), "--out", str(out)], check=True, cwd=ROOT)
    summary = (out / "summary.md").read_text()
    assert "status: **complete**" in summary
    for nb in notebooks():
        assert (out / "notebooks" / nb.name).is_file()
    for name in ("fig2_signal_distribution.png", "fig3_hysteresis_area.png"):
        assert (out / "figures" / name).stat().st_size > 1000
    assert "experiment" in (out / "tables" / "hysteresis.csv").read_text()


def test_failing_notebook_stops_the_run_and_says_so(tmp_path):
    out = tmp_path / "report"
    result = subprocess.run([sys.executable, "-m", "driftlib", "reproduce", "--smoke", "--only", "10",
                             "--data", str(tmp_path / "no_such_study"), "--out", str(out)],
                            cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 1
    summary = (out / "summary.md").read_text()
    assert "status: **failed**" in summary and "StudyFormatError" in summary
    assert "study folder is missing" in result.stderr
