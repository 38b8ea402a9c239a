"""Tables derived from ``results.csv``: Table I, RMSE matrices, transfer metrics, ablation.

Nothing here trains or evaluates a model: every table is a view of the tidy
results (``method, trial, task, metric, value``), so a table can always be
regenerated from the one file a run wrote.

Example
-------
>>> import pandas as pd
>>> results = pd.DataFrame({"method": ["cl", "cl"], "trial": [0, 1], "task": [0, 0],
...                         "metric": ["rmse", "rmse"], "value": [2.0, 4.0]})
>>> mean_std(results, "rmse").loc[0, ["mean", "std"]].tolist()
[3.0, 1.4142135623730951]
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from .methods import method_label, method_names

__all__ = ["PAPER_TABLE1", "mean_std", "table1", "rmse_matrices", "transfer_table",
           "ablation_table", "write_table1", "write_table", "registry_order", "methods_in"]

#: Table I of the paper: RMSE (deg), mean and std over 5 runs, Exp0..Exp8.
PAPER_TABLE1 = {
    "baseline": [(1.67, 0.45), (9.85, 0.49), (17.79, 2.19), (8.53, 0.53), (11.07, 0.82),
                 (5.49, 0.34), (6.75, 0.30), (10.46, 0.97), (8.43, 0.86)],
    "tl": [(5.35, 1.74), (8.19, 1.67), (12.30, 2.15), (7.19, 1.62), (9.72, 1.98),
           (6.38, 1.44), (5.62, 1.53), (8.79, 1.70), (7.23, 1.93)],
    "cl": [(6.43, 2.02), (3.48, 1.85), (3.045, 4.31), (2.48, 1.90), (2.86, 1.83),
           (3.59, 1.52), (2.96, 2.28), (2.62, 1.66), (2.07, 2.03)],
}


def registry_order(names) -> list:
    """``names`` sorted as the registry lists methods (unregistered ones last, by name)."""
    order = {m: i for i, m in enumerate(method_names())}
    return sorted(set(names), key=lambda m: (order.get(m, len(order)), m))


def methods_in(results: pd.DataFrame, trained_after_base: bool = False) -> list:
    """The methods of a results table in registry order; optionally only those that learn after task 0.

    "Learn after task 0" is measured: the method consumed labelled samples of a later task.
    """
    methods = set(results.method) - {"random_init"}
    if trained_after_base:
        used = results[(results.metric == "labelled_samples") & (results.task > 0) & (results.value > 0)]
        methods &= set(used.method)
    return registry_order(methods)


def mean_std(results: pd.DataFrame, metric: str) -> pd.DataFrame:
    """Mean and std over trials of ``metric`` per method and task."""
    sel = results[results.metric == metric]
    return sel.groupby(["method", "task"]).value.agg(["mean", "std"]).reset_index()


def _fmt(mean, std):
    return f"{mean:.2f} ± {std:.2f}" if np.isfinite(std) else f"{mean:.2f}"


def table1(results: pd.DataFrame, methods=("baseline", "tl", "cl")) -> pd.DataFrame:
    """Final RMSE per method (rows) and task (columns), ``mean ± std``, with the paper's rows."""
    stats = mean_std(results, "rmse")
    n_tasks = int(stats.task.max()) + 1
    rows = []
    for method in methods:
        sub = stats[stats.method == method].set_index("task")
        if sub.empty:
            continue
        row = {"model": f"{method_label(method)} (driftlib)"}
        row.update({f"Exp{j}": _fmt(sub.loc[j, "mean"], sub.loc[j, "std"]) for j in range(n_tasks)})
        row["mean"] = f"{sub['mean'].mean():.2f}"
        rows.append(row)
        if method in PAPER_TABLE1 and n_tasks == len(PAPER_TABLE1[method]):
            paper = PAPER_TABLE1[method]
            prow = {"model": f"{method_label(method)} (paper)"}
            prow.update({f"Exp{j}": _fmt(*paper[j]) for j in range(n_tasks)})
            prow["mean"] = f"{np.mean([m for m, _ in paper]):.2f}"
            rows.append(prow)
    return pd.DataFrame(rows)


def rmse_matrices(results: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """Mean over trials of R[i][j] per method (rows: after task i; columns: task j)."""
    sel = results[results.metric.str.startswith("rmse_after_task_")].copy()
    sel["after_task"] = sel.metric.str.rsplit("_", n=1).str[1].astype(int)
    out = {}
    for method, g in sel.groupby("method"):
        out[method] = g.pivot_table(index="after_task", columns="task", values="value", aggfunc="mean")
    return out


def transfer_table(results: pd.DataFrame) -> pd.DataFrame:
    """BWT, FWT, forgetting and R² per method and task (mean and std over trials)."""
    parts = [mean_std(results, m).assign(metric=m) for m in ("bwt", "fwt", "forgetting", "r2")]
    return pd.concat(parts, ignore_index=True)[["method", "metric", "task", "mean", "std"]]


def ablation_table(results: pd.DataFrame) -> pd.DataFrame:
    """Overall RMSE per method: mean over tasks of the final RMSE, then mean ± std over trials."""
    sel = results[(results.metric == "rmse") & (results.method != "random_init")]
    per_trial = sel.groupby(["method", "trial"]).value.mean().reset_index()
    table = per_trial.groupby("method").value.agg(["mean", "std"]).reset_index()
    table["label"] = table.method.map(method_label)
    order = {m: i for i, m in enumerate(registry_order(table.method))}
    return table.sort_values("method", key=lambda s: s.map(order)).reset_index(drop=True)


def write_table(table: pd.DataFrame, tables_dir: str | Path, name: str) -> None:
    """``table`` as ``<name>.csv``, ``<name>.md`` and ``<name>.tex`` under ``tables_dir``."""
    out = Path(tables_dir)
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / f"{name}.csv", index=False)
    header = "| " + " | ".join(map(str, table.columns)) + " |\n|" + "---|" * len(table.columns) + "\n"
    body = "".join("| " + " | ".join(str(v) for v in row) + " |\n" for row in table.itertuples(index=False))
    (out / f"{name}.md").write_text(header + body)
    cols = "l" + "c" * (len(table.columns) - 1)
    tex = [r"\begin{tabular}{" + cols + "}", r"\hline",
           " & ".join(str(c).replace("_", r"\_") for c in table.columns) + r" \\", r"\hline"]
    tex += [" & ".join(str(v).replace("±", r"$\pm$").replace("_", r"\_") for v in row) + r" \\"
            for row in table.itertuples(index=False)]
    tex += [r"\hline", r"\end{tabular}"]
    (out / f"{name}.tex").write_text("\n".join(tex) + "\n")


def write_table1(table: pd.DataFrame, tables_dir: str | Path) -> None:
    """Table I as ``table1.csv``, ``table1.md`` and ``table1.tex``."""
    write_table(table, tables_dir, "table1")
