"""Is one method's lower error larger than chance? Paired tests over a study's drifted sessions.

The comparison (:mod:`driftlib.comparison`) gives mean ± std over trials,
as the paper's Table I does. A std over trials measures how much a method's
training varies, not whether it would still win on new sessions: for that
the units are the sessions, each a restart of the rig. So for a reference
method and every other method, per study:

- each drifted session's final RMSE (tasks 1.., ``rmse`` of the results
  table) is averaged over trials, for both methods: one pair per session;
- ``reference_better``: on how many of the ``sessions`` the reference errs less;
- ``median_ratio``: the median over sessions of reference RMSE / method RMSE
  (below 1: the reference errs less);
- ``mean_difference`` and its 95 % t-interval (``ci_low``, ``ci_high``):
  method RMSE minus reference RMSE, in the study's target unit (above 0:
  the reference errs less);
- ``p_value``: the two-sided Wilcoxon signed-rank test of the differences
  (``scipy.stats.wilcoxon``; sessions where the two are equal are dropped,
  as its ``zero_method="wilcox"`` does), and ``p_value_bh``: adjusted for the
  study's several comparisons by Benjamini-Hochberg
  (``scipy.stats.false_discovery_control``);
- ``smallest_p``: the smallest p-value the test can give with that many
  sessions, ``2 / 2**n``: with 4 sessions (Thuruthel's) it is 0.125, so no
  difference there can be significant at 5 %, however large;
- ``trials_reference_better``: in how many trials (a trial is one seed, the
  same for every method) the reference's mean over the drifted sessions is
  lower, out of ``trials``.

Example
-------
>>> import pandas as pd
>>> rows = [(m, tr, j, "rmse", (1.0 if m == "a" else 2.0) + j + 0.1 * tr)
...         for m in ("a", "b") for tr in (0, 1) for j in range(9)]
>>> res = pd.DataFrame(rows, columns=["method", "trial", "task", "metric", "value"])
>>> row = paired_table({"toy": res}, reference="a").iloc[0]
>>> row.method, int(row.reference_better), int(row.sessions), round(float(row.p_value), 4)
('b', 8, 8, 0.0078)
"""
from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from .tables import registry_order

__all__ = ["session_rmse", "paired_table", "format_paired"]

COLUMNS = ["study", "method", "reference", "sessions", "reference_better", "median_ratio", "mean_difference",
           "ci_low", "ci_high", "p_value", "p_value_bh", "smallest_p", "trials_reference_better", "trials"]


def _drifted_final_rmse(results: pd.DataFrame, by: str) -> pd.DataFrame:
    """The final model's RMSE on the drifted sessions, averaged within each ``by`` (rows) and method (columns)."""
    final = results[(results.metric == "rmse") & (results.task > 0) & (results.method != "random_init")]
    return final.groupby([by, "method"]).value.mean().unstack()


def session_rmse(results: pd.DataFrame) -> pd.DataFrame:
    """Final RMSE per drifted session (rows) and method (columns), averaged over trials."""
    return _drifted_final_rmse(results, "task")


def _compare(sessions: pd.DataFrame, trials: pd.DataFrame, reference: str, method: str) -> dict:
    pair = sessions[[reference, method]].dropna()
    diff = (pair[method] - pair[reference]).to_numpy()
    n = len(diff)
    nan = float("nan")
    mean, half = (float(diff.mean()) if n else nan), nan
    if n >= 2 and np.any(diff != 0):
        p = float(stats.wilcoxon(diff, zero_method="wilcox").pvalue)
        half = stats.t.ppf(0.975, n - 1) * diff.std(ddof=1) / np.sqrt(n)
    else:  # one session, or the same numbers (e.g. a mode that reduces to another method): nothing to test
        p = 1.0 if n else nan
    both = trials[[reference, method]].dropna()
    return {"method": method, "reference": reference, "sessions": n,
            "reference_better": int(np.sum(diff > 0)),
            "median_ratio": float(np.median(pair[reference] / pair[method])) if n else nan,
            "mean_difference": mean, "ci_low": mean - half, "ci_high": mean + half,
            "p_value": p, "smallest_p": 2.0 / 2 ** n if n else nan,
            "trials_reference_better": int(np.sum(both[reference] < both[method])), "trials": len(both)}


def paired_table(results_by_study: dict[str, pd.DataFrame], reference: str = "driftlib",
                 pool: str | None = None) -> pd.DataFrame:
    """Every method against ``reference`` on every study that ran both (columns: see the module docstring).

    ``results_by_study``: study name -> the tidy results of its grid (as
    :func:`driftlib.comparison.run_comparison` returns them). A study
    without ``reference`` is left out.

    ``pool``: test the drifted sessions of all the studies as one set, one
    row per method with ``study`` = ``pool``. Sessions of different studies
    are other restarts (e.g. fresh twin seeds), and pooling them gives the
    test more sessions than one study's eight; a trial is then one study's
    trial.

    >>> rows = [(m, tr, j, "rmse", (1.0 if m == "a" else 2.0) + j) for m in ("a", "b") for tr in (0, 1)
    ...         for j in range(3)]
    >>> res = pd.DataFrame(rows, columns=["method", "trial", "task", "metric", "value"])
    >>> row = paired_table({"s1": res, "s2": res}, reference="a", pool="both").iloc[0]
    >>> row.study, int(row.sessions), int(row.reference_better), int(row.trials)
    ('both', 4, 4, 4)
    """
    if pool is None or not results_by_study:
        groups = [(study, session_rmse(results), _drifted_final_rmse(results, "trial"))
                  for study, results in results_by_study.items()]
    else:
        groups = [(pool, pd.concat({s: session_rmse(r) for s, r in results_by_study.items()}, names=["study"]),
                   pd.concat({s: _drifted_final_rmse(r, "trial") for s, r in results_by_study.items()},
                             names=["study"]))]
    rows = []
    for study, sessions, trials in groups:
        if reference not in sessions:
            continue
        part = [_compare(sessions, trials, reference, m) for m in registry_order(sessions.columns) if m != reference]
        if not part:
            continue
        p = np.array([r["p_value"] for r in part])
        adjusted = np.full(len(p), np.nan)
        finite = np.isfinite(p)
        if finite.any():
            adjusted[finite] = stats.false_discovery_control(p[finite])
        rows += [{"study": study, **r, "p_value_bh": float(a)} for r, a in zip(part, adjusted)]
    return pd.DataFrame(rows, columns=COLUMNS)


def format_paired(table: pd.DataFrame) -> pd.DataFrame:
    """The table the README shows: one row per study and method, rounded, the interval as ``[low, high]``."""
    out = pd.DataFrame({
        "study": table.study, "method": table.method,
        "reference errs less": [f"{b}/{n}" for b, n in zip(table.reference_better, table.sessions)],
        "median ratio": table.median_ratio.round(2),
        "mean difference [95 % CI]": [f"{m:.2f} [{lo:.2f}, {hi:.2f}]" if np.isfinite(lo) else f"{m:.2f}"
                                      for m, lo, hi in zip(table.mean_difference, table.ci_low, table.ci_high)],
        "p (signed-rank)": table.p_value.map(lambda v: f"{v:.3g}"),
        "p (BH)": table.p_value_bh.map(lambda v: f"{v:.3g}"),
        "smallest p possible": table.smallest_p.map(lambda v: f"{v:.3g}"),
        "trials": [f"{b}/{n}" for b, n in zip(table.trials_reference_better, table.trials)],
    })
    return out
