"""What a method is, and the two families most methods belong to.

A method is an object with a ``name`` (its registry key), a ``label`` and a
``color`` (tables and figures), a ``source`` (where it comes from), a class
docstring, :meth:`Method.labelled_samples_per_session` (the labelled samples
of a new session it may consume) and :meth:`Method.run`, which takes the
trial's tasks, the shared :class:`~driftlib.strategies.TrainingConfig` and
:class:`~driftlib.strategies.SharedModels` and returns a
:class:`~driftlib.strategies.MethodResult`.

:class:`ContinualMethod` is the loop shared by every method that trains a
network task by task (TL, the paper's CL and its ablation, fine-tuning,
joint training, EWC): it starts from a shared model, optionally asks the
drift gate, calls :meth:`ContinualMethod.adapt` and evaluates every task
after each one. :class:`InputCorrection` is the family of label-free
methods that leave the naive model alone and correct the signal it reads.
"""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field

import numpy as np

from ..gate import WassersteinGate
from ..network import predict
from ..strategies import MethodResult, TrainingConfig, array_digest, epoch_logger, evaluate, rmse_deg
from ..training import Batches, ReplayBuffer

__all__ = ["Method", "ContinualMethod", "Context", "InputCorrection"]


class Method:
    """Base class of a method; see the module docstring for the interface."""

    name: str = ""
    label: str = ""
    color: str = "gray"
    source: str = ""
    # About the seconds of one adaptive task at the paper's settings on this
    # project's 2-core machines (bench --methods all, c2a2e92). It only deals a
    # grid's methods out to its jobs (benchmark.split_methods), so a wrong
    # hint costs time, never a number.
    seconds_per_task_hint: float = 1.0

    def labelled_samples_per_session(self, config: TrainingConfig) -> int:
        """The most labelled samples of a new session (after the base) the method consumes."""
        raise NotImplementedError

    def run(self, tasks, config: TrainingConfig, shared, progress) -> MethodResult:
        raise NotImplementedError

    def shared_work(self):
        """A key shared by the methods that train the same models (a grid runs them in one job); None."""
        return None

    def related_work(self):
        """A key shared by the methods that train some of the same models; None.

        On up to two jobs per trial (a grid on two cores) they run in one job,
        so what they share is trained once; with more jobs they are dealt
        out apart, so that no job grows long.
        """
        return None

    def __repr__(self):
        return f"<method {self.name!r}: {self.label}>"


@dataclass
class Context:
    """What :meth:`ContinualMethod.adapt` gets for task ``t``."""

    tasks: list
    t: int
    config: TrainingConfig
    losses: list
    seeds: object
    buffer: ReplayBuffer | None = None
    state: dict = field(default_factory=dict)  # the method's own state across tasks

    @property
    def task(self):
        return self.tasks[self.t]

    def batches(self, t: int | None = None) -> Batches:
        task = self.tasks[self.t if t is None else t]
        return Batches(task.train_voltage_v, task.train_angle_deg, self.config.batch_size)

    def log(self, phase: str):
        return epoch_logger(self.losses, self.t, phase)


class ContinualMethod(Method):
    """A network trained task by task from a shared model, every task evaluated after each.

    ``starts_from`` : ``"base"`` (the paper's base model) or ``"naive"``.
    ``uses_gate`` : keep the paper's memory - the drift gate decides whether
    a task is trained, and the replay buffer holds the first
    ``buffer_samples`` of every task learnt.
    """

    starts_from = "base"
    uses_gate = False

    def labelled_samples_per_session(self, config):
        return config.max_samples

    def begin(self, net, ctx: Context) -> None:
        """Called once after task 0, before any adaptation (e.g. EWC's first Fisher)."""

    def adapt(self, net, ctx: Context) -> None:
        """Train ``net`` in place on task ``ctx.t``."""
        raise NotImplementedError

    def run(self, tasks, config, shared, progress):
        start_model = shared.base() if self.starts_from == "base" else shared.naive()
        net = copy.deepcopy(start_model)
        losses = list(shared.losses[self.starts_from])
        seconds = [shared.seconds[self.starts_from]]
        labelled = [len(tasks[0].train_angle_deg)]
        n = len(tasks)
        matrix = np.zeros((n, n))
        matrix[0] = evaluate(net, tasks)
        buffer = gate = None
        gate_log = []
        if self.uses_gate:
            buffer = ReplayBuffer(config.buffer_samples, config.batch_size)
            gate = WassersteinGate(config.gate_threshold_v, config.gate_window_samples)
            buffer.add(tasks[0].train_voltage_v, tasks[0].train_angle_deg)
            gate.remember(tasks[0].train_voltage_v)
        ctx = Context(tasks, 0, config, losses, shared.seeds, buffer)
        self.begin(net, ctx)
        for t in range(1, n):
            ctx.t = t
            start = time.perf_counter()
            trained, distances = self.learn(net, ctx, gate)
            if gate is not None:
                gate_log.append((t, trained, distances))
            labelled.append(len(tasks[t].train_angle_deg) if trained else 0)
            seconds.append(time.perf_counter() - start)
            matrix[t] = evaluate(net, tasks)
            progress(f"{self.name}: task {t} {'trained' if trained else 'skipped by the gate'} "
                     f"in {seconds[-1]:.1f} s, RMSE on it {matrix[t, t]:.2f} deg")
        return MethodResult(self.name, matrix, [predict(net, t.test_voltage_v) for t in tasks],
                            losses, gate_log, seconds, labelled,
                            final={"model": net, "state": ctx.state, "buffer": buffer, "gate": gate})

    def learn(self, net, ctx: Context, gate) -> tuple[bool, tuple]:
        """Task ``ctx.t``: ask the gate (if any), adapt if it lets the task through, remember it.

        Returns (trained, the gate's distances). Shared by :meth:`run` and by
        a saved model that goes on learning (:meth:`driftlib.saved_model.SavedModel.learn`).
        """
        task = ctx.task
        distances = ()
        if gate is not None:
            decision = gate.update(task.train_voltage_v)
            distances = decision.distances
            if not decision.drift_detected:
                return False, distances
        self.adapt(net, ctx)
        if gate is not None:
            ctx.buffer.add(task.train_voltage_v, task.train_angle_deg)
            gate.remember(task.train_voltage_v)
        return True, distances


class InputCorrection(Method):
    """Label-free: the naive model reads each recording through a correction fitted on it alone.

    The correction of a recording is fitted on that recording's own voltage
    (no angle: the camera is not needed), against a reference taken from the
    base session's training recording. So the method keeps no state across
    sessions, needs no session identity at test time, and in live use fits
    on the recent window of the stream; every row of its RMSE matrix is the
    same.
    """

    seconds_per_task_hint = 0.0  # correcting a recording (ot_map's transport map: 0.6)
    # Whether correct() reads the naive model. One that does not (ot_map's transport) corrects a
    # recording the same way in every trial, so a grid computes it once (SharedModels.memo_across_trials).
    reads_model = True

    def labelled_samples_per_session(self, config):
        return 0

    def for_config(self, config) -> "InputCorrection":
        """This correction with its own sample counts (set for 30 Hz) at ``config``'s rate; itself if it has none."""
        return self

    def reference(self, naive, base_task):
        """What the correction maps onto, from the base session's training recording."""
        raise NotImplementedError

    def correct(self, naive, voltage_v, reference):
        """The recording's voltage, corrected (same shape)."""
        raise NotImplementedError

    def _corrected(self, correction, naive, voltage_v, reference, shared):
        """``(the corrected recording, the seconds correcting it took)``, whichever trial computed it."""
        def make():
            start = time.perf_counter()
            corrected = correction.correct(naive, voltage_v, reference)
            return corrected, time.perf_counter() - start

        if correction.reads_model:
            return make()
        return shared.memo_across_trials(("corrected", correction, array_digest(voltage_v),
                                          array_digest(reference)), make)

    def run(self, tasks, config, shared, progress):
        naive = shared.naive()
        correction = self.for_config(config)
        reference = correction.reference(naive, tasks[0])
        seconds = [shared.seconds["naive"]]  # task 0: the naive model's training
        predictions, errors = [], []
        for j, task in enumerate(tasks):
            corrected, correct_seconds = self._corrected(correction, naive, task.test_voltage_v, reference, shared)
            start = time.perf_counter()
            pred = predict(naive, corrected)
            if j > 0:  # a later task: the time to correct and read its recording
                seconds.append(correct_seconds + time.perf_counter() - start)
            predictions.append(pred)
            errors.append(rmse_deg(pred, task.test_angle_deg))
        progress(f"{self.name}: {len(tasks)} recordings corrected, mean RMSE {np.mean(errors):.2f} deg")
        n = len(tasks)
        labelled = [len(tasks[0].train_angle_deg)] + [0] * (n - 1)
        return MethodResult(self.name, np.tile(errors, (n, 1)), predictions,
                            list(shared.losses["naive"]), [], seconds, labelled)
