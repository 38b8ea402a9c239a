"""Figures of the study and of the hysteresis analysis (the paper's Figs. 2 and 3).

Every function draws onto a new figure, saves it when ``path`` is given
(PNG, parent folders created) and returns the figure, so a notebook shows
it and the run keeps it as a file.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

__all__ = ["save", "plot_voltage", "plot_signal_distribution", "plot_loop_areas", "plot_loops", "plot_live_session",
           "plot_shape_comparison"]

#: The authors' published figures that :func:`plot_shape_comparison` puts beside a study.
AUTHOR_FIGURES = ("fig_hysteresis_loops_all_experiments.png", "fig_sensor_voltage_all_experiments.png")


def save(fig, path: str | Path | None):
    """Save ``fig`` as ``path`` (creating folders) and return it."""
    if path is not None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=120, bbox_inches="tight")
    return fig


def _draw_voltage(ax, recordings: dict[str, pd.DataFrame], legend_fontsize: int = 7):
    for exp_id, df in recordings.items():
        ax.plot(df["voltage_v"].to_numpy(), lw=0.8, label=f"exp {exp_id}")
    ax.set(xlabel="sample", ylabel="sensor voltage (V)")
    ax.legend(ncol=3, fontsize=legend_fontsize)


def _draw_loop(ax, df: pd.DataFrame):
    ax.plot(df["voltage_v"], df["angle_deg"], lw=0.7, color="slategray")


def plot_voltage(recordings: dict[str, pd.DataFrame], path=None):
    """Sensor voltage against sample index, all experiments overlaid."""
    fig, ax = plt.subplots(figsize=(8, 4))
    _draw_voltage(ax, recordings)
    return save(fig, path)


def plot_signal_distribution(recordings: dict[str, pd.DataFrame], path=None, base: str | None = None):
    """Violin plot of the sensor voltage per experiment (the paper's Fig. 2)."""
    ids = list(recordings)
    fig, ax = plt.subplots(figsize=(7, 4))
    parts = ax.violinplot([recordings[e]["voltage_v"].to_numpy() for e in ids],
                          showmedians=True, showextrema=True)
    for body, exp_id in zip(parts["bodies"], ids):
        body.set_alpha(0.6 if exp_id != base else 0.9)
    ax.set_xticks(range(1, len(ids) + 1), [f"{e}{' (base)' if e == base else ''}" for e in ids])
    ax.set(xlabel="experiment", ylabel="sensor voltage (V)",
           title="Distribution of the sensor signal per experiment")
    return save(fig, path)


def plot_loop_areas(table: pd.DataFrame, path=None):
    """Bar chart of the loop area per experiment, the base highlighted (the paper's Fig. 3)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    colors = ["tab:red" if b else "tab:gray" for b in table["is_base"]]
    ax.bar(table["experiment"].astype(str), table["loop_area_v_deg"], color=colors)
    ax.set(xlabel="experiment", ylabel="loop area ∫V dθ (V·deg)",
           title="Hysteresis area per experiment (red: base)")
    return save(fig, path)


def plot_loops(recordings: dict[str, pd.DataFrame], path=None, ncols: int = 5):
    """Angle against voltage per experiment: the hysteresis loops."""
    ids = list(recordings)
    nrows = -(-len(ids) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols, 2.8 * nrows), squeeze=False)
    for ax, exp_id in zip(axes.flat, ids):
        _draw_loop(ax, recordings[exp_id])
        ax.set_title(f"experiment {exp_id}", fontsize=9)
    for ax in axes.flat[len(ids):]:
        ax.axis("off")
    for ax in axes[:, 0]:
        ax.set_ylabel("bending angle (deg)")
    for ax in axes[-1, :]:
        ax.set_xlabel("sensor voltage (V)")
    fig.tight_layout()
    return save(fig, path)


def plot_shape_comparison(recordings: dict[str, pd.DataFrame], reference_dir=None, path=None,
                          experiments: int = 4):
    """A study's loops and voltage traces above the authors' published figures.

    The top row draws the loops of the first ``experiments`` recordings
    (angle against voltage, as the authors plot them) and every voltage trace
    overlaid; the bottom row shows the authors' loop and voltage figures from
    ``reference_dir`` when they are there, so shapes can be compared by eye.
    """
    ids = list(recordings)[:experiments]
    refs = [Path(reference_dir) / name for name in AUTHOR_FIGURES] if reference_dir else []
    refs = [r for r in refs if r.is_file()]
    nrows = 2 if refs else 1
    fig = plt.figure(figsize=(4.0 * (len(ids) + 2), 3.6 + 5.8 * (nrows - 1)))
    grid = fig.add_gridspec(nrows, len(ids) + 2, height_ratios=[1.0, 1.6][:nrows])
    for k, exp_id in enumerate(ids):
        ax = fig.add_subplot(grid[0, k])
        _draw_loop(ax, recordings[exp_id])
        ax.set(title=f"twin: experiment {exp_id}", xlabel="sensor voltage (V)",
               ylabel="bending angle (deg)" if k == 0 else None)
    ax = fig.add_subplot(grid[0, len(ids):])
    _draw_voltage(ax, recordings, legend_fontsize=6)
    ax.set_title("twin: sensor voltage")
    if refs:
        spans = [grid[1, :len(ids)], grid[1, len(ids):]]
        for span, ref in zip(spans, refs):
            ax = fig.add_subplot(span)
            ax.imshow(plt.imread(ref))
            ax.set_title(f"authors: {ref.name}", fontsize=9)
            ax.axis("off")
    fig.tight_layout()
    return save(fig, path)


def plot_live_session(stream: pd.DataFrame, truth_deg=None, threshold_v: float | None = None, path=None):
    """A live session (the output of :func:`driftlib.live.run_live`): estimate, truth, gate, events.

    Top: the estimated angle beside ``truth_deg`` (the emulated rig's true
    angle, or the camera's) and beside the camera column when there is one.
    Bottom: the gate's distance against its threshold. Events (board
    restarts, drift alarms, adaptations) are vertical lines on both.
    """
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True, height_ratios=[2, 1])
    t = stream["time_s"].to_numpy()
    if truth_deg is not None:
        top.plot(t, truth_deg[: len(t)], color="black", lw=1.0, label="true angle")
    if stream["angle_deg_camera"].notna().any():
        top.plot(t, stream["angle_deg_camera"], color="tab:gray", lw=0.8, ls=":", label="camera")
    top.plot(t, stream["angle_deg_estimate"], color="tab:blue", lw=1.0, label="estimate (no camera)")
    top.set(ylabel="tip angle (deg)")
    gate = stream.dropna(subset=["gate_distance_v"])
    bottom.plot(gate["time_s"], gate["gate_distance_v"], color="tab:purple", lw=1.0, label="gate distance")
    if threshold_v is not None:
        bottom.axhline(threshold_v, color="tab:red", ls="--", lw=1.0, label="threshold")
    bottom.set(xlabel="time (s)", ylabel="distance to the\nlearnt signals (V)")
    events = stream[stream["event"].fillna("").astype(str) != ""]
    for ax in (top, bottom):
        for _, row in events.iterrows():
            ax.axvline(row["time_s"], color="tab:orange", lw=1.0, alpha=0.8)
        ax.legend(fontsize=7, loc="upper right")
    for _, row in events.iterrows():
        top.annotate(str(row["event"])[:40], (row["time_s"], top.get_ylim()[1]), fontsize=7, rotation=90,
                     va="top", ha="right", color="tab:orange")
    return save(fig, path)
