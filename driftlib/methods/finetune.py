"""``finetune``: the whole network trained on each new task, MSE only.

The lower bound of continual learning: no replay, no regularisation, no
gate; each session overwrites what the previous ones taught.
"""
from __future__ import annotations

from ..training import LossWeights, run_phase
from .base import ContinualMethod
from .registry import register

__all__ = ["FineTune"]


class FineTune(ContinualMethod):
    """Naive fine-tuning: from the paper's base model, the whole network trained on each new task (MSE).

    Source: the standard lower bound of continual learning ("naive" strategy
    in Avalanche; De Lange et al. 2021). It starts from the same base model
    as ``tl``, ``rr_no_adaptive`` and ``cl``, so it is ``rr_no_adaptive``
    without replay and LwF. Labels: the whole training recording of each
    new session.
    """

    name, label, color = "finetune", "Fine-tune", "tab:red"
    source = "De Lange et al. 2021 (naive fine-tuning, the lower bound)"
    seconds_per_task_hint = 0.65

    def adapt(self, net, ctx):
        run_phase(net, ctx.batches(), epochs=ctx.config.adapt_epochs, train="all",
                  optimizer_args={"lr": ctx.config.lr, "weight_decay": ctx.config.weight_decay},
                  weights=LossWeights(1.0, 0.0, 0.0), engine=ctx.config.engine,
                  on_epoch=ctx.log("all"))


FINETUNE = register(FineTune())
