"""Sweeps: a grid over studies x training configurations x seeds, as one tidy results table.

``python -m driftlib sweep --data STUDY [STUDY ...] --seeds 0,1,2 --set NAME:key=value,...``
runs every method (``--methods``) for ``--trials`` trials of every
combination and writes one table with the columns ``study, training,
seed, method, trial, task, metric, value`` (the metrics of
:mod:`driftlib.benchmark`). With ``--tables DIR`` it also writes the
comparison of :mod:`driftlib.comparison` and the paired tests of
:mod:`driftlib.significance` against ``--reference``, per study and with
the sessions of all studies pooled (:func:`write_summary`): e.g. ten fresh
twin seeds, 80 drifted sessions, in one test. The trials run on the local
process pool, or on an existing Dask distributed cluster with ``--cluster tcp://HOST:8786``
(:func:`driftlib.benchmark.execute_trials`); a trial's numbers depend only
on its seed and number, so the table is the same wherever it ran
(``tests/test_sweep.py`` checks it on a ``LocalCluster``).

Example
-------
>>> parse_setting("short:adapt_epochs=200,static_epochs=20")
('short', {'adapt_epochs': 200, 'static_epochs': 20})
>>> parse_setting("paper")
('paper', {})
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import pandas as pd

from .benchmark import GridProgress, available_cores, run_split_trials, stderr_line, trial_chunks
from .comparison import comparison_table, format_comparison
from .hysteresis import ensure_base
from .methods import get_method, resolve
from .significance import format_paired, paired_table
from .strategies import Task, TrainingConfig
from .study import load_study
from .tables import write_table

__all__ = ["SweepConfig", "parse_setting", "default_trainings", "run_sweep", "grids", "write_summary"]

COLUMNS = ["study", "training", "seed", "method", "trial", "task", "metric", "value"]


def parse_setting(text: str) -> tuple[str, dict]:
    """``NAME`` or ``NAME:key=value,key=value`` -> (name, TrainingConfig overrides)."""
    name, _, assignments = text.partition(":")
    if not name.strip():
        raise ValueError(f"a training setting needs a name before ':', got {text!r}")
    known = {f for f in TrainingConfig.__dataclass_fields__ if f != "loss"}
    overrides = {}
    for item in filter(None, (a.strip() for a in assignments.split(","))):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or key not in known:
            raise ValueError(f"{item!r} in setting {name!r}: expected key=value with key one of {sorted(known)}")
        default = getattr(TrainingConfig(), key)
        try:
            overrides[key] = value.strip() if isinstance(default, str) else type(default)(value)
        except ValueError:
            raise ValueError(f"{item!r} in setting {name!r}: {key} takes a {type(default).__name__}") from None
    return name.strip(), overrides


@dataclass(frozen=True)
class SweepConfig:
    """What a sweep runs: every combination of studies, trainings and seeds, ``trials`` each.

    trainings : name -> TrainingConfig (default: the paper's settings, "paper"). Its
        sample counts are at 30 Hz; each study's copy is scaled to the study's
        rate (:meth:`~driftlib.strategies.TrainingConfig.at_sample_rate`).
    """

    studies: tuple
    seeds: tuple = (0,)
    trainings: dict = field(default_factory=lambda: {"paper": TrainingConfig()})
    methods: tuple = ("all",)
    trials: int = 1
    workers: int | None = None      # local processes; None: every core (benchmark.available_cores)
    cluster: str | None = None

    def __post_init__(self):
        object.__setattr__(self, "methods", resolve(self.methods))
        if not self.studies or not self.seeds or not self.trainings:
            raise ValueError("a sweep needs at least one study, one seed and one training setting")
        if self.workers is None:
            object.__setattr__(self, "workers", available_cores())
        for name in ("trials", "workers"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"SweepConfig.{name} must be an integer >= 1, got {value!r}")


def run_sweep(config: SweepConfig, progress=stderr_line) -> pd.DataFrame:
    """Every study x training x seed x trial; the tidy table (see module doc).

    Each trial's methods are split over jobs as a grid's are
    (:func:`~driftlib.benchmark.default_jobs_per_trial` for the local
    processes or the cluster's threads), and merged back; the split does not
    change a number.
    """
    methods = tuple(get_method(m) for m in config.methods)
    combos = len(config.studies) * len(config.trainings) * len(config.seeds) * config.trials
    chunks = trial_chunks(methods, combos, config.workers, config.cluster)
    trials, labels, all_tasks = [], [], []
    for study_path in config.studies:
        study = load_study(study_path)
        ensure_base(study)
        for training_name, training in config.trainings.items():
            training = training.at_sample_rate(study.meta.sample_rate_hz)  # counts are at 30 Hz
            tasks = Task.from_study(study, training.max_samples)
            for seed in config.seeds:
                for trial in range(config.trials):
                    trials.append({"tasks": tasks, "config": training, "trial": trial, "seed": int(seed),
                                   "progress_key": len(labels)})
                    labels.append((Path(study_path).name, training_name, int(seed)))
                    all_tasks.append(tasks)
    progress(f"sweep: {len(labels)} trials of {len(methods)} methods "
             f"({len(config.studies)} studies x {len(config.trainings)} settings x {len(config.seeds)} seeds x "
             f"{config.trials} trials) as {len(trials) * len(chunks)} jobs on "
             f"{config.cluster or f'{config.workers} local processes'}")
    tracker = GridProgress(len(labels), len(methods), len(all_tasks[0]) if all_tasks else 0, progress,
                           hints={m.name: m.seconds_per_task_hint for m in methods})
    parts = run_split_trials(trials, chunks, methods, config.workers, config.cluster, tracker)
    rows = []
    for (study, training, seed), part in zip(labels, parts):
        rows += [(study, training, seed, *row) for row in part["results"]]
    return pd.DataFrame(rows, columns=COLUMNS)


def default_trainings(settings, smoke: bool = False) -> dict:
    """Named TrainingConfigs from ``--set`` texts (the paper's settings alone when none)."""
    base = TrainingConfig().smoke() if smoke else TrainingConfig()
    named = dict(parse_setting(s) for s in settings) if settings else {"paper": {}}
    return {name: replace(base, **overrides) for name, overrides in named.items()}


def grids(table: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """A sweep's table as one results table per grid (a study, training setting and seed), in a grid's columns.

    Keyed by the study's name, with ``" / <training>"`` and ``" / seed <N>"``
    where the sweep ran more than one of them.

    >>> t = pd.DataFrame([("s1", "paper", 0, "cl", 0, 0, "rmse", 1.0), ("s2", "paper", 0, "cl", 0, 0, "rmse", 2.0)],
    ...                  columns=COLUMNS)
    >>> {k: v.value.tolist() for k, v in grids(t).items()}
    {'s1': [1.0], 's2': [2.0]}
    """
    suffix = _suffixes(table)
    return {study + suffix(training, seed): part.drop(columns=["study", "training", "seed"]).reset_index(drop=True)
            for (study, training, seed), part in table.groupby(["study", "training", "seed"], sort=False)}


def _suffixes(table: pd.DataFrame):
    """(training, seed) -> the part of a grid's name that tells it from the sweep's other settings and seeds."""
    several_trainings, several_seeds = table.training.nunique() > 1, table.seed.nunique() > 1
    return lambda training, seed: ((f" / {training}" if several_trainings else "")
                                   + (f" / seed {seed}" if several_seeds else ""))


def write_summary(table: pd.DataFrame, tables_dir: str | Path, reference: str = "driftlib") -> pd.DataFrame | None:
    """Write ``sweep_comparison`` and, where ``reference`` ran, ``sweep_paired`` (csv, md, tex) to ``tables_dir``.

    ``sweep_comparison``: :func:`~driftlib.comparison.format_comparison` of
    every grid (:func:`grids`). ``sweep_paired``: every method against
    ``reference`` over the drifted sessions (:func:`~driftlib.significance.paired_table`),
    per grid, then with the studies' sessions pooled, one pool per training
    setting and seed (the same restarts under two settings are not two
    sessions). Returns the pooled rows (None without ``reference``).
    """
    by_grid = grids(table)
    write_table(format_comparison(comparison_table(by_grid)), tables_dir, "sweep_comparison")
    if reference not in set(table.method):
        return None
    suffix = _suffixes(table)
    pooled = []
    for (training, seed), part in table.groupby(["training", "seed"], sort=False):
        name = f"all {part.study.nunique()} studies" + suffix(training, seed)
        studies = {s: g.drop(columns=["study", "training", "seed"]) for s, g in part.groupby("study", sort=False)}
        pooled.append(paired_table(studies, reference, pool=name))
    pooled = pd.concat(pooled, ignore_index=True)
    write_table(format_paired(pd.concat([paired_table(by_grid, reference), pooled], ignore_index=True)),
                tables_dir, "sweep_paired")
    return pooled
