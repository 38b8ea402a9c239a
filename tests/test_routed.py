"""driftlib's routed experts and the session signature they route by."""
import numpy as np
import torch
import pytest
from scipy.stats import wasserstein_distance

from driftlib import signature as sig
from driftlib.benchmark import configure_torch
from driftlib.methods import get_method
from driftlib.methods.routed import RoutedExperts
from driftlib.strategies import SharedModels, Task, TrainingConfig, TrialSeeds
from driftlib.study import load_study
from tests.conftest import ROOT

TINY = TrainingConfig().smoke()


def test_distance_is_zero_for_itself_symmetric_and_refuses_other_channel_counts():
    study = load_study(ROOT / "data" / "default")
    a, b = (sig.signature(study.train[e].voltage_v) for e in ("0", "1"))
    assert sig.distance(a, a) == 0.0
    assert sig.distance(a, b) == pytest.approx(sig.distance(b, a)) and sig.distance(a, b) > 0
    two = sig.signature(np.column_stack([study.train["0"].voltage_v] * 2))
    with pytest.raises(ValueError, match="channels"):
        sig.distance(a, two)


def test_the_signature_finds_the_session_of_most_default_test_recordings():
    """The gate's whole-distribution distance finds 3 of 9; the signature must do far better."""
    study = load_study(ROOT / "data" / "default")
    known = {e: sig.signature(study.train[e].voltage_v) for e in study.meta.experiments}
    right = sum(sig.route(sig.signature(study.test[e].voltage_v), known) == e for e in study.meta.experiments)
    assert right >= 7


def test_the_signature_keeps_its_durations_at_another_sample_rate(tmp_path, monkeypatch):
    """Two sessions whose pulse periods differ are as far apart at 90 Hz as at 30 Hz, and driftlib routes so."""
    def pulses(rate_hz, period_s, levels=(0.1, 0.2, 0.4)):
        t_s = np.arange(int(53 * rate_hz)) / rate_hz
        phase, n = (t_s % period_s) / period_s, np.floor(t_s / period_s).astype(int)
        return np.interp(phase, [0, 0.45, 0.75, 1], [0, 1, 0, 0]) * np.take(levels, n % len(levels))

    at_30, at_90 = sig.SignatureConfig(), sig.SignatureConfig().at_sample_rate(90.0)
    assert (at_90.min_pulse_samples, at_90.period_unit_samples) == (90, 300)
    assert sig.SignatureConfig().at_sample_rate(30.0) == at_30
    d_30 = sig.distance(sig.signature(pulses(30, 4.7), at_30), sig.signature(pulses(30, 6.7), at_30), at_30)
    d_90 = sig.distance(sig.signature(pulses(90, 4.7), at_90), sig.signature(pulses(90, 6.7), at_90), at_90)
    unscaled = sig.distance(sig.signature(pulses(90, 4.7)), sig.signature(pulses(90, 6.7)))
    assert d_90 == pytest.approx(d_30, rel=0.02) and unscaled > 2.5 * d_30
    # driftlib's router, trained on a 90 Hz study, measures every signature at 90 Hz.
    from driftlib.methods import routed
    from driftlib.strategies import run_config, run_method
    from driftlib.twin import SCENARIOS, simulate_study, with_sample_rate

    simulate_study(with_sample_rate(SCENARIOS["small"], 90.0), seed=3, out=tmp_path)
    study = load_study(tmp_path)
    config = run_config(study, smoke=True)
    seen = []
    monkeypatch.setattr(routed, "signature", lambda v, c: seen.append(c.min_pulse_samples) or sig.signature(v, c))
    run_method("driftlib", Task.from_study(study, config.max_samples), config, seed=0)
    assert seen and set(seen) == {90}


def test_the_level_set_distance_ignores_how_often_a_level_recurs():
    once, thrice = np.array([0.1, 0.2, 0.3, 0.4]), np.array([0.1, 0.1, 0.1, 0.2, 0.3, 0.4, 0.4])
    assert sig.level_set_distance(once, thrice) == 0.0
    assert sig.level_set_distance(once, once + 0.05) == pytest.approx(0.05)
    assert sig.level_set_distance(once, thrice) < wasserstein_distance(once, thrice)
    with pytest.raises(ValueError, match="level_metric"):
        sig.SignatureConfig(level_metric="chamfer")


@pytest.fixture(scope="module")
def development_studies():
    """The twin's development seeds 100-109, as ``(meta, train, test)``."""
    from driftlib.twin import TwinConfig, simulate_study

    return [simulate_study(TwinConfig(), seed=seed) for seed in range(100, 110)]


def test_the_level_set_router_finds_the_session_of_the_development_seeds_test_recordings(development_studies):
    """Seeds 100-109 (development seeds): the default (level set) routes 90 of 90, Wasserstein 82."""
    configs = {"default": sig.SignatureConfig(), "wasserstein": sig.SignatureConfig(level_metric="wasserstein")}
    right = dict.fromkeys(configs, 0)
    for meta, train, test in development_studies:
        for name, config in configs.items():
            known = {e: sig.signature(train[e].voltage_v, config) for e in meta.experiments}
            right[name] += sum(sig.route(sig.signature(test[e].voltage_v, config), known, config) == e
                               for e in meta.experiments)
    assert right["default"] >= 88 and right["wasserstein"] < right["default"]


def test_a_streams_window_is_routed_by_its_levels_being_the_sessions(development_studies):
    """Seeds 100-104: 600-sample windows of the test recordings, as the live router sees them.

    Compared one way (the window's levels among the session's), 401 of 405
    windows go to their own session; both ways (a window lacks most levels), 379.
    """
    config = sig.SignatureConfig()
    right = {True: 0, False: 0}
    for meta, train, test in development_studies[:5]:
        known = {e: sig.signature(train[e].voltage_v, config) for e in meta.experiments}
        for e in meta.experiments:
            v = test[e].voltage_v.to_numpy()
            for stop in range(600, len(v) + 1, 120):
                window = sig.signature(v[stop - 600:stop], config)
                for partial in right:
                    right[partial] += sig.route(window, known, config, partial) == e
    assert right[True] >= 395 and right[True] > right[False]
    assert sig.level_subset_distance([0.2, 0.4], [0.1, 0.2, 0.3, 0.4]) == 0.0


@pytest.fixture(scope="module")
def runs(small_study):
    configure_torch()
    tasks = Task.from_study(load_study(small_study))
    shared = SharedModels(tasks, TINY, TrialSeeds(3))
    out = {name: get_method(name).run(tasks, TINY, shared, lambda m: None)
           for name in ("driftlib", "driftlib_no_routing", "tl", "baseline", "driftlib_label_free",
                        "rezero")}
    one_model = RoutedExperts(name="one_model", experts=False, naive_base=False, layers="dynamic")
    out["one_model"] = one_model.run(tasks, TINY, shared, lambda m: None)
    return tasks, out


def test_one_model_from_the_base_training_the_dynamic_part_is_tl(runs):
    _, res = runs
    np.testing.assert_array_equal(res["one_model"].rmse_matrix, res["tl"].rmse_matrix)


def test_before_any_adaptation_everything_is_read_by_the_naive_model(runs):
    _, res = runs
    np.testing.assert_array_equal(res["driftlib"].rmse_matrix[0], res["baseline"].rmse_matrix[0])
    assert res["driftlib"].routes[0] == [0] * len(res["driftlib"].routes[0])


def test_a_session_routed_to_its_own_expert_is_not_forgotten(runs):
    tasks, res = runs
    r = res["driftlib"]
    final = r.rmse_matrix[-1]
    for j, key in enumerate(r.routes[-1]):
        if key == j:
            assert final[j] == r.rmse_matrix[j, j]
    assert len(r.routes) == len(tasks)


def test_ablations_are_registered_and_differ_from_the_method():
    full = get_method("driftlib")
    assert isinstance(full, RoutedExperts)
    for name, flag in (("driftlib_no_routing", "routing"), ("driftlib_no_experts", "experts"),
                       ("driftlib_no_naive_base", "naive_base"), ("driftlib_no_warm_start", "warm_start")):
        assert getattr(full, flag) and not getattr(get_method(name), flag)
    assert full.layers == "all" and get_method("driftlib_dynamic_only").layers == "dynamic"


def test_the_routing_ablation_reads_the_same_experts(runs):
    """Trained once per trial (SharedModels.memo): where driftlib routes a session to itself,
    the ablation's reading of it with the latest expert is the same number."""
    _, res = runs
    full, latest = res["driftlib"], res["driftlib_no_routing"]
    assert full.train_seconds == latest.train_seconds
    for t, keys in enumerate(full.routes):
        assert latest.routes[t] == [t] * len(keys)
        if keys[t] == t:
            assert full.rmse_matrix[t, t] == latest.rmse_matrix[t, t]


def test_the_label_free_mode_uses_no_label_and_is_rezero_when_only_the_base_is_labelled(runs):
    tasks, res = runs
    lf = res["driftlib_label_free"]
    assert lf.labelled == [len(tasks[0].train_angle_deg)] + [0] * (len(tasks) - 1)
    assert get_method("driftlib_label_free").labelled_samples_per_session(TINY) == 0
    np.testing.assert_allclose(lf.rmse_matrix, res["rezero"].rmse_matrix, rtol=1e-6)
    assert not np.allclose(lf.rmse_matrix[-1, 1:], res["baseline"].rmse_matrix[-1, 1:])
    assert all(sec > 0 for sec in lf.train_seconds[1:])  # routing, re-zeroing and reading take time


def test_the_label_free_reading_ignores_an_offset_of_the_recording(small_study):
    """Re-zeroing against the reading session's rest: a constant offset changes nothing."""
    tasks = Task.from_study(load_study(small_study))
    naive = SharedModels(tasks, TINY, TrialSeeds(3)).naive()
    lf = get_method("driftlib_label_free")
    v = tasks[1].test_voltage_v
    np.testing.assert_allclose(lf._read({0: naive}, 0, tasks, v + 0.02), lf._read({0: naive}, 0, tasks, v),
                               atol=1e-3)


@pytest.fixture(scope="module")
def saved(small_study, tmp_path_factory):
    from driftlib.saved_model import fit_model, load_model

    study = load_study(small_study)
    folder = tmp_path_factory.mktemp("driftlib") / "model"
    model = fit_model(study, "driftlib", TINY, seed=3)
    model.save(folder)
    return study, model, load_model(folder, input_channels=1)


def test_a_saved_driftlib_model_reads_each_recording_with_the_expert_the_grid_used(saved, runs):
    study, fitted, loaded = saved
    tasks, res = runs
    assert sorted(loaded.experts()) == list(range(len(tasks))) and loaded.routes and loaded.can_learn
    for j, task in enumerate(tasks):
        _, _, session = loaded.reader(task.test_voltage_v)
        assert session == res["driftlib"].routes[-1][j]
        np.testing.assert_allclose(loaded.predict(task.test_voltage_v), res["driftlib"].predictions[j],
                                   atol=1e-4)


def test_a_saved_driftlib_model_learns_a_session_as_a_new_expert(saved):
    import copy

    study, _, loaded = saved
    model = copy.deepcopy(loaded)
    before = {k: {n: w.clone() for n, w in net.state_dict().items()} for k, net in model.experts().items()}
    recording = study.train[study.tasks()[1]]
    assert model.learn(recording.voltage_v.to_numpy() + 0.05, recording.angle_deg.to_numpy(), "moved")
    assert len(model.experts()) == len(before) + 1 and model.sessions[-1].experiment == "moved"
    for k, weights in before.items():  # the earlier experts are untouched
        for n, w in model.experts()[k].state_dict().items():
            assert torch.equal(w, weights[n])
    _, _, session = model.reader(recording.voltage_v.to_numpy() + 0.05)
    assert session == len(before)


def test_the_label_free_saved_model_cannot_learn_and_says_why(small_study):
    from driftlib.saved_model import ModelFormatError, fit_model

    model = fit_model(load_study(small_study), "driftlib_label_free", TINY, seed=3)
    assert not model.can_learn and sorted(model.experts()) == [0]
    with pytest.raises(ModelFormatError, match="does not learn"):
        model.learn(np.zeros(50), np.zeros(50))


@pytest.mark.parametrize("name, trains", [("driftlib", {"naive"}), ("driftlib_label_free", {"naive"}),
                                          ("driftlib_no_naive_base", {"base"}),
                                          ("driftlib_no_warm_start", {"base", "naive"})])
def test_a_variant_trains_only_the_models_of_task_0_it_uses(small_study, name, trains):
    """The paper's base model is trained (and its epochs logged, its seconds counted) only where an expert
    starts from it; driftlib itself starts from the naive model."""
    configure_torch()
    tasks = Task.from_study(load_study(small_study))
    shared = SharedModels(tasks, TINY, TrialSeeds(3))
    res = get_method(name).run(tasks, TINY, shared, lambda m: None)
    assert {k for k in ("base", "naive") if k in shared._models} == trains
    assert res.train_seconds[0] == pytest.approx(sum(shared.seconds[k] for k in trains))
    assert res.losses[:sum(len(shared.losses[k]) for k in trains)] == [
        row for k in sorted(trains) for row in shared.losses[k]]


def test_variants_that_meet_on_an_expert_train_it_once_and_give_the_numbers_they_give_alone(small_study):
    """The experts of a trial are shared by lineage (RoutedExperts._shared_expert): the same bits as
    each variant trained alone, fewer trainings, and a shared expert's seconds counted for each."""
    configure_torch()
    tasks = Task.from_study(load_study(small_study))
    names = ("driftlib", "driftlib_no_experts", "driftlib_no_naive_base", "driftlib_no_warm_start")
    together = SharedModels(tasks, TINY, TrialSeeds(3))
    res = {name: get_method(name).run(tasks, TINY, together, lambda m: None) for name in names}
    for name in names:
        alone = get_method(name).run(tasks, TINY, SharedModels(tasks, TINY, TrialSeeds(3)), lambda m: None)
        np.testing.assert_array_equal(res[name].rmse_matrix, alone.rmse_matrix)
        for a, b in zip(res[name].predictions, alone.predictions):
            np.testing.assert_array_equal(a, b)
        assert res[name].losses == alone.losses and res[name].routes == alone.routes
        assert all(sec > 0 for sec in res[name].train_seconds[1:])
    trained = [key for key in together._models if isinstance(key, tuple) and key[0] == "expert"]
    # every variant's first expert is trained from the naive or the base model: two trainings, not four
    assert sorted(key[3] for key in trained if key[4:] == (1,)) == ["base", "naive"]
    assert len(trained) < len(names) * (len(tasks) - 1)
    assert res["driftlib_no_experts"].train_seconds[1] >= together._models[("expert", TINY, "all", "naive", 1)][2]
