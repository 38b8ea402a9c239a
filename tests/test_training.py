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

SHORT = TrainingConfig(base_epochs=4, baseline_epochs=10, adapt_epochs=10, static_epochs=3)
# Tasks each method is compared on. On rr_no_adaptive's third task its model
# already fits well, so the L1 (LwF) term's sign flips on rows where the
# network and its copy differ by rounding: there the plain loop itself moves
# by 0.16 deg of RMSE when its training voltages are scaled by 1 + 1e-6, too
# much for a comparison to mean anything, so it is compared on two tasks
# (0.004 deg). Its step is also checked exactly
# (test_compiled_step_gradient_equals_autograd).
# driftlib's experts start from the naive model (untied units: the live-unit
# path), its warm-start ablation from the base model (tied), and its
# dynamic-only ablation trains the dynamic part of untied experts.
TASKS_COMPARED = {"tl": 3, "rr_no_adaptive": 2, "cl": 3, "joint": 3, "finetune": 3, "ewc": 3,
                  "driftlib": 3, "driftlib_no_warm_start": 3, "driftlib_dynamic_only": 3}


@pytest.fixture(scope="module")
def tasks():
    configure_torch()
    return Task.from_study(load_study(ROOT / "data" / "default"))[:3]


def _gaps(a, b) -> dict:
    """Largest differences of two runs: RMSE matrix and predictions in deg, losses relative."""
    la, lb = np.array([row[3] for row in a.losses]), np.array([row[3] for row in b.losses])
    return {"rmse_deg": float(np.abs(a.rmse_matrix - b.rmse_matrix).max()),
            "prediction_deg": max(float(np.abs(p - q).max()) for p, q in zip(a.predictions, b.predictions)),
            "loss_relative": float((np.abs(la - lb) / np.abs(lb)).max())}


#: What two float32 engines that sum in another order may differ by when training is calm.
ROUNDING_GAPS = {"rmse_deg": 1e-3, "prediction_deg": 0.02, "loss_relative": 1e-4}


# TrainingConfig.variant changes only the paper's methods (their adaptive phase).
VARIANT_METHODS = {"tl", "rr_no_adaptive", "cl"}


@pytest.mark.parametrize("method, variant", [(m, v) for m in sorted(TASKS_COMPARED)
                                             for v in (["paper", "authors"] if m in VARIANT_METHODS else ["paper"])])
def test_fast_engine_equals_plain_loop(tasks, method, variant):
    """The fast engine is as close to the plain loop as rounding moves the plain loop itself.

    The bound is the larger of :data:`ROUNDING_GAPS` and three times how far
    the plain loop moves when its training voltages are scaled by 1 + 1e-6
    (a change at float32's resolution). Ten epochs amplify rounding on some
    tasks: with the default study of the second calibration, cl with the
    authors' L1 LwF differs on its third task by 0.0014 deg of RMSE, 0.033
    deg in a sample and 1.5e-4 in a loss, and the plain loop from itself
    under that perturbation by 0.0014 and 0.031 deg.
    """
    compared = tasks[:TASKS_COMPARED[method]]
    perturbed = [replace(t, train_voltage_v=t.train_voltage_v * (1 + 1e-6)) for t in compared]

    def run(engine, recordings):
        config = replace(SHORT, engine=engine, variant=variant)
        return run_method(method, recordings, config, seed=3, base=train_base(recordings[0], config, seed=3))

    plain = run("plain", compared)
    engine_gap, own_gap = _gaps(run("fast", compared), plain), _gaps(run("plain", perturbed), plain)
    # The bound only means something while rounding stays small (else compare fewer tasks).
    assert own_gap["rmse_deg"] <= 0.01 and own_gap["prediction_deg"] <= 0.1, own_gap
    for key, floor in ROUNDING_GAPS.items():
        assert engine_gap[key] <= max(floor, 3 * own_gap[key]), (key, engine_gap, own_gap)


def test_fast_engine_equals_plain_loop_for_the_baseline(tasks):
    runs = [run_method("baseline", tasks, replace(SHORT, engine=e), seed=1) for e in ("plain", "fast")]
    np.testing.assert_allclose(runs[1].rmse_matrix, runs[0].rmse_matrix, rtol=0, atol=1e-3)
    np.testing.assert_allclose([row[3] for row in runs[1].losses], [row[3] for row in runs[0].losses],
                               rtol=1e-4)


def _tie_units(net, generator):
    """Give every hidden unit of the dynamic part the same (random) weights, as the all-ones start does."""
    dyn = net.dynamic
    with torch.no_grad():
        dyn.hidden.weight.copy_(0.2 * torch.randn(1, dyn.hidden.in_features, generator=generator))
        dyn.hidden.bias.fill_(0.05)
        dyn.out.weight.fill_(0.01)


@pytest.mark.parametrize("units", ["ordinary", "half_off", "tied"])
@pytest.mark.parametrize("train", ["static", "all"])
def test_compiled_step_gradient_equals_autograd(train, units):
    """One step of the compiled whole-network engine: loss and gradient as autograd gives them.

    A current batch of 64 samples, a replay batch of 16 (sequences of
    different lengths), an LwF term against another network, several input
    channels: everything a step of any method can hold. ``half_off``: half
    the dynamic part's hidden units are off on every row (the backward
    products skip them). ``tied``: every hidden unit has the same weights, so
    the kernel computes one and writes only unit 0's gradient slots.
    """
    from driftlib.network import DriftNet
    from driftlib.network_kernel import (dynamic_offset, network_forward, network_step, parameter_sizes,
                                         tied_segments, untie)
    from driftlib.training import _flat_parameters, _Sequences

    generator = torch.Generator().manual_seed(0)
    net, previous = DriftNet.create(1, input_channels=2), DriftNet.create(2, input_channels=2)
    tied = units == "tied"
    if tied:
        _tie_units(net, generator)
    elif units == "half_off":
        with torch.no_grad():
            net.dynamic.hidden.bias[::2] = -100.0
    x, x_replay = torch.randn(64, 2, generator=generator), torch.randn(16, 2, generator=generator)
    y, y_replay = 10 * torch.randn(64, 1, generator=generator), 10 * torch.randn(16, 1, generator=generator)
    weights = (1.0, 2.0, 0.95)
    net.freeze("all", frozen=False)
    loss = (weights[0] * torch.mean((net(x) - y) ** 2) + weights[1] * torch.mean((net(x_replay) - y_replay) ** 2)
            + weights[2] * torch.mean(torch.abs(net(x) - previous(x).detach())))
    loss.backward()
    seq = _Sequences([x, x_replay], [y, y_replay], [2 * weights[0] / 64, 2 * weights[1] / 16], 16)
    sizes, dims = parameter_sizes(net), np.array([16, 2, 64, 256])
    seq.previous_out[:] = network_forward(seq.x, seq.lengths, seq.rows, _flat_parameters(previous).numpy(),
                                          sizes, dims, *seq.buffers())[3][:64]
    flat = _flat_parameters(net).numpy()
    grad = np.full_like(flat, np.nan)
    value = network_step(seq.x, seq.lengths, seq.rows, seq.y, seq.grad_scale, 64, seq.previous_out, weights[2],
                         flat, grad, sizes, dims, train == "all", tied, *seq.buffers(), seq.dh, seq.dgates)
    assert value == pytest.approx(loss.item(), rel=1e-5)
    expected = torch.cat([p.grad.reshape(-1) for p in net.parameters()]).numpy()
    n_static = sum(p.numel() for p in net.static.parameters())
    if tied and train == "all":
        # Only unit 0's slots were written; every unit's gradient is unit 0's.
        offset = dynamic_offset(sizes)
        written = np.zeros(len(grad), bool)
        for start, end, _ in tied_segments(offset, 64, 256):
            written[start:end] = True
        assert np.isnan(grad[~written]).all() and not np.isnan(grad[written]).any()
        untie(grad, offset, 64, 256)
        assert (0.1 < (expected[n_static:] != 0).mean()) and np.abs(expected[n_static:]).max() > 1e-3
    trained = slice(None) if train == "all" else slice(0, n_static)
    np.testing.assert_allclose(grad[trained], expected[trained], rtol=1e-4, atol=1e-5 * np.abs(expected).max())
    if train == "static":  # the dynamic part's slots are not touched
        assert np.isnan(grad[n_static:]).all()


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
    # Two tasks, 5e-3 deg: with two channels cl's LwF term meets the sign flips
    # described above (TASKS_COMPARED) early; on three tasks the two engines'
    # RMSE matrices differed by 0.0016 deg after the second and 0.008 after
    # the third (10 epochs each). A channel mixed
    # up or dropped errs by degrees; the exact check of a two-channel step is
    # test_compiled_step_gradient_equals_autograd.
    two = [replace(t, train_voltage_v=np.column_stack([t.train_voltage_v, 0.5 * t.train_voltage_v ** 2]),
                   test_voltage_v=np.column_stack([t.test_voltage_v, 0.5 * t.test_voltage_v ** 2]))
           for t in tasks[:2]]
    runs = {}
    for engine in ("plain", "fast"):
        config = replace(SHORT, engine=engine)
        runs[engine] = run_method(method, two, config, seed=4, base=train_base(two[0], config, seed=4))
    assert two[0].input_channels == 2
    np.testing.assert_allclose(runs["fast"].rmse_matrix, runs["plain"].rmse_matrix, rtol=0, atol=5e-3)
