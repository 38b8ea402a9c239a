"""What every method shares: the training settings, the task stream, seeds, evaluation.

A *method* (:mod:`driftlib.methods`, one object in one registry) runs over a
stream of tasks - task 0 the base, then one task per restart of the rig -
and returns a :class:`MethodResult`: the RMSE matrix ``R[i][j]`` (RMSE, deg,
on the test recording of task j after training on task i), the final
model's predictions, per-epoch losses, the drift gate's log and the labelled
samples it consumed on each task.

The defaults are the authors' (``shared/spec/reference-implementation.md``):
batch 128, Adam lr 1e-3; base 550 epochs; adaptation 850 epochs with weight
decay 1e-4 on the dynamic optimiser; loss 1 * MSE + 2 * MSE(replay) +
0.95 * L1(LwF); buffer 200 samples per task; gate threshold 0.0005 V over
the first 200 samples.

Two models are trained on task 0 once per trial and shared by the methods
that start from them (:class:`SharedModels`): the paper's **base model**
(static part trained with the dynamic part set to ones and frozen) and the
**naive model** (the whole network, ordinary initialisation: the paper's
baseline). Every random draw of a trial comes from :class:`TrialSeeds`.

Example
-------
>>> TrainingConfig(variant="mine")
Traceback (most recent call last):
...
ValueError: TrainingConfig.variant must be 'paper' or 'authors', got 'mine'
>>> TrialSeeds(0, trial=0).torch("base") != TrialSeeds(0, trial=1).torch("naive")
True
"""
from __future__ import annotations

import contextlib
import hashlib
import math
import pickle
import time
import zlib
from dataclasses import dataclass, field, fields, replace

import numpy as np

from .network import DriftNet, channels, predict
from .study import PAPER_SAMPLE_RATE_HZ, checked_sample_rate_hz, rescale_sample_counts, samples_at_rate
from .training import Batches, LossWeights, run_phase

__all__ = ["TrainingConfig", "PAPER_SAMPLE_RATE_HZ", "rescale_sample_counts", "run_config", "Task", "MethodResult",
           "TrialSeeds", "SharedModels", "train_base", "train_naive", "run_method", "rmse_deg", "evaluate",
           "random_init_rmse", "array_digest", "update_digest"]

#: The settings counted in samples, which stand for durations: at 30 Hz a 128-sample sequence is
#: 4.3 s (about one pulse of the programme), 1600 samples 53 s, 200 samples one 6.7 s cycle.
_DURATION_FIELDS = ("batch_size", "max_samples", "buffer_samples", "gate_window_samples")
_INT_FIELDS = {"batch_size": 1, "max_samples": 1, "base_epochs": 0, "baseline_epochs": 0,
               "adapt_epochs": 0, "static_epochs": 0, "buffer_samples": 1, "gate_window_samples": 1}


@dataclass(frozen=True)
class TrainingConfig:
    """Every shared training setting, defaults as in the authors' runs; checked when built."""

    batch_size: int = 128              # samples per minibatch (one sequence each)
    max_samples: int = 1600            # the authors use the first 1600 rows of a file
    lr: float = 1e-3                   # Adam's learning rate
    base_epochs: int = 550             # static part on task 0
    baseline_epochs: int = 450         # "a few hundred" (their loss figure spans 450)
    adapt_epochs: int = 850            # per later task, all phases together
    static_epochs: int = 50            # the brief static retraining inside those 850
    weight_decay: float = 1e-4         # dynamic optimiser only (paper); both in "authors"
    loss: LossWeights = field(default_factory=LossWeights)
    buffer_samples: int = 200          # replay: one cycle per task
    gate_threshold_v: float = 0.0005   # in the input's unit; see driftlib.gate.calibrate_threshold
    gate_window_samples: int = 200     # the first cycle of a signal, compared by the gate
    variant: str = "paper"             # "paper" or "authors" (see driftlib.methods.paper)
    engine: str = "fast"               # "fast" or "plain" (same results, see driftlib.training)
    sample_rate_hz: float = PAPER_SAMPLE_RATE_HZ  # the rate the counts above are at (set by at_sample_rate)

    def __post_init__(self):
        for name, low in _INT_FIELDS.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ValueError(f"TrainingConfig.{name} must be an integer >= {low}, got {value!r}")
        for name in ("lr", "weight_decay", "gate_threshold_v"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0 \
                    or (name == "lr" and value == 0):
                rule = "> 0" if name == "lr" else ">= 0"
                raise ValueError(f"TrainingConfig.{name} must be a finite number {rule}, got {value!r}")
        checked_sample_rate_hz(self.sample_rate_hz, "TrainingConfig.sample_rate_hz")
        if self.static_epochs > self.adapt_epochs:
            raise ValueError(f"TrainingConfig.static_epochs ({self.static_epochs}) must not exceed "
                             f"adapt_epochs ({self.adapt_epochs})")
        if self.variant not in ("paper", "authors"):
            raise ValueError(f"TrainingConfig.variant must be 'paper' or 'authors', got {self.variant!r}")
        if self.engine not in ("plain", "fast"):
            raise ValueError(f"TrainingConfig.engine must be 'plain' or 'fast', got {self.engine!r}")

    def smoke(self) -> "TrainingConfig":
        """Tiny epoch counts, for tests and ``--smoke`` runs."""
        return replace(self, base_epochs=4, baseline_epochs=4, adapt_epochs=6, static_epochs=2)

    def at_sample_rate(self, sample_rate_hz: float) -> "TrainingConfig":
        """A copy whose sample counts span at ``sample_rate_hz`` what this config's span at its own rate.

        The paper's counts (sequence, labelled samples, replay buffer, gate
        window) are durations of a 30 Hz recording. Taken as they are at
        another rate they are other durations: at 90 Hz a 128-sample
        sequence is 1.4 s, shorter than a pulse, and 1600 labelled samples
        are the first 18 s of a 53 s recording. Epoch counts, learning rate
        and loss weights are kept.

        >>> TrainingConfig().at_sample_rate(90.0).batch_size
        384
        >>> TrainingConfig().at_sample_rate(30.0) == TrainingConfig()
        True
        """
        rate_hz = checked_sample_rate_hz(sample_rate_hz)
        scaled = rescale_sample_counts(self, _DURATION_FIELDS, rate_hz * PAPER_SAMPLE_RATE_HZ / self.sample_rate_hz)
        return replace(scaled, sample_rate_hz=rate_hz)

    def samples(self, samples_at_30_hz: int) -> int:
        """A method's own sample count, set for a 30 Hz recording, as the same duration at this config's rate.

        >>> TrainingConfig().at_sample_rate(90.0).samples(200)  # one 6.7 s cycle
        600
        """
        return samples_at_rate(samples_at_30_hz, self.sample_rate_hz)

    def with_epochs(self, **epochs) -> "TrainingConfig":
        """A copy with some epoch counts changed (``None`` keeps a count)."""
        names = {f.name for f in fields(self) if f.name.endswith("_epochs")}
        unknown = set(epochs) - names
        if unknown:
            raise ValueError(f"unknown epoch settings {sorted(unknown)}; expected some of {sorted(names)}")
        return replace(self, **{k: v for k, v in epochs.items() if v is not None})


def run_config(study, smoke: bool = False, gate_threshold_v="0.0005", **epochs) -> TrainingConfig:
    """The training settings of a notebook run: the paper's, or tiny ones when ``smoke``.

    Their sample counts are scaled to the study's ``sample_rate_hz``
    (:meth:`TrainingConfig.at_sample_rate`; unchanged at 30 Hz).
    ``epochs`` overrides epoch counts (``base_epochs=...``; ``None`` keeps
    one); ``gate_threshold_v`` is a number in the input's unit or
    ``"calibrated"`` (:func:`driftlib.gate.calibrate_threshold` on ``study``).
    """
    from .gate import resolve_threshold

    config = (TrainingConfig().smoke() if smoke else TrainingConfig()).with_epochs(**epochs)
    config = config.at_sample_rate(study.meta.sample_rate_hz)
    signals = {e: study.inputs(study.train[e]) for e in study.meta.experiments}
    threshold = resolve_threshold(gate_threshold_v, signals, config.gate_window_samples)
    return replace(config, gate_threshold_v=threshold)


@dataclass
class Task:
    """One experiment as a task: training and test recordings (voltage, angle).

    Voltages are (T,) for one sensor channel, (T, C) for several.
    """

    experiment: str
    train_voltage_v: np.ndarray
    train_angle_deg: np.ndarray
    test_voltage_v: np.ndarray
    test_angle_deg: np.ndarray

    @classmethod
    def from_study(cls, study, max_samples: int | None = None) -> list["Task"]:
        """Tasks in the study's task order (base first), first ``max_samples`` rows.

        None (the default) is :func:`run_config`'s count for the study: the
        authors' first 1600 rows at 30 Hz, as the same 53 s at the study's
        ``sample_rate_hz`` (4800 rows at 90 Hz), not 1600 rows whatever the rate.
        """
        if max_samples is None:
            max_samples = TrainingConfig().at_sample_rate(study.meta.sample_rate_hz).max_samples

        def rec(frame):
            return study.inputs(frame)[:max_samples], frame["angle_deg"].to_numpy()[:max_samples]

        return [cls(e, *rec(study.train[e]), *rec(study.test[e])) for e in study.tasks()]

    @property
    def input_channels(self) -> int:
        return channels(self.train_voltage_v)


@dataclass
class MethodResult:
    """What one method did over the task stream of one trial."""

    method: str
    rmse_matrix: np.ndarray                  # (tasks, tasks): after task i, on task j
    predictions: list                        # final model's test prediction per task
    losses: list = field(default_factory=list)   # (task, phase, epoch, loss)
    gate: list = field(default_factory=list)     # (task, trained?, distances)
    train_seconds: list = field(default_factory=list)
    labelled: list = field(default_factory=list)  # labelled samples consumed per task
    # What it takes to use the final model and to go on learning with it
    # (driftlib.saved_model): {"model", "state", "buffer", "gate"}; None for
    # methods whose prediction is not one network's (the input corrections).
    final: dict | None = None
    # Routed methods: after task i, the task whose model read each test recording j.
    routes: list = field(default_factory=list)


class TrialSeeds:
    """Every seed of one trial, drawn from ``numpy.random.SeedSequence([seed, trial, purpose])``.

    Each purpose (``"base"``, ``"naive"``, ``"random_init"``, a method's own
    name) gets its own independent stream, so no two trials and no two
    models of a trial share an initialisation.
    """

    def __init__(self, seed: int, trial: int = 0):
        self.seed, self.trial = int(seed), int(trial)

    def sequence(self, purpose: str) -> np.random.SeedSequence:
        return np.random.SeedSequence([self.seed, self.trial, zlib.crc32(purpose.encode())])

    def torch(self, purpose: str) -> int:
        """A torch seed (0 <= s < 2**63) for ``purpose``."""
        hi, lo = self.sequence(purpose).generate_state(2, np.uint32)
        return int((int(hi) << 31) ^ int(lo))


def rmse_deg(pred, truth) -> float:
    """Root mean squared error (deg)."""
    pred, truth = np.asarray(pred, float), np.asarray(truth, float)
    return float(np.sqrt(np.mean((pred - truth) ** 2)))


def evaluate(net, tasks: list[Task]) -> np.ndarray:
    """RMSE on every task's test recording, each run as one sequence."""
    return np.array([rmse_deg(predict(net, t.test_voltage_v), t.test_angle_deg) for t in tasks])


def epoch_logger(losses, task, phase):
    """An ``on_epoch`` callback appending ``(task, phase, epoch, loss)`` to ``losses``."""
    return lambda epoch, loss: losses.append((task, phase, epoch, loss))


def train_base(task: Task, config: TrainingConfig, seed: int, losses: list | None = None) -> DriftNet:
    """Base training: dynamic part = ones and frozen; static part trained on task 0 (MSE)."""
    net = DriftNet.create(seed, task.input_channels)
    net.dynamic.set_to_ones()
    run_phase(net, Batches(task.train_voltage_v, task.train_angle_deg, config.batch_size),
              epochs=config.base_epochs, train="static", optimizer_args={"lr": config.lr},
              weights=LossWeights(1.0, 0.0, 0.0), engine=config.engine,
              on_epoch=epoch_logger(losses, 0, "base") if losses is not None else None)
    return net


def train_naive(task: Task, config: TrainingConfig, seed: int, losses: list | None = None) -> DriftNet:
    """The paper's baseline: the whole network, ordinary initialisation, trained on task 0 (MSE)."""
    net = DriftNet.create(seed, task.input_channels)
    run_phase(net, Batches(task.train_voltage_v, task.train_angle_deg, config.batch_size),
              epochs=config.baseline_epochs, train="all", optimizer_args={"lr": config.lr},
              weights=LossWeights(1.0, 0.0, 0.0), engine=config.engine,
              on_epoch=epoch_logger(losses, 0, "baseline") if losses is not None else None)
    return net


class SharedModels:
    """The models trained on task 0 once per trial: ``base()`` and ``naive()``, on first use.

    ``losses[name]`` and ``seconds[name]`` hold each one's training log and time.

    ``store``: a mapping that the jobs of one grid share (a dict in one
    process, a ``multiprocessing.Manager`` dict across a local pool of
    them, a :class:`~driftlib.cluster_store.ClusterStore` on a Dask
    cluster), and ``store_key`` this trial's key in it, unique within the
    grid. A trial whose methods are split over several jobs then trains its
    base and naive models in the first job that needs them, and the other
    jobs load them (pickled: the same bits, the same training log and
    seconds). A model not stored yet is trained here, as without a store, so
    two jobs of a local pool that need it at once both train it: that costs
    time, never a number. A store with a ``lock(key)`` (the cluster's, whose
    jobs start together) makes the second wait for the first instead.
    :meth:`memo_across_trials` shares work no seed enters with every trial
    of the grid.
    """

    def __init__(self, tasks: list[Task], config: TrainingConfig, seeds: TrialSeeds,
                 base: DriftNet | None = None, store=None, store_key=None):
        self.tasks, self.config, self.seeds = tasks, config, seeds
        self._models = {} if base is None else {"base": base}
        self.losses = {"base": []}
        self.seconds = {"base": 0.0}
        self.store, self.store_key = store, store_key

    def _locked(self, key):
        """The store's lock for ``key`` where it has one (a cluster's), else nothing to wait for."""
        lock = getattr(self.store, "lock", None)
        return lock(key) if lock is not None else contextlib.nullcontext()

    def _train(self, name, trainer):
        start = time.perf_counter()
        self.losses[name] = []
        self._models[name] = trainer(self.tasks[0], self.config, self.seeds.torch(name), self.losses[name])
        self.seconds[name] = time.perf_counter() - start

    def _get(self, name, trainer):
        if name in self._models:
            return self._models[name]
        if self.store is None or self.store_key is None:
            self._train(name, trainer)
            return self._models[name]
        key = ("model", self.store_key, name)
        with self._locked(key):
            saved = self.store.get(key)
            if saved is None:
                self._train(name, trainer)
                self.store[key] = pickle.dumps((self._models[name], self.losses[name], self.seconds[name]))
            else:
                self._models[name], self.losses[name], self.seconds[name] = pickle.loads(saved)
        return self._models[name]

    def base(self) -> DriftNet:
        """The paper's base model (static part trained, dynamic part = ones)."""
        return self._get("base", train_base)

    def naive(self) -> DriftNet:
        """The naive model (the paper's baseline)."""
        return self._get("naive", train_naive)

    def memo(self, key, make):
        """``make()`` once per trial for ``key``: what several methods of a trial train alike.

        E.g. the experts of ``driftlib`` and of its ablation that only reads
        them differently. ``key`` must say everything the result depends on.
        """
        if key not in self._models:
            self._models[key] = make()
        return self._models[key]

    def memo_across_trials(self, key, make):
        """``make()`` once per grid for ``key`` (with a ``store``; else every time): work no seed enters.

        E.g. ``ot_map``'s transport of a recording, which depends on the
        recordings alone, so every trial of a grid would compute the same
        one. ``key`` must say everything the result depends on (the
        arrays' :func:`array_digest`, not the arrays). Each call gets its
        own unpickled copy.
        """
        if self.store is None:
            return make()
        # The store's process sees only strings and bytes, so it never imports a method's class.
        key = ("across_trials", hashlib.sha256(pickle.dumps(key)).hexdigest())
        with self._locked(key):
            saved = self.store.get(key)
            if saved is None:
                saved = pickle.dumps(make())
                self.store[key] = saved
        return pickle.loads(saved)


def update_digest(digest, values) -> None:
    """Feed an array's dtype, shape and bytes to ``digest`` (a ``hashlib`` hash)."""
    values = np.ascontiguousarray(values)
    digest.update(f"{values.dtype.str}{values.shape}".encode())
    digest.update(values.tobytes())


def array_digest(values) -> str:
    """SHA-256 of an array's dtype, shape and bytes: a key for :meth:`SharedModels.memo_across_trials`."""
    digest = hashlib.sha256()
    update_digest(digest, values)
    return digest.hexdigest()


def run_method(method, tasks: list[Task], config: TrainingConfig, seed: int, trial: int = 0,
               base: DriftNet | None = None, progress=None, shared: SharedModels | None = None
               ) -> MethodResult:
    """Run a registered method (name or object) over ``tasks``; evaluate every task after each.

    ``base`` is a trained base model to start from (copied, not changed);
    ``shared`` the trial's shared models (made here when None).
    ``progress(message)`` is called once per task.

    Example
    -------
    >>> from driftlib.twin import SCENARIOS, simulate_study
    >>> import tempfile
    >>> from driftlib.study import load_study
    >>> folder = tempfile.mkdtemp()
    >>> _ = simulate_study(SCENARIOS["small"], seed=7, out=folder)
    >>> tasks = Task.from_study(load_study(folder))
    >>> res = run_method("rezero", tasks, TrainingConfig().smoke(), seed=0)
    >>> res.rmse_matrix.shape, res.labelled[1:]
    ((3, 3), [0, 0])
    """
    from .methods import get_method

    m = get_method(method) if isinstance(method, str) else method
    shared = shared or SharedModels(tasks, config, TrialSeeds(seed, trial), base=base)
    return m.run(tasks, config, shared, progress or (lambda message: None))


def random_init_rmse(tasks: list[Task], seeds: TrialSeeds) -> np.ndarray:
    """RMSE of an untrained network on every task: the reference a'_j of FWT."""
    return evaluate(DriftNet.create(seeds.torch("random_init"), tasks[0].input_channels), tasks)
