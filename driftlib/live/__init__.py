"""The calibrated finger in use: per-sample angle estimates on the board's stream, without the camera.

One module per part of a live session:

- :mod:`~driftlib.live.estimator` - :class:`StreamingEstimator` runs the
  saved network one sample at a time, carrying the LSTM's hidden and cell
  state from each sample to the next (the same angles as the offline
  :func:`driftlib.network.predict`, to float32 rounding);
  :func:`inference_benchmark` times it;
- :mod:`~driftlib.live.stream_gate` - the drift gates on the unlabelled
  stream, their thresholds calibrated on the model's own sessions:
  :class:`SignatureGate` (the default: the window's session signature
  against the learnt sessions') and :class:`StreamGate` (the paper's 1-D
  Wasserstein distance over a sliding window); :func:`evaluate_stream_gate`,
  their false alarms and detections on a study;
- :mod:`~driftlib.live.change_detectors` - :class:`ChangeDetectorGate`,
  river's change detectors (ADWIN, KSWIN, Page-Hinkley) on the stream, for
  comparison with the gates (:func:`evaluate_stream_gate`), not offered live;
- :mod:`~driftlib.live.router` - :class:`StreamRouter`, which expert of a
  routed model (``driftlib``) reads the stream, and :func:`replay_stream`,
  the same on a recording offline;
- :mod:`~driftlib.live.config` - :class:`LiveConfig`, a session's settings;
- :mod:`~driftlib.live.session` - :class:`LiveSession` ties a serial port
  (and optionally a camera) to the three above, writes one row per frame
  (:data:`COLUMNS`) and, with a camera, adapts a copy of the model in the
  background after an alarm or a restart; :func:`run_live` opens the port
  and runs one;
- :mod:`~driftlib.live.report` - a session's table against the recording
  the emulated rig played (:func:`recording_rows`, :func:`session_report`).

The example of :mod:`~driftlib.live.estimator` runs a network on a stream.
"""
from .change_detectors import CHANGE_DETECTORS, ChangeDetectorGate
from .config import LiveConfig
from .estimator import StreamingEstimator, inference_benchmark
from .report import recording_rows, session_report, stream_restarts
from .router import StreamRouter, replay_stream
from .session import COLUMNS, LiveSession, run_live
from .stream_gate import SignatureGate, StreamGate, evaluate_stream_gate

__all__ = ["StreamingEstimator", "StreamGate", "SignatureGate", "StreamRouter", "LiveConfig", "LiveSession", "run_live",
           "replay_stream", "stream_restarts", "recording_rows", "session_report", "evaluate_stream_gate",
           "inference_benchmark", "COLUMNS", "ChangeDetectorGate", "CHANGE_DETECTORS"]
