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

import hashlib
import json
import multiprocessing
import os
import queue as queue_module
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from . import metrics
from .methods import PAPER_METHODS, get_method, resolve
from .strategies import SharedModels, Task, TrainingConfig, TrialSeeds, random_init_rmse, update_digest

__all__ = ["GridConfig", "GridResult", "GridProgress", "run_trial", "execute_trials", "run_grid", "run_or_load",
           "configure_torch", "stderr_line", "available_cores", "default_jobs_per_trial", "cluster_threads",
           "trial_chunks", "run_split_trials", "code_sha256", "tasks_sha256"]


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity where the OS has one), at least 1.

    The default number of a grid's or a sweep's local processes: each runs
    on one thread, so one per core.
    """
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # macOS and Windows have no affinity call
        return max(1, os.cpu_count() or 1)


def default_jobs_per_trial(workers: int, trials: int) -> int:
    """How many jobs a trial's methods are split over (:func:`split_methods`): enough for ``workers`` processes.

    At least 2, so that with 5 trials on 2 processes the last trial does not
    run alone; with more processes than trials, about two jobs per process,
    so that a long job (``driftlib``'s experts) does not leave the others
    idle at the end. :func:`split_methods` makes no more jobs than the
    methods allow.

    >>> default_jobs_per_trial(2, 5), default_jobs_per_trial(16, 5), default_jobs_per_trial(8, 1)
    (2, 7, 16)
    """
    return max(2, -(-2 * workers // trials))


def code_sha256() -> str:
    """SHA-256 of driftlib's Python source files (their paths and bytes, in path order).

    Part of a grid's manifest: any edit to the package makes a saved grid
    stale, whatever its version string says.
    """
    package = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


def tasks_sha256(tasks) -> str:
    """SHA-256 of the tasks' experiments and recordings (every array's dtype, shape and bytes, in order)."""
    digest = hashlib.sha256()
    for task in tasks:
        digest.update(str(task.experiment).encode() + b"\0")
        for values in (task.train_voltage_v, task.train_angle_deg, task.test_voltage_v, task.test_angle_deg):
            update_digest(digest, values)
    return digest.hexdigest()


@dataclass(frozen=True)
class GridConfig:
    """Which methods, how many trials, from which seed, on how many processes or which cluster.

    methods : registered method names (see :func:`driftlib.methods.resolve`;
        ``("all",)`` is every registered method).
    cluster : address of a running Dask distributed scheduler to send the
        trials to (see :func:`execute_trials`); where trials run does not
        enter the manifest, since it does not change the numbers.
    workers : local processes; None (the default) is every core this
        process may run on (:func:`available_cores`).
    jobs_per_trial : each trial's methods are split over this many jobs
        (:func:`split_methods`), so that with 5 trials on 2 processes the
        last trial does not run alone on one core. Each job trains the
        trial's shared models again (seeded the same, so identical); the
        numbers do not depend on it, and it is not in the manifest. None
        (the default) is :func:`default_jobs_per_trial`: 2 on up to 5
        processes, more on more cores so that every process has work; with
        a ``cluster``, for the threads of its workers, asked when the grid
        runs (it stays None here).
    """

    methods: tuple = PAPER_METHODS
    trials: int = 5
    seed: int = 0
    workers: int | None = None
    training: TrainingConfig = field(default_factory=TrainingConfig)
    cluster: str | None = None     # a Dask scheduler's address; None: the local process pool
    jobs_per_trial: int | None = None

    def __post_init__(self):
        object.__setattr__(self, "methods", resolve(self.methods))
        if self.workers is None:
            object.__setattr__(self, "workers", available_cores())
        for name in ("trials", "workers", "jobs_per_trial"):
            value = getattr(self, name)
            if value is None and name == "jobs_per_trial":
                continue
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"GridConfig.{name} must be an integer >= 1, got {value!r}")
        if self.jobs_per_trial is None and not self.cluster:  # a cluster's size is asked by run_grid
            object.__setattr__(self, "jobs_per_trial", default_jobs_per_trial(self.workers, self.trials))

    def manifest(self, tasks) -> dict:
        """What determines a grid's numbers on ``tasks`` (see :func:`run_or_load`).

        The methods' own settings enter through their ``repr`` (a method's
        dataclass fields, e.g. EWC's penalty weight); the code through a
        hash of driftlib's source files (:func:`code_sha256`), so that an
        edit to a method or to the training makes a saved grid stale; the
        recordings through a hash of the tasks' arrays
        (:func:`tasks_sha256`), so that a study regenerated or re-imported
        under the same experiment names does too. A method defined outside
        driftlib (a notebook's, a script's) enters by its settings only.
        """
        from . import __version__

        return {"methods": list(self.methods), "trials": self.trials, "seed": self.seed,
                "training": asdict(self.training), "experiments": [t.experiment for t in tasks],
                "method_settings": {m: repr(get_method(m)) for m in self.methods},
                "driftlib": __version__, "code_sha256": code_sha256(), "data_sha256": tasks_sha256(tasks)}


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
    """One thread per process (torch's and the BLAS libraries'), and denormal floats flushed to zero.

    Late in training, Adam's second moments and some LSTM activations fall
    into the denormal range, where a CPU computes 2-3x slower. Flushing them
    changes nothing at the precision RMSE is reported at, and both engines
    run under the same setting. The compiled step's matrix products go to
    scipy's OpenBLAS, whose pool starts one thread per core: beside another
    trial's process those threads wait on each other and a step takes twice
    as long (0.78 against 1.5 ms measured with a second process busy), so
    every pool that is loaded is held to one thread (threadpoolctl).
    """
    import scipy.linalg.cython_blas  # noqa: F401  (loads the OpenBLAS numba calls, so it is limited too)
    import torch
    from threadpoolctl import threadpool_limits

    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    threadpool_limits(limits=1)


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


def stderr_line(message: str) -> None:
    """Print one progress line on stderr (where ``reproduce`` shows a notebook's progress)."""
    print(message, file=sys.stderr, flush=True)


class GridProgress:
    """How far a grid is: method runs and tasks done per trial, elapsed and remaining time.

    ``trials`` counts the jobs (a grid's trials; a sweep's every study x
    configuration x seed x trial), each reported under its number. The
    trials report each finished method run (:meth:`method_done`); one line
    is said per run, e.g. ``grid 7/20 runs (63/180 tasks) | trials done
    1/5, running 1 at 3/4 | cl of trial 1 took 40 s | 2.0 min, about 3.7
    min left``.

    The time left: with ``hints`` (each method's ``seconds_per_task_hint``
    by name), each method's remaining runs take as long as its finished
    ones did on average, and a method with none finished yet takes its hint
    times the tasks, scaled by how the finished methods' seconds compare
    with their hints; the remaining work over the work done so far, times
    the time elapsed, so the processes' parallelism is measured, not
    assumed. The longest jobs start first, so an estimate from the runs'
    average alone (without ``hints``, or while no run has taken a second)
    is several times too long at first: after the first 5 % of runs of
    each grid of a fresh-clone reproduction, the elapsed time plus this
    estimate came to 2.3-4.6 times the grid's real time, and 0.9-1.1 with
    the hints (README, "Speed").
    """

    def __init__(self, trials: int, methods: int, tasks: int, say=stderr_line, clock=time.monotonic,
                 hints: dict | None = None):
        self.trials, self.methods, self.tasks = trials, methods, tasks
        self.say, self.clock = say, clock
        self.start = clock()
        self.per_trial = [0] * trials
        self.hints = dict(hints or {})
        self.run_seconds: dict = {}  # method -> the seconds of each of its finished runs

    @property
    def done(self) -> int:
        return sum(self.per_trial)

    def seconds_left(self, elapsed: float) -> float:
        """The estimate of the class docstring, from ``elapsed`` seconds since the grid started."""
        total = self.trials * self.methods
        by_runs = elapsed / self.done * (total - self.done)
        done_work = sum(sum(runs) for runs in self.run_seconds.values())
        if not self.hints or done_work <= 0:
            return by_runs
        mean = {m: sum(runs) / len(runs) for m, runs in self.run_seconds.items()}
        hinted = sum(self.hints.get(m, 0.0) * self.tasks for m in mean)
        per_hinted_second = sum(mean.values()) / hinted if hinted > 0 else None
        remaining = 0.0
        for m, hint in self.hints.items():
            runs_left = self.trials - len(self.run_seconds.get(m, ()))
            if m in mean:
                remaining += runs_left * mean[m]
            elif per_hinted_second is not None:
                remaining += runs_left * hint * self.tasks * per_hinted_second
            else:
                remaining += runs_left * done_work / self.done
        return elapsed / done_work * remaining

    def method_done(self, trial: int, method: str, seconds: float) -> str:
        self.per_trial[trial] += 1
        self.run_seconds.setdefault(method, []).append(seconds)
        total = self.trials * self.methods
        elapsed = self.clock() - self.start
        left = self.seconds_left(elapsed)
        finished = sum(n == self.methods for n in self.per_trial)
        running = ", ".join(f"{t} at {n}/{self.methods}" for t, n in enumerate(self.per_trial) if 0 < n < self.methods)
        trials = f"trials done {finished}/{self.trials}" + (f", running {running}" if running else "")
        line = (f"grid {self.done}/{total} runs ({self.done * self.tasks}/{total * self.tasks} tasks) | {trials} | "
                f"{method} of trial {trial} took {seconds:.0f} s | {elapsed / 60:.1f} min, "
                f"about {left / 60:.1f} min left")
        self.say(line)
        return line

    def put(self, event) -> None:
        """``(trial, method, seconds)``, as a trial's ``events`` queue receives it."""
        self.method_done(*event)


def run_trial(tasks: list[Task], methods, config: TrainingConfig, trial: int, seed: int,
              progress=print, models_dir=None, study_meta=None, events=None, progress_key=None,
              random_init: bool = True, store=None, store_key=None) -> dict:
    """One trial of every method (names or objects); the shared models are trained once.

    ``random_init``: include the rows of the untrained network's RMSE (a
    trial split over several jobs has them in its first job only).

    With ``models_dir`` (and the study's ``study_meta``) each method's final
    model is saved to ``models_dir/<method>`` (:mod:`driftlib.saved_model`),
    for the methods that end with one network. ``events``: a queue that gets
    ``(progress_key, method, seconds)`` after each method (a grid's progress;
    the key is the trial number unless given). ``store`` and ``store_key``:
    what the grid's jobs share, and this trial's key in it (see
    :class:`~driftlib.strategies.SharedModels`; :func:`execute_trials` gives
    the store, :func:`run_split_trials` the key).
    """
    configure_torch()
    seeds = TrialSeeds(seed, trial)
    out = {"results": [], "predictions": [], "losses": [], "gate": [], "timings": []}
    random_rmse = random_init_rmse(tasks, seeds)
    if random_init:
        out["results"] += [("random_init", trial, j, "rmse", v) for j, v in enumerate(random_rmse)]
    shared = SharedModels(tasks, config, seeds, store=store, store_key=store_key)
    for method in methods:
        m = get_method(method) if isinstance(method, str) else method
        start = time.perf_counter()
        res = m.run(tasks, config, shared, lambda message: progress(f"trial {trial}: {message}"))
        method = m.name
        if events is not None:
            events.put((trial if progress_key is None else progress_key, method, time.perf_counter() - start))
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


def _run_trial_quietly(job: dict):
    # A worker's per-task messages would interleave; the parent says one line per method run.
    return run_trial(**job, progress=lambda message: None)


def execute_trials(jobs: list[dict], workers: int | None = None, cluster: str | None = None,
                   tracker: GridProgress | None = None) -> list[dict]:
    """``run_trial(**job)`` for every job, results in the jobs' order.

    Where: in this process (``workers`` 1 or a single job), on a local pool
    of ``workers`` processes (the default), or - with ``cluster``, the
    address of a running Dask distributed scheduler (``tcp://host:8786``) -
    on that cluster's workers, which must have driftlib installed. Every
    trial is seeded by its seed and number alone, so where it ran does not
    change its numbers. The jobs share a store (a dict here, a
    ``multiprocessing.Manager`` dict across the local pool, the scheduler's
    metadata on a cluster: :class:`~driftlib.cluster_store.ClusterStore`),
    so a trial's base and naive models are trained once however many jobs
    it is split into, and work no seed enters once per grid
    (:class:`~driftlib.strategies.SharedModels`). ``tracker`` hears of each method run as it ends
    (on a cluster: of a trial's runs as the trial ends). ``workers`` None:
    :func:`available_cores`.
    """
    workers = available_cores() if workers is None else workers
    if cluster:
        from distributed import Client, as_completed

        from .cluster_store import ClusterStore

        store = ClusterStore()
        with Client(cluster, timeout="10s") as client:
            try:
                futures = client.map(_run_trial_quietly, [{**job, "store": store} for job in jobs], pure=False)
                index = {f.key: i for i, f in enumerate(futures)}
                parts = [None] * len(jobs)
                for future in as_completed(futures):
                    i = index[future.key]
                    parts[i] = future.result()
                    if tracker is not None:
                        for method, seconds in _method_seconds(parts[i]).items():
                            key = jobs[i].get("progress_key")
                            tracker.method_done(jobs[i]["trial"] if key is None else key, method, seconds)
            finally:
                store.clear(client)
            return parts
    if workers > 1 and len(jobs) > 1:
        with multiprocessing.Manager() as manager, \
                ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
            events, store = manager.Queue(), manager.dict()
            futures = [pool.submit(_run_trial_quietly, {**job, "events": events, "store": store}) for job in jobs]
            pending = set(futures)
            while pending:
                _, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
                while True:
                    try:
                        event = events.get_nowait()
                    except queue_module.Empty:
                        break
                    if tracker is not None:
                        tracker.put(event)
            return [f.result() for f in futures]
    store = {}
    return [run_trial(**job, progress=lambda message: None, events=tracker, store=store) for job in jobs]


def cluster_threads(cluster: str) -> int:
    """The threads of every worker of the Dask scheduler at ``cluster`` (at least 1)."""
    from distributed import Client

    with Client(cluster, timeout="10s") as client:
        return max(1, sum(client.nthreads().values()))


def _method_seconds(part: dict) -> dict:
    """Seconds each method of a finished trial took, from its timings rows."""
    seconds: dict = {}
    for method, _, _, sec in part["timings"]:
        seconds[method] = seconds.get(method, 0.0) + sec
    return seconds


def _hinted_seconds(methods) -> float:
    """What ``methods`` should cost per task, by their ``seconds_per_task_hint``: only to balance jobs."""
    return sum(m.seconds_per_task_hint for m in methods)


def split_methods(methods, parts: int) -> list[tuple]:
    """``methods`` over at most ``parts`` jobs, in their order within each, about equal in training time.

    Methods that share their training (:meth:`~driftlib.methods.base.Method.shared_work`,
    e.g. ``driftlib`` and its routing ablation) stay in one job, so it is
    done once. On up to two jobs, so do methods that share part of it
    (:meth:`~driftlib.methods.base.Method.related_work`: ``driftlib`` and
    the ablations whose experts train the same layers): there the work
    saved matters more than a long job. The
    groups are dealt out longest first, each to the job with the least
    work so far, by their methods' ``seconds_per_task_hint``; ties go to
    the earlier job. Only the time depends on the split, not a number
    (``tests/test_strategies.py``).

    >>> from driftlib.methods import get_method
    >>> names = ("baseline", "tl", "cl", "driftlib", "driftlib_no_routing", "rezero")
    >>> [[m.name for m in job] for job in split_methods([get_method(n) for n in names], 2)]
    [['driftlib', 'driftlib_no_routing'], ['baseline', 'tl', 'cl', 'rezero']]
    """
    groups: dict = {}
    for m in methods:
        key = (m.related_work() if parts <= 2 else None) or m.shared_work()
        groups.setdefault(m.name if key is None else key, []).append(m)
    ordered = sorted(groups.values(), key=_hinted_seconds, reverse=True)  # stable: equal costs keep their order
    jobs = [[] for _ in range(min(parts, len(ordered)) or 1)]
    load = [0.0] * len(jobs)
    for group in ordered:
        k = load.index(min(load))
        jobs[k].extend(group)
        load[k] += _hinted_seconds(group)
    order = {m.name: i for i, m in enumerate(methods)}
    return [tuple(sorted(job, key=lambda m: order[m.name])) for job in jobs if job]


def trial_chunks(methods, trials: int, workers: int, cluster: str | None = None,
                 jobs_per_trial: int | None = None) -> list[tuple]:
    """The jobs each trial's ``methods`` run as (:func:`split_methods`): ``jobs_per_trial``, or
    :func:`default_jobs_per_trial` for ``workers`` local processes or the ``cluster``'s threads."""
    if jobs_per_trial is None:
        jobs_per_trial = default_jobs_per_trial(cluster_threads(cluster) if cluster else workers, trials)
    return split_methods(methods, jobs_per_trial)


def run_split_trials(trials: list[dict], chunks: list[tuple], methods, workers: int, cluster: str | None,
                     tracker: GridProgress | None) -> list[dict]:
    """Each trial (:func:`run_trial`'s arguments but ``methods``) run as one job per chunk, merged back.

    The first chunk of a trial also gives the untrained network's rows.
    Returns one :func:`run_trial` output per trial, in order; the split
    changes no number. A trial's jobs share its base and naive models (its
    ``store_key``; see :func:`execute_trials`). The jobs start longest first (by their methods'
    ``seconds_per_task_hint``), so that a long one does not start last and
    run alone while the other processes idle.
    """
    jobs = [{**trial, "methods": chunk, "random_init": k == 0, "store_key": i}
            for i, trial in enumerate(trials) for k, chunk in enumerate(chunks)]
    order = sorted(range(len(jobs)), key=lambda i: -_hinted_seconds(jobs[i]["methods"]))  # stable: a trial's jobs keep their order
    finished = execute_trials([jobs[i] for i in order], workers, cluster, tracker)
    done = [None] * len(jobs)
    for i, part in zip(order, finished):
        done[i] = part
    n = len(chunks)
    return [merge_trial_parts(done[i * n:(i + 1) * n], methods) for i in range(len(trials))]


def merge_trial_parts(parts: list[dict], methods) -> dict:
    """The jobs of one trial as one :func:`run_trial` output: rows in ``methods`` order, as one job gives."""
    order = {"random_init": -1, **{m.name: i for i, m in enumerate(methods)}}
    merged = {}
    for key in parts[0]:
        if key == "predictions":
            frames = [df for p in parts for df in p[key]]
            merged[key] = sorted(frames, key=lambda df: order[df["method"].iloc[0]])
        else:
            merged[key] = sorted((row for p in parts for row in p[key]), key=lambda row: order[row[0]])
    return merged


def run_grid(tasks: list[Task], grid: GridConfig = GridConfig(), progress=stderr_line, models_dir=None,
             study_meta=None) -> GridResult:
    """Every method, ``grid.trials`` times, over ``tasks``; trials in parallel processes.

    The method objects themselves go to the worker processes, so a method
    registered in the calling process (a notebook, a test) runs there too.
    With ``models_dir`` and ``study_meta`` the final models of trial 0 are
    saved there, one folder per method (see :func:`run_trial`).
    ``progress`` gets one :class:`GridProgress` line per finished method run
    (on stderr by default: under ``reproduce`` it reaches the terminal).
    """
    if models_dir is not None and study_meta is None:
        raise ValueError("saving the models (models_dir) needs the study's metadata (study_meta)")
    methods = tuple(get_method(m) for m in grid.methods)
    chunks = trial_chunks(methods, grid.trials, grid.workers, grid.cluster, grid.jobs_per_trial)
    trials = [{"tasks": tasks, "config": grid.training, "trial": trial, "seed": grid.seed,
               "models_dir": models_dir if trial == 0 else None, "study_meta": study_meta}
              for trial in range(grid.trials)]
    n_jobs = grid.trials * len(chunks)
    plural = lambda n, word, suffix="s": f"{n} {word}{suffix if n != 1 else ''}"
    where = f"the Dask scheduler at {grid.cluster}" if grid.cluster else \
        f"{plural(min(grid.workers, n_jobs), 'local process', 'es')}"
    progress(f"grid: {plural(grid.trials, 'trial')} of {plural(len(methods), 'method')} as "
             f"{plural(n_jobs, 'job')} on {where}")
    tracker = GridProgress(grid.trials, len(methods), len(tasks), progress,
                           hints={m.name: m.seconds_per_task_hint for m in methods})
    parts = run_split_trials(trials, chunks, methods, grid.workers, grid.cluster, tracker)
    cols = {"results": ["method", "trial", "task", "metric", "value"],
            "losses": ["method", "trial", "task", "phase", "epoch", "loss"],
            "gate": ["method", "trial", "task", "trained", "min_distance_v"],
            "timings": ["method", "trial", "task", "seconds"]}
    frames = {k: pd.DataFrame([r for p in parts for r in p[k]], columns=c) for k, c in cols.items()}
    predictions = pd.concat([df for p in parts for df in p["predictions"]], ignore_index=True)
    experiments = [t.experiment for t in tasks]
    return GridResult(frames["results"], predictions, frames["losses"], frames["gate"],
                      frames["timings"], experiments, grid.manifest(tasks))


def run_or_load(tasks: list[Task], grid: GridConfig, tables_dir: str | Path, progress=stderr_line) -> GridResult:
    """The grid saved in ``tables_dir`` if it was run with the same settings, else run and save it.

    "The same settings" is the manifest (:meth:`GridConfig.manifest`):
    methods and their settings, trials, seed, every training setting, the
    task order, and hashes of driftlib's code and of the recordings. The
    comparison notebook uses this to reuse the benchmark notebook's grid on
    the default study. A saved grid that differs is run again, and
    ``progress`` says which entries differ.
    """
    folder = Path(tables_dir)
    wanted = json.loads(json.dumps(grid.manifest(tasks)))
    if (folder / "grid.json").is_file():
        saved = json.loads((folder / "grid.json").read_text())
        if saved == wanted:
            progress(f"reusing the grid saved in {folder}")
            return GridResult.load(folder)
        changed = sorted(k for k in wanted.keys() | saved.keys() if saved.get(k) != wanted.get(k))
        progress(f"not reusing the grid saved in {folder}: its {', '.join(changed)} differ; running it again")
    result = run_grid(tasks, grid, progress)
    result.save(folder)
    return result
