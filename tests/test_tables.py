import numpy as np
import pandas as pd

from driftlib import tables


def _results(n_tasks=9):
    rows = []
    for method, level in (("baseline", 9.0), ("tl", 7.0), ("cl", 3.0), ("rr_no_adaptive", 5.0)):
        for trial in range(2):
            for task in range(n_tasks):
                rows.append((method, trial, task, "rmse", level + trial))
                rows += [(method, trial, task, f"rmse_after_task_{i}", level + i) for i in range(n_tasks)]
    return pd.DataFrame(rows, columns=["method", "trial", "task", "metric", "value"])


def test_table1_has_our_rows_and_the_papers(tmp_path):
    table = tables.table1(_results())
    assert table.model.tolist() == ["Baseline (driftlib)", "Baseline (paper)", "TL (driftlib)",
                                    "TL (paper)", "CL (RR + adaptive) (driftlib)", "CL (RR + adaptive) (paper)"]
    assert table.loc[0, "Exp0"] == "9.50 ± 0.71"
    assert table.loc[1, "Exp0"] == "1.67 ± 0.45" and table.loc[1, "mean"] == "8.89"
    tables.write_table1(table, tmp_path)
    assert "9.50 ± 0.71" in (tmp_path / "table1.md").read_text()
    assert r"9.50 $\pm$ 0.71" in (tmp_path / "table1.tex").read_text()


def test_table1_on_other_task_counts_leaves_out_the_paper():
    table = tables.table1(_results(n_tasks=3))
    assert not table.model.str.contains("paper").any() and "Exp2" in table.columns


def test_matrices_and_ablation():
    res = _results(n_tasks=3)
    matrix = tables.rmse_matrices(res)["cl"]
    assert matrix.shape == (3, 3) and matrix.loc[2, 0] == 5.0
    ablation = tables.ablation_table(res)
    assert ablation.method.tolist() == ["baseline", "tl", "rr_no_adaptive", "cl"]
    assert np.allclose(ablation["mean"], [9.5, 7.5, 5.5, 3.5])
