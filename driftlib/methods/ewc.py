"""``ewc``: elastic weight consolidation for regression."""
from __future__ import annotations

from dataclasses import dataclass

import torch

from ..training import LossWeights, QuadraticAnchor, run_phase
from .base import ContinualMethod
from .registry import register

__all__ = ["EWC", "diagonal_fisher"]


def diagonal_fisher(net, batches) -> list[torch.Tensor]:
    """Mean over minibatches of the squared gradient of the MSE, per parameter.

    For a Gaussian likelihood with fixed variance the Fisher information is
    proportional to the squared gradient of the squared error, so this is
    the (empirical, diagonal) Fisher of regression up to a constant that the
    penalty weight absorbs.
    """
    params = list(net.parameters())
    for p in params:
        p.requires_grad_(True)
    fisher = [torch.zeros_like(p) for p in params]
    for x, y in zip(batches.x, batches.y):
        net.zero_grad()
        torch.mean((net(x) - y) ** 2).backward()
        for f, p in zip(fisher, params):
            f.add_(p.grad.detach() ** 2)
    net.zero_grad()
    return [f / len(batches) for f in fisher]


@dataclass(frozen=True)
class EWC(ContinualMethod):
    """Online EWC: the whole network trained on each new task, MSE plus a quadratic anchor.

    Source: Kirkpatrick et al. 2017 (PNAS), in its online form (Schwarz et
    al. 2018): after each task the diagonal Fisher of that task is added to
    the running sum and the anchor moves to the new parameters; training on
    task t minimises ``MSE + penalty_weight / 2 * sum_i F_i (theta_i - theta*_i)^2``.
    Avalanche's EWC computes importances from any criterion, so this is the
    same idea with MSE. Starts from the paper's base model, like ``finetune``.
    Labels: the whole training recording of each new session.

    penalty_weight : lambda, in deg^-2 relative to the MSE in deg^2 (the
        Fisher is in deg^2 per unit parameter^2). The default was chosen on
        the twin's training recordings only (README, "Results on the embedded default study").
    """

    penalty_weight: float = 100.0

    name, label, color = "ewc", "EWC", "tab:gray"
    source = "Kirkpatrick et al. 2017; Schwarz et al. 2018 (online EWC)"
    seconds_per_task_hint = 0.7

    def __post_init__(self):
        if not self.penalty_weight >= 0:
            raise ValueError(f"EWC.penalty_weight must be >= 0, got {self.penalty_weight!r}")

    def _consolidate(self, net, ctx):
        fisher = diagonal_fisher(net, ctx.batches())
        total = ctx.state.get("fisher")
        ctx.state["fisher"] = fisher if total is None else [a + b for a, b in zip(total, fisher)]
        ctx.state["anchor"] = [p.detach().clone() for p in net.parameters()]

    def begin(self, net, ctx):
        self._consolidate(net, ctx)

    def adapt(self, net, ctx):
        penalty = QuadraticAnchor(self.penalty_weight, ctx.state["fisher"], ctx.state["anchor"])
        run_phase(net, ctx.batches(), epochs=ctx.config.adapt_epochs, train="all",
                  optimizer_args={"lr": ctx.config.lr, "weight_decay": ctx.config.weight_decay},
                  weights=LossWeights(1.0, 0.0, 0.0), engine=ctx.config.engine,
                  on_epoch=ctx.log("all"), penalty=penalty)
        self._consolidate(net, ctx)


EWC_METHOD = register(EWC())
