"""driftlib: drift compensation for soft sensorised fingers with continual learning.

A reproduction, and extension, of Kushawaha et al., "Adaptive Drift
Compensation for Soft Sensorized Finger Using Continual Learning"
(RoboSoft 2025). One concept per module:

- :mod:`driftlib.study` - the study format (experiments on disk)
- :mod:`driftlib.twin` - the digital twin of the rig (the default data)
- :mod:`driftlib.geometry` - tip angle from two markers (Eq. 1)
- :mod:`driftlib.hysteresis` - loop areas and the choice of the base
- :mod:`driftlib.calibration` - the twin against the published statistics
- :mod:`driftlib.plots` - the figures
- :mod:`driftlib.reproduce` - runs the numbered notebooks headless
"""
__version__ = "0.1.0"
