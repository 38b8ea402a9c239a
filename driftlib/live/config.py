"""A live session's settings: how long, how to read the board's counts, when to adapt and route."""
from __future__ import annotations

from dataclasses import dataclass

from .change_detectors import CHANGE_DETECTORS
from .stream_gate import DETECTORS

__all__ = ["LiveConfig"]


@dataclass(frozen=True)
class LiveConfig:
    """How long to run, how to read the counts, and when to adapt.

    seconds : stop after this much stream time (None: until Ctrl-C).
    zero_counts, pressure_v_per_bar : as :class:`driftlib.recorder.RecorderConfig`.
    adapt : with a camera, collect one session of labelled samples after an
        alarm or a board restart and adapt the model on it in the background.
    max_interp_gap_s : longest camera gap the angle is interpolated across.
    beyond_learnt_margin : how far past the voltages the reading network was
        trained on (a fraction of their span) a sample must go to be marked
        ``beyond_learnt`` (an extrapolated estimate).
    drift_gate : what raises a drift alarm on the unlabelled stream:
        ``"signature"`` (:class:`~driftlib.live.stream_gate.SignatureGate`,
        the default: the window's pulse levels, rest and period against the
        learnt sessions', over ``signature_window_samples``) or
        ``"wasserstein"`` (the paper's gate, over ``gate_window_samples``).

    The ``*_samples`` counts are at 30 Hz, the rig's default rate; a
    :class:`LiveSession` scales them to its model's ``sample_rate_hz``
    (:meth:`at_sample_rate`), so that they keep their durations.
    """

    seconds: float | None = None
    zero_counts: float = 2048
    pressure_v_per_bar: float = 3.0
    adapt: bool = True
    max_interp_gap_s: float = 0.1
    progress_every_s: float = 0.5
    drift_gate: str = "signature"
    gate_window_samples: int = 200
    gate_check_every_samples: int = 30
    # The signature gate's window: the router's 20 s, three or more pulses (a signature needs pulses).
    signature_window_samples: int = 600
    # A routed model's window: 20 s at 30 Hz, three or more pulses of the rig's programmes
    # (a signature needs pulses; one pulse cannot tell a staircase's levels apart), routed
    # from 10 s (two pulses) on; a new route must hold for route_patience checks (3 s).
    route_window_samples: int = 600
    route_min_samples: int = 300
    route_patience: int = 3
    # A sample more than this part of the reading network's training voltage span beyond that span
    # is marked beyond_learnt: its estimate there is an extrapolation (held-out sessions of the default
    # study read by another session's expert erred 2-4x more on such samples; README, "The calibrated
    # finger, live").
    beyond_learnt_margin: float = 0.05

    def __post_init__(self):
        if not self.beyond_learnt_margin >= 0:
            raise ValueError(f"LiveConfig.beyond_learnt_margin must be >= 0 (a fraction of the learnt voltage "
                             f"span), got {self.beyond_learnt_margin!r}")
        if self.drift_gate not in DETECTORS:
            evaluation_only = (" (river's change detectors are for evaluate_stream_gate, not a live session)"
                               if self.drift_gate in CHANGE_DETECTORS else "")
            raise ValueError(f"LiveConfig.drift_gate must be one of {sorted(DETECTORS)}, "
                             f"got {self.drift_gate!r}{evaluation_only}")

    def at_sample_rate(self, sample_rate_hz: float) -> "LiveConfig":
        """A copy whose sample counts span at ``sample_rate_hz`` what this config's span at 30 Hz.

        >>> LiveConfig().at_sample_rate(60.0).route_window_samples
        1200
        """
        from ..study import rescale_sample_counts

        counts = ("gate_window_samples", "gate_check_every_samples", "signature_window_samples",
                  "route_window_samples", "route_min_samples")
        return rescale_sample_counts(self, counts, sample_rate_hz)
