"""driftlib: drift compensation for soft sensorised fingers with continual learning.

A reproduction, and extension, of Kushawaha et al., "Adaptive Drift
Compensation for Soft Sensorized Finger Using Continual Learning"
(RoboSoft 2025). One concept per module, in the order of the pipeline:

Acquisition (the rig: an Arduino Due over serial, a camera on two markers)
  - :mod:`driftlib.frame`, :mod:`driftlib.serial_reader` - the board's frames and their reader
  - :mod:`driftlib.clock` - the recording clock across micros() wraps and board restarts
  - :mod:`driftlib.geometry` - tip angle from two markers (Eq. 1); :mod:`driftlib.camera` - the marker tracker
  - :mod:`driftlib.recorder` - sensor frames and camera angles, synchronised into one experiment file
  - :mod:`driftlib.emulator` - the board and camera, emulated from the twin (no hardware needed)
  - :mod:`driftlib.stopping` - Ctrl-C at a safe point of a long loop

Data
  - :mod:`driftlib.study` - the study format (experiments on disk), ``Study.tasks()``
  - :mod:`driftlib.twin` - the digital twin of the rig (the default data)
  - :mod:`driftlib.datasets` - public recordings of other soft sensors, imported as studies
  - :mod:`driftlib.calibration` - the twin against the published statistics
  - :mod:`driftlib.hysteresis` - loop areas and the choice of the base
  - :mod:`driftlib.peaks` - pulse peaks at least a distance apart, ties settled by position (not by numpy's sort)
  - :mod:`driftlib.plots` - figures of the study and of the hysteresis analysis

Methods
  - :mod:`driftlib.network` - the static/dynamic LSTM network
  - :mod:`driftlib.training` - training loops (the plain PyTorch loop and the fast engine that equals it);
    the fast engine's compiled parts: :mod:`driftlib.network_kernel` (a whole training step),
    :mod:`driftlib.lstm_kernel`, :mod:`driftlib.lstm_vector_step`, :mod:`driftlib.vector_exp`
    (the LSTM's recurrence) and :mod:`driftlib.kernel_cache` (numba's on-disk cache)
  - :mod:`driftlib.gate` - the Wasserstein drift gate; :mod:`driftlib.signature` - which session a
    recording comes from, from its voltage alone
  - :mod:`driftlib.strategies` - what methods share: settings, tasks, seeds, shared models, evaluation
  - :mod:`driftlib.methods` - the methods, one object each in one registry (the paper's four,
    the field's baselines and driftlib's routed experts)
  - :mod:`driftlib.validation` - a validation split inside the training recordings, for choosing settings

Evaluation
  - :mod:`driftlib.metrics` - BWT, FWT, forgetting, R² for RMSE
  - :mod:`driftlib.benchmark` - trials of every method into one tidy table (local processes or Dask);
    :mod:`driftlib.cluster_store` - what a grid's jobs share on a Dask cluster
  - :mod:`driftlib.sweep` - a grid over studies x training settings x seeds
  - :mod:`driftlib.comparison` - every method on several studies, one table
  - :mod:`driftlib.significance` - paired tests over sessions: is one method's lower error more than chance?
  - :mod:`driftlib.held_out_sessions` - each session held out in turn: how a model reads a session it never learnt
  - :mod:`driftlib.tables` - Table I and the other tables; :mod:`driftlib.result_plots` - their figures
  - :mod:`driftlib.bench` - the speed benchmark
  - :mod:`driftlib.reproduce` - runs the numbered notebooks headless

Use
  - :mod:`driftlib.saved_model` - a trained model on disk (``fit``), checked when loaded
  - :mod:`driftlib.live` - per-sample estimates, the drift gate and routing on the board's stream (``live``)

And :mod:`driftlib.kernels` pins the CPU kernels of OpenBLAS, oneDNN and numpy (imported first, before numpy),
so that a seed gives the same numbers on any x86-64 machine.
"""
from .kernels import pin_blas_kernels as _pin_blas_kernels, pin_numpy_simd as _pin_numpy_simd, \
    pin_onednn_isa as _pin_onednn_isa

_pin_numpy_simd()
_pin_blas_kernels()
_pin_onednn_isa()
__version__ = "0.1.0"
