"""Paired tests over sessions (driftlib.significance), checked against sums written out here."""
import itertools

import numpy as np
import pandas as pd
import pytest

from driftlib.significance import format_paired, paired_table, session_rmse


def _results(rmse):
    """A results table from ``rmse[method]``: an array (trials, tasks) of final RMSEs."""
    rows = [(m, tr, j, "rmse", float(v[tr, j])) for m, v in rmse.items()
            for tr in range(v.shape[0]) for j in range(v.shape[1])]
    rows += [("random_init", 0, j, "rmse", 99.0) for j in range(next(iter(rmse.values())).shape[1])]
    return pd.DataFrame(rows, columns=["method", "trial", "task", "metric", "value"])


def _exact_signed_rank_p(d):
    """Two-sided exact p of the signed-rank statistic, by every sign flip (no zeros, no ties)."""
    ranks = np.argsort(np.argsort(np.abs(d))) + 1
    observed = ranks[d > 0].sum()
    n = len(d)
    centre = n * (n + 1) / 4
    flips = [sum(r for r, s in zip(ranks, signs) if s) for signs in itertools.product((0, 1), repeat=n)]
    return np.mean([abs(w - centre) >= abs(observed - centre) - 1e-9 for w in flips])


def test_sessions_are_the_pairs_and_the_p_value_is_the_exact_signed_rank():
    rng = np.random.default_rng(4)
    trials, tasks = 3, 9
    ref = rng.uniform(1, 3, (trials, tasks))
    other = ref + rng.normal(0.4, 0.5, (trials, tasks))
    results = _results({"driftlib": ref, "tl": other})
    row = paired_table({"twin": results}, reference="driftlib").iloc[0]

    d = other[:, 1:].mean(axis=0) - ref[:, 1:].mean(axis=0)  # per drifted session, over trials
    assert row.sessions == 8 and row.reference_better == np.sum(d > 0)
    assert row.mean_difference == pytest.approx(d.mean())
    assert row.p_value == pytest.approx(_exact_signed_rank_p(d))
    assert row.ci_low < d.mean() < row.ci_high
    assert row.median_ratio == pytest.approx(np.median(ref[:, 1:].mean(0) / other[:, 1:].mean(0)))
    assert row.trials_reference_better == np.sum(ref[:, 1:].mean(1) < other[:, 1:].mean(1)) and row.trials == 3
    assert list(session_rmse(results).index) == list(range(1, 9))  # the base (task 0) is no drifted session


def test_better_everywhere_is_only_as_significant_as_the_sessions_allow():
    ones = np.ones((2, 9))
    worse = ones + np.arange(9) * 0.1 + 0.5
    row = paired_table({"s": _results({"driftlib": ones, "cl": worse})}).iloc[0]
    assert row.reference_better == 8 and row.p_value == pytest.approx(2 / 2 ** 8) == row.smallest_p
    assert row.ci_low > 0 and row.median_ratio < 1
    four = paired_table({"s": _results({"driftlib": ones[:, :5], "cl": worse[:, :5]})}).iloc[0]
    assert four.sessions == 4 and four.p_value == pytest.approx(0.125) == four.smallest_p  # never below 0.05
    better = paired_table({"s": _results({"driftlib": worse, "cl": ones})}).iloc[0]
    assert better.reference_better == 0 and better.mean_difference < 0 and better.median_ratio > 1


def test_the_same_numbers_are_no_difference_and_bh_adjusts_within_a_study():
    rng = np.random.default_rng(1)
    ref = rng.uniform(1, 2, (2, 9))
    methods = {"driftlib": ref, "rezero": ref.copy(), "tl": ref + 1 + rng.uniform(0, 1, (2, 9)),
               "cl": ref + rng.normal(0, 1, (2, 9))}
    table = paired_table({"a": _results(methods), "b": _results({"tl": ref})}, reference="driftlib")
    assert set(table.study) == {"a"}  # study b has no driftlib
    same = table.set_index("method").loc["rezero"]
    assert same.p_value == 1.0 and same.mean_difference == 0 and same.reference_better == 0
    assert (table.p_value_bh >= table.p_value - 1e-12).all()
    shown = format_paired(table)
    assert list(table.method) == list(shown.method) == ["tl", "cl", "rezero"]  # the registry's order
    assert shown.loc[shown.method == "tl", "reference errs less"].item() == "8/8"


def test_pooled_studies_are_one_set_of_sessions_and_a_study_without_the_reference_adds_none():
    rng = np.random.default_rng(11)
    parts, diffs = {}, []
    for name, tasks in (("seed_a", 5), ("seed_b", 4)):  # 4 + 3 drifted sessions
        ref = rng.uniform(1, 3, (2, tasks))
        other = ref + rng.normal(0.3, 0.5, (2, tasks))
        parts[name] = _results({"driftlib": ref, "tl": other})
        diffs.append(other[:, 1:].mean(axis=0) - ref[:, 1:].mean(axis=0))
    parts["no_reference"] = _results({"tl": rng.uniform(1, 3, (2, 6))})
    row = paired_table(parts, reference="driftlib", pool="pooled").iloc[0]
    d = np.concatenate(diffs)
    assert (row.study, row.method, row.sessions, row.trials) == ("pooled", "tl", 7, 4)
    assert row.reference_better == np.sum(d > 0) and row.mean_difference == pytest.approx(d.mean())
    assert row.p_value == pytest.approx(_exact_signed_rank_p(d))
    per_study = paired_table(parts, reference="driftlib")
    assert list(per_study.study) == ["seed_a", "seed_b"] and list(per_study.sessions) == [4, 3]
    assert paired_table({}, pool="none").empty  # nothing to pool is no row, not an error
