"""Public recordings of other soft sensors, turned into driftlib studies.

- :func:`import_berkeley` - a liquid-metal strain gauge on a servo-driven
  finger hinge, one CSV per session (static and re-application sessions);
- :func:`import_thuruthel` - seven soft strain sensors in a pneumatic
  actuator, one long session in a MATLAB file, cut into consecutive segments.

Every importer writes an ordinary study folder (``driftlib.study``) and puts
each assumption it made (sample rate, volts per count, sign conventions,
rows removed, how sessions were split) into ``study.json``'s
``provenance``. The recordings themselves stay outside the repository:
``python -m driftlib import {berkeley,thuruthel} SRC... --out STUDY``.
"""
from .common import prepare_output
from .berkeley import BerkeleyConfig, import_berkeley
from .thuruthel import ThuruthelConfig, import_thuruthel

__all__ = ["BerkeleyConfig", "import_berkeley", "ThuruthelConfig", "import_thuruthel", "prepare_output"]
