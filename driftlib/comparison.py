"""One comparison across datasets: every registered method on several studies.

:func:`prepare_studies` finds, imports or simulates the studies (the twin
default, the public recordings, imported with :mod:`driftlib.datasets`
where their folder exists, and fresh twin studies ``twin_seed_<N>``: the
twin simulated with seed N, seeds no setting was chosen on),
:func:`run_comparison` runs one grid per study (reusing a grid already
saved with the same settings), and :func:`comparison_table`
reduces the per-study ``results.csv`` frames to one table, per study and
method, of:

- ``drifted_rmse`` - mean over the drifted sessions (tasks 1..) of the final model's RMSE;
- ``base_rmse`` - the final model's RMSE on the base session (task 0);
- ``bwt`` - BWT after the last task (RMSE version; negative is good);
- ``forgetting`` - mean over tasks of forgetting;
- ``labelled_per_session`` - labelled samples consumed per new session (measured);
- ``seconds_per_session`` - training seconds per new session.

Each is the mean (and std) over trials of a per-trial value.

Example
-------
>>> import pandas as pd
>>> rows = [("cl", tr, j, m, v) for tr in (0, 1) for j in (0, 1, 2)
...         for m, v in (("rmse", 1.0 + j + tr), ("forgetting", 0.0), ("labelled_samples", 100.0),
...                      ("train_seconds", 2.0))]
>>> res = pd.DataFrame(rows, columns=["method", "trial", "task", "metric", "value"])
>>> t = comparison_table({"toy": res})
>>> t[t.metric == "drifted_rmse"][["study", "method", "mean"]].values.tolist()
[['toy', 'cl', 3.0]]
"""
from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from .benchmark import GridConfig, stderr_line, run_or_load
from .hysteresis import ensure_base
from .methods import method_color, method_label
from .plots import save
from .strategies import Task
from .study import load_study
from .tables import registry_order

__all__ = ["PUBLIC_STUDIES", "twin_seed", "prepare_studies", "run_comparison", "comparison_table",
           "format_comparison", "plot_comparison"]

#: The public studies the comparison knows how to import: name -> (folder, what it is).
PUBLIC_STUDIES = {
    "berkeley_2.27": ("berkeley_strain_sensor", "liquid-metal strain gauge, re-application sessions"),
    "thuruthel": ("thuruthel_disjoint_sensors", "7 soft sensors in a pneumatic actuator, one session"),
}
METRICS = ("drifted_rmse", "base_rmse", "bwt", "forgetting", "labelled_per_session",
           "seconds_per_session")


def twin_seed(name: str) -> int | None:
    """The seed of a fresh twin study's name (``"twin_seed_7"`` -> 7); None for any other name.

    >>> twin_seed("twin_seed_2027"), twin_seed("thuruthel")
    (2027, None)
    """
    prefix = "twin_seed_"
    if name.startswith(prefix) and name[len(prefix):].isdigit():
        return int(name[len(prefix):])
    return None


def prepare_studies(default_dir, public_dir, out_dir, names=("default", *PUBLIC_STUDIES),
                    progress=stderr_line) -> dict[str, Path]:
    """Study folders by name: ``default`` is ``default_dir``; the others are made in ``out_dir``.

    A public study is imported from ``public_dir``; one whose source folder
    is absent is left out with a message saying so (the recordings are not
    part of the repository). ``twin_seed_<N>`` is the twin's default
    configuration simulated with seed ``N`` (:func:`driftlib.twin.simulate_study`).
    """
    from .datasets import BerkeleyConfig, ThuruthelConfig, import_berkeley, import_thuruthel
    from .twin import TwinConfig, simulate_study

    studies, public_dir, out_dir = {}, Path(public_dir), Path(out_dir)
    for name in names:
        if name == "default":
            studies[name] = Path(default_dir)
            continue
        seed = twin_seed(name)
        if seed is not None:
            target = out_dir / name
            shutil.rmtree(target, ignore_errors=True)
            simulate_study(TwinConfig(), seed=seed, out=target, name=name)
            progress(f"{name}: the twin simulated with seed {seed} into {target}")
            studies[name] = target
            continue
        if name not in PUBLIC_STUDIES:
            raise ValueError(f"unknown study {name!r}; expected 'default', 'twin_seed_<N>' (N an integer) "
                             f"or one of {list(PUBLIC_STUDIES)}")
        source = public_dir / PUBLIC_STUDIES[name][0]
        if not source.is_dir():
            progress(f"{name}: left out, its recordings are not at {source}")
            continue
        target = out_dir / name
        if name.startswith("berkeley"):
            files = sorted(source.glob(f"{name.split('_', 1)[1]}_*.csv"))
            # Acquisition order: the static session first, then the re-applications.
            files = [f for f in files if "static" in f.name] + [f for f in files if "static" not in f.name]
            import_berkeley(files, target, BerkeleyConfig(), overwrite=True)
        else:
            import_thuruthel(source / "7sensors.mat", target, ThuruthelConfig(), overwrite=True)
        progress(f"{name}: imported from {source} into {target}")
        studies[name] = target
    return studies


def run_comparison(studies: dict, make_grid, tables_dir, reuse: dict | None = None,
                   progress=stderr_line, methods: dict | None = None) -> dict[str, pd.DataFrame]:
    """``results`` of one grid per study; a study named in ``reuse`` reads/writes that folder.

    ``methods`` (study name -> method names) runs a study with fewer
    methods than its grid's (e.g. the fresh twin seeds with the paper's
    methods and driftlib's only, to keep the run short).

    ``make_grid(study) -> GridConfig`` gives each loaded study its grid (a
    calibrated gate threshold depends on the study). The grid of study
    ``name`` is saved under ``tables_dir/comparison/<name>`` unless
    ``reuse[name]`` names another folder (the benchmark notebook's tables,
    for the default study); a saved grid with the same settings is read
    instead of run again.
    """
    out = {}
    for name, path in studies.items():
        study = load_study(path)
        ensure_base(study)
        grid: GridConfig = make_grid(study)
        if name in (methods or {}):
            grid = replace(grid, methods=tuple(methods[name]))
        tasks = Task.from_study(study, grid.training.max_samples)
        folder = Path((reuse or {}).get(name, Path(tables_dir) / "comparison" / name))
        progress(f"{name}: {len(tasks)} tasks, base {study.meta.base}, {grid.trials} trials "
                 f"of {len(grid.methods)} methods")
        out[name] = run_or_load(tasks, grid, folder, progress).results
    return out


def _per_trial(results: pd.DataFrame) -> pd.DataFrame:
    r = results[results.method != "random_init"]
    last = r.task.max()
    final = r[r.metric == "rmse"]
    parts = {
        "drifted_rmse": final[final.task > 0].groupby(["method", "trial"]).value.mean(),
        "base_rmse": final[final.task == 0].groupby(["method", "trial"]).value.mean(),
        "bwt": r[(r.metric == "bwt") & (r.task == last)].groupby(["method", "trial"]).value.mean(),
        "forgetting": r[r.metric == "forgetting"].groupby(["method", "trial"]).value.mean(),
        "labelled_per_session": r[(r.metric == "labelled_samples") & (r.task > 0)]
        .groupby(["method", "trial"]).value.mean(),
        "seconds_per_session": r[(r.metric == "train_seconds") & (r.task > 0)]
        .groupby(["method", "trial"]).value.mean(),
    }
    return pd.DataFrame(parts).reset_index().melt(["method", "trial"], var_name="metric")


def comparison_table(results_by_study: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Tidy ``study, method, metric, mean, std, trials`` over every study (see the module docstring)."""
    parts = []
    for study, results in results_by_study.items():
        per_trial = _per_trial(results).dropna(subset=["value"])
        stats = per_trial.groupby(["method", "metric"]).value.agg(["mean", "std", "count"]).reset_index()
        parts.append(stats.rename(columns={"count": "trials"}).assign(study=study))
    table = pd.concat(parts, ignore_index=True)[["study", "method", "metric", "mean", "std", "trials"]]
    order = {m: i for i, m in enumerate(registry_order(table.method))}
    studies = {s: i for i, s in enumerate(results_by_study)}
    metrics = {m: i for i, m in enumerate(METRICS)}
    return table.sort_values(["study", "method", "metric"], key=lambda c: c.map(
        {"study": studies, "method": order, "metric": metrics}[c.name])).reset_index(drop=True)


def format_comparison(table: pd.DataFrame) -> pd.DataFrame:
    """One row per study and method, ``mean ± std`` per metric: the table the README shows."""
    def cell(row):
        digits = 0 if row.metric == "labelled_per_session" else 2
        if not np.isfinite(row["std"]) or row.metric == "labelled_per_session":
            return f"{row['mean']:.{digits}f}"
        return f"{row['mean']:.{digits}f} ± {row['std']:.{digits}f}"

    t = table.assign(cell=table.apply(cell, axis=1))
    wide = t.pivot_table(index=["study", "method"], columns="metric", values="cell", aggfunc="first",
                         sort=False)
    wide = wide[[m for m in METRICS if m in wide.columns]].reset_index()
    wide.insert(2, "label", wide.method.map(method_label))
    return wide


def plot_comparison(table: pd.DataFrame, path=None):
    """Final RMSE on drifted sessions (bars) and on the base session (dots) per study and method."""
    studies = list(dict.fromkeys(table.study))
    methods = registry_order(table.method)
    fig, axes = plt.subplots(1, len(studies), figsize=(4.2 * len(studies), 3.8), squeeze=False)
    for ax, study in zip(axes[0], studies):
        sub = table[table.study == study]
        for k, method in enumerate(methods):
            drift = sub[(sub.method == method) & (sub.metric == "drifted_rmse")]
            base = sub[(sub.method == method) & (sub.metric == "base_rmse")]
            if drift.empty:
                continue
            ax.bar(k, drift["mean"], yerr=drift["std"].fillna(0), color=method_color(method), capsize=2)
            ax.plot(k, base["mean"], "kD", ms=4)
        ax.set_xticks(range(len(methods)), [method_label(m) for m in methods], rotation=70, fontsize=7)
        ax.set(title=study, ylabel="final RMSE (target unit)")
    axes[0][0].plot([], [], "kD", ms=4, label="on the base session")
    axes[0][0].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return save(fig, path)
