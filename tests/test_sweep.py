"""Sweeps: one tidy table over studies x settings x seeds, the same on a Dask cluster as locally."""
import subprocess
import sys

import pandas as pd
import pytest

from driftlib.benchmark import GridConfig, GridProgress, run_grid
from driftlib.strategies import Task, TrainingConfig
from driftlib.study import load_study
from driftlib.sweep import SweepConfig, default_trainings, parse_setting, run_sweep
from tests.conftest import ROOT


def _config(small_study, **kwargs):
    trainings = {"smoke": TrainingConfig().smoke(), "shorter": TrainingConfig().smoke().with_epochs(adapt_epochs=3)}
    return SweepConfig(studies=(str(small_study),), seeds=(0, 1), trainings=trainings, methods=("tl", "rezero"),
                       trials=2, **kwargs)


def test_sweep_on_a_local_dask_cluster_gives_the_local_pool_s_table(small_study, monkeypatch):
    import driftlib.benchmark as benchmark

    distributed = pytest.importorskip("distributed")
    local = run_sweep(_config(small_study, workers=2), progress=lambda line: None)
    # Each trial's methods run as two jobs here (tl; rezero and the random reference), merged back: as one job.
    monkeypatch.setattr(benchmark, "default_jobs_per_trial", lambda workers, trials: 1)
    whole = run_sweep(_config(small_study, workers=2), progress=lambda line: None)
    monkeypatch.undo()
    timed = local.metric == "train_seconds"
    pd.testing.assert_frame_equal(local[~timed], whole[~timed])
    assert set(local.training) == {"smoke", "shorter"} and set(local.seed) == {0, 1}
    assert set(local.method) == {"tl", "rezero", "random_init"} and set(local.trial) == {0, 1}
    methods = ("tl", "cl", "finetune", "rezero")
    grid = dict(methods=methods, trials=1, training=TrainingConfig().smoke())
    tasks = Task.from_study(load_study(small_study))
    local_grid = run_grid(tasks, GridConfig(workers=1, **grid), progress=lambda line: None)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                                  processes=True) as cluster:
        lines = []
        remote = run_sweep(_config(small_study, cluster=cluster.scheduler_address), progress=lines.append)
        said = []
        remote_grid = run_grid(tasks, GridConfig(cluster=cluster.scheduler_address, **grid), progress=said.append)
    # A grid on a cluster splits its trial for the cluster's 2 threads (default_jobs_per_trial(2, 1) = 4 jobs).
    assert said[0] == f"grid: 1 trial of 4 methods as 4 jobs on the Dask scheduler at {cluster.scheduler_address}"
    timed = local_grid.results.metric == "train_seconds"
    pd.testing.assert_frame_equal(local_grid.results[~timed], remote_grid.results[~timed])
    # Every number but the seconds each task took is the same wherever the trial ran.
    timing = local.metric == "train_seconds"
    assert (remote.metric == "train_seconds").equals(timing)
    pd.testing.assert_frame_equal(local[~timing], remote[~timing])
    assert sum(line.startswith("grid ") for line in lines) == 2 * 2 * 2 * 2  # every method run of 8 trials


def test_settings_and_progress_lines():
    assert parse_setting("a:adapt_epochs=5,gate_threshold_v=0.001") == ("a", {"adapt_epochs": 5,
                                                                             "gate_threshold_v": 0.001})
    with pytest.raises(ValueError, match="expected key=value"):
        parse_setting("a:speed=3")
    assert default_trainings([], smoke=True)["paper"] == TrainingConfig().smoke()
    now = [0.0]
    lines = []
    tracker = GridProgress(trials=2, methods=2, tasks=3, say=lines.append, clock=lambda: now[0])
    now[0] = 60.0
    tracker.put((0, "cl", 60.0))
    assert lines[-1].startswith("grid 1/4 runs (3/12 tasks) | trials done 0/2, running 0 at 1/2 | cl of trial 0")
    assert "about 3.0 min left" in lines[-1]
    # With the methods' hints: a method not run yet is expected to take its hint's share of the time.
    # "a" took 30 s for a hint of 1 s per task: "b", hinted 3 s per task, should take 90 s per run.
    now[0], lines = 0.0, []
    tracker = GridProgress(trials=2, methods=2, tasks=3, say=lines.append, clock=lambda: now[0],
                           hints={"a": 1.0, "b": 3.0})
    now[0] = 30.0
    tracker.put((0, "a", 30.0))
    assert "about 3.5 min left" in lines[-1]  # 30 + 2 x 90 s more; the runs' average says 1.5
    now[0] = 90.0
    tracker.put((0, "b", 60.0))
    assert "about 1.5 min left" in lines[-1]  # a 30 s and a 60 s run to go, as the finished ones took


def test_sweep_command_writes_one_table(small_study, tmp_path):
    out = tmp_path / "sweep.csv"
    result = subprocess.run([sys.executable, "-m", "driftlib", "sweep", "--data", str(small_study), "--seeds", "0,1",
                             "--methods", "tl", "--smoke", "--set", "a", "--set", "b:adapt_epochs=3", "--out", str(out)],
                            cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    table = pd.read_csv(out)
    assert list(table.columns) == ["study", "training", "seed", "method", "trial", "task", "metric", "value"]
    assert set(table.training) == {"a", "b"} and "grid 4/4 runs" in result.stderr
    bad = subprocess.run([sys.executable, "-m", "driftlib", "sweep", "--data", str(small_study), "--set", "a:x=1",
                          "--out", str(tmp_path / "x.csv")], cwd=ROOT, capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "expected key=value" in bad.stderr


def test_sweep_tables_pool_the_studies_sessions_in_the_paired_tests(small_study, tmp_path):
    from driftlib.twin import SCENARIOS, simulate_study

    other = tmp_path / "small_8"
    simulate_study(SCENARIOS["small"], seed=8, out=other)
    out, tables = tmp_path / "sweep.csv", tmp_path / "tables"
    args = [sys.executable, "-m", "driftlib", "sweep", "--data", str(small_study), str(other), "--methods",
            "tl,rezero", "--smoke", "--trials", "2", "--out", str(out)]
    result = subprocess.run(args + ["--tables", str(tables), "--reference", "tl"], cwd=ROOT, capture_output=True,
                            text=True)
    assert result.returncode == 0, result.stderr
    paired = pd.read_csv(tables / "sweep_paired.csv")
    drifted = {s: len(load_study(p).meta.experiments) - 1 for s, p in ((small_study.name, small_study),
                                                                      ("small_8", other))}
    pooled = paired[paired.study == "all 2 studies"]
    assert list(pooled.method) == ["rezero"] and pooled["reference errs less"].iloc[0].endswith(
        f"/{sum(drifted.values())}")
    per_study = paired[paired.study != "all 2 studies"].set_index("study")["reference errs less"]
    assert {s: int(v.split("/")[1]) for s, v in per_study.items()} == drifted
    assert (tables / "sweep_comparison.md").read_text().count("\n") == 2 + 2 * 2  # header, 2 studies x 2 methods
    assert "the studies pooled" in result.stdout
    missing = subprocess.run(args + ["--overwrite", "--tables", str(tables), "--reference", "cl"], cwd=ROOT,
                             capture_output=True, text=True)
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1 and "--reference cl is not among" in missing.stderr


def test_write_summary_pools_the_studies_once_per_setting(tmp_path):
    from driftlib.sweep import COLUMNS, grids, write_summary

    rows = [(study, training, 0, method, trial, task, "rmse", (1.0 if method == "driftlib" else 2.0) + task + k)
            for k, study in enumerate(("s1", "s2")) for training in ("a", "b") for method in ("driftlib", "cl")
            for trial in (0, 1) for task in range(4)]
    table = pd.DataFrame(rows, columns=COLUMNS)
    assert list(grids(table)) == ["s1 / a", "s1 / b", "s2 / a", "s2 / b"]
    pooled = write_summary(table, tmp_path)
    # The same restarts under two settings are not two sessions: one pool per setting, 2 studies x 3 sessions.
    assert list(pooled.study) == ["all 2 studies / a", "all 2 studies / b"] and list(pooled.sessions) == [6, 6]
    assert list(pd.read_csv(tmp_path / "sweep_paired.csv").study) == [*grids(table), *pooled.study]
    assert write_summary(table[table.method == "cl"], tmp_path / "no_reference") is None
    assert (tmp_path / "no_reference" / "sweep_comparison.md").is_file()


def test_a_grid_on_a_cluster_shares_its_trials_models_through_the_scheduler(small_study):
    """On a Dask cluster the jobs of a trial train its naive and base models once (the others wait and
    load them: the same seconds in every job), the numbers equal one process's, and the grid's entries
    leave the scheduler with it."""
    distributed = pytest.importorskip("distributed")
    tasks = Task.from_study(load_study(small_study))
    grid = dict(methods=("baseline", "tl", "ot_map", "driftlib"), trials=2, training=TrainingConfig().smoke(),
                jobs_per_trial=2)
    local = run_grid(tasks, GridConfig(workers=1, **grid), progress=lambda line: None)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None,
                                  processes=True) as cluster:
        remote = run_grid(tasks, GridConfig(cluster=cluster.scheduler_address, **grid), progress=lambda line: None)
        with distributed.Client(cluster.scheduler_address) as client:
            left = client.get_metadata(["driftlib"], default={})
    timed = local.results.metric == "train_seconds"
    pd.testing.assert_frame_equal(local.results[~timed], remote.results[~timed])
    pd.testing.assert_frame_equal(local.predictions, remote.predictions)
    # baseline and driftlib run in different jobs of a trial; both read the one naive model's seconds.
    naive = remote.timings[(remote.timings.task == 0) & remote.timings.method.isin(["baseline", "driftlib"])]
    assert naive.groupby("trial").seconds.nunique().eq(1).all(), naive
    assert left and all(entries is None for entries in left.values()), left
