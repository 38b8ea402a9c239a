"""The fast engine gives the plain loop's results (to float32 rounding)."""
from dataclasses import replace

import numpy as np
import pytest
import torch

from driftlib.benchmark import configure_torch
from driftlib.strategies import Task, TrainingConfig, run_method, train_base
from driftlib.study import load_study
from driftlib.training import FlatAdam
from tests.conftest import ROOT

SHORT = TrainingConfig(base_epochs=4, adapt_epochs=10, static_epochs=3)


@pytest.fixture(scope="module")
def tasks():
    configure_torch()
    return Task.from_study(load_study(ROOT / "data" / "default"))[:3]


@pytest.mark.parametrize("variant", ["paper", "authors"])
@pytest.mark.parametrize("method", ["tl", "rr_no_adaptive", "cl", "joint"])
def test_fast_engine_equals_plain_loop(tasks, method, variant):
    results = {}
    for engine in ("plain", "fast"):
        config = replace(SHORT, engine=engine, variant=variant)
        base = train_base(tasks[0], config, seed=3)
        results[engine] = run_method(method, tasks, config, seed=3, base=base)
    plain, fast = results["plain"], results["fast"]
    np.testing.assert_allclose(fast.rmse_matrix, plain.rmse_matrix, rtol=0, atol=1e-3)
    for p, f in zip(plain.predictions, fast.predictions):
        np.testing.assert_allclose(f, p, rtol=0, atol=0.02)
    # Same losses epoch by epoch, whichever engine computed them.
    np.testing.assert_allclose([row[3] for row in fast.losses], [row[3] for row in plain.losses],
                               rtol=1e-4)


def test_fast_engine_equals_plain_loop_for_the_baseline(tasks):
    runs = [run_method("baseline", tasks, replace(SHORT, engine=e), seed=1) for e in ("plain", "fast")]
    np.testing.assert_array_equal(runs[0].rmse_matrix, runs[1].rmse_matrix)


def test_flat_adam_matches_torch_adam():
    torch.manual_seed(0)
    a = [torch.randn(5, 3, requires_grad=True), torch.randn(3, requires_grad=True)]
    b = [t.detach().clone() for t in a]
    reference = torch.optim.Adam(a, lr=1e-2, weight_decay=1e-3)
    flat = FlatAdam(b, lr=1e-2, weight_decay=1e-3)
    views = flat.views(flat.param)
    grads = flat.views(flat.grad)
    for step in range(200):
        target = torch.sin(torch.tensor(float(step)))
        loss = (a[0].sum() * a[1].sum() - target) ** 2
        reference.zero_grad()
        loss.backward()
        reference.step()
        with torch.no_grad():
            s0, s1 = views[0].sum(), views[1].sum()
            g = 2 * (s0 * s1 - target)
            grads[0].fill_(float(g * s1))
            grads[1].fill_(float(g * s0))
        flat.step()
    for ref, mine in zip(a, views):
        torch.testing.assert_close(mine, ref.detach(), rtol=1e-5, atol=1e-6)


def test_unknown_engine_is_refused():
    with pytest.raises(ValueError, match="engine must be 'plain' or 'fast'"):
        replace(SHORT, engine="turbo")


@pytest.mark.parametrize("method", ["cl", "ewc"])
def test_fast_engine_equals_plain_loop_on_several_input_channels(tasks, method):
    two = [replace(t, train_voltage_v=np.column_stack([t.train_voltage_v, 0.5 * t.train_voltage_v ** 2]),
                   test_voltage_v=np.column_stack([t.test_voltage_v, 0.5 * t.test_voltage_v ** 2]))
           for t in tasks]
    runs = {}
    for engine in ("plain", "fast"):
        config = replace(SHORT, engine=engine)
        runs[engine] = run_method(method, two, config, seed=4, base=train_base(two[0], config, seed=4))
    assert two[0].input_channels == 2
    np.testing.assert_allclose(runs["fast"].rmse_matrix, runs["plain"].rmse_matrix, rtol=0, atol=1e-3)
