"""The study format: experiments on disk, loaded as tidy pandas objects.

One *experiment* is a headerless, comma-separated text file with seven
columns, in the order the authors of the paper recorded them (see
``COLUMNS``). A *study* is a folder::

    study.json          order of experiments, base, sample rate, units, source
    train/<id>.txt      one training recording per experiment
    test/<id>.txt       one test recording per experiment (same ids)

A sensor of several channels (``StudyMeta.input_columns``) appends its
further channels as columns 8, 9, ... after the seven; the model reads the
columns ``input_columns`` names, in that order.

Every reader error is a :class:`StudyFormatError` naming the file, the line
and the column (1-based, as an editor shows them) and what was expected.

The reader accepts what common exports add around the numbers: a UTF-8 byte
order mark, one header row of the authors' or our column names, a trailing
comma on a row, blank lines at the end. It rejects what would poison a
study: text that is not UTF-8, a value whose magnitude no sensor of this
kind reads (``MAX_ABS_VALUE``; such a value overflows the loop areas that
choose the base), duplicate experiment ids, a non-positive sample rate.

Example
-------
>>> import tempfile, numpy as np, pandas as pd
>>> frame = pd.DataFrame({c: np.arange(3.0) + 1 for c in COLUMNS})
>>> path = tempfile.mkdtemp() + "/0.txt"
>>> write_experiment(frame, path)
>>> read_experiment(path, min_samples=2).equals(frame)
True
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = [
    "COLUMNS", "AUTHOR_COLUMNS", "UNITS", "PAPER_SAMPLE_RATE_HZ", "checked_sample_rate_hz", "samples_at_rate",
    "rescale_sample_counts", "StudyFormatError", "StudyMeta", "Study",
    "read_experiment", "write_experiment", "format_row", "load_study", "write_study", "write_meta",
]

#: Our column names (with units) for the authors' seven columns, in file order.
COLUMNS = (
    "time_s",                 # idx: seconds since the start of the recording
    "pressure_bar",           # measured chamber pressure
    "integrated_voltage_vs",  # running integral of the sensor voltage
    "voltage_v",              # piezo voltage after the voltage follower (model input)
    "angle_deg",              # tip bending angle from the camera (model target)
    "angle_extra_deg",        # second, slower angle estimate
    "pressure_extra_bar",     # commanded pressure ramp
)
#: The authors' names of the same columns (for reference and for users' files).
AUTHOR_COLUMNS = (
    "idx", "pressure", "sensor_integrated_voltage", "sensor_real_voltage",
    "bending_angle", "angle_extra", "pressure_extra",
)
UNITS = {"time_s": "s", "pressure_bar": "bar", "integrated_voltage_vs": "V*s",
         "voltage_v": "V", "angle_deg": "deg", "angle_extra_deg": "deg",
         "pressure_extra_bar": "bar"}

#: The rate the paper's sample counts refer to (the authors' rig samples at about 30 Hz): its
#: sequence lengths, buffers and windows, and the shape targets of its figures, count samples at it.
PAPER_SAMPLE_RATE_HZ = 30.0


def checked_sample_rate_hz(sample_rate_hz, name: str = "sample_rate_hz") -> float:
    """``sample_rate_hz`` as a float if it is a finite positive number (not a bool); else ValueError."""
    if isinstance(sample_rate_hz, bool) or not isinstance(sample_rate_hz, (int, float, np.floating)) \
            or not math.isfinite(sample_rate_hz) or sample_rate_hz <= 0:
        raise ValueError(f"{name} must be a positive number, got {sample_rate_hz!r}")
    return float(sample_rate_hz)


def samples_at_rate(samples_at_30_hz: int, sample_rate_hz: float) -> int:
    """A count of samples at 30 Hz as the same duration at ``sample_rate_hz`` (rounded, at least 1).

    >>> samples_at_rate(200, 90.0)  # one 6.7 s cycle
    600
    """
    return max(1, int(round(samples_at_30_hz * checked_sample_rate_hz(sample_rate_hz) / PAPER_SAMPLE_RATE_HZ)))


def rescale_sample_counts(config, names, sample_rate_hz: float):
    """A copy of the dataclass ``config`` whose fields ``names``, sample counts at 30 Hz, span the same
    durations at ``sample_rate_hz`` (:func:`samples_at_rate`)."""
    return replace(config, **{name: samples_at_rate(getattr(config, name), sample_rate_hz) for name in names})


#: Largest magnitude accepted in a column (time may be an absolute clock, up to 1e12 s).
MAX_ABS_VALUE = 1e6
MAX_ABS_TIME_S = 1e12
DEFAULT_MIN_SAMPLES = 200  # one pulse cycle at 30 Hz (6.7 s): the replay buffer and drift gate need this much


class StudyFormatError(ValueError):
    """A study folder or experiment file that does not follow the format.

    ``path``, ``line`` and ``column`` locate the problem (``None`` where they
    do not apply); the message says what was expected and what was found.
    """

    def __init__(self, message: str, path: str | Path | None = None,
                 line: int | None = None, column: int | None = None):
        self.path, self.line, self.column = path, line, column
        where = str(path) if path is not None else "<study>"
        if line is not None:
            where += f", line {line}"
        if column is not None:
            where += f", column {column} ({COLUMNS[column - 1]})" if column <= len(COLUMNS) \
                else f", column {column}"
        super().__init__(f"{where}: {message}")


@dataclass
class StudyMeta:
    """The contents of ``study.json``.

    Attributes
    ----------
    experiments : ids of the experiments in acquisition order (file stems).
    base : id of the base experiment (least hysteretic), or ``None`` when it
        is to be found by :func:`driftlib.hysteresis.select_base`.
    sample_rate_hz : nominal sample rate of the recordings.
    source : ``"recorded"`` (a real rig) or ``"simulated"`` (the twin).
    units : unit of every column.
    twin : for simulated studies, every twin parameter and the seed.
    input_columns : the model's input channels; ``voltage_v`` is column 4,
        any other name is an extra column appended after the seven.
    provenance : for imported studies, the source files and every assumption
        the importer made (sample rate, volts per count, rows removed).
    """

    experiments: list[str]
    base: str | None = None
    sample_rate_hz: float = PAPER_SAMPLE_RATE_HZ
    source: str = "recorded"
    name: str = "study"
    units: dict = field(default_factory=lambda: dict(UNITS))
    twin: dict | None = None
    notes: str = ""
    input_columns: list = field(default_factory=lambda: ["voltage_v"])
    provenance: dict | None = None

    def extra_columns(self) -> list[str]:
        """Input channels stored after the seven standard columns, in file order."""
        return [c for c in self.input_columns if c not in COLUMNS]

    def task_order(self) -> list[str]:
        """Experiment ids with the base first (task 0), the rest in acquisition order."""
        if self.base is None:
            return list(self.experiments)
        return [self.base] + [e for e in self.experiments if e != self.base]


@dataclass
class Study:
    """A loaded study: metadata and one DataFrame per experiment and split."""

    meta: StudyMeta
    train: dict[str, pd.DataFrame]
    test: dict[str, pd.DataFrame]
    path: Path | None = None

    def frame(self) -> pd.DataFrame:
        """All recordings as one tidy frame with ``experiment`` and ``split`` columns."""
        parts = []
        for split, recs in (("train", self.train), ("test", self.test)):
            for exp_id, df in recs.items():
                parts.append(df.assign(experiment=exp_id, split=split,
                                       sample=np.arange(len(df))))
        return pd.concat(parts, ignore_index=True)

    def tasks(self) -> list[str]:
        """Experiment ids in task order (base first)."""
        return self.meta.task_order()

    def without(self, experiments) -> "Study":
        """The same study without some experiments (e.g. one held out as a session never seen).

        >>> from driftlib.twin import SCENARIOS, simulate_study
        >>> import tempfile
        >>> folder = tempfile.mkdtemp()
        >>> _ = simulate_study(SCENARIOS["small"], seed=7, out=folder)
        >>> load_study(folder).without(["2"]).meta.experiments
        ['0', '1']
        """
        drop = {str(e) for e in experiments}
        unknown = drop - set(self.meta.experiments)
        if unknown:
            raise ValueError(f"no experiments {sorted(unknown)} in this study; it has {self.meta.experiments}")
        keep = [e for e in self.meta.experiments if e not in drop]
        if len(keep) < 2:
            raise ValueError(f"a study needs at least 2 experiments; {keep} would remain")
        meta = replace(self.meta, experiments=keep, base=self.meta.base if self.meta.base in keep else None)
        return Study(meta, {e: self.train[e] for e in keep}, {e: self.test[e] for e in keep}, self.path)

    def inputs(self, frame: pd.DataFrame) -> np.ndarray:
        """The model's input of a recording: (T,) for one channel, (T, C) for several."""
        cols = list(self.meta.input_columns)
        return frame[cols[0] if len(cols) == 1 else cols].to_numpy()


def read_experiment(path: str | Path, min_samples: int = DEFAULT_MIN_SAMPLES,
                    extra_columns=(), min_samples_why: str = "") -> pd.DataFrame:
    """Read one headerless 7-column experiment file into a DataFrame.

    Every row must have seven finite numbers (plus one per name in
    ``extra_columns``) and the time column must increase strictly, and there
    must be ``min_samples`` rows (``min_samples_why`` says why, in the error).
    The first problem found raises :class:`StudyFormatError` with file, line
    and column.
    """
    names = list(COLUMNS) + list(extra_columns)
    path = Path(path)
    if not path.is_file():
        raise StudyFormatError("experiment file is missing", path)
    lines = _decode(path).splitlines()
    if not any(line.strip() for line in lines):
        raise StudyFormatError("file is empty; expected rows of 7 comma-separated numbers", path)
    last = max(i for i, line in enumerate(lines) if line.strip())  # blank lines after it are harmless
    header_names = [{n.lower() for n in names}, {n.lower() for n in AUTHOR_COLUMNS + tuple(extra_columns)}]
    rows = []
    previous_time = -math.inf
    for number, line in enumerate(lines[: last + 1], start=1):
        if not line.strip():
            raise StudyFormatError(f"blank line; expected {len(names)} comma-separated numbers",
                                   path, number)
        cells = line.split(",")
        if len(cells) == len(names) + 1 and not cells[-1].strip():
            cells = cells[:-1]  # a trailing comma, as some spreadsheets export
        if number == 1 and len(cells) == len(names) and \
                {c.strip().strip('"').lower() for c in cells} in header_names:
            continue  # one header row of column names
        if len(cells) != len(names):
            raise StudyFormatError(
                f"expected {len(names)} comma-separated columns, found {len(cells)}", path, number)
        values = []
        for col, cell in enumerate(cells, start=1):
            try:
                value = float(cell)
            except ValueError:
                raise StudyFormatError(f"expected a number, found {cell.strip()!r}",
                                       path, number, col) from None
            if not math.isfinite(value):
                raise StudyFormatError(f"expected a finite number, found {cell.strip()!r}",
                                       path, number, col)
            limit = MAX_ABS_TIME_S if col == 1 else MAX_ABS_VALUE
            if abs(value) > limit:
                raise StudyFormatError(f"expected a magnitude of at most {limit:g}, found {cell.strip()!r}",
                                       path, number, col)
            values.append(value)
        if values[0] <= previous_time:
            raise StudyFormatError(
                f"time must increase strictly: {values[0]!r} s follows {previous_time!r} s",
                path, number, 1)
        previous_time = values[0]
        rows.append(values)
    if len(rows) < min_samples:
        raise StudyFormatError(f"too few samples: {len(rows)} rows, expected at least "
                               f"{min_samples}{f' ({min_samples_why})' if min_samples_why else ''}", path)
    return pd.DataFrame(np.array(rows, dtype=float), columns=names)


def _decode(path: Path) -> str:
    """The file's text (UTF-8, a leading byte order mark dropped); a located error otherwise."""
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        line = data.count(b"\n", 0, err.start) + 1
        column = err.start - (data.rfind(b"\n", 0, err.start) + 1) + 1
        raise StudyFormatError(f"byte 0x{data[err.start]:02X} is not UTF-8 text; expected ASCII numbers "
                               "(re-export the file as UTF-8 or plain CSV)", path, line, column) from None
    return text[1:] if text.startswith("\ufeff") else text


def write_experiment(frame: pd.DataFrame, path: str | Path) -> None:
    """Write one experiment in the headerless 7-column format.

    Columns of ``frame`` beyond the seven (extra input channels) follow them
    in ``frame``'s order. Values are written as Python's shortest round-trip
    representation, so reading the file back gives identical floats.
    """
    missing = [c for c in COLUMNS if c not in frame.columns]
    if missing:
        raise ValueError(f"frame lacks the columns {missing}; expected {list(COLUMNS)}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    extra = [c for c in frame.columns if c not in COLUMNS]
    values = frame[list(COLUMNS) + extra].to_numpy(dtype=float).tolist()
    with path.open("w") as fh:
        for row in values:
            fh.write(format_row(row, len(COLUMNS) + len(extra)))


def format_row(values, n_columns: int = len(COLUMNS)) -> str:
    """One line of an experiment file: the floats in shortest round-trip form, newline."""
    if len(values) != n_columns:
        raise ValueError(f"expected {n_columns} values ({', '.join(COLUMNS)}, then any extra "
                         f"channels), got {len(values)}")
    return ",".join(repr(float(v)) for v in values) + "\n"


def _experiment_ids(folder: Path) -> list[str]:
    return sorted((p.stem for p in folder.glob("*.txt")), key=_natural_key)


def _natural_key(name: str):
    return (0, int(name), "") if name.isdigit() else (1, 0, name)


def _read_meta(root: Path) -> StudyMeta:
    meta_path = root / "study.json"
    train_ids = _experiment_ids(root / "train")
    if not meta_path.is_file():
        # A folder of recordings without metadata is still a study: ids from file names.
        return StudyMeta(experiments=train_ids)
    try:
        raw = json.loads(meta_path.read_text())
    except json.JSONDecodeError as err:
        raise StudyFormatError(f"invalid JSON: {err.msg}", meta_path, err.lineno, err.colno) from None
    if not isinstance(raw, dict) or "experiments" not in raw:
        raise StudyFormatError('expected an object with an "experiments" list', meta_path)
    known = set(StudyMeta.__dataclass_fields__)
    unknown = set(raw) - known
    if unknown:
        raise StudyFormatError(f"unknown keys {sorted(unknown)}; expected some of {sorted(known)}",
                               meta_path)
    if not isinstance(raw["experiments"], list) or not all(isinstance(e, (str, int)) and not isinstance(e, bool)
                                                          for e in raw["experiments"]):
        raise StudyFormatError(f'"experiments" must be a list of ids (strings), got {raw["experiments"]!r}',
                               meta_path)
    meta = StudyMeta(**raw)
    meta.experiments = [str(e) for e in meta.experiments]
    duplicates = sorted({e for e in meta.experiments if meta.experiments.count(e) > 1})
    if duplicates:
        raise StudyFormatError(f'"experiments" lists {duplicates} more than once; each id must be unique',
                               meta_path)
    try:
        checked_sample_rate_hz(meta.sample_rate_hz, '"sample_rate_hz"')
    except ValueError as err:
        raise StudyFormatError(str(err), meta_path) from None
    if not isinstance(meta.input_columns, list) or not meta.input_columns \
            or not all(isinstance(c, str) for c in meta.input_columns) \
            or len(set(meta.input_columns)) != len(meta.input_columns):
        raise StudyFormatError(f'"input_columns" must be a non-empty list of distinct column names, '
                               f"got {meta.input_columns!r}", meta_path)
    bad = [c for c in meta.input_columns if c in COLUMNS and c != "voltage_v"]
    if bad:
        raise StudyFormatError(f'"input_columns" names {bad}, which are not sensor channels; '
                               'expected "voltage_v" and names of extra columns', meta_path)
    if meta.base is not None:
        meta.base = str(meta.base)
        if meta.base not in meta.experiments:
            raise StudyFormatError(f"base {meta.base!r} is not one of the experiments "
                                   f"{meta.experiments}", meta_path)
    return meta


def load_study(path: str | Path, min_samples: int | None = None) -> Study:
    """Load a study folder (``train/``, ``test/``, optional ``study.json``).

    min_samples : the shortest recording accepted; None: one pulse cycle
        (6.7 s, ``DEFAULT_MIN_SAMPLES`` at 30 Hz) at the study's ``sample_rate_hz``,
        the least the replay buffer and the drift gate take (600 samples at 90 Hz).

    Example
    -------
    >>> from driftlib.twin import TwinConfig, simulate_study
    >>> import tempfile
    >>> folder = tempfile.mkdtemp()
    >>> _ = simulate_study(TwinConfig(n_experiments=2, n_samples=300), seed=1, out=folder)
    >>> study = load_study(folder)
    >>> len(study.train), study.train["0"].shape
    (2, (300, 7))
    """
    root = Path(path)
    if not root.is_dir():
        raise StudyFormatError("study folder is missing", root)
    for split in ("train", "test"):
        if not (root / split).is_dir():
            raise StudyFormatError(f"expected a {split}/ folder with one <id>.txt per experiment",
                                   root / split)
    meta = _read_meta(root)
    train_ids, test_ids = _experiment_ids(root / "train"), _experiment_ids(root / "test")
    if set(train_ids) != set(test_ids):
        raise StudyFormatError(
            f"train and test list different experiments: only in train {sorted(set(train_ids) - set(test_ids))}, "
            f"only in test {sorted(set(test_ids) - set(train_ids))}", root)
    for exp_id in meta.experiments:
        for split in ("train", "test"):
            if not (root / split / f"{exp_id}.txt").is_file():
                raise StudyFormatError(f"experiment {exp_id!r} listed in study.json has no file",
                                       root / split / f"{exp_id}.txt")
    extra = set(train_ids) - set(meta.experiments)
    if extra:
        raise StudyFormatError(f"files {sorted(extra)} are not listed in study.json's experiments",
                               root / "study.json")
    if len(meta.experiments) < 2:
        raise StudyFormatError(f"a study needs at least 2 experiments, found {len(meta.experiments)}",
                               root)
    extra_cols = meta.extra_columns()
    why = ""
    if min_samples is None:
        min_samples = samples_at_rate(DEFAULT_MIN_SAMPLES, meta.sample_rate_hz)
        why = (f"one {DEFAULT_MIN_SAMPLES / PAPER_SAMPLE_RATE_HZ:.1f} s pulse cycle at the study's "
               f"{meta.sample_rate_hz:g} Hz")
    train = {e: read_experiment(root / "train" / f"{e}.txt", min_samples, extra_cols, why) for e in meta.experiments}
    test = {e: read_experiment(root / "test" / f"{e}.txt", min_samples, extra_cols, why) for e in meta.experiments}
    return Study(meta=meta, train=train, test=test, path=root)


def write_study(out: str | Path, meta: StudyMeta, train: dict[str, pd.DataFrame],
                test: dict[str, pd.DataFrame]) -> Path:
    """Write a study folder; the inverse of :func:`load_study`."""
    root = Path(out)
    for split, recs in (("train", train), ("test", test)):
        for exp_id in meta.experiments:
            write_experiment(recs[exp_id], root / split / f"{exp_id}.txt")
    return write_meta(root, meta)


def write_meta(out: str | Path, meta: StudyMeta) -> Path:
    """Write ``study.json`` into the study folder ``out``."""
    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    (root / "study.json").write_text(json.dumps(asdict(meta), indent=2, sort_keys=True) + "\n")
    return root
