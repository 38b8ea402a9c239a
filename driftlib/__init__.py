"""driftlib: drift compensation for soft sensorised fingers with continual learning.

A reproduction, and extension, of Kushawaha et al., "Adaptive Drift
Compensation for Soft Sensorized Finger Using Continual Learning"
(RoboSoft 2025). One concept per module:

- :mod:`driftlib.study` - the study format (experiments on disk)
- :mod:`driftlib.twin` - the digital twin of the rig (the default data)
- :mod:`driftlib.geometry` - tip angle from two markers (Eq. 1)
- :mod:`driftlib.hysteresis` - loop areas and the choice of the base
- :mod:`driftlib.calibration` - the twin against the published statistics
- :mod:`driftlib.plots` - figures of the study; :mod:`driftlib.result_plots` - of the results
- :mod:`driftlib.network` - the static/dynamic LSTM network
- :mod:`driftlib.training` - training loops (plain and fast engine)
- :mod:`driftlib.gate` - the Wasserstein drift gate
- :mod:`driftlib.strategies` - what methods share: settings, tasks, seeds, shared models, evaluation
- :mod:`driftlib.methods` - the methods, one object each in one registry (the paper's four and
  the field's baselines)
- :mod:`driftlib.validation` - a validation split inside the training recordings
- :mod:`driftlib.metrics` - BWT, FWT, forgetting, R² for RMSE
- :mod:`driftlib.benchmark` - trials of every method into one tidy table
- :mod:`driftlib.tables` - Table I and the other tables derived from it
- :mod:`driftlib.datasets` - public recordings of other soft sensors, imported as studies
- :mod:`driftlib.comparison` - every method on several studies, one table
- :mod:`driftlib.bench` - the speed benchmark
- :mod:`driftlib.frame`, :mod:`driftlib.serial_reader` - the board's frames and their reader
- :mod:`driftlib.clock` - the recording clock across micros() wraps and board restarts
- :mod:`driftlib.camera` - the marker tracker; :mod:`driftlib.recorder` - the synchronised recorder
- :mod:`driftlib.emulator` - the board and camera, emulated from the twin
- :mod:`driftlib.saved_model` - a trained model on disk (``fit``), checked when loaded
- :mod:`driftlib.live` - per-sample estimates and the drift gate on the board's stream (``live``)
- :mod:`driftlib.reproduce` - runs the numbered notebooks headless
- :mod:`driftlib.kernels` - the matrix library's CPU kernels, pinned (imported first, before numpy)
"""
from .kernels import pin_blas_kernels as _pin_blas_kernels

_pin_blas_kernels()
__version__ = "0.1.0"
