"""Saved models: what fit writes is what live reads, and learning goes on as if never saved."""
import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from driftlib.network import predict
from driftlib.saved_model import ModelFormatError, fit_model, load_model
from driftlib.strategies import Task, TrainingConfig, run_method
from driftlib.study import load_study
from tests.conftest import ROOT

SMOKE = TrainingConfig().smoke()


@pytest.mark.parametrize("method", ["cl", "ewc", "joint", "baseline"])
def test_a_saved_model_predicts_and_goes_on_learning_as_before(small_study, tmp_path, method):
    study = load_study(small_study)
    tasks = Task.from_study(study, SMOKE.max_samples)
    everything = run_method(method, tasks, SMOKE, seed=3)
    # Fit on all but the last session, save, load, then learn the last one.
    model = fit_model(load_study(small_study).without([tasks[-1].experiment]), method, SMOKE, seed=3)
    model.save(tmp_path / "model")
    loaded = load_model(tmp_path / "model", input_channels=1)
    t = tasks[-1]
    assert np.array_equal(loaded.predict(t.test_voltage_v), model.predict(t.test_voltage_v))
    if method != "baseline":
        loaded.learn(t.train_voltage_v, t.train_angle_deg, t.experiment)
    final = everything.final["model"]
    for a, b in zip(loaded.net.state_dict().values(), final.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(loaded.predict(t.test_voltage_v), predict(final, t.test_voltage_v), atol=1e-3)


def test_loading_checks_version_channels_and_folder(small_study, tmp_path):
    model = fit_model(load_study(small_study), "tl", SMOKE, seed=0)
    path = model.save(tmp_path / "m")
    with pytest.raises(FileExistsError, match="already exists"):
        model.save(path)
    with pytest.raises(ModelFormatError, match="reads 1 input channel.*the data has 2"):
        load_model(path, input_channels=2)
    meta = json.loads((path / "model.json").read_text())
    (path / "model.json").write_text(json.dumps({**meta, "driftlib": "9.9.0"}))
    with pytest.raises(ModelFormatError, match="saved by driftlib 9.9.0"):
        load_model(path)
    with pytest.raises(ModelFormatError, match="no model.json"):
        load_model(tmp_path)


def test_an_input_correction_has_no_single_network_to_save(small_study):
    with pytest.raises(ModelFormatError, match="corrects each recording on its own"):
        fit_model(load_study(small_study), "rezero", SMOKE, seed=0)


def test_fit_command_writes_a_model_and_refuses_to_overwrite(small_study, tmp_path):
    def fit(*args):
        return subprocess.run([sys.executable, "-m", "driftlib", "fit", "--data", str(small_study), "--method", "cl",
                               "--smoke", "--out", str(tmp_path / "model"), *args], cwd=ROOT,
                              capture_output=True, text=True)
    first = fit()
    assert first.returncode == 0, first.stderr
    assert "RMSE" in first.stdout and load_model(tmp_path / "model").method == "cl"
    again = fit()
    assert again.returncode == 1 and "already exists" in again.stderr and again.stderr.count("\n") == 1
    assert fit("--overwrite").returncode == 0
    bad = subprocess.run([sys.executable, "-m", "driftlib", "fit", "--data", str(small_study), "--method", "magic",
                          "--out", str(tmp_path / "m2")], cwd=ROOT, capture_output=True, text=True)
    assert bad.returncode == 2 and "unknown method 'magic'" in bad.stderr and "Traceback" not in bad.stderr
