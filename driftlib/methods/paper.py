"""The paper's four methods (Kushawaha et al., RoboSoft 2025, Table I and Fig. 9).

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

The adaptive phase follows the paper's text by default (``variant="paper"``):
``static_epochs`` of the static part alone on the new signal (MSE, its own
Adam without weight decay), then ``adapt_epochs - static_epochs`` of the
dynamic part with replay and LwF (its own Adam with weight decay). The
authors' script (``variant="authors"``) instead trains both parts together
with one Adam (weight decay on both) and the full loss for the first
``static_epochs``, then freezes the static part and continues the same
optimiser on the dynamic part.
"""
from __future__ import annotations

import copy

import numpy as np

from ..network import predict
from ..strategies import MethodResult, evaluate
from ..training import LossWeights, run_phase
from .base import ContinualMethod, Method
from .registry import register

__all__ = ["Baseline", "TransferLearning", "ReplayRegularisation", "ContinualLearning"]

MSE_ONLY = LossWeights(1.0, 0.0, 0.0)


def _dynamic_args(config):
    return {"lr": config.lr, "weight_decay": config.weight_decay}


class Baseline(Method):
    """The naive model: the whole network trained on task 0 only, then never again.

    Source: the paper's "baseline model" (Sec. V-B). Labels: none after the base.
    """

    name, label, color = "baseline", "Baseline", "tab:green"
    source = "Kushawaha et al. 2025, baseline model"
    seconds_per_task_hint = 0.0

    def labelled_samples_per_session(self, config):
        return 0

    def run(self, tasks, config, shared, progress):
        net = shared.naive()
        n = len(tasks)
        row = evaluate(net, tasks)  # never trained again: every row is the same
        progress(f"{self.name}: task 0 trained in {shared.seconds['naive']:.1f} s")
        return MethodResult(self.name, np.tile(row, (n, 1)), [predict(net, t.test_voltage_v) for t in tasks],
                            list(shared.losses["naive"]), [], [shared.seconds["naive"]] + [0.0] * (n - 1),
                            [len(tasks[0].train_angle_deg)] + [0] * (n - 1),
                            final={"model": net, "state": {}, "buffer": None, "gate": None})


class TransferLearning(ContinualMethod):
    """Static part frozen after the base; the dynamic part trained on each new task alone (MSE).

    Source: Thuruthel et al. 2020 (RoboSoft), as benchmarked by the paper.
    Labels: the whole training recording of each new session.
    """

    name, label, color = "tl", "TL", "tab:orange"
    source = "Thuruthel et al. 2020, transfer learning"
    seconds_per_task_hint = 0.1

    def adapt(self, net, ctx):
        run_phase(net, ctx.batches(), epochs=ctx.config.adapt_epochs, train="dynamic",
                  optimizer_args=_dynamic_args(ctx.config), weights=MSE_ONLY,
                  engine=ctx.config.engine, on_epoch=ctx.log("dynamic"))


class ReplayRegularisation(ContinualMethod):
    """The paper's ablation "RR - adaptive": the whole network trained with replay and LwF.

    Source: Kushawaha et al. 2025, Fig. 9. Labels: the whole training
    recording of each session the drift gate lets through.
    """

    name, label, color = "rr_no_adaptive", "RR - adaptive", "tab:purple"
    source = "Kushawaha et al. 2025, ablation (Fig. 9)"
    seconds_per_task_hint = 1.2
    uses_gate = True

    def adapt(self, net, ctx):
        previous = copy.deepcopy(net)
        run_phase(net, ctx.batches(), epochs=ctx.config.adapt_epochs, train="all",
                  optimizer_args=_dynamic_args(ctx.config), weights=ctx.config.loss,
                  replay=ctx.buffer.batches(), previous=previous, engine=ctx.config.engine,
                  on_epoch=ctx.log("all"))


class ContinualLearning(ContinualMethod):
    """The paper's method: drift gate, brief static retraining, dynamic part with replay and LwF.

    Source: Kushawaha et al. 2025, Sec. III ("RR + adaptive training").
    Labels: the whole training recording of each session the gate lets through.
    """

    name, label, color = "cl", "CL (RR + adaptive)", "tab:blue"
    source = "Kushawaha et al. 2025, the proposed method"
    seconds_per_task_hint = 0.2
    uses_gate = True

    def adapt(self, net, ctx):
        cfg, batches = ctx.config, ctx.batches()
        previous, replay = copy.deepcopy(net), ctx.buffer.batches()
        if cfg.variant == "paper":
            run_phase(net, batches, epochs=cfg.static_epochs, train="static",
                      optimizer_args={"lr": cfg.lr}, weights=MSE_ONLY,
                      engine=cfg.engine, on_epoch=ctx.log("static"))
            run_phase(net, batches, epochs=cfg.adapt_epochs - cfg.static_epochs, train="dynamic",
                      optimizer_args=_dynamic_args(cfg), weights=cfg.loss, replay=replay,
                      previous=previous, engine=cfg.engine, on_epoch=ctx.log("dynamic"))
        else:  # "authors" (TrainingConfig refuses any other value)
            opt = run_phase(net, batches, epochs=cfg.static_epochs, train="all",
                            optimizer_args=_dynamic_args(cfg), weights=cfg.loss, replay=replay,
                            previous=previous, engine=cfg.engine, on_epoch=ctx.log("both"))
            run_phase(net, batches, epochs=cfg.adapt_epochs - cfg.static_epochs, train="dynamic",
                      optimizer=opt, weights=cfg.loss, replay=replay, previous=previous,
                      engine=cfg.engine, on_epoch=ctx.log("dynamic"))


BASELINE = register(Baseline())
TL = register(TransferLearning())
RR_NO_ADAPTIVE = register(ReplayRegularisation())
CL = register(ContinualLearning())
