"""Speed benchmark: ``python -m driftlib bench --json``.

Times, on the default study at the paper's epoch counts and one thread per
process: the base training (550 epochs on task 0), the mean adaptive task of
the paper's method (850 epochs, averaged over every task the gate lets
through in one trial), and the full grid (every method, ``trials`` trials,
``workers`` processes) - the work of the whole reproduction's benchmark
notebook. ``--compare-plain`` also times one adaptive task with the plain
PyTorch loop, the reference the fast engine must equal. It also times live
inference: one sample at a time with the LSTM's state carried on, as
``python -m driftlib live`` runs it (``live_inference_khz``).
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from pathlib import Path

from .benchmark import GridConfig, configure_torch, run_grid
from .hysteresis import ensure_base
from .live import inference_benchmark
from .strategies import Task, TrainingConfig, TrialSeeds, run_method, train_base
from .study import load_study

__all__ = ["bench"]


def _say(message):
    print(message, file=sys.stderr, flush=True)


def bench(data_dir: Path, trials: int = 5, workers: int = 2, grid: bool = True,
          compare_plain: bool = False, seed: int = 0) -> dict:
    """Run the timings; return them as a dict (seconds)."""
    configure_torch()
    study = load_study(data_dir)
    ensure_base(study)
    config = TrainingConfig()
    tasks = Task.from_study(study, config.max_samples)
    start = time.perf_counter()
    base = train_base(tasks[0], config, TrialSeeds(seed, 0).torch("base"))
    out = {"base_training_s": round(time.perf_counter() - start, 2)}
    _say(f"base training: {out['base_training_s']} s")
    live = inference_benchmark(base)  # per-sample, state carried on: what `live` does per frame
    out["live_inference_khz"], out["live_inference_p99_us"] = live["rate_khz"], live["p99_us"]
    _say(f"live inference: {live['rate_khz']} kHz per sample (p99 {live['p99_us']} us)")
    cl = run_method("cl", tasks, config, seed, base=base, progress=_say)
    adapted = [sec for (t, trained, _), sec in zip(cl.gate, cl.train_seconds[1:]) if trained]
    out["adaptive_task_s"] = round(sum(adapted) / len(adapted), 2) if adapted else None
    out["adaptive_task_max_s"] = round(max(adapted), 2) if adapted else None
    if compare_plain:
        plain = replace(config, engine="plain")
        res = run_method("cl", tasks[:2], plain, seed, base=base, progress=_say)
        out["plain_adaptive_task_s"] = round(res.train_seconds[1], 2)
    if grid:
        start = time.perf_counter()
        run_grid(tasks, GridConfig(trials=trials, workers=workers, seed=seed, training=config),
                 progress=_say)
        out["full_grid_s"] = round(time.perf_counter() - start, 1)
    out.update({"trials": trials, "workers": workers, "tasks": len(tasks)})
    return out


def main(args) -> int:
    result = bench(args.data, args.trials, args.workers, not args.no_grid, args.compare_plain, args.seed)
    print(json.dumps(result) if args.json else "\n".join(f"{k}: {v}" for k, v in result.items()))
    return 0
