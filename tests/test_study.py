import json
import shutil

import numpy as np
import pandas as pd
import pytest

from driftlib.study import COLUMNS, StudyFormatError, load_study, read_experiment, write_experiment


def _frame(n=5):
    rng = np.random.default_rng(0)
    data = np.round(rng.normal(size=(n, len(COLUMNS))), 6)
    data[:, 0] = np.arange(n) * 0.033 + 0.003
    return pd.DataFrame(data, columns=list(COLUMNS))


def _write_lines(tmp_path, lines, name="0.txt"):
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


GOOD = "0.003112,0.00146,0.000002,0.0024,1.995524,0.726853,0.000000"


def test_round_trip_is_exact(tmp_path, small_study):
    study = load_study(small_study)
    for exp_id, frame in study.train.items():
        write_experiment(frame, tmp_path / f"{exp_id}.txt")
        again = read_experiment(tmp_path / f"{exp_id}.txt")
        pd.testing.assert_frame_equal(frame, again, check_exact=True)
    assert list(study.train["0"].columns) == list(COLUMNS)


def test_reads_the_authors_rows(tmp_path):
    path = _write_lines(tmp_path, [GOOD, "0.007195,0.00162,0.000020,0.0040,1.995524,0.726853,0.008696"])
    frame = read_experiment(path, min_samples=2)
    assert frame["voltage_v"].tolist() == [0.0024, 0.0040]
    assert frame["angle_deg"].iloc[0] == 1.995524


@pytest.mark.parametrize("lines, line, column, words", [
    ([GOOD, "0.04,1,2,3,4,5"], 2, None, "expected 7 comma-separated columns, found 6"),
    ([GOOD, "0.04,1,2,abc,4,5,6"], 2, 4, "expected a number, found 'abc'"),
    ([GOOD, "0.04,1,2,nan,4,5,6"], 2, 4, "expected a finite number, found 'nan'"),
    ([GOOD, "0.04,1,2,3,inf,5,6"], 2, 5, "expected a finite number, found 'inf'"),
    ([GOOD, "0.003,1,2,3,4,5,6"], 2, 1, "time must increase strictly"),
    ([GOOD, "", "0.05,1,2,3,4,5,6"], 2, None, "blank line"),
])
def test_bad_rows_name_file_line_and_column(tmp_path, lines, line, column, words):
    path = _write_lines(tmp_path, lines)
    with pytest.raises(StudyFormatError) as err:
        read_experiment(path, min_samples=1)
    assert err.value.line == line and err.value.column == column
    assert str(path) in str(err.value) and words in str(err.value)
    if column:
        assert f"column {column} ({COLUMNS[column - 1]})" in str(err.value)


def test_empty_file(tmp_path):
    path = tmp_path / "0.txt"
    path.write_text("")
    with pytest.raises(StudyFormatError, match="file is empty"):
        read_experiment(path)


def test_too_few_samples(tmp_path):
    path = _write_lines(tmp_path, [GOOD])
    with pytest.raises(StudyFormatError, match="too few samples: 1 rows, expected at least 200"):
        read_experiment(path)


def test_a_study_s_shortest_recording_is_one_cycle_at_its_rate(tmp_path):
    """Before: 200 samples at any rate, a third of a cycle at 90 Hz."""
    from driftlib.study import StudyMeta, write_meta
    from driftlib.twin import TwinConfig, simulate_study

    simulate_study(TwinConfig(n_experiments=2, n_samples=400), seed=1, out=tmp_path)
    assert len(load_study(tmp_path).train["0"]) == 400
    meta = json.loads((tmp_path / "study.json").read_text())
    write_meta(tmp_path, StudyMeta(**{**meta, "sample_rate_hz": 90.0}))
    with pytest.raises(StudyFormatError, match=r"400 rows, expected at least 600 \(one 6.7 s pulse cycle at the "
                                               r"study's 90 Hz\)") as err:
        load_study(tmp_path)
    assert err.value.path.name == "0.txt"
    assert len(load_study(tmp_path, min_samples=400).train["0"]) == 400  # a caller's own minimum stands


def test_missing_file_and_folder(tmp_path, small_study):
    with pytest.raises(StudyFormatError, match="experiment file is missing"):
        read_experiment(tmp_path / "nope.txt")
    with pytest.raises(StudyFormatError, match="study folder is missing"):
        load_study(tmp_path / "nope")
    copy = shutil.copytree(small_study, tmp_path / "s")
    shutil.rmtree(copy / "test")
    with pytest.raises(StudyFormatError, match="expected a test/ folder"):
        load_study(copy)


def test_train_and_test_lists_differ(tmp_path, small_study):
    copy = shutil.copytree(small_study, tmp_path / "s")
    (copy / "test" / "2.txt").unlink()
    with pytest.raises(StudyFormatError, match=r"only in train \['2'\]"):
        load_study(copy)


def test_study_json_lists_a_missing_experiment(tmp_path, small_study):
    copy = shutil.copytree(small_study, tmp_path / "s")
    meta = json.loads((copy / "study.json").read_text())
    meta["experiments"].append("9")
    (copy / "study.json").write_text(json.dumps(meta))
    with pytest.raises(StudyFormatError, match="'9' listed in study.json has no file"):
        load_study(copy)


def test_bad_json_names_line_and_column(tmp_path, small_study):
    copy = shutil.copytree(small_study, tmp_path / "s")
    (copy / "study.json").write_text('{"experiments": [0, 1,\n oops]}')
    with pytest.raises(StudyFormatError) as err:
        load_study(copy)
    assert err.value.line == 2 and "invalid JSON" in str(err.value)


def test_any_number_and_length_of_experiments(tmp_path):
    from driftlib.twin import TwinConfig, simulate_study

    simulate_study(TwinConfig(n_experiments=2, n_samples=250), seed=3, out=tmp_path)
    study = load_study(tmp_path)
    assert study.meta.experiments == ["0", "1"] and len(study.test["1"]) == 250
    assert study.tasks()[0] == study.meta.base
    tidy = study.frame()
    assert set(tidy["split"]) == {"train", "test"} and len(tidy) == 4 * 250


def test_folder_without_study_json_is_still_a_study(tmp_path, small_study):
    copy = shutil.copytree(small_study, tmp_path / "s")
    (copy / "study.json").unlink()
    study = load_study(copy)
    assert study.meta.experiments == ["0", "1", "2"] and study.meta.base is None


def test_extra_input_channels_round_trip_and_are_checked(tmp_path):
    from driftlib.study import StudyMeta, write_study

    frame = _frame(300).assign(voltage_2_v=np.linspace(0, 1, 300))
    meta = StudyMeta(experiments=["a", "b"], input_columns=["voltage_v", "voltage_2_v"])
    write_study(tmp_path / "s", meta, {"a": frame, "b": frame}, {"a": frame, "b": frame})
    study = load_study(tmp_path / "s")
    pd.testing.assert_frame_equal(study.train["a"], frame, check_exact=True)
    # A row that lacks the extra column is located.
    lines = (tmp_path / "s" / "test" / "b.txt").read_text().splitlines()
    lines[4] = ",".join(lines[4].split(",")[:7])
    (tmp_path / "s" / "test" / "b.txt").write_text("\n".join(lines) + "\n")
    with pytest.raises(StudyFormatError, match="expected 8 comma-separated columns, found 7") as err:
        load_study(tmp_path / "s")
    assert err.value.line == 5
    raw = json.loads((tmp_path / "s" / "study.json").read_text())
    for bad in ([], ["angle_deg"], ["voltage_v", "voltage_v"], "voltage_v"):
        (tmp_path / "s" / "study.json").write_text(json.dumps({**raw, "input_columns": bad}))
        with pytest.raises(StudyFormatError, match="input_columns"):
            load_study(tmp_path / "s")


ROW2 = "0.007195,0.00162,0.000020,0.0040,1.995524,0.726853,0.008696"


@pytest.mark.parametrize("name, data", [
    ("utf-8 byte order mark", ("\ufeff" + GOOD + "\n" + ROW2 + "\n").encode()),
    ("our header", (",".join(COLUMNS) + "\n" + GOOD + "\n" + ROW2 + "\n").encode()),
    ("authors' header", ('"idx","pressure","sensor_integrated_voltage","sensor_real_voltage",'
                         '"bending_angle","angle_extra","pressure_extra"\n' + GOOD + "\n" + ROW2 + "\n").encode()),
    ("trailing blank lines", (GOOD + "\n" + ROW2 + "\n\n\n  \n").encode()),
    ("trailing commas", (GOOD + ",\n" + ROW2 + ",\n").encode()),
    ("windows line ends, bom and header", ("\ufeff" + ",".join(COLUMNS) + "\r\n" + GOOD + "\r\n" + ROW2 + "\r\n").encode()),
])
def test_common_exports_are_read(tmp_path, name, data):
    path = tmp_path / "0.txt"
    path.write_bytes(data)
    frame = read_experiment(path, min_samples=2)
    assert frame["voltage_v"].tolist() == [0.0024, 0.0040], name


@pytest.mark.parametrize("data, line, column, words", [
    ((GOOD + "\n" + "0.007,0.0016,0.00002,0.004\xb5,1.99,0.72,0.008\n").encode("latin-1"), 2, 27, "byte 0xB5 is not UTF-8"),
    ((GOOD + "\n" + ROW2.replace("0.0040", "1e308") + "\n").encode(), 2, 4, "magnitude of at most 1e+06"),
    ((GOOD + "\n" + "idx,pressure,x,y,z,w,v\n").encode(), 2, 1, "expected a number, found 'idx'"),
])
def test_garbage_is_refused_with_its_place(tmp_path, data, line, column, words):
    path = tmp_path / "0.txt"
    path.write_bytes(data)
    with pytest.raises(StudyFormatError) as err:
        read_experiment(path, min_samples=1)
    assert (err.value.line, err.value.column) == (line, column) and words in str(err.value)
    assert str(path) in str(err.value)


@pytest.mark.parametrize("change, words", [
    ({"experiments": ["0", "1", "1", "2"]}, "lists ['1'] more than once"),
    ({"sample_rate_hz": -30}, '"sample_rate_hz" must be a positive number, got -30'),
    ({"sample_rate_hz": "thirty"}, "got 'thirty'"),
    ({"sample_rate_hz": 0}, "positive number, got 0"),
    ({"experiments": "012"}, '"experiments" must be a list'),
])
def test_bad_study_json_is_refused(tmp_path, small_study, change, words):
    copy = shutil.copytree(small_study, tmp_path / "s")
    meta = json.loads((copy / "study.json").read_text())
    meta.update(change)
    (copy / "study.json").write_text(json.dumps(meta))
    with pytest.raises(StudyFormatError, match="study.json") as err:
        load_study(copy)
    assert words in str(err.value)


def test_twin_refuses_a_non_empty_folder_unless_overwrite(tmp_path):
    import subprocess
    import sys

    from tests.conftest import ROOT

    out = tmp_path / "study"

    def twin(*args):
        return subprocess.run([sys.executable, "-m", "driftlib", "twin", "--scenario", "small", "--out", str(out),
                               *args], cwd=ROOT, capture_output=True, text=True)

    assert twin("--experiments", "4").returncode == 0
    refused = twin()
    assert refused.returncode == 1 and "not empty; pass --overwrite" in refused.stderr
    assert refused.stderr.count("\n") == 1
    assert twin("--overwrite").returncode == 0
    study = load_study(out)  # the older, larger study left no stale file behind
    assert study.meta.experiments == ["0", "1", "2"]
    (out / "notes.txt").write_text("mine")
    foreign = twin("--overwrite")
    assert foreign.returncode == 1 and "notes.txt" in foreign.stderr and (out / "notes.txt").exists()
