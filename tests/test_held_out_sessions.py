"""Sessions a model has not learnt, each held out in turn: what reads them and how well."""
import numpy as np
import pytest

from driftlib.held_out_sessions import read_held_out_sessions
from driftlib.network import predict
from driftlib.saved_model import fit_model
from driftlib.strategies import Task, TrainingConfig, rmse_deg
from driftlib.study import load_study

SMOKE = TrainingConfig().smoke()


def test_each_held_out_session_is_read_by_a_learnt_sessions_expert_and_by_their_mean(small_study):
    study = load_study(small_study)
    table = read_held_out_sessions(study, "driftlib", SMOKE, progress=None)
    base, *others = study.tasks()
    assert table.held_out.tolist() == others
    for row in table.itertuples():
        assert row.reader != row.held_out and row.reader in study.tasks()
        # The same numbers from the model fitted without that session, computed here directly.
        model = fit_model(study.without([row.held_out]), "driftlib", SMOKE, 0)
        task = {t.experiment: t for t in Task.from_study(study, SMOKE.max_samples)}[row.held_out]
        readings = [predict(net, task.test_voltage_v) for net in model.experts().values()]
        assert row.rmse_mean_of_experts_deg == pytest.approx(rmse_deg(np.mean(readings, axis=0), task.test_angle_deg))
        assert row.rmse_best_expert_deg == pytest.approx(min(rmse_deg(p, task.test_angle_deg) for p in readings))
        assert row.rmse_best_expert_deg <= row.rmse_deg
        assert row.nearest_signature_distance == pytest.approx(min(model.signature_distances(task.test_voltage_v)
                                                                   .values()))
        assert row.learnt_own_distance_max >= 0


def test_a_one_network_method_has_no_experts_and_the_base_cannot_be_held_out(small_study):
    study = load_study(small_study)
    table = read_held_out_sessions(study, "cl", SMOKE, sessions=study.tasks()[1:2], progress=None)
    assert len(table) == 1 and table.reader.iloc[0] == "" and np.isfinite(table.rmse_deg.iloc[0])
    assert table.rmse_mean_of_experts_deg.isna().all() and table.nearest_signature_distance.isna().all()
    with pytest.raises(ValueError, match="the base session .* cannot be held out"):
        read_held_out_sessions(study, "cl", SMOKE, sessions=study.tasks()[:1], progress=None)
