"""``joint``: retrained on all labelled data seen so far (the upper bound)."""
from __future__ import annotations

from ..training import Batches, LossWeights, run_phase
from .base import ContinualMethod
from .registry import register

__all__ = ["Joint"]


class Joint(ContinualMethod):
    """Cumulative joint training: on each new task, the whole network trained on every session so far.

    Source: the "cumulative" upper bound of continual learning (Avalanche's
    ``Cumulative`` strategy; De Lange et al. 2021): it keeps every labelled
    sample and continues from the current model. To keep the cost of a
    task the same as the other methods' (``adapt_epochs`` passes over the
    new task's minibatches), each step pairs one minibatch of the new task
    with one minibatch of the history (all earlier training recordings, in
    order, cycling), the history weighted by the number of earlier tasks so
    that every session counts equally in the loss. Labels: the whole
    training recording of each new session, all of them kept.
    """

    name, label, color = "joint", "Joint (all data)", "tab:brown"
    source = "De Lange et al. 2021; Avalanche Cumulative (the upper bound)"
    seconds_per_task_hint = 1.2

    def adapt(self, net, ctx):
        history = Batches.concat([ctx.batches(k) for k in range(ctx.t)])
        run_phase(net, ctx.batches(), epochs=ctx.config.adapt_epochs, train="all",
                  optimizer_args={"lr": ctx.config.lr, "weight_decay": ctx.config.weight_decay},
                  weights=LossWeights(1.0, float(ctx.t), 0.0), replay=history,
                  engine=ctx.config.engine, on_epoch=ctx.log("all"))


JOINT = register(Joint())
