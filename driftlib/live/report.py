"""A live session's table against the recording the emulated rig played: rows matched, errors per segment."""
from __future__ import annotations

import numpy as np

from .router import replay_stream

__all__ = ["stream_restarts", "recording_rows", "session_report"]


def _board_samples(stream) -> np.ndarray:
    if "board_sample" not in stream:
        raise ValueError("the live table has no board_sample column (written before driftlib recorded the "
                         "board's sample counter): run the session again to compare it with a recording")
    return stream["board_sample"].to_numpy(np.int64)


def stream_restarts(stream) -> list[int]:
    """Rows of a live table at which the board had restarted: its sample counter went back.

    >>> import pandas as pd
    >>> stream_restarts(pd.DataFrame({"board_sample": [7, 8, 1, 2, 3, 1]}))
    [2, 5]
    """
    return [int(i) + 1 for i in np.nonzero(np.diff(_board_samples(stream)) < 0)[0]]


def recording_rows(stream, restarts_at=(), n_recording: int | None = None) -> np.ndarray:
    """The sample of the played recording that each row of a live stream is, by the board's counter.

    The host may miss frames: those the board sent before the port was
    opened, or around a reboot. Row ``i`` is therefore matched by its
    ``board_sample`` (1, 2, ... from each start of the board), not by its
    position: after ``k`` reboots (the counter going back) it is sample
    ``restarts_at[k - 1] + board_sample - 1`` of the recording, ``restarts_at``
    being where :func:`~driftlib.emulator.serve_recording` rebooted the board.

    >>> import pandas as pd
    >>> stream = pd.DataFrame({"board_sample": [3, 4, 5, 1, 2]})  # 2 frames missed, then a reboot at 5
    >>> recording_rows(stream, restarts_at=[5]).tolist()
    [2, 3, 4, 5, 6]
    """
    seq = _board_samples(stream)
    reboots = stream_restarts(stream)
    segment = np.searchsorted(reboots, np.arange(len(seq)), side="right")  # reboots seen before each row
    starts = np.array([0, *sorted(int(i) for i in restarts_at)], np.int64)
    if len(reboots) >= len(starts):
        raise ValueError(f"the stream shows {len(reboots)} board restart(s) but the recording has "
                         f"{len(starts) - 1} (restarts_at={list(restarts_at)})")
    rows = starts[segment] + seq - 1
    if n_recording is not None and len(rows) and (rows.min() < 0 or rows.max() >= n_recording):
        raise ValueError(f"the stream's board_sample reaches sample {rows.max()} of a recording of {n_recording}")
    return rows


def session_report(model, stream, truth_deg, restarts_at=(), names=None):
    """Per segment of a live session (between board restarts): samples, RMSE against the truth, alarms.

    ``stream`` is the table :func:`run_live` returns, ``truth_deg`` the true
    angle per sample of the played recording (the emulated rig's),
    ``restarts_at`` the sample index of each restart in that recording. Each
    row is compared with the truth of the sample the board sent it as
    (:func:`recording_rows`), so frames the host missed do not shift the
    rest: ``samples_missed`` counts them (samples of the segment up to its
    last row received that the host never got). ``samples_beyond_learnt``
    counts the rows whose voltage was beyond what the reading network was
    trained on (0 for a table written before that column). ``max_offline_gap_deg`` is
    the largest difference between the live estimate and
    :meth:`~driftlib.saved_model.SavedModel.predict` on the same voltages
    (for a routed model, :func:`replay_stream` with the default
    :class:`LiveConfig`, restarted where the stream restarted): live
    inference equals the offline one.
    """
    import pandas as pd

    from ..strategies import rmse_deg

    n = len(stream)
    truth_deg = np.asarray(truth_deg, float)
    rows = recording_rows(stream, restarts_at, len(truth_deg))
    starts = [0, *sorted(int(i) for i in restarts_at)]
    edges = [0, *stream_restarts(stream), n]
    voltage = stream["voltage_v"].to_numpy()
    offline = replay_stream(model, voltage, restarts_at=edges[1:-1])[0] if model.routes \
        else model.predict(voltage)
    estimate = stream["angle_deg_estimate"].to_numpy()
    truth = truth_deg[rows]
    events = stream["event"].fillna("").astype(str)
    beyond = stream["beyond_learnt"].fillna(0).to_numpy(int) if "beyond_learnt" in stream else np.zeros(n, int)
    out = []
    for k, (a, b) in enumerate(zip(edges, edges[1:])):
        out.append({"segment": names[k] if names else k, "samples": b - a,
                    "samples_missed": int(rows[b - 1] - starts[k] + 1 - (b - a)) if b > a else 0,
                    "rmse_deg": rmse_deg(estimate[a:b], truth[a:b]),
                    "drift_alarms": int(events.iloc[a:b].str.contains("drift alarm").sum()),
                    "board_restarts": int(events.iloc[a:b].str.contains("restarted").sum()),
                    "samples_beyond_learnt": int(beyond[a:b].sum()),
                    "max_offline_gap_deg": float(np.max(np.abs(estimate[a:b] - offline[a:b])))})
    return pd.DataFrame(out)
