"""The comparison across datasets: its table, its figure, and the reuse of a saved grid."""
import numpy as np
import pandas as pd

from driftlib import comparison
from driftlib.benchmark import GridConfig, run_or_load
from driftlib.strategies import Task, TrainingConfig
from driftlib.study import load_study


def _results(study_offset):
    rows = []
    for method, level in (("baseline", 6.0), ("cl", 3.0)):
        for trial in range(2):
            for task in range(3):
                rmse = level + study_offset + trial + (0 if task == 0 else 1)
                rows += [(method, trial, task, "rmse", rmse), (method, trial, task, "forgetting", 0.5),
                         (method, trial, task, "labelled_samples", 0.0 if method == "baseline" else 400.0),
                         (method, trial, task, "train_seconds", 1.0)]
                if task:
                    rows.append((method, trial, task, "bwt", -1.0 * task))
    return pd.DataFrame(rows, columns=["method", "trial", "task", "metric", "value"])


def test_table_per_study_and_method(tmp_path):
    table = comparison.comparison_table({"twin": _results(0), "real": _results(10)})
    pick = table.set_index(["study", "method", "metric"])["mean"]
    assert pick["twin", "cl", "drifted_rmse"] == 4.5 and pick["twin", "cl", "base_rmse"] == 3.5
    assert pick["real", "baseline", "drifted_rmse"] == 17.5
    assert pick["twin", "cl", "bwt"] == -2.0 and pick["twin", "cl", "labelled_per_session"] == 400
    assert table.study.unique().tolist() == ["twin", "real"]
    assert table.method.unique().tolist() == ["baseline", "cl"]  # registry order
    wide = comparison.format_comparison(table)
    assert wide.loc[1, "drifted_rmse"] == "4.50 ± 0.71" and wide.loc[1, "label"] == "CL (RR + adaptive)"
    comparison.plot_comparison(table, tmp_path / "c.png")
    assert (tmp_path / "c.png").stat().st_size > 1000


def test_a_saved_grid_is_reused_only_with_the_same_settings(small_study, tmp_path):
    tasks = Task.from_study(load_study(small_study))
    grid = GridConfig(methods=("baseline", "rezero"), trials=1, workers=1, training=TrainingConfig().smoke())
    said = []
    first = run_or_load(tasks, grid, tmp_path, progress=said.append)
    again = run_or_load(tasks, grid, tmp_path, progress=said.append)
    assert any(m.startswith("reusing") for m in said)
    pd.testing.assert_frame_equal(first.results, again.results)
    said.clear()
    other = GridConfig(methods=("baseline", "rezero"), trials=1, workers=1, seed=1,
                       training=TrainingConfig().smoke())
    changed = run_or_load(tasks, other, tmp_path, progress=said.append)
    assert not any(m.startswith("reusing") for m in said)
    assert not np.array_equal(changed.results.value, first.results.value)
    # A method's own setting is part of the manifest too.
    from driftlib.methods import register
    from driftlib.methods.rezero import ReZero
    register(ReZero(rest_quantile=0.3), replace=True)
    try:
        said.clear()
        run_or_load(tasks, other, tmp_path, progress=said.append)
        assert not any(m.startswith("reusing") for m in said)
    finally:
        register(ReZero(), replace=True)


def test_a_saved_grid_is_stale_when_the_recordings_or_the_code_change(small_study, tmp_path, monkeypatch):
    import driftlib.benchmark as benchmark

    tasks = Task.from_study(load_study(small_study))
    grid = GridConfig(methods=("baseline",), trials=1, workers=1, training=TrainingConfig().smoke())
    run_or_load(tasks, grid, tmp_path, progress=lambda m: None)
    # The same experiment names over other recordings (a study regenerated in place): run again.
    moved = [Task(t.experiment, t.train_voltage_v + 0.01, t.train_angle_deg, t.test_voltage_v + 0.01,
                  t.test_angle_deg) for t in tasks]
    said = []
    run_or_load(moved, grid, tmp_path, progress=said.append)
    assert any(m.startswith("not reusing") and "data_sha256" in m for m in said), said
    assert benchmark.tasks_sha256(moved) != benchmark.tasks_sha256(tasks)
    # An edit to driftlib's code, which its version string does not show: run again.
    monkeypatch.setattr(benchmark, "code_sha256", lambda: "edited")
    said.clear()
    run_or_load(moved, grid, tmp_path, progress=said.append)
    assert any(m.startswith("not reusing") and "code_sha256" in m for m in said), said
    monkeypatch.undo()
    assert benchmark.code_sha256() == benchmark.code_sha256() and len(benchmark.code_sha256()) == 64


def test_missing_public_recordings_are_left_out_with_a_reason(tmp_path, small_study):
    said = []
    studies = comparison.prepare_studies(small_study, tmp_path / "none", tmp_path / "out",
                                         progress=said.append)
    assert list(studies) == ["default"]
    assert len(said) == 2 and all("left out" in m for m in said)


def test_a_fresh_twin_seed_is_simulated_and_can_run_fewer_methods(tmp_path, small_study):
    import pytest

    studies = comparison.prepare_studies(small_study, tmp_path / "none", tmp_path / "out",
                                         names=("twin_seed_11",), progress=lambda m: None)
    study = load_study(studies["twin_seed_11"])
    assert study.meta.twin["seed"] == 11 and len(study.meta.experiments) == 9 and study.meta.base
    with pytest.raises(ValueError, match="twin_seed_<N>"):
        comparison.prepare_studies(small_study, tmp_path, tmp_path / "out", names=("twin_seed_x",))
    grid = lambda s: GridConfig(methods=("baseline", "rezero"), trials=1, workers=1,
                                training=TrainingConfig().smoke())
    out = comparison.run_comparison({"small": small_study}, grid, tmp_path / "tables",
                                    progress=lambda m: None, methods={"small": ("rezero",)})
    assert set(out["small"].method) == {"random_init", "rezero"}
