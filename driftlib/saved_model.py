"""A trained model on disk: everything needed to use it on a stream and to go on learning.

``python -m driftlib fit --data STUDY --method NAME --out MODEL_DIR`` trains a
method over a study's tasks (:func:`fit_model`) and saves the final model
(:meth:`SavedModel.save`); ``live`` loads it (:func:`load_model`). A model
folder holds::

    model.json    method, driftlib version, input channels and units, sample rate,
                  every training setting, the study it was fitted on, the gate's settings
    weights.pt    the network's parameters (a state dict)
    state.pt      the method's own state across sessions (e.g. EWC's Fisher), tensors only
    memory.npz    the sessions learnt (training voltage and angle), the replay buffer,
                  the drift gate's buffered signals

Loading checks the format, driftlib's version (major.minor must match: the
network or the training may have changed between them) and, when given, the
input channels of the data it is to read; each mismatch is a
:class:`ModelFormatError` that says what differs.

Example
-------
>>> import tempfile
>>> from driftlib.twin import SCENARIOS, simulate_study
>>> from driftlib.study import load_study
>>> from driftlib.strategies import TrainingConfig
>>> folder = tempfile.mkdtemp()
>>> _ = simulate_study(SCENARIOS["small"], seed=7, out=folder + "/study")
>>> model = fit_model(load_study(folder + "/study"), "tl", TrainingConfig().smoke(), seed=0)
>>> _ = model.save(folder + "/model")
>>> load_model(folder + "/model", input_channels=1).method
'tl'
"""
from __future__ import annotations

import copy
import json
import shutil
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import torch

from .gate import WassersteinGate
from .network import DriftNet, predict
from .strategies import Task, TrainingConfig, rmse_deg, run_method
from .training import LossWeights, ReplayBuffer

__all__ = ["SavedModel", "ModelFormatError", "fit_model", "from_result", "load_model", "FORMAT_VERSION"]

FORMAT_VERSION = 1


class ModelFormatError(ValueError):
    """A model folder that cannot be used here: missing, corrupt, or made for other data or code."""


@dataclass
class SavedModel:
    """A method's final network and its memory, with what the data it reads must look like.

    ``sessions`` are the recordings it learnt from, task order (the base
    first), as :class:`~driftlib.strategies.Task` objects whose test
    recordings are empty; ``state``, ``buffer`` and ``gate`` are the
    method's state across sessions, its replay buffer and its drift gate
    (``None`` for methods without them).
    """

    net: DriftNet
    method: str
    config: TrainingConfig
    input_columns: list
    units: dict
    sample_rate_hz: float
    sessions: list = field(default_factory=list)
    learnt: list = field(default_factory=list)   # per session: did the method train on its labels?
    state: dict = field(default_factory=dict)
    buffer: ReplayBuffer | None = None
    gate: WassersteinGate | None = None
    study: dict = field(default_factory=dict)
    driftlib_version: str = ""

    @property
    def input_channels(self) -> int:
        return len(self.input_columns)

    def _method(self):
        from .methods import get_method

        return get_method(self.method)

    @property
    def routes(self) -> bool:
        """Whether the network that reads a recording depends on the recording (driftlib's experts)."""
        return hasattr(self._method(), "reader_saved")

    def experts(self) -> dict:
        """A routed method's networks by session index (``state["experts"]``); ``{}`` for other methods."""
        saved = self.state.get("experts", {})
        cache = self.__dict__.setdefault("_expert_nets", {})
        for k, weights in saved.items():
            if k not in cache:
                net = DriftNet(self.input_channels)
                net.load_state_dict(weights)
                cache[k] = net
        return {k: cache[k] for k in saved}

    def reader(self, voltage_v, partial: bool = False):
        """``(network, input offset, session index or None)`` that reads ``voltage_v``.

        One network for most methods; for a routed method the expert of the
        session nearest to the recording (or, ``partial=True``, to a stream's
        recent window, which sees part of a session's pulse levels), with
        the offset its label-free mode subtracts from the input.
        """
        method = self._method()
        if hasattr(method, "reader_saved"):
            return method.reader_saved(self, voltage_v, partial)
        return self.net, np.zeros(self.input_channels), None

    def signature_distances(self, voltage_v) -> dict:
        """A routed method's session index -> signature distance of ``voltage_v`` to it; ``{}`` for other methods."""
        method = self._method()
        return method.signature_distances_saved(self, voltage_v) if hasattr(method, "signature_distances_saved") \
            else {}

    def predict(self, voltage_v) -> np.ndarray:
        """Angle (deg) of a whole recording, evaluated as one sequence from a zero state."""
        if not self.routes:
            return predict(self.net, voltage_v)
        net, offset, _ = self.reader(voltage_v)
        v = np.asarray(voltage_v, float)
        return predict(net, v - (offset if v.ndim > 1 else offset[0]))

    @property
    def can_learn(self) -> bool:
        """Whether the method goes on learning session by session (the baseline does not)."""
        from .methods.base import ContinualMethod

        method = self._method()
        return isinstance(method, ContinualMethod) or getattr(method, "can_learn_saved", False)

    def learn(self, voltage_v, angle_deg, experiment: str = "live") -> bool:
        """Go on learning from one more labelled session, as the method did during ``fit``.

        The method's gate (if any) decides first; returns whether it trained.
        The network is updated in place (live use adapts a copy and swaps it in).
        """
        from .methods.base import Context, ContinualMethod

        method = self._method()
        if not self.can_learn:
            raise ModelFormatError(f"method {self.method!r} does not learn session by session")
        empty = np.zeros((0,) + np.shape(voltage_v)[1:])
        new = Task(experiment, np.asarray(voltage_v, float), np.asarray(angle_deg, float), empty, np.zeros(0))
        if not isinstance(method, ContinualMethod):
            return method.learn_saved(self, new)
        self.sessions.append(new)
        ctx = Context(self.sessions, len(self.sessions) - 1, self.config, [], None, self.buffer, self.state)
        trained, _ = method.learn(self.net, ctx, self.gate)
        self.learnt.append(trained)
        return trained

    def known_signals(self) -> list:
        """The signals the model has learnt: the gate's buffer, else the learnt sessions' training voltages."""
        if self.gate is not None and self.gate.buffered:
            return list(self.gate.buffered)
        return [s.train_voltage_v for s, learnt in zip(self.sessions, self.learnt) if learnt]

    def save(self, out: str | Path, overwrite: bool = False) -> Path:
        """Write the model folder ``out`` (refused if it exists, unless ``overwrite``)."""
        from . import __version__

        out = Path(out)
        if out.exists():
            if not overwrite:
                raise FileExistsError(f"{out} already exists; pass --overwrite to replace the model in it")
            if not (out / "model.json").is_file() and any(out.iterdir()):
                raise FileExistsError(f"{out} is not a model folder (no model.json); choose another --out")
            shutil.rmtree(out)
        out.mkdir(parents=True)
        meta = {
            "format": FORMAT_VERSION, "driftlib": __version__, "method": self.method,
            "input_columns": list(self.input_columns), "units": self.units,
            "sample_rate_hz": self.sample_rate_hz, "training": asdict(self.config), "study": self.study,
            "sessions": [t.experiment for t in self.sessions], "learnt": [bool(x) for x in self.learnt],
            "gate": None if self.gate is None else {"threshold_v": self.gate.threshold,
                                                    "window_samples": self.gate.window},
            "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        }
        (out / "model.json").write_text(json.dumps(meta, indent=2) + "\n")
        torch.save(self.net.state_dict(), out / "weights.pt")
        torch.save(self.state, out / "state.pt")
        arrays = {}
        for k, t in enumerate(self.sessions):
            arrays[f"session_{k}_voltage"], arrays[f"session_{k}_angle"] = t.train_voltage_v, t.train_angle_deg
        if self.buffer is not None:
            for k, (v, a) in enumerate(zip(self.buffer.voltage, self.buffer.angle)):
                arrays[f"buffer_{k}_voltage"], arrays[f"buffer_{k}_angle"] = v, a
        if self.gate is not None:
            for k, signal in enumerate(self.gate.buffered):
                arrays[f"gate_{k}"] = signal
        np.savez(out / "memory.npz", **arrays)
        return out


def load_model(path: str | Path, input_channels: int | None = None) -> SavedModel:
    """A model folder written by :meth:`SavedModel.save`, checked against this driftlib and the data.

    ``input_channels``: the number of channels of the data the model is to
    read (checked when given).
    """
    from . import __version__

    path = Path(path)
    if not (path / "model.json").is_file():
        raise ModelFormatError(f"{path} is not a model folder: no model.json (make one with python -m driftlib fit)")
    try:
        meta = json.loads((path / "model.json").read_text())
    except json.JSONDecodeError as err:
        raise ModelFormatError(f"{path / 'model.json'}, line {err.lineno}: invalid JSON: {err.msg}") from None
    if meta.get("format") != FORMAT_VERSION:
        raise ModelFormatError(f"{path}: model format {meta.get('format')!r}, this driftlib reads format "
                               f"{FORMAT_VERSION}")
    saved_by = str(meta.get("driftlib", "?"))
    if saved_by.split(".")[:2] != __version__.split(".")[:2]:
        raise ModelFormatError(f"{path}: saved by driftlib {saved_by}, this is driftlib {__version__}; the network "
                               "or its training may differ - fit the model again with this version")
    columns = list(meta["input_columns"])
    if input_channels is not None and input_channels != len(columns):
        raise ModelFormatError(f"{path}: the model reads {len(columns)} input channel(s) ({', '.join(columns)}), "
                               f"the data has {input_channels}")
    training = dict(meta["training"])
    training["loss"] = LossWeights(**training["loss"])
    training.setdefault("sample_rate_hz", float(meta["sample_rate_hz"]))  # saved before the config kept its rate
    config = TrainingConfig(**training)
    net = DriftNet(len(columns))
    try:
        net.load_state_dict(torch.load(path / "weights.pt", weights_only=True))
        state = torch.load(path / "state.pt", weights_only=True)
        memory = np.load(path / "memory.npz")
    except (OSError, RuntimeError, ValueError) as err:
        raise ModelFormatError(f"{path}: cannot read the saved weights or memory: {err}") from None
    empty = np.zeros(0)
    sessions = [Task(name, memory[f"session_{k}_voltage"], memory[f"session_{k}_angle"], empty, empty)
                for k, name in enumerate(meta["sessions"])]
    buffer = gate = None
    if any(k.startswith("buffer_") for k in memory.files):
        buffer = ReplayBuffer(config.buffer_samples, config.batch_size)
        k = 0
        while f"buffer_{k}_voltage" in memory.files:
            buffer.voltage.append(memory[f"buffer_{k}_voltage"])
            buffer.angle.append(memory[f"buffer_{k}_angle"])
            k += 1
    if meta.get("gate") is not None:
        gate = WassersteinGate(meta["gate"]["threshold_v"], meta["gate"]["window_samples"])
        gate.buffered = [memory[f"gate_{k}"] for k in range(sum(f.startswith("gate_") for f in memory.files))]
    return SavedModel(net, meta["method"], config, columns, meta["units"], float(meta["sample_rate_hz"]),
                      sessions, list(meta["learnt"]), state, buffer, gate, meta.get("study", {}), saved_by)


def from_result(result, tasks: list[Task], config: TrainingConfig, study_meta, study_path=None) -> SavedModel:
    """The final model of a :class:`~driftlib.strategies.MethodResult` over ``tasks``, with its memory."""
    if result.final is None:
        raise ModelFormatError(f"method {result.method!r} corrects each recording on its own; it has no one "
                               "network to save - choose a method that trains one (e.g. cl, tl, baseline)")
    final, empty = result.final, np.zeros(0)
    units = {c: study_meta.units.get(c, study_meta.units.get("voltage_v", "V")) for c in study_meta.input_columns}
    units["angle_deg"] = study_meta.units.get("angle_deg", "deg")
    study = {"name": study_meta.name, "source": study_meta.source, "base": tasks[0].experiment,
             "experiments": [t.experiment for t in tasks]}
    if study_path is not None:
        study["path"] = str(study_path)
    return SavedModel(copy.deepcopy(final["model"]), result.method, config, list(study_meta.input_columns),
                      units, float(study_meta.sample_rate_hz),
                      [Task(t.experiment, t.train_voltage_v, t.train_angle_deg, empty, empty) for t in tasks],
                      [n > 0 for n in result.labelled], copy.deepcopy(final["state"]), copy.deepcopy(final["buffer"]), copy.deepcopy(final["gate"]),
                      study)


def fit_model(study, method: str, config: TrainingConfig = TrainingConfig(), seed: int = 0,
              progress=None) -> SavedModel:
    """Train ``method`` over the study's tasks (trial 0 of ``seed``); the final model, not yet saved.

    The model's ``fit_rmse_deg`` attribute holds its RMSE (deg) on every
    task's test recording after the last task. Torch runs as in a grid's
    trials (one thread, denormals flushed: :func:`driftlib.benchmark.configure_torch`),
    so the model is trial 0 of a grid with the same seed, number for number.
    """
    from .benchmark import configure_torch
    from .hysteresis import ensure_base

    configure_torch()
    ensure_base(study)
    tasks = Task.from_study(study, config.max_samples)
    result = run_method(method, tasks, config, seed, progress=progress)
    model = from_result(result, tasks, config, study.meta, study.path)
    model.fit_rmse_deg = {t.experiment: rmse_deg(model.predict(t.test_voltage_v), t.test_angle_deg) for t in tasks}
    return model
