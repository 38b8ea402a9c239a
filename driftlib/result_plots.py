"""Figures of the methods' results (the paper's Figs. 5-9 and the loss curves).

Each reads the tidy tables a run wrote (``results.csv``, predictions, loss
curves), draws a new figure, saves it when ``path`` is given and returns it.
"""
from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from .methods import method_color, method_label
from .plots import save
from .tables import ablation_table, mean_std

__all__ = ["plot_predictions", "plot_bwt_forgetting", "plot_fwt", "plot_r2", "plot_ablation",
           "plot_loss_curves"]


def plot_predictions(predictions: pd.DataFrame, experiments, methods=("baseline", "cl"),
                     path=None, ncols: int = 3):
    """Prediction against truth per task; line = mean over trials, band = min..max (Fig. 5)."""
    n = int(predictions.task.max()) + 1
    nrows = -(-n // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5 * ncols, 2.6 * nrows), squeeze=False)
    for j, ax in zip(range(n), axes.flat):
        sub = predictions[predictions.task == j]
        truth = sub[(sub.method == sub.method.iloc[0]) & (sub.trial == sub.trial.min())]
        ax.plot(truth["sample"], truth.truth_deg, color="k", lw=0.9, label="ground truth")
        for method in methods:
            m = sub[sub.method == method].pivot_table(index="sample", columns="trial", values="pred_deg")
            if m.empty:
                continue
            ax.plot(m.index, m.mean(axis=1), color=method_color(method), lw=0.9,
                    ls="--" if method == "baseline" else "-", label=method_label(method))
            ax.fill_between(m.index, m.min(axis=1), m.max(axis=1), color=method_color(method), alpha=0.2)
        ax.set_title(f"task {j} (experiment {experiments[j]}){' - base' if j == 0 else ''}", fontsize=9)
        ax.set_ylabel("angle (deg)")
    for ax in axes.flat[n:]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    fig.tight_layout()
    return save(fig, path)


def _bars(ax, table, methods, ylabel):
    width = 0.8 / max(len(methods), 1)
    for k, method in enumerate(methods):
        sub = table[table.method == method]
        ax.bar(sub.task + (k - (len(methods) - 1) / 2) * width, sub["mean"], width,
               yerr=sub["std"], color=method_color(method), label=method_label(method), capsize=2)
    ax.axhline(0, color="k", lw=0.6)
    ax.set(xlabel="task", ylabel=ylabel)
    ax.legend(fontsize=7)


def plot_bwt_forgetting(results: pd.DataFrame, methods=("cl",), path=None):
    """BWT at the end of each task and forgetting after the last task (Fig. 6)."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.6))
    _bars(a, mean_std(results, "bwt"), methods, "BWT (deg RMSE; < 0 is good)")
    _bars(b, mean_std(results, "forgetting"), methods, "forgetting (deg RMSE)")
    fig.tight_layout()
    return save(fig, path)


def plot_fwt(results: pd.DataFrame, methods=("cl",), path=None):
    """FWT per task, R[j-1][j] - a'_j (Fig. 7)."""
    fig, ax = plt.subplots(figsize=(6, 3.6))
    _bars(ax, mean_std(results, "fwt"), methods, "FWT (deg RMSE; < 0 is good)")
    return save(fig, path)


def plot_r2(results: pd.DataFrame, methods=("baseline", "tl", "cl"), path=None):
    """R² of the final model per task (Fig. 8)."""
    fig, ax = plt.subplots(figsize=(8, 3.6))
    _bars(ax, mean_std(results, "r2"), methods, "R²")
    return save(fig, path)


def plot_ablation(results: pd.DataFrame, path=None):
    """Overall RMSE per method, mean ± std over trials (Fig. 9)."""
    table = ablation_table(results)
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.bar(table.label, table["mean"], yerr=table["std"], capsize=3,
           color=[method_color(m) for m in table.method])
    ax.set(ylabel="overall RMSE (deg)")
    ax.tick_params(axis="x", labelsize=8)
    return save(fig, path)


def plot_loss_curves(losses: pd.DataFrame, methods=("baseline", "cl"), path=None):
    """Training loss per epoch: the base / baseline on task 0 and the adaptation of later tasks."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.6))
    for method in methods:
        sub = losses[(losses.method == method) & (losses.task == 0)]
        curve = sub.groupby("epoch").loss.mean()
        a.plot(curve.index, curve.values, color=method_color(method), label=method_label(method))
        later = losses[(losses.method == method) & (losses.task > 0)]
        for task, g in later.groupby("task"):
            c = g.groupby(["phase", "epoch"], sort=False).loss.mean().to_numpy()
            b.plot(np.arange(len(c)), c, lw=0.8, alpha=0.8, color=method_color(method))
    a.set(yscale="log", xlabel="epoch", ylabel="loss (deg²)", title="task 0")
    b.set(yscale="log", xlabel="epoch within task", ylabel="loss", title="later tasks")
    a.legend(fontsize=7)
    fig.tight_layout()
    return save(fig, path)
