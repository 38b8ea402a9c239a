"""The methods compared in the paper, each a named procedure over a task stream.

=================  ==========================================================
``baseline``       one network, ordinary initialisation, trained on task 0
                   only (MSE), then used unchanged on every task.
``tl``             after Thuruthel et al. 2020: the static part trained on
                   task 0 (dynamic part = ones, frozen) and frozen for good;
                   the dynamic part trained on each new task alone (MSE).
``rr_no_adaptive`` ablation: the whole network trained on each new task with
                   replay and the LwF term, no adaptive phase.
``cl``             the paper's method ("RR + adaptive training"): on a task
                   the drift gate flags, the static part is retrained briefly
                   (dynamic frozen), then the dynamic part is trained with
                   replay and the LwF term.
=================  ==========================================================

All but ``baseline`` start from the same base model (:func:`train_base`).
Every method returns the RMSE matrix ``R[i][j]``: RMSE (deg) on the test
recording of task j after training on task i, plus per-epoch losses.

The defaults are the authors' (``shared/spec/reference-implementation.md``):
batch 128, Adam lr 1e-3; base 550 epochs; adaptation 850 epochs with weight
decay 1e-4 on the dynamic optimiser; loss 1 * MSE + 2 * MSE(replay) +
0.95 * L1(LwF); buffer 200 samples per task; gate threshold 0.0005 V.

The adaptive phase follows the paper's text by default (``variant="paper"``):
``static_epochs`` of the static part alone on the new signal (MSE, its own
Adam without weight decay), then ``epochs - static_epochs`` of the dynamic
part with replay and LwF (its own Adam with weight decay). The authors'
script (``variant="authors"``) instead trains both parts together with one
Adam (weight decay on both) and the full loss for the first
``static_epochs``, then freezes the static part and continues the same
optimiser on the dynamic part.
"""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field, replace

import numpy as np

from .gate import WassersteinGate
from .network import DriftNet, predict
from .training import Batches, LossWeights, ReplayBuffer, run_phase

__all__ = ["TrainingConfig", "Task", "MethodResult", "train_base", "run_method", "METHODS",
           "rmse_deg", "evaluate", "random_init_rmse"]


@dataclass(frozen=True)
class TrainingConfig:
    """Every setting of every method, defaults as in the authors' runs."""

    batch_size: int = 128
    max_samples: int = 1600            # the authors use the first 1600 rows of a file
    lr: float = 1e-3
    base_epochs: int = 550             # static part on task 0
    baseline_epochs: int = 450         # "a few hundred" (their loss figure spans 450)
    adapt_epochs: int = 850            # per later task, all phases together
    static_epochs: int = 50            # the brief static retraining inside those 850
    weight_decay: float = 1e-4         # dynamic optimiser only (paper); both in "authors"
    loss: LossWeights = field(default_factory=LossWeights)
    buffer_samples: int = 200          # one cycle per task
    gate_threshold: float = 0.0005     # V; see driftlib.gate.calibrate_threshold
    variant: str = "paper"             # "paper" or "authors" (see module docstring)
    engine: str = "fast"               # "fast" or "plain" (same results, see driftlib.training)

    def smoke(self) -> "TrainingConfig":
        """Tiny epoch counts, for tests and ``--smoke`` runs."""
        return replace(self, base_epochs=4, baseline_epochs=4, adapt_epochs=6, static_epochs=2)


@dataclass
class Task:
    """One experiment as a task: training and test recordings (voltage, angle)."""

    experiment: str
    train_voltage_v: np.ndarray
    train_angle_deg: np.ndarray
    test_voltage_v: np.ndarray
    test_angle_deg: np.ndarray

    @classmethod
    def from_study(cls, study, max_samples: int = 1600) -> list["Task"]:
        """Tasks in the study's task order (base first), first ``max_samples`` rows."""
        return [cls(e, study.train[e]["voltage_v"].to_numpy()[:max_samples],
                    study.train[e]["angle_deg"].to_numpy()[:max_samples],
                    study.test[e]["voltage_v"].to_numpy()[:max_samples],
                    study.test[e]["angle_deg"].to_numpy()[:max_samples]) for e in study.tasks()]


@dataclass
class MethodResult:
    """What one method did over the task stream of one trial."""

    method: str
    rmse_matrix: np.ndarray                  # (tasks, tasks): after task i, on task j
    predictions: list                        # final model's test prediction per task
    losses: list = field(default_factory=list)   # (task, phase, epoch, loss)
    gate: list = field(default_factory=list)     # (task, trained?, distances)
    train_seconds: list = field(default_factory=list)


def rmse_deg(pred, truth) -> float:
    """Root mean squared error (deg)."""
    pred, truth = np.asarray(pred, float), np.asarray(truth, float)
    return float(np.sqrt(np.mean((pred - truth) ** 2)))


def evaluate(net, tasks: list[Task]) -> np.ndarray:
    """RMSE on every task's test recording, each run as one sequence."""
    return np.array([rmse_deg(predict(net, t.test_voltage_v), t.test_angle_deg) for t in tasks])


def _logger(losses, task, phase):
    return lambda epoch, loss: losses.append((task, phase, epoch, loss))


def train_base(task: Task, config: TrainingConfig, seed: int, losses: list | None = None) -> DriftNet:
    """Base training: dynamic part = ones and frozen; static part trained on task 0 (MSE)."""
    net = DriftNet.create(seed)
    net.dynamic.set_to_ones()
    run_phase(net, Batches(task.train_voltage_v, task.train_angle_deg, config.batch_size),
              epochs=config.base_epochs, train="static", optimizer_args={"lr": config.lr},
              weights=LossWeights(1.0, 0.0, 0.0), engine=config.engine,
              on_epoch=_logger(losses, 0, "base") if losses is not None else None)
    return net


def _adapt_cl(net, batches, replay, previous, config, losses, t):
    cfg, dyn_args = config, {"lr": config.lr, "weight_decay": config.weight_decay}
    if cfg.variant == "paper":
        run_phase(net, batches, epochs=cfg.static_epochs, train="static",
                  optimizer_args={"lr": cfg.lr}, weights=LossWeights(1.0, 0.0, 0.0),
                  engine=cfg.engine, on_epoch=_logger(losses, t, "static"))
        run_phase(net, batches, epochs=cfg.adapt_epochs - cfg.static_epochs, train="dynamic",
                  optimizer_args=dyn_args, weights=cfg.loss, replay=replay, previous=previous,
                  engine=cfg.engine, on_epoch=_logger(losses, t, "dynamic"))
    elif cfg.variant == "authors":
        opt = run_phase(net, batches, epochs=cfg.static_epochs, train="all", optimizer_args=dyn_args,
                        weights=cfg.loss, replay=replay, previous=previous, engine=cfg.engine,
                        on_epoch=_logger(losses, t, "both"))
        run_phase(net, batches, epochs=cfg.adapt_epochs - cfg.static_epochs, train="dynamic",
                  optimizer=opt, weights=cfg.loss, replay=replay, previous=previous,
                  engine=cfg.engine, on_epoch=_logger(losses, t, "dynamic"))
    else:
        raise ValueError(f"variant must be 'paper' or 'authors', got {cfg.variant!r}")


def _adapt_rr(net, batches, replay, previous, config, losses, t):
    run_phase(net, batches, epochs=config.adapt_epochs, train="all",
              optimizer_args={"lr": config.lr, "weight_decay": config.weight_decay},
              weights=config.loss, replay=replay, previous=previous, engine=config.engine,
              on_epoch=_logger(losses, t, "all"))


def _adapt_tl(net, batches, replay, previous, config, losses, t):
    run_phase(net, batches, epochs=config.adapt_epochs, train="dynamic",
              optimizer_args={"lr": config.lr, "weight_decay": config.weight_decay},
              weights=LossWeights(1.0, 0.0, 0.0), engine=config.engine,
              on_epoch=_logger(losses, t, "dynamic"))


_ADAPT = {"cl": _adapt_cl, "rr_no_adaptive": _adapt_rr, "tl": _adapt_tl}
METHODS = ("baseline", "tl", "rr_no_adaptive", "cl")


def run_method(method: str, tasks: list[Task], config: TrainingConfig, seed: int,
               base: DriftNet | None = None, progress=None) -> MethodResult:
    """Run ``method`` over ``tasks`` (task 0 first); evaluate every task after each task.

    ``base`` is a trained base model to start from (copied, not changed); it
    is trained here when None. ``progress(message)`` is called once per task.
    """
    say = progress or (lambda message: None)
    losses, gate_log, seconds = [], [], []
    n = len(tasks)
    matrix = np.zeros((n, n))
    start = time.perf_counter()
    if method == "baseline":
        net = DriftNet.create(seed + 1)
        run_phase(net, Batches(tasks[0].train_voltage_v, tasks[0].train_angle_deg, config.batch_size),
                  epochs=config.baseline_epochs, train="all", optimizer_args={"lr": config.lr},
                  weights=LossWeights(1.0, 0.0, 0.0), engine=config.engine,
                  on_epoch=_logger(losses, 0, "baseline"))
        seconds.append(time.perf_counter() - start)
        matrix[:] = evaluate(net, tasks)  # never trained again: every row is the same
        say(f"{method}: task 0 trained in {seconds[0]:.1f} s")
        return MethodResult(method, matrix, [predict(net, t.test_voltage_v) for t in tasks],
                            losses, gate_log, seconds)
    if method not in _ADAPT:
        raise ValueError(f"unknown method {method!r}; expected one of {METHODS}")
    net = copy.deepcopy(base) if base is not None else train_base(tasks[0], config, seed, losses)
    seconds.append(time.perf_counter() - start if base is None else 0.0)
    matrix[0] = evaluate(net, tasks)
    use_memory = method in ("cl", "rr_no_adaptive")
    buffer = ReplayBuffer(config.buffer_samples, config.batch_size)
    gate = WassersteinGate(config.gate_threshold, config.buffer_samples)
    buffer.add(tasks[0].train_voltage_v, tasks[0].train_angle_deg)
    gate.remember(tasks[0].train_voltage_v)
    for t in range(1, n):
        task = tasks[t]
        start = time.perf_counter()
        trained = True
        if use_memory:
            decision = gate.update(task.train_voltage_v)
            gate_log.append((t, decision.drift_detected, decision.distances))
            trained = decision.drift_detected
        if trained:
            previous = copy.deepcopy(net) if use_memory else None
            batches = Batches(task.train_voltage_v, task.train_angle_deg, config.batch_size)
            _ADAPT[method](net, batches, buffer.batches() if use_memory else None, previous,
                           config, losses, t)
            if use_memory:
                buffer.add(task.train_voltage_v, task.train_angle_deg)
                gate.remember(task.train_voltage_v)
        seconds.append(time.perf_counter() - start)
        matrix[t] = evaluate(net, tasks)
        say(f"{method}: task {t} {'trained' if trained else 'skipped by the gate'} "
            f"in {seconds[-1]:.1f} s, RMSE on it {matrix[t, t]:.2f} deg")
    return MethodResult(method, matrix, [predict(net, t.test_voltage_v) for t in tasks],
                        losses, gate_log, seconds)


def random_init_rmse(tasks: list[Task], seed: int) -> np.ndarray:
    """RMSE of an untrained network on every task: the reference a'_j of FWT."""
    return evaluate(DriftNet.create(seed + 2), tasks)

