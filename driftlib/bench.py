"""Speed benchmark: ``python -m driftlib bench --json [--compare-plain] [--methods ...]``.

Times, on a study (the default one by default) at the paper's epoch counts
and one thread per process:

- ``kernel_load_s``: loading (or, after a fresh clone, compiling) the fast
  engine's numba kernels, paid once per process and kept out of the rest;
- ``base_training_s``: the base training (550 epochs on task 0);
- ``methods``: for every method (all registered ones by default), one trial
  over the tasks from the same base model; ``adaptive_task_mean_s`` and
  ``adaptive_task_max_s`` over the tasks it trained on (an input
  correction: over the recordings it corrected). With ``--compare-plain``,
  for every method that trains a network on a new session's labels, its
  first adaptive task again with the plain PyTorch loop
  (``engine="plain"``, the reference the fast engine must equal) in the
  same run, and the ratio ``plain_over_fast``;
- ``full_grid_s``: the grid of those methods, ``trials`` trials on
  ``workers`` processes - the work of the benchmark notebook;
- ``whole_network_step_ms``: where a whole-network training step's time
  goes (:func:`step_breakdown_ms`);
- ``live_inference_khz``: live inference, one sample at a time with the
  LSTM's state carried on, as ``python -m driftlib live`` runs it;
- ``peak_rss_mb``: the largest resident memory of this process and of any
  process it started (the grid's workers);
- ``blas_kernels``, ``onednn_max_cpu_isa``, ``numpy_simd``, ``cpu``: the
  kernels OpenBLAS used, oneDNN's cap, numpy's code path and the CPU
  (:mod:`driftlib.kernels`): timings, and the last bits of the numbers,
  belong to them.
"""
from __future__ import annotations

import copy
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

from .benchmark import GridConfig, available_cores, configure_torch, run_grid
from .hysteresis import ensure_base
from .kernels import blas_kernels, cpu_name, numpy_simd
from .live import inference_benchmark
from .methods import get_method, resolve
from .methods.base import InputCorrection
from .network import DriftNet
from .reproduce import peak_rss_mb
from .strategies import SharedModels, Task, TrainingConfig, TrialSeeds, train_base
from .training import load_kernels
from .study import load_study

__all__ = ["bench", "step_breakdown_ms"]


def _say(message):
    print(message, file=sys.stderr, flush=True)


def _adaptive_seconds(result) -> list[float]:
    """Seconds of the tasks after the base that the method worked on.

    A gated method: the tasks its gate let through. Any other: the tasks it
    trained on, or (an input correction) the recordings it corrected; the
    baseline never works again after the base.
    """
    if result.gate:
        return [sec for (_, trained, _), sec in zip(result.gate, result.train_seconds[1:]) if trained]
    return [sec for sec, labelled in zip(result.train_seconds[1:], result.labelled[1:]) if labelled or sec > 0]


def step_breakdown_ms(net, steps: int = 300) -> dict:
    """Where one whole-network training step's time goes (ms, one thread, a 128-sample batch).

    The parts of the plain autograd step of ``rr_no_adaptive``/``finetune``:
    the LSTM's forward and backward alone, the MLP's (LSTM features to
    angle) alone, Adam's update, and whole steps without and with a replay
    batch; then the fast engine's compiled step (loss, gradient and flat
    Adam update of the whole network), without and with a replay batch, on
    ``net`` (for the paper's base model: tied hidden units, so one is
    computed) and on a freshly initialised network (``*_untied``: 256).
    """
    import torch

    net = copy.deepcopy(net)
    net.freeze("all", frozen=False)
    generator = torch.Generator().manual_seed(0)
    x, y = torch.randn(128, 1, generator=generator), torch.randn(128, 1, generator=generator)
    features = torch.randn(128, 16, generator=generator, requires_grad=True)
    optimizer = torch.optim.Adam(net.parameters(), 1e-3)

    def timed(fn):
        for _ in range(20):
            fn()
        start = time.perf_counter()
        for _ in range(steps):
            fn()
        return round((time.perf_counter() - start) / steps * 1e3, 3)

    def lstm():
        net.static.lstm(x)[0].sum().backward()

    def mlp():
        net.dynamic(torch.relu(net.static.linear(features))).sum().backward()

    def step(replay):
        loss = ((net(x) - y) ** 2).mean()
        if replay:
            loss = loss + 2 * ((net(x) - y) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    out = {"lstm_forward_backward": timed(lstm), "mlp_forward_backward": timed(mlp)}
    step(False)
    out["adam_step"] = timed(optimizer.step)
    out["step"], out["step_with_replay"] = timed(lambda: step(False)), timed(lambda: step(True))
    # The fast engine's compiled step and its Adam update: on ``net`` (the paper's base
    # model: tied hidden units, one computed) and on an ordinary network (256 units).
    untied = DriftNet.create(1, net.input_channels)
    for name, model in (("compiled_step", net), ("compiled_step_untied", untied)):
        for replay in (False, True):
            out[name + ("_with_replay" if replay else "")] = timed(_compiled_step(model, x, y, replay))
    return out


def _compiled_step(net, x, y, replay: bool):
    """One whole-network step of the fast engine as a callable (loss, gradient, Adam update)."""
    import numpy as np

    from .network_kernel import dynamic_offset, network_step, parameter_sizes
    from .training import FlatAdam, _flat_parameters, _network_dims, _Sequences

    xs, ys = ([x, x], [y, y]) if replay else ([x], [y])
    seq = _Sequences(xs, ys, [2.0 / len(x)] * len(xs), net.static.lstm.hidden_size)
    flat = _flat_parameters(net)
    adam = FlatAdam.over(flat, flat.clone())
    dims = _network_dims(net)
    sizes, flat_np, grad_np = parameter_sizes(net), flat.numpy(), adam.grad.numpy()
    tied = adam.tie(dynamic_offset(sizes), int(dims[2]), int(dims[3]))

    def step():
        network_step(seq.x, seq.lengths, seq.rows, seq.y, seq.grad_scale, seq.n_current, seq.previous_out,
                     0.0, flat_np, grad_np, sizes, dims, True, tied, *seq.buffers(), seq.dh, seq.dgates)
        adam.step()

    return step


def bench(data_dir: Path, trials: int = 5, workers: int | None = None, grid: bool = True,
          compare_plain: bool = False, seed: int = 0, methods=("all",), smoke: bool = False) -> dict:
    """Run the timings; return them as a dict (seconds, unless a key says otherwise).

    ``smoke``: tiny epoch counts (for tests; the figures then mean nothing).
    ``workers``: the grid's processes (None: every core, as :class:`GridConfig`).
    """
    configure_torch()
    workers = available_cores() if workers is None else workers
    study = load_study(data_dir)
    ensure_base(study)
    config = (TrainingConfig().smoke() if smoke else TrainingConfig()).at_sample_rate(study.meta.sample_rate_hz)
    tasks = Task.from_study(study, config.max_samples)
    names = resolve(methods)
    kernels_s = load_kernels(tasks[0].input_channels)
    _say(f"fast engine's kernels loaded in {kernels_s:.1f} s")
    start = time.perf_counter()
    base = train_base(tasks[0], config, TrialSeeds(seed, 0).torch("base"))
    out = {"base_training_s": round(time.perf_counter() - start, 2), "methods": {},
           "kernel_load_s": round(kernels_s, 2)}
    _say(f"base training: {out['base_training_s']} s")
    live = inference_benchmark(base)  # per-sample, state carried on: what `live` does per frame
    out["live_inference_khz"], out["live_inference_p99_us"] = live["rate_khz"], live["p99_us"]
    _say(f"live inference: {live['rate_khz']} kHz per sample (p99 {live['p99_us']} us)")
    out["whole_network_step_ms"] = step_breakdown_ms(base)
    _say(f"whole-network step (ms): {out['whole_network_step_ms']}")
    shared = SharedModels(tasks, config, TrialSeeds(seed, 0), base=base)
    plain_shared = {}  # first labelled task -> the plain loop's shared models (its naive model, once)
    for name in names:
        method = get_method(name)
        result = method.run(tasks, config, shared, lambda message: None)
        seconds = _adaptive_seconds(result)
        row = {"adaptive_task_mean_s": round(sum(seconds) / len(seconds), 3) if seconds else None,
               "adaptive_task_max_s": round(max(seconds), 3) if seconds else None,
               "adaptive_tasks": len(seconds)}
        # Every method that trains a network on a new session's labels (not an input correction).
        if compare_plain and not isinstance(method, InputCorrection) and any(result.labelled[1:]):
            first = next(t for t in range(1, len(tasks)) if result.labelled[t])
            plain = replace(config, engine="plain")
            if first not in plain_shared:
                plain_shared[first] = SharedModels([tasks[0], tasks[first]], plain, TrialSeeds(seed, 0), base=base)
            again = method.run([tasks[0], tasks[first]], plain, plain_shared[first], lambda message: None)
            fast_s = result.train_seconds[first]
            row["plain_adaptive_task_s"] = round(again.train_seconds[1], 3)
            row["plain_over_fast"] = round(again.train_seconds[1] / fast_s, 2) if fast_s else None
        out["methods"][name] = row
        _say(f"{name}: " + ", ".join(f"{k} {v}" for k, v in row.items()))
    if grid:
        start = time.perf_counter()
        run_grid(tasks, GridConfig(methods=names, trials=trials, workers=workers, seed=seed, training=config),
                 progress=_say)
        out["full_grid_s"] = round(time.perf_counter() - start, 1)
    out.update({"trials": trials, "workers": workers, "tasks": len(tasks), "smoke": smoke,
                "peak_rss_mb": peak_rss_mb(), "blas_kernels": blas_kernels(),
                "onednn_max_cpu_isa": os.environ.get("ONEDNN_MAX_CPU_ISA"), "numpy_simd": numpy_simd(),
                "cpu": cpu_name()})
    return out


def main(args) -> int:
    result = bench(args.data, args.trials, args.workers, not args.no_grid, args.compare_plain, args.seed,
                   args.methods, args.smoke)
    print(json.dumps(result) if args.json else "\n".join(f"{k}: {v}" for k, v in result.items()))
    return 0
