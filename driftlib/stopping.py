"""Ctrl-C at a safe point: a long loop checks ``stop.requested`` instead of dying mid-write.

A KeyboardInterrupt raised between writing a row and counting it leaves a
file and its sidecar that disagree by one row. Inside :class:`StopOnInterrupt`
the first Ctrl-C only sets ``requested``; the loop finishes its step, the
caller writes its summary and then raises :class:`KeyboardInterrupt` itself
(:meth:`StopOnInterrupt.raise_if_requested`). A second Ctrl-C interrupts at
once, as usual. Outside the main thread (where Python cannot install signal
handlers) it changes nothing.

Example
-------
>>> with StopOnInterrupt() as stop:
...     steps = 0
...     while not stop.requested and steps < 3:
...         steps += 1
>>> steps
3
"""
from __future__ import annotations

import signal
import threading

__all__ = ["StopOnInterrupt"]


class StopOnInterrupt:
    def __init__(self):
        self.requested = False
        self._previous = None

    def _handler(self, signum, frame):
        if self.requested:  # a second Ctrl-C: the user insists
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None
        return False

    def raise_if_requested(self):
        if self.requested:
            raise KeyboardInterrupt
