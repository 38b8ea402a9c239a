"""Contract tests over every registered method, the registry, and the drift gate inside the stream."""
import dataclasses
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from driftlib import strategies, tables
from driftlib.benchmark import GridConfig, configure_torch, run_grid
from driftlib.methods import (PAPER_METHODS, ContinualMethod, get_method, method_names, register,
                              registered, resolve, unregister)
from driftlib.strategies import SharedModels, Task, TrainingConfig, TrialSeeds, run_method
from driftlib.study import load_study

TINY = TrainingConfig().smoke()


@pytest.fixture(scope="module")
def tasks(small_study):
    configure_torch()
    return Task.from_study(load_study(small_study))


@pytest.mark.parametrize("method", method_names())
def test_same_seed_same_numbers_other_seed_other_numbers(tasks, method):
    a = run_method(method, tasks, TINY, seed=5)
    b = run_method(method, tasks, TINY, seed=5)
    c = run_method(method, tasks, TINY, seed=6)
    np.testing.assert_array_equal(a.rmse_matrix, b.rmse_matrix)
    assert not np.array_equal(a.rmse_matrix, c.rmse_matrix)
    assert a.rmse_matrix.shape == (len(tasks), len(tasks)) and np.isfinite(a.rmse_matrix).all()
    assert len(a.train_seconds) == len(a.labelled) == len(tasks)


@pytest.mark.parametrize("method", registered(), ids=lambda m: m.name)
def test_every_method_is_documented_and_keeps_its_label_budget(tasks, method):
    assert type(method).__doc__.strip() and method.source and method.label and method.color
    budget = method.labelled_samples_per_session(TINY)
    res = method.run(tasks, TINY, SharedModels(tasks, TINY, TrialSeeds(0)), lambda m: None)
    assert all(0 <= n <= budget for n in res.labelled[1:]), (res.labelled, budget)
    if dataclasses.is_dataclass(method):
        assert type(method).__dataclass_params__.frozen


def test_label_free_methods_use_no_labels_of_a_new_session(tasks):
    for name in ("baseline", "rezero", "ot_map"):
        assert get_method(name).labelled_samples_per_session(TINY) == 0
    poisoned = [tasks[0]] + [replace(t, train_angle_deg=np.full_like(t.train_angle_deg, np.nan),
                                     test_angle_deg=t.test_angle_deg) for t in tasks[1:]]
    for name in ("rezero", "ot_map"):
        clean = run_method(name, tasks, TINY, seed=1)
        blind = run_method(name, poisoned, TINY, seed=1)
        np.testing.assert_array_equal(clean.rmse_matrix, blind.rmse_matrix)


def test_a_correction_that_says_it_does_not_read_the_model_does_not(tasks):
    """``reads_model = False`` lets a grid's trials share each corrected recording: it must not depend on the model."""
    from driftlib.methods import InputCorrection
    from driftlib.network import DriftNet

    free = [m for m in map(get_method, method_names()) if isinstance(m, InputCorrection) and not m.reads_model]
    assert "ot_map" in {m.name for m in free}
    one, other = DriftNet.create(0), DriftNet.create(1)
    for method in free:
        correction = method.for_config(TINY)
        voltage = tasks[1].test_voltage_v[:300]
        reference = correction.reference(one, tasks[0])
        np.testing.assert_array_equal(reference, correction.reference(other, tasks[0]))
        np.testing.assert_array_equal(correction.correct(one, voltage, reference),
                                      correction.correct(other, voltage, reference))


def test_trial_seeds_give_every_model_its_own_initialisation():
    seeds = [TrialSeeds(0, t).torch(p) for t in range(5) for p in ("base", "naive", "random_init")]
    assert len(set(seeds)) == len(seeds)
    assert TrialSeeds(3, 1).torch("base") == TrialSeeds(3, 1).torch("base")


def test_configs_are_frozen_documented_and_validated():
    for cls in (TrainingConfig, GridConfig):
        assert cls.__dataclass_params__.frozen and cls.__doc__
        for f in dataclasses.fields(cls):
            assert f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
    for name in ("run_method", "train_base", "train_naive", "evaluate", "random_init_rmse"):
        assert getattr(strategies, name).__doc__
    bad = {"variant": "mine", "engine": "turbo", "gate_threshold_v": -1.0, "gate_window_samples": 0,
           "batch_size": 0, "adapt_epochs": 2.5, "lr": float("nan"), "static_epochs": 10_000}
    for name, value in bad.items():
        with pytest.raises(ValueError, match=f"TrainingConfig.{name}"):
            TrainingConfig(**{name: value})
    with pytest.raises(ValueError, match="unknown method 'magic'"):
        GridConfig(methods=("tl", "magic"))


def test_a_grid_uses_every_core_unless_told_and_splits_its_trials_to_keep_them_busy(monkeypatch):
    import driftlib.benchmark as benchmark

    monkeypatch.setattr(benchmark, "available_cores", lambda: 16)
    grid = GridConfig(trials=5)
    assert (grid.workers, grid.jobs_per_trial) == (16, 7)  # 35 jobs: about two per process
    assert (GridConfig(trials=5, workers=2).jobs_per_trial, GridConfig(trials=5, workers=6).jobs_per_trial) == (2, 3)
    assert GridConfig(trials=5, workers=16, jobs_per_trial=1).jobs_per_trial == 1  # a given split is kept
    assert GridConfig(trials=5, cluster="tcp://127.0.0.1:1").jobs_per_trial is None  # asked of it when run
    for bad in ({"workers": 0}, {"trials": 0}, {"jobs_per_trial": 0}, {"workers": 2.5}, {"trials": "5"}):
        with pytest.raises(ValueError, match=f"GridConfig.{next(iter(bad))} must be an integer >= 1"):
            GridConfig(**bad)
    monkeypatch.undo()
    assert GridConfig().workers == benchmark.available_cores() >= 1


def test_sample_counts_keep_their_durations_at_another_sample_rate(tmp_path):
    from driftlib.live import LiveConfig
    from driftlib.twin import SCENARIOS, simulate_study, with_sample_rate

    paper = TrainingConfig()
    assert paper.at_sample_rate(30.0) == paper and LiveConfig().at_sample_rate(30) == LiveConfig()
    fast = paper.at_sample_rate(90.0)
    assert (fast.batch_size, fast.max_samples, fast.buffer_samples, fast.gate_window_samples) == (384, 4800, 600, 600)
    assert (fast.adapt_epochs, fast.lr, fast.loss) == (paper.adapt_epochs, paper.lr, paper.loss)
    live = LiveConfig().at_sample_rate(90.0)
    assert (live.gate_window_samples, live.route_window_samples, live.route_min_samples) == (600, 1800, 900)
    for bad in (0, -30.0, float("nan"), True):
        with pytest.raises(ValueError, match="sample_rate_hz"):
            paper.at_sample_rate(bad)
    # A study recorded at 90 Hz: 53 s are 4800 samples, and its tasks keep all of them (not the first 18 s).
    simulate_study(with_sample_rate(replace(SCENARIOS["small"], n_samples=800), 90.0), seed=3, out=tmp_path)
    study = load_study(tmp_path)
    config = strategies.run_config(study)
    assert (config.batch_size, config.max_samples) == (384, 4800)
    assert len(Task.from_study(study, config.max_samples)[0].train_angle_deg) == 2400
    assert len(Task.from_study(study)[0].train_angle_deg) == 2400  # the default is that count, not 1600 rows
    # The config keeps its rate: rescaled again it goes back, and a method's own counts (linear
    # recalibration's one cycle of labels) scale with it.
    assert config.sample_rate_hz == 90.0 and config.at_sample_rate(30.0) == paper
    assert (paper.samples(200), config.samples(200)) == (200, 600)
    tasks = Task.from_study(study, config.max_samples)
    labelled = strategies.run_method("linear_recal", tasks, config.smoke(), seed=0).labelled[1:]
    assert labelled == [600] * (len(tasks) - 1) == [get_method("linear_recal").labelled_samples_per_session(config)] * 2
    with pytest.raises(ValueError, match="TrainingConfig.sample_rate_hz must be a positive number"):
        replace(paper, sample_rate_hz=0)


def test_ot_maps_delay_window_keeps_its_duration_at_another_sample_rate(tmp_path, monkeypatch):
    from driftlib.methods import ot_map
    from driftlib.twin import SCENARIOS, simulate_study, with_sample_rate

    method = get_method("ot_map")
    assert method.for_config(TrainingConfig()) == method
    # One 6.7 s cycle per recording keeps the exact transport plans small.
    simulate_study(with_sample_rate(replace(SCENARIOS["small"], n_samples=200), 90.0), seed=3, out=tmp_path)
    study = load_study(tmp_path)
    config = strategies.run_config(study, smoke=True)
    windows = []
    original = ot_map.delay_windows
    monkeypatch.setattr(ot_map, "delay_windows", lambda v, n: windows.append(n) or original(v, n))
    run_method("ot_map", Task.from_study(study, config.max_samples), config, seed=0)
    assert set(windows) == {15}  # 5 samples at 30 Hz: 0.17 s


def test_baseline_is_never_trained_after_task_0(tasks):
    res = run_method("baseline", tasks, TINY, seed=1)
    assert (res.rmse_matrix == res.rmse_matrix[0]).all()


def test_tl_keeps_the_static_part_frozen(tasks):
    base = strategies.train_base(tasks[0], TINY, seed=2)
    before = [p.detach().clone() for p in base.static.parameters()]
    run_method("tl", tasks, TINY, seed=2, base=base)  # works on a copy
    after = [p.detach() for p in base.static.parameters()]
    assert all((x == y).all() for x, y in zip(before, after))


def test_finetune_and_ewc_start_from_the_base_and_differ_by_the_penalty(tasks):
    from driftlib.methods.ewc import EWC

    shared = SharedModels(tasks, TINY, TrialSeeds(4))
    plain = get_method("finetune").run(tasks, TINY, shared, lambda m: None)
    unpenalised = EWC(penalty_weight=0.0).run(tasks, TINY, shared, lambda m: None)
    penalised = EWC(penalty_weight=1e6).run(tasks, TINY, shared, lambda m: None)
    np.testing.assert_allclose(unpenalised.rmse_matrix, plain.rmse_matrix, rtol=1e-6)
    # A huge penalty holds the network at the base model: its rows barely move.
    assert np.abs(penalised.rmse_matrix[-1] - penalised.rmse_matrix[0]).max() < \
        np.abs(plain.rmse_matrix[-1] - plain.rmse_matrix[0]).max()


def test_gate_skips_a_task_it_already_knows(tasks):
    repeated = [tasks[0], tasks[1], tasks[1]]
    res = run_method("cl", repeated, TINY, seed=3)
    (t1, trained1, _), (t2, trained2, d2) = res.gate
    assert trained1 and not trained2 and min(d2) == 0.0 and res.labelled[2] == 0
    np.testing.assert_array_equal(res.rmse_matrix[2], res.rmse_matrix[1])


def test_huge_threshold_skips_every_task(tasks):
    res = run_method("cl", tasks, replace(TINY, gate_threshold_v=1e9), seed=3)
    assert not any(trained for _, trained, _ in res.gate)
    assert (res.rmse_matrix == res.rmse_matrix[0]).all()


def test_unknown_method_is_refused(tasks):
    with pytest.raises(ValueError, match="unknown method"):
        run_method("magic", tasks, TINY, seed=0)
    assert resolve("all") == method_names() and method_names()[:4] == PAPER_METHODS


class ShiftTheBase(ContinualMethod):
    """A toy method for the registry test: the base model, its output moved by the new task's mean error."""

    name, label, color, source = "toy_shift", "Toy shift", "black", "tests/test_strategies.py"

    def adapt(self, net, ctx):
        import torch

        from driftlib.network import predict
        error = float(np.mean(ctx.task.train_angle_deg - predict(net, ctx.task.train_voltage_v)))
        with torch.no_grad():
            net.dynamic.out.bias += error


def test_a_registered_method_appears_in_the_grid_and_the_tables(tasks):
    register(ShiftTheBase())
    try:
        grid = run_grid(tasks, GridConfig(methods=("baseline", "toy_shift"), trials=2, workers=2,
                                          training=TINY))
        assert set(grid.results.method) == {"baseline", "toy_shift", "random_init"}
        ablation = tables.ablation_table(grid.results)
        assert ablation.method.tolist() == ["baseline", "toy_shift"]
        assert ablation.label.tolist() == ["Baseline", "Toy shift"]
        labelled = grid.results[(grid.results.method == "toy_shift")
                                & (grid.results.metric == "labelled_samples")]
        assert labelled[labelled.task > 0].value.eq(len(tasks[1].train_angle_deg)).all()
        assert "toy_shift" in resolve("all")
    finally:
        unregister("toy_shift")
    assert "toy_shift" not in method_names()


def test_grid_results_do_not_depend_on_how_trials_are_split_into_jobs(tasks):
    methods = ("baseline", "tl", "cl", "rezero", "driftlib", "driftlib_no_routing")
    grids = [run_grid(tasks, GridConfig(methods=methods, trials=1, workers=1, training=TINY, jobs_per_trial=k),
                      progress=lambda m: None) for k in (1, 3)]
    timed = [g.results.metric == "train_seconds" for g in grids]
    pd.testing.assert_frame_equal(grids[0].results[~timed[0]], grids[1].results[~timed[1]])
    pd.testing.assert_frame_equal(grids[0].predictions, grids[1].predictions)
    pd.testing.assert_frame_equal(grids[0].losses, grids[1].losses)
    pd.testing.assert_frame_equal(grids[0].gate, grids[1].gate)
    assert (grids[1].results.method == "random_init").sum() == len(tasks)


def test_a_grids_longest_jobs_start_first_and_its_trials_come_back_in_order(tasks, monkeypatch):
    """Jobs start by their methods' seconds_per_task_hint, longest first; the results are merged per trial."""
    from driftlib import benchmark

    submitted = []
    real = benchmark.execute_trials
    monkeypatch.setattr(benchmark, "execute_trials", lambda jobs, *a: submitted.extend(
        (job["trial"], tuple(m.name for m in job["methods"])) for job in jobs) or real(jobs, *a))
    methods = ("tl", "rezero", "driftlib")
    grid = run_grid(tasks, GridConfig(methods=methods, trials=2, workers=1, training=TINY, jobs_per_trial=2),
                    progress=lambda m: None)
    assert submitted == [(0, ("driftlib",)), (1, ("driftlib",)), (0, ("tl", "rezero")), (1, ("tl", "rezero"))]
    one = run_grid(tasks, GridConfig(methods=methods, trials=2, workers=1, training=TINY, jobs_per_trial=1),
                   progress=lambda m: None)
    timed = [g.results.metric == "train_seconds" for g in (grid, one)]
    pd.testing.assert_frame_equal(grid.results[~timed[0]], one.results[~timed[1]])
    pd.testing.assert_frame_equal(grid.predictions, one.predictions)


def test_a_trials_jobs_train_its_models_once_and_a_grids_trials_share_the_ot_transport(tasks, monkeypatch):
    """With the grid's store: base and naive trained once per trial however it is split, ot_map's
    transport of a recording once per grid; the same numbers as each job training its own."""
    from driftlib import benchmark
    from driftlib.methods import ot_map

    trained, transported = [], []
    for name in ("train_base", "train_naive"):
        real = getattr(strategies, name)
        monkeypatch.setattr(strategies, name, lambda *a, _real=real, _name=name, **k:
                            trained.append(_name) or _real(*a, **k))
    real_correct = ot_map.OTMap.correct
    monkeypatch.setattr(ot_map.OTMap, "correct", lambda self, *a: transported.append(1) or real_correct(self, *a))
    # driftlib alone in one job (naive), baseline, tl (base) and ot_map (naive) in the other
    grid = GridConfig(methods=("baseline", "tl", "ot_map", "driftlib"), trials=2, workers=1, training=TINY,
                      jobs_per_trial=2)
    stored = run_grid(tasks, grid, progress=lambda m: None)
    assert sorted(trained) == ["train_base"] * 2 + ["train_naive"] * 2 and len(transported) == len(tasks)
    trained.clear(), transported.clear()
    monkeypatch.setattr(benchmark, "execute_trials", lambda jobs, *a: [  # every job on its own: no store
        benchmark.run_trial(**job, progress=lambda m: None) for job in jobs])
    alone = run_grid(tasks, grid, progress=lambda m: None)
    assert sorted(trained) == ["train_base"] * 2 + ["train_naive"] * 4 and len(transported) == 2 * len(tasks)
    timed = [g.results.metric == "train_seconds" for g in (stored, alone)]
    pd.testing.assert_frame_equal(stored.results[~timed[0]], alone.results[~timed[1]])
    pd.testing.assert_frame_equal(stored.predictions, alone.predictions)
    pd.testing.assert_frame_equal(stored.losses, alone.losses)
    # A stored model's seconds are its training's, in every job that loads it (driftlib's job and the other).
    for grid_result, same in ((stored, True), (alone, False)):
        naive = grid_result.timings[(grid_result.timings.task == 0)
                                    & grid_result.timings.method.isin(["baseline", "driftlib"])]
        assert naive.groupby("trial").seconds.nunique().eq(1).all() == same


def test_methods_that_share_some_experts_run_in_one_job_on_two_cores_and_apart_on_more():
    from driftlib.benchmark import split_methods

    methods = [get_method(n) for n in ("tl", "driftlib", "driftlib_no_routing", "driftlib_no_experts")]
    names = lambda parts: [tuple(m.name for m in job) for job in split_methods(methods, parts)]
    assert names(2) == [("driftlib", "driftlib_no_routing", "driftlib_no_experts"), ("tl",)]
    assert names(4) == [("driftlib", "driftlib_no_routing"), ("driftlib_no_experts",), ("tl",)]


def test_grid_results_do_not_depend_on_workers(tasks):
    one = run_grid(tasks, GridConfig(trials=2, workers=1, training=TINY), progress=lambda m: None)
    two = run_grid(tasks, GridConfig(trials=2, workers=2, training=TINY))
    assert list(one.results.columns) == ["method", "trial", "task", "metric", "value"]
    timed = one.results.metric == "train_seconds"  # wall-clock time: the one column that may differ
    pd.testing.assert_frame_equal(one.results[~timed], two.results[~timed])
    metrics = set(one.results.metric)
    assert {"rmse", "r2", "bwt", "fwt", "forgetting", "rmse_after_task_0", "labelled_samples",
            "train_seconds"} <= metrics


def test_a_new_file_in_the_methods_folder_is_a_registered_method(tmp_path):
    """Adding a method is one file: a copy of the package with one more module lists it, after the built-ins."""
    import json
    import shutil
    import subprocess
    import sys

    from tests.conftest import ROOT

    shutil.copytree(ROOT / "driftlib", tmp_path / "driftlib", ignore=shutil.ignore_patterns("__pycache__"))
    (tmp_path / "driftlib" / "methods" / "zz_toy_offset.py").write_text(
        'from .base import ContinualMethod\n'
        'from .registry import register\n\n\n'
        'class ToyOffset(ContinualMethod):\n'
        '    """A toy method for the test: the base model, adapted by nothing."""\n\n'
        '    name, label, color, source = "toy_offset", "Toy offset", "black", "tests/test_strategies.py"\n\n'
        '    def adapt(self, net, ctx):\n'
        '        pass\n\n\n'
        'register(ToyOffset())\n')
    script = ("import json; from driftlib.methods import method_names, resolve; "
              "print(json.dumps([method_names(), resolve('all')]))")
    out = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, check=True)
    names, everything = json.loads(out.stdout)
    assert names == [*method_names(), "toy_offset"] and everything == names
