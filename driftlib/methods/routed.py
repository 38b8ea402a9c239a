"""``driftlib``: one expert per session, each recording routed to its session by a signature.

Why: right after learning a session, the paper's networks err far less on
it than the final model does (one shared model serves every session, so
each adaptation moves it away from the earlier ones). Keeping one small
expert per session removes that forgetting; the question becomes which
expert to use for an unlabelled recording, which :mod:`driftlib.signature`
answers from the voltage alone (pulse levels above rest, resting level,
pulse period).

Components, each of which an ablation removes (registered beside it):

- ``experts``: one expert per session (off: a single model adapted session
  after session, which is ``tl``);
- ``routing``: each recording read by the expert of its nearest session
  (off: the latest session's expert reads everything);
- ``naive_base``: the base session is read by the naive model, the best
  model there (off: by the paper's base model);
- ``warm_start``: a new expert starts from the expert of the known session
  nearest to it (off: from the paper's base model);
- ``layers="all"``: an expert trains the whole network (``"dynamic"``:
  only TL's dynamic part).

Its label-free mode (``label_free=True``, registered as
``driftlib_label_free``) trains no expert for a new session (0 labelled
samples): a recording is read by the expert of its nearest labelled session
with its input moved so that its resting level matches that session's
(:func:`~driftlib.methods.rezero.rest_level`). With only the base labelled,
as in the benchmark's protocol, that is the naive model with re-zeroing, so
its numbers equal ``rezero``'s (a test checks it); with several labelled
sessions it re-zeroes against the nearest one instead of the base.
"""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..network import predict
from ..signature import SignatureConfig, distance, route, signature
from ..strategies import MethodResult, epoch_logger, rmse_deg
from ..training import Batches, LossWeights, run_phase
from .base import Method
from .registry import register
from .rezero import rest_level

__all__ = ["RoutedExperts", "routing_table"]


@dataclass(frozen=True)
class RoutedExperts(Method):
    """driftlib's method: one expert network per session, recordings routed by a session signature.

    Each new session trains a copy of the expert of the known session
    nearest to it (by signature) on the session's training recording (MSE,
    the paper's adaptation epochs, the whole network): that copy is the
    session's expert. The base session's expert is the naive model. A recording is read by the expert of the known session
    whose signature (:mod:`driftlib.signature`) is nearest to the
    recording's own; so at test time and on a live stream no session
    identity is needed. Source: this project (issue 11); experts-with-a-
    router is the "expert gate" idea of Aljundi et al. 2017 with a physical
    signature in place of autoencoders. Labels: the whole training recording
    of each new session, as the paper's method.
    """

    name: str = "driftlib"
    experts: bool = True
    routing: bool = True
    naive_base: bool = True
    # Chosen on validation splits of the training recordings of the twin's
    # default study and Berkeley 2.27 (driftlib.validation.sweep, last 25 %,
    # 1 trial; geometric mean of the drifted RMSE over the two): from the
    # base, dynamic part 4.57; warm start 4.89; whole network 4.04; warm
    # start and whole network 3.81.
    warm_start: bool = True     # a new expert starts from the nearest known session's expert
    layers: str = "all"         # what an expert trains: "all" or "dynamic" (TL's part)
    label_free: bool = False    # no expert for a new session; read re-zeroed by its nearest labelled one
    rest_quantile: float = 0.1  # label-free: the fraction of a recording read as being at rest (as rezero)
    signature_config: SignatureConfig = field(default_factory=SignatureConfig)  # its counts at 30 Hz
    label: str = "driftlib (routed experts)"
    color: str = "black"
    source: str = "this project; expert gate after Aljundi et al. 2017"

    def labelled_samples_per_session(self, config):
        return 0 if self.label_free else config.max_samples

    def __post_init__(self):
        if self.layers not in ("dynamic", "all"):
            raise ValueError(f"RoutedExperts.layers must be 'dynamic' or 'all', got {self.layers!r}")
        if not 0 < self.rest_quantile < 1:
            raise ValueError(f"RoutedExperts.rest_quantile must be in ]0, 1[, got {self.rest_quantile!r}")

    @property
    def seconds_per_task_hint(self) -> float:
        """Untied experts (descended from the naive model) train about three times slower than tied ones."""
        if self.label_free:
            return 0.0
        if self.layers == "dynamic":
            return 1.25
        untied = self.naive_base and (self.warm_start or not self.experts)
        return 2.1 if untied else 0.65

    def _signatures_at(self, sample_rate_hz: float) -> SignatureConfig:
        """The signature's settings, whose counts are set for 30 Hz, at ``sample_rate_hz``."""
        return self.signature_config.at_sample_rate(sample_rate_hz)

    def _train_expert(self, start, task, config, losses, t):
        net = copy.deepcopy(start)
        run_phase(net, Batches(task.train_voltage_v, task.train_angle_deg, config.batch_size),
                  epochs=config.adapt_epochs, train=self.layers,
                  optimizer_args={"lr": config.lr, "weight_decay": config.weight_decay},
                  weights=LossWeights(1.0, 0.0, 0.0), engine=config.engine,
                  on_epoch=epoch_logger(losses, t, "expert"))
        return net

    def _shared_expert(self, lineage, start, task, config, shared, t):
        """``(expert, its training log, its training seconds)``, trained once per trial for ``lineage``.

        An expert is fixed by what it was copied from and what it trained
        on: ``lineage`` is the model of task 0 it descends from (``"naive"``
        or ``"base"``), then the task of each training on the way, and what
        the trainings train (``layers``). The variants meet on such paths:
        every one that starts from the naive model trains the same first
        expert, and ``driftlib`` and its one-model ablation go on together
        while each session's nearest known one is the one just before it.
        Training has no randomness (the minibatches are consecutive, in
        order), so a copy from the memo is the expert the variant would
        have trained itself, to the bit.
        """
        def train():
            rows, begin = [], time.perf_counter()
            net = self._train_expert(start, task, config, rows, t)
            return net, rows, time.perf_counter() - begin

        return shared.memo(("expert", config, self.layers) + lineage, train)

    def _train_experts(self, tasks, config, shared):
        """Every session's expert and signature, with the training log and seconds per task.

        Without per-session experts, "expert" ``t`` is the one model as it
        stands after task ``t``. A task's seconds are the expert's training
        time, whichever variant of the trial trained it first, plus its routing.
        """
        # The paper's base model is trained only where it is used: as the base
        # session's expert, or as every new expert's start without the warm start.
        starts = ["naive"] if self.naive_base else ["base"]
        if self.experts and not self.warm_start and not self.label_free:
            starts = sorted(set(starts) | {"base"})
        models = {name: getattr(shared, name)() for name in starts}
        base = models.get("base")
        losses = [row for name in starts for row in shared.losses[name]]
        experts = {0: models["naive" if self.naive_base else "base"]}
        lineages = {0: ("naive" if self.naive_base else "base",)}
        sig_config = self._signatures_at(config.sample_rate_hz)
        signatures = {0: signature(tasks[0].train_voltage_v, sig_config)}
        seconds = [sum(shared.seconds[name] for name in starts)]
        if self.label_free:  # no labels after the base: the base session's expert is the only one
            return experts, signatures, losses, seconds
        for t in range(1, len(tasks)):
            start = time.perf_counter()
            if not self.experts:
                k = t - 1
            elif self.warm_start:
                k = route(signature(tasks[t].train_voltage_v, sig_config), signatures, sig_config)
            else:
                k = None  # the paper's base model
            origin, lineage = (base, ("base",)) if k is None else (experts[k], lineages[k])
            lineages[t] = lineage + (t,)
            routed = time.perf_counter()
            experts[t], rows, train_seconds = self._shared_expert(lineages[t], origin, tasks[t], config, shared, t)
            after = time.perf_counter()
            losses.extend(rows)
            signatures[t] = signature(tasks[t].train_voltage_v, sig_config)
            seconds.append((routed - start) + train_seconds + (time.perf_counter() - after))
        return experts, signatures, losses, seconds

    def _reader(self, signatures, t: int, voltage_v, sig_config: SignatureConfig) -> int:
        """Which expert reads a recording after task ``t``."""
        if self.label_free:
            t = max(signatures)  # the latest labelled session (the base, in the benchmark's protocol)
        if not (self.experts and self.routing):
            return t
        known = {k: signatures[k] for k in range(t + 1)}
        return route(signature(voltage_v, sig_config), known, sig_config)

    def _read(self, experts, k, tasks, voltage_v):
        """Expert ``k``'s reading of a recording; label-free, re-zeroed against session ``k``'s rest."""
        if self.label_free:
            rest = rest_level(experts[k], tasks[k].train_voltage_v, self.rest_quantile)
            voltage_v = np.asarray(voltage_v, float)
            voltage_v = voltage_v - (rest_level(experts[k], voltage_v, self.rest_quantile) - rest)
        return predict(experts[k], voltage_v)

    def shared_work(self):
        # The ablation that only reads the experts differently trains the same ones: train them once.
        return ("routed_experts", self.experts, self.naive_base, self.warm_start, self.layers,
                self.label_free, self.signature_config)

    def related_work(self):
        # The variants whose experts train the same layers meet on some experts (_shared_expert).
        return ("routed_experts", self.layers, self.label_free)

    def run(self, tasks, config, shared, progress):
        experts, signatures, losses, seconds = shared.memo(
            (self.shared_work(), config), lambda: self._train_experts(tasks, config, shared))
        n = len(tasks)
        matrix = np.zeros((n, n))
        routes = []
        sig_config = self._signatures_at(config.sample_rate_hz)
        for t in range(n):
            row, predictions, read_seconds = [], [], []
            for task in tasks:
                start = time.perf_counter()
                row.append(self._reader(signatures, t, task.test_voltage_v, sig_config))
                predictions.append(self._read(experts, row[-1], tasks, task.test_voltage_v))
                read_seconds.append(time.perf_counter() - start)
            routes.append(row)
            matrix[t] = [rmse_deg(pred, task.test_angle_deg) for pred, task in zip(predictions, tasks)]
            if t > 0 and not self.label_free:
                progress(f"{self.name}: task {t} expert trained in {seconds[t]:.1f} s, "
                         f"RMSE on it {matrix[t, t]:.2f} deg")
        if self.label_free:  # a later task's seconds: routing, re-zeroing and reading it (as rezero's)
            seconds = list(seconds[:1]) + read_seconds[1:]
        right = sum(k == j for j, k in enumerate(routes[-1]))
        progress(f"{self.name}: the final model reads {right} of {n} test recordings with their own session's expert")
        labelled = [len(task.train_angle_deg) if t == 0 or not self.label_free else 0
                    for t, task in enumerate(tasks)]
        # What a saved model keeps: every expert's weights, by session (its saved sessions give the signatures).
        final = {"model": experts[max(experts)], "buffer": None, "gate": None,
                 "state": {"experts": {k: net.state_dict() for k, net in experts.items()}}}
        return MethodResult(self.name, matrix, predictions, list(losses), [], list(seconds), labelled,
                            final=final, routes=routes)

    # A saved model (driftlib.saved_model) of this method: reading and learning -------------------------
    def reader_saved(self, model, voltage_v, partial: bool = False):
        """``(network, input offset, session)`` that reads ``voltage_v`` (a recording, or a stream's window).

        The expert of the saved session whose signature is nearest (the
        latest expert without routing; ``partial``: ``voltage_v`` is a
        stream's window, see :func:`driftlib.signature.distance`);
        label-free, the offset moves the window's rest level onto that
        session's.
        """
        experts = model.experts()
        if self.routing and self.experts:
            k = self._route_saved(model, experts, voltage_v, partial)
        else:
            k = max(experts)
        offset = np.zeros(model.input_channels)
        if self.label_free:
            q = self.rest_quantile
            offset = offset + (rest_level(experts[k], voltage_v, q)
                               - rest_level(experts[k], model.sessions[k].train_voltage_v, q))
        return experts[k], offset, k

    def _route_saved(self, model, experts, voltage_v, partial: bool = False) -> int:
        """The saved session with an expert whose training recording's signature is nearest ``voltage_v``'s."""
        sig_config = self._signatures_at(model.sample_rate_hz)  # as LiveSession takes its windows
        known = {k: signature(model.sessions[k].train_voltage_v, sig_config) for k in experts}
        return route(signature(voltage_v, sig_config), known, sig_config, partial)

    def signature_distances_saved(self, model, voltage_v) -> dict:
        """Session index -> distance of ``voltage_v``'s signature to that session's training recording's.

        The distances :meth:`reader_saved` routes a whole recording by (the
        nearest is the session it reads with, when the method routes).
        """
        sig_config = self._signatures_at(model.sample_rate_hz)
        sig = signature(voltage_v, sig_config)
        return {k: distance(sig, signature(model.sessions[k].train_voltage_v, sig_config), sig_config)
                for k in model.experts()}

    @property
    def can_learn_saved(self) -> bool:
        """A saved model of it can learn a new session: it trains experts, and keeps what they start from."""
        return not self.label_free and (self.warm_start or not self.experts)

    def learn_saved(self, model, task) -> bool:
        """One more labelled session for a saved model: its expert, started as during ``fit``."""
        if not self.can_learn_saved:
            raise ValueError(f"{self.name} does not learn from labels after the base" if self.label_free else
                             f"{self.name} starts each expert from the paper's base model, which a saved "
                             "model does not keep")
        experts = model.experts()
        if self.experts:
            origin = experts[self._route_saved(model, experts, task.train_voltage_v)]
        else:
            origin = experts[max(experts)]
        t = len(model.sessions)
        expert = self._train_expert(origin, task, model.config, [], t)
        model.sessions.append(task)
        model.learnt.append(True)
        model.state["experts"][t] = expert.state_dict()
        model.net = expert
        return True



def routing_table(result: MethodResult, tasks, reference: MethodResult | None = None) -> pd.DataFrame:
    """Which session's expert read each test recording at the end, and what it cost.

    One row per test recording: its session (task and experiment), the
    session whose expert read it, whether that is its own, the final RMSE,
    the RMSE right after its own session was learnt (``R[j][j]``), and with
    ``reference`` (another method's result on the same tasks) that method's
    final RMSE beside it.

    Example
    -------
    >>> from driftlib.strategies import MethodResult
    >>> import numpy as np
    >>> class T:  # two sessions; the final model read recording 1 with session 0's expert
    ...     def __init__(self, e): self.experiment = e
    >>> res = MethodResult("driftlib", np.array([[1.0, 5.0], [1.0, 4.0]]), [], [], [], [0, 0], [0, 0],
    ...                    routes=[[0, 0], [0, 0]])
    >>> routing_table(res, [T("a"), T("b")])[["experiment", "read_by", "own_expert"]].values.tolist()
    [['a', 'a', True], ['b', 'a', False]]
    """
    final = result.routes[-1]
    rows = []
    for j, task in enumerate(tasks):
        row = {"task": j, "experiment": task.experiment, "read_by": tasks[final[j]].experiment,
               "own_expert": final[j] == j, "rmse_final_deg": float(result.rmse_matrix[-1, j]),
               "rmse_after_own_session_deg": float(result.rmse_matrix[j, j])}
        if reference is not None:
            row[f"{reference.method}_final_deg"] = float(reference.rmse_matrix[-1, j])
        rows.append(row)
    return pd.DataFrame(rows)

DRIFTLIB = register(RoutedExperts())
register(RoutedExperts(name="driftlib_no_routing", routing=False,
                       label="driftlib - routing (latest expert)", color="dimgray"))
register(RoutedExperts(name="driftlib_no_experts", experts=False,
                       label="driftlib - experts (one model)", color="silver"))
register(RoutedExperts(name="driftlib_no_naive_base", naive_base=False,
                       label="driftlib - naive base", color="darkgray"))
register(RoutedExperts(name="driftlib_no_warm_start", warm_start=False,
                       label="driftlib - warm start", color="gainsboro"))
register(RoutedExperts(name="driftlib_dynamic_only", layers="dynamic",
                       label="driftlib - whole-network experts", color="lightgray"))
register(RoutedExperts(name="driftlib_label_free", label_free=True,
                       label="driftlib, label-free mode", color="olivedrab"))
