"""Trials of every method on a study, collected into one tidy results table.

:func:`run_grid` runs N trials (independent seeds) of each method over the
study's tasks and returns :class:`GridResult`, whose ``results`` frame has
the columns ``method, trial, task, metric, value``:

- ``rmse``, ``r2`` - the final model (after the last task) on task j's test recording;
- ``rmse_after_task_<i>`` - the full matrix R[i][j];
- ``bwt`` - BWT at the end of task j; ``fwt`` - R[j-1][j] - a'_j; ``forgetting`` of task j;
- method ``random_init``, metric ``rmse`` - the untrained reference a'_j of FWT.

Every other table derives from it (:mod:`driftlib.tables`). Trials run in
parallel processes, each single-threaded and seeded from ``seed`` and its
trial number alone, so the numbers do not depend on ``workers``.
"""
from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from . import metrics
from .strategies import METHODS, Task, TrainingConfig, random_init_rmse, run_method, train_base

__all__ = ["GridConfig", "GridResult", "run_trial", "run_grid", "trial_seed", "configure_torch"]


@dataclass(frozen=True)
class GridConfig:
    """Which methods, how many trials, from which seed, on how many processes."""

    methods: tuple = METHODS
    trials: int = 5
    seed: int = 0
    workers: int = 2
    training: TrainingConfig = field(default_factory=TrainingConfig)


@dataclass
class GridResult:
    results: pd.DataFrame       # method, trial, task, metric, value
    predictions: pd.DataFrame   # method, trial, task, sample, truth_deg, pred_deg
    losses: pd.DataFrame        # method, trial, task, phase, epoch, loss
    gate: pd.DataFrame          # method, trial, task, trained, min_distance_v
    timings: pd.DataFrame       # method, trial, task, seconds
    experiments: list

    def save(self, tables_dir: str | Path) -> None:
        """Write every frame under ``tables_dir`` (``results.csv`` first of all)."""
        out = Path(tables_dir)
        out.mkdir(parents=True, exist_ok=True)
        self.results.to_csv(out / "results.csv", index=False)
        self.predictions.to_csv(out / "predictions.csv.gz", index=False)
        self.losses.to_csv(out / "loss_curves.csv.gz", index=False)
        self.gate.to_csv(out / "gate_log.csv", index=False)
        self.timings.to_csv(out / "timings.csv", index=False)
        pd.DataFrame({"task": range(len(self.experiments)), "experiment": self.experiments}) \
            .to_csv(out / "task_order.csv", index=False)


def trial_seed(seed: int, trial: int) -> int:
    """The seed of one trial: depends on the run's seed and the trial number only."""
    return int(seed) * 1000 + int(trial)


def configure_torch() -> None:
    """One thread per process, and denormal floats flushed to zero.

    Late in training, Adam's second moments and some LSTM activations fall
    into the denormal range, where a CPU computes 2-3x slower. Flushing them
    changes nothing at the precision RMSE is reported at, and both engines
    run under the same setting.
    """
    import torch

    torch.set_num_threads(1)
    torch.set_flush_denormal(True)


def _rows(method, trial, R, final_pred, tasks, random_rmse):
    rows = []
    forgetting = metrics.forgetting(R)
    bwt = metrics.bwt_per_task(R)
    fwt = metrics.fwt_per_task(R, random_rmse)
    for j, task in enumerate(tasks):
        rows.append((method, trial, j, "rmse", R[-1, j]))
        rows.append((method, trial, j, "r2", metrics.r2_score(final_pred[j], task.test_angle_deg)))
        rows.append((method, trial, j, "forgetting", forgetting[j]))
        if j > 0:
            rows.append((method, trial, j, "bwt", bwt[j]))
            rows.append((method, trial, j, "fwt", fwt[j]))
        rows += [(method, trial, j, f"rmse_after_task_{i}", R[i, j]) for i in range(len(tasks))]
    return rows


def run_trial(tasks: list[Task], methods, config: TrainingConfig, trial: int, seed: int,
              progress=print) -> dict:
    """One trial of every method; the base model is trained once and shared."""
    configure_torch()
    s = trial_seed(seed, trial)
    out = {"results": [], "predictions": [], "losses": [], "gate": [], "timings": []}
    random_rmse = random_init_rmse(tasks, s)
    out["results"] += [("random_init", trial, j, "rmse", v) for j, v in enumerate(random_rmse)]
    base = None
    if any(m != "baseline" for m in methods):
        start = time.perf_counter()
        base_losses: list = []
        base = train_base(tasks[0], config, s, base_losses)
        base_seconds = time.perf_counter() - start
        progress(f"trial {trial}: base trained in {base_seconds:.1f} s")
    for method in methods:
        res = run_method(method, tasks, config, s, base=base,
                         progress=lambda m: progress(f"trial {trial}: {m}"))
        losses = res.losses if method == "baseline" else base_losses + res.losses
        seconds = res.train_seconds if method == "baseline" else [base_seconds] + res.train_seconds[1:]
        out["results"] += _rows(method, trial, res.rmse_matrix, res.predictions, tasks, random_rmse)
        out["losses"] += [(method, trial, *row) for row in losses]
        out["gate"] += [(method, trial, t, trained, min(d) if d else np.nan)
                        for t, trained, d in res.gate]
        out["timings"] += [(method, trial, t, sec) for t, sec in enumerate(seconds)]
        for j, (task, pred) in enumerate(zip(tasks, res.predictions)):
            out["predictions"].append(pd.DataFrame({
                "method": method, "trial": trial, "task": j, "sample": np.arange(len(pred)),
                "truth_deg": task.test_angle_deg, "pred_deg": np.round(pred, 4)}))
    return out


def _run_trial_star(args):
    import sys

    # Progress goes to stderr, so that stdout stays for results (bench --json).
    return run_trial(*args, progress=lambda m: print(m, file=sys.stderr, flush=True))


def run_grid(tasks: list[Task], grid: GridConfig = GridConfig(), progress=print) -> GridResult:
    """Every method, ``grid.trials`` times, over ``tasks``; trials in parallel processes."""
    jobs = [(tasks, grid.methods, grid.training, trial, grid.seed) for trial in range(grid.trials)]
    if grid.workers > 1 and grid.trials > 1:
        with ProcessPoolExecutor(max_workers=min(grid.workers, grid.trials)) as pool:
            parts = list(pool.map(_run_trial_star, jobs))
    else:
        parts = [run_trial(*job, progress=progress) for job in jobs]
    cols = {"results": ["method", "trial", "task", "metric", "value"],
            "losses": ["method", "trial", "task", "phase", "epoch", "loss"],
            "gate": ["method", "trial", "task", "trained", "min_distance_v"],
            "timings": ["method", "trial", "task", "seconds"]}
    frames = {k: pd.DataFrame([r for p in parts for r in p[k]], columns=c) for k, c in cols.items()}
    predictions = pd.concat([df for p in parts for df in p["predictions"]], ignore_index=True)
    return GridResult(frames["results"], predictions, frames["losses"], frames["gate"],
                      frames["timings"], [t.experiment for t in tasks])
