"""Sessions a model has not learnt: each held out in turn and read as a new restart is, before its labels.

The benchmark's final model has learnt every session it is scored on. In
live use a restart brings a session the model has never seen, and until its
labels arrive it is read by what the model already has: for ``driftlib``,
the expert of the learnt session whose signature is nearest
(:mod:`driftlib.signature`). :func:`read_held_out_sessions` measures that
case. For each session but the base it fits the method on the other
sessions (trial 0 of ``seed``, as ``fit`` does) and reads the held-out
session's test recording:

- as the model reads it (``rmse_deg``; ``reader``: the session whose expert
  reads it, for a routed model);
- for a routed model, also with the mean of every expert's reading
  (``rmse_mean_of_experts_deg``) and with each expert alone (the best:
  ``best_expert``, ``rmse_best_expert_deg``);
- with the signature distances behind the route: to the nearest learnt
  session (``nearest_signature_distance``) and, for comparison, the largest
  distance between a learnt session's test recording and its own training
  recording (``learnt_own_distance_max``).

It reads test labels, so it is for evaluation and diagnosis, never for
choosing a setting. Each held-out session costs one fit (about 20 s for
``driftlib`` on the default study at the paper's epochs).

Example
-------
>>> import tempfile
>>> from driftlib.strategies import TrainingConfig
>>> from driftlib.study import load_study
>>> from driftlib.twin import SCENARIOS, simulate_study
>>> folder = tempfile.mkdtemp()
>>> _ = simulate_study(SCENARIOS["small"], seed=7, out=folder)
>>> table = read_held_out_sessions(load_study(folder), "driftlib", TrainingConfig().smoke(), progress=None)
>>> list(table.columns)[:4]
['held_out', 'reader', 'rmse_deg', 'rmse_mean_of_experts_deg']
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from .network import predict
from .strategies import Task, TrainingConfig, rmse_deg

__all__ = ["read_held_out_sessions"]


def _routed_columns(model, tasks: dict, voltage_v, angle_deg) -> dict:
    """The columns only a routed model has: the mean of its experts, the best one, the signature distances."""
    experts = model.experts()
    readings = {k: predict(net, voltage_v) for k, net in experts.items()}
    errors = {k: rmse_deg(p, angle_deg) for k, p in readings.items()}
    best = min(errors, key=errors.get)
    own = [model.signature_distances(tasks[model.sessions[k].experiment].test_voltage_v)[k] for k in experts]
    return {"rmse_mean_of_experts_deg": rmse_deg(np.mean(list(readings.values()), axis=0), angle_deg),
            "best_expert": model.sessions[best].experiment, "rmse_best_expert_deg": errors[best],
            "nearest_signature_distance": min(model.signature_distances(voltage_v).values()),
            "learnt_own_distance_max": max(own)}


def read_held_out_sessions(study, method: str = "driftlib", config: TrainingConfig | None = None, seed: int = 0,
                           sessions=None, progress=print) -> pd.DataFrame:
    """One row per held-out session (every one but the base by default): see the module's docstring.

    ``config``: the training settings (the paper's, at the study's rate, by
    default); ``progress(line)`` hears of each session as it is read.
    """
    from .hysteresis import ensure_base
    from .saved_model import fit_model

    ensure_base(study)
    config = config or TrainingConfig().at_sample_rate(study.meta.sample_rate_hz)
    tasks = {t.experiment: t for t in Task.from_study(study, config.max_samples)}  # as a grid reads them
    base, *others = study.tasks()
    sessions = others if sessions is None else list(sessions)
    if base in sessions:
        raise ValueError(f"the base session {base!r} cannot be held out: every method starts from it")
    rows = []
    for held in sessions:
        model = fit_model(study.without([held]), method, config, seed)
        voltage_v, angle_deg = tasks[held].test_voltage_v, tasks[held].test_angle_deg
        row = {"held_out": held, "reader": "", "rmse_deg": rmse_deg(model.predict(voltage_v), angle_deg),
               "rmse_mean_of_experts_deg": np.nan, "best_expert": "", "rmse_best_expert_deg": np.nan,
               "nearest_signature_distance": np.nan, "learnt_own_distance_max": np.nan}
        if model.routes:
            row["reader"] = model.sessions[model.reader(voltage_v)[2]].experiment
            row.update(_routed_columns(model, tasks, voltage_v, angle_deg))
        rows.append(row)
        if progress:
            progress(f"held out {held}: read at {row['rmse_deg']:.2f} deg"
                     + (f" by session {row['reader']}'s expert, the mean of the experts "
                        f"{row['rmse_mean_of_experts_deg']:.2f}" if row["reader"] else ""))
    return pd.DataFrame(rows)
