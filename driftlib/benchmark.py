"""Trials of every method on a study, collected into one tidy results table.

:func:`run_grid` runs N trials (independent seeds) of each method over the
study's tasks and returns :class:`GridResult`, whose ``results`` frame has
the columns ``method, trial, task, metric, value``:

- ``rmse``, ``r2`` - the final model (after the last task) on task j's test recording;
- ``rmse_after_task_<i>`` - the full matrix R[i][j];
- ``bwt`` - BWT at the end of task j; ``fwt`` - R[j-1][j] - a'_j; ``forgetting`` of task j;
- ``labelled_samples`` - labelled samples the method consumed on task j;
- ``train_seconds`` - seconds it spent on task j (task 0: training the shared model);
- method ``random_init``, metric ``rmse`` - the untrained reference a'_j of FWT.

Every other table derives from it (:mod:`driftlib.tables`). The methods are
those of the registry (:mod:`driftlib.methods`). Trials run in parallel
processes, each single-threaded and seeded from ``seed`` and its trial
number alone (:class:`~driftlib.strategies.TrialSeeds`), so the numbers do
not depend on ``workers``.
"""
from __future__ import annotations

import json
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from . import metrics
from .methods import PAPER_METHODS, get_method, resolve
from .strategies import SharedModels, Task, TrainingConfig, TrialSeeds, random_init_rmse

__all__ = ["GridConfig", "GridResult", "run_trial", "run_grid", "run_or_load", "configure_torch"]


@dataclass(frozen=True)
class GridConfig:
    """Which methods, how many trials, from which seed, on how many processes.

    methods : registered method names (see :func:`driftlib.methods.resolve`;
        ``("all",)`` is every registered method).
    """

    methods: tuple = PAPER_METHODS
    trials: int = 5
    seed: int = 0
    workers: int = 2
    training: TrainingConfig = field(default_factory=TrainingConfig)

    def __post_init__(self):
        object.__setattr__(self, "methods", resolve(self.methods))
        for name in ("trials", "workers"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"GridConfig.{name} must be an integer >= 1, got {value!r}")

    def manifest(self, experiments) -> dict:
        """What determines a grid's numbers (see :func:`run_or_load`).

        The methods' own settings enter through their ``repr`` (a method's
        dataclass fields, e.g. EWC's penalty weight), the code through
        driftlib's version.
        """
        from . import __version__

        return {"methods": list(self.methods), "trials": self.trials, "seed": self.seed,
                "training": asdict(self.training), "experiments": list(experiments),
                "method_settings": {m: repr(get_method(m)) for m in self.methods},
                "driftlib": __version__}


@dataclass
class GridResult:
    results: pd.DataFrame       # method, trial, task, metric, value
    predictions: pd.DataFrame   # method, trial, task, sample, truth_deg, pred_deg
    losses: pd.DataFrame        # method, trial, task, phase, epoch, loss
    gate: pd.DataFrame          # method, trial, task, trained, min_distance_v
    timings: pd.DataFrame       # method, trial, task, seconds
    experiments: list
    manifest: dict = field(default_factory=dict)

    def save(self, tables_dir: str | Path) -> None:
        """Write every frame under ``tables_dir`` (``results.csv`` first of all)."""
        out = Path(tables_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "grid.json").unlink(missing_ok=True)  # written last: present means complete
        self.results.to_csv(out / "results.csv", index=False)
        self.predictions.to_csv(out / "predictions.csv.gz", index=False)
        self.losses.to_csv(out / "loss_curves.csv.gz", index=False)
        self.gate.to_csv(out / "gate_log.csv", index=False)
        self.timings.to_csv(out / "timings.csv", index=False)
        pd.DataFrame({"task": range(len(self.experiments)), "experiment": self.experiments}) \
            .to_csv(out / "task_order.csv", index=False)
        (out / "grid.json").write_text(json.dumps(self.manifest, indent=1, sort_keys=True) + "\n")

    @classmethod
    def load(cls, tables_dir: str | Path) -> "GridResult":
        """A grid saved by :meth:`save`."""
        out = Path(tables_dir)
        return cls(pd.read_csv(out / "results.csv"), pd.read_csv(out / "predictions.csv.gz"),
                   pd.read_csv(out / "loss_curves.csv.gz"), pd.read_csv(out / "gate_log.csv"),
                   pd.read_csv(out / "timings.csv"),
                   pd.read_csv(out / "task_order.csv").experiment.astype(str).tolist(),
                   json.loads((out / "grid.json").read_text()))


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


def _rows(method, trial, res, tasks, random_rmse):
    R, final_pred = res.rmse_matrix, res.predictions
    rows = []
    forgetting = metrics.forgetting(R)
    bwt = metrics.bwt_per_task(R)
    fwt = metrics.fwt_per_task(R, random_rmse)
    for j, task in enumerate(tasks):
        rows.append((method, trial, j, "rmse", R[-1, j]))
        rows.append((method, trial, j, "r2", metrics.r2_score(final_pred[j], task.test_angle_deg)))
        rows.append((method, trial, j, "forgetting", forgetting[j]))
        rows.append((method, trial, j, "labelled_samples", float(res.labelled[j])))
        rows.append((method, trial, j, "train_seconds", float(res.train_seconds[j])))
        if j > 0:
            rows.append((method, trial, j, "bwt", bwt[j]))
            rows.append((method, trial, j, "fwt", fwt[j]))
        rows += [(method, trial, j, f"rmse_after_task_{i}", R[i, j]) for i in range(len(tasks))]
    return rows


def run_trial(tasks: list[Task], methods, config: TrainingConfig, trial: int, seed: int,
              progress=print, models_dir=None, study_meta=None) -> dict:
    """One trial of every method (names or objects); the shared models are trained once.

    With ``models_dir`` (and the study's ``study_meta``) each method's final
    model is saved to ``models_dir/<method>`` (:mod:`driftlib.saved_model`),
    for the methods that end with one network.
    """
    configure_torch()
    seeds = TrialSeeds(seed, trial)
    out = {"results": [], "predictions": [], "losses": [], "gate": [], "timings": []}
    random_rmse = random_init_rmse(tasks, seeds)
    out["results"] += [("random_init", trial, j, "rmse", v) for j, v in enumerate(random_rmse)]
    shared = SharedModels(tasks, config, seeds)
    for method in methods:
        m = get_method(method) if isinstance(method, str) else method
        res = m.run(tasks, config, shared, lambda message: progress(f"trial {trial}: {message}"))
        method = m.name
        if models_dir is not None and res.final is not None:
            from .saved_model import from_result

            from_result(res, tasks, config, study_meta).save(Path(models_dir) / method, overwrite=True)
        out["results"] += _rows(method, trial, res, tasks, random_rmse)
        out["losses"] += [(method, trial, *row) for row in res.losses]
        out["gate"] += [(method, trial, t, trained, min(d) if d else np.nan)
                        for t, trained, d in res.gate]
        out["timings"] += [(method, trial, t, sec) for t, sec in enumerate(res.train_seconds)]
        for j, (task, pred) in enumerate(zip(tasks, res.predictions)):
            out["predictions"].append(pd.DataFrame({
                "method": method, "trial": trial, "task": j, "sample": np.arange(len(pred)),
                "truth_deg": task.test_angle_deg, "pred_deg": np.round(pred, 4)}))
    return out


def _run_trial_star(job: dict):
    import sys

    # Progress goes to stderr, so that stdout stays for results (bench --json).
    return run_trial(**job, progress=lambda m: print(m, file=sys.stderr, flush=True))


def run_grid(tasks: list[Task], grid: GridConfig = GridConfig(), progress=print, models_dir=None,
             study_meta=None) -> GridResult:
    """Every method, ``grid.trials`` times, over ``tasks``; trials in parallel processes.

    The method objects themselves go to the worker processes, so a method
    registered in the calling process (a notebook, a test) runs there too.
    With ``models_dir`` and ``study_meta`` the final models of trial 0 are
    saved there, one folder per method (see :func:`run_trial`).
    """
    if models_dir is not None and study_meta is None:
        raise ValueError("saving the models (models_dir) needs the study's metadata (study_meta)")
    methods = tuple(get_method(m) for m in grid.methods)
    jobs = [{"tasks": tasks, "methods": methods, "config": grid.training, "trial": trial, "seed": grid.seed,
             "models_dir": models_dir if trial == 0 else None, "study_meta": study_meta}
            for trial in range(grid.trials)]
    if grid.workers > 1 and grid.trials > 1:
        with ProcessPoolExecutor(max_workers=min(grid.workers, grid.trials)) as pool:
            parts = list(pool.map(_run_trial_star, jobs))
    else:
        parts = [run_trial(**job, progress=progress) for job in jobs]
    cols = {"results": ["method", "trial", "task", "metric", "value"],
            "losses": ["method", "trial", "task", "phase", "epoch", "loss"],
            "gate": ["method", "trial", "task", "trained", "min_distance_v"],
            "timings": ["method", "trial", "task", "seconds"]}
    frames = {k: pd.DataFrame([r for p in parts for r in p[k]], columns=c) for k, c in cols.items()}
    predictions = pd.concat([df for p in parts for df in p["predictions"]], ignore_index=True)
    experiments = [t.experiment for t in tasks]
    return GridResult(frames["results"], predictions, frames["losses"], frames["gate"],
                      frames["timings"], experiments, grid.manifest(experiments))


def run_or_load(tasks: list[Task], grid: GridConfig, tables_dir: str | Path, progress=print) -> GridResult:
    """The grid saved in ``tables_dir`` if it was run with the same settings, else run and save it.

    "The same settings" is the manifest: methods, trials, seed, every
    training setting and the task order. The comparison notebook uses this
    to reuse the benchmark notebook's grid on the default study.
    """
    folder = Path(tables_dir)
    wanted = json.loads(json.dumps(grid.manifest([t.experiment for t in tasks])))
    if (folder / "grid.json").is_file() and json.loads((folder / "grid.json").read_text()) == wanted:
        progress(f"reusing the grid saved in {folder}")
        return GridResult.load(folder)
    result = run_grid(tasks, grid, progress)
    result.save(folder)
    return result
