"""Contract tests over every strategy, and the drift gate inside the stream."""
import dataclasses
from dataclasses import replace

import numpy as np
import pytest

from driftlib import strategies
from driftlib.benchmark import GridConfig, configure_torch, run_grid
from driftlib.strategies import METHODS, Task, TrainingConfig, run_method
from driftlib.study import load_study

TINY = TrainingConfig().smoke()


@pytest.fixture(scope="module")
def tasks(small_study):
    configure_torch()
    return Task.from_study(load_study(small_study))


@pytest.mark.parametrize("method", METHODS)
def test_same_seed_same_numbers_other_seed_other_numbers(tasks, method):
    a = run_method(method, tasks, TINY, seed=5)
    b = run_method(method, tasks, TINY, seed=5)
    c = run_method(method, tasks, TINY, seed=6)
    np.testing.assert_array_equal(a.rmse_matrix, b.rmse_matrix)
    assert not np.array_equal(a.rmse_matrix, c.rmse_matrix)
    assert a.rmse_matrix.shape == (len(tasks), len(tasks)) and np.isfinite(a.rmse_matrix).all()


def test_configs_are_frozen_and_documented():
    for cls in (TrainingConfig, GridConfig):
        assert cls.__dataclass_params__.frozen and cls.__doc__
        for f in dataclasses.fields(cls):
            assert f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
    for name in ("run_method", "train_base", "evaluate", "random_init_rmse"):
        assert getattr(strategies, name).__doc__


def test_baseline_is_never_trained_after_task_0(tasks):
    res = run_method("baseline", tasks, TINY, seed=1)
    assert (res.rmse_matrix == res.rmse_matrix[0]).all()


def test_tl_keeps_the_static_part_frozen(tasks):
    base = strategies.train_base(tasks[0], TINY, seed=2)
    before = [p.detach().clone() for p in base.static.parameters()]
    run_method("tl", tasks, TINY, seed=2, base=base)  # works on a copy
    after = [p.detach() for p in base.static.parameters()]
    assert all((x == y).all() for x, y in zip(before, after))


def test_gate_skips_a_task_it_already_knows(tasks):
    repeated = [tasks[0], tasks[1], tasks[1]]
    res = run_method("cl", repeated, TINY, seed=3)
    (t1, trained1, _), (t2, trained2, d2) = res.gate
    assert trained1 and not trained2 and min(d2) == 0.0
    np.testing.assert_array_equal(res.rmse_matrix[2], res.rmse_matrix[1])


def test_huge_threshold_skips_every_task(tasks):
    res = run_method("cl", tasks, replace(TINY, gate_threshold=1e9), seed=3)
    assert not any(trained for _, trained, _ in res.gate)
    assert (res.rmse_matrix == res.rmse_matrix[0]).all()


def test_unknown_method_and_variant_are_refused(tasks):
    with pytest.raises(ValueError, match="unknown method"):
        run_method("ewc", tasks, TINY, seed=0)
    with pytest.raises(ValueError, match="variant must be"):
        run_method("cl", tasks, replace(TINY, variant="mine"), seed=0)


def test_grid_results_do_not_depend_on_workers(tasks):
    one = run_grid(tasks, GridConfig(trials=2, workers=1, training=TINY), progress=lambda m: None)
    two = run_grid(tasks, GridConfig(trials=2, workers=2, training=TINY))
    assert list(one.results.columns) == ["method", "trial", "task", "metric", "value"]
    np.testing.assert_array_equal(one.results.value.to_numpy(), two.results.value.to_numpy())
    metrics = set(one.results.metric)
    assert {"rmse", "r2", "bwt", "fwt", "forgetting", "rmse_after_task_0"} <= metrics
