"""The recording clock of a board's stream: seconds from its first frame, across wraps and restarts.

The board stamps each frame with ``micros()``, which wraps every 2^32 us
(71.6 minutes) and starts again near zero when the board restarts. The
clock turns these stamps into one increasing time axis (``time_s``): a
wrap adds 2^32 us; after a restart (a frame the parser marks
``after_restart``) time goes on one nominal sample period after the last
frame before it, and the restart is listed in ``restarts``.

Example
-------
>>> from driftlib.frame import Frame
>>> clock = BoardClock()
>>> [clock.time_s(Frame(1, 1000, 0, 0)), clock.time_s(Frame(2, 34333, 0, 0))]
[0.0, 0.033333]
>>> clock.time_s(Frame(1, 1000, 0, 0, after_restart=True), rate_hz=30.0)
0.066666
>>> clock.restarts
[0.066666]
"""
from __future__ import annotations

__all__ = ["BoardClock"]

MICROS_MODULO = 2 ** 32


class BoardClock:
    """Seconds since the stream's first frame; ``restarts`` holds the time of each board restart."""

    def __init__(self):
        self.first_us: int | None = None
        self.last_us: int | None = None
        self.offset_us = 0.0
        self.restarts: list[float] = []

    def time_s(self, frame, rate_hz: float | None = None) -> float:
        """The recording time of ``frame`` (s), rounded to the microsecond."""
        if self.first_us is None:
            self.first_us = frame.t_us
        elif frame.after_restart:
            # The board rebooted and its micros() started again: go on one
            # nominal period after the last frame before the restart.
            self.offset_us = self.last_us + self.offset_us + 1e6 / (rate_hz or 30.0) - frame.t_us
            self.restarts.append(round((frame.t_us + self.offset_us - self.first_us) / 1e6, 6))
        elif frame.t_us < self.last_us:
            self.offset_us += MICROS_MODULO  # micros() wrapped
        self.last_us = frame.t_us
        return round((frame.t_us + self.offset_us - self.first_us) / 1e6, 6)

    @property
    def started(self) -> bool:
        return self.first_us is not None
