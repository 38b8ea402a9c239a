"""The digital twin: a physical simulator of the sensorised finger rig.

No finger is attached to the machines this project runs on and the
authors' recordings are not public, so the default study is simulated.
Each stage is a small, documented physical model:

1. **Pressure programme** - inflation pulses whose peak heights follow a
   staircase (rising, falling, paired or irregular). The operator sets one
   of two pulse periods (~150 or ~195 samples at 30 Hz, as in the authors'
   recordings); the regulator ramps the pressure up linearly and the valve
   vents it in a slightly shorter ramp, then the finger rests at 0 bar for
   a fifth of the period (the authors' angle pulses are symmetric
   triangles with 20-30 samples near rest). The training
   and test recordings of an experiment run the same programme (as an
   operator would), each from its own starting pulse.
2. **Actuator** - a saturating pressure-to-bending map,
   ``theta_eq = theta_sat * tanh(p / p_sat)``, nearly linear up to ~110 deg.
   The wire sits on the strain-limiting layer and sees this bending at once;
   the tip follows it through a viscoelastic lag that is short while the
   chambers drive it (loading) and up to twice as long when they vent,
   since only the silicone's elastic recovery brings the finger back
   (release). Then a rate-independent material hysteresis (a
   Prandtl-Ishlinskii sum of play operators). The slow release is what makes
   the loops wide up to their top: the voltage falls as soon as the chambers
   vent, while the tip is still bent (the authors' loops reach ~0 V at
   12-43 deg on the way down), and it turns the venting ramp into an angle
   pulse as long as its rise (symmetric triangles).
3. **Piezo wire + voltage follower** - the wire's charge is proportional to
   its strain, which softens slowly with the bending (``tanh`` over a
   ~100 deg scale: 4-5 mV/deg above 50 deg against 6-7 below, not a
   saturation); the follower sees it through the element's capacitance and
   the finite input resistance, a leaky integrator of the strain rate::

       dV/dt = S * d(eps)/dt - V / tau_leak

   with a leak of 10-50 minutes (a high-impedance follower), so the baseline
   barely moves within a 53 s recording. The silicone holding the wire is
   viscoelastic: the wire is stretched a little ahead of the bending while
   loading and pushed into compression by a fast release, relaxing with the
   silicone's retardation time. How strongly it couples is drawn per restart
   (how the wire sits in its channel), so some experiments undershoot to
   about -0.05 V after large pulses and others hardly at all.
4. **Electronics** - the resting voltage after power-up (op-amp offset
   plus the charge left on the wire), bias-current drift (a linear ramp),
   a slow random walk, white noise and a 12-bit ADC over 3.3 V.
5. **Camera** - two tip markers with pixel noise, the angle by Eq. 1
   against the nominal rest vector, so a shifted rest pose reads as a
   resting-angle offset.
6. **Restart** - every experiment redraws offset, sensitivity, leakage
   time constant, play width, release lag, silicone coupling, drift rate and
   rest pose from the ranges in :class:`RestartRanges`. About one restart in
   four seats the finger pre-bent (rest at 6.5-9 deg); its wire is then
   pre-tensioned, with narrower play, a quicker release and a quarter more
   charge per degree; the silicone hardly drags the taut wire (little
   undershoot), and the taut wire stiffens the finger, so the same pressure
   programme bends it less (x0.8) and its loading lag is shorter by as
   much. This is our reading of the
   authors' figures (their two experiments resting at ~8 deg, the base and
   Exp5, have the two smallest loop areas of nine and the steepest loading
   branches, and peak at 65 and 68 deg where the other seven's median is
   80 deg: 0.81-0.85), not a measured law.

Example
-------
>>> rec = simulate_recording(draw_restart(TwinConfig(), 0), TwinConfig(), rng_seed=0)
>>> list(rec.columns)[:4]
['time_s', 'pressure_bar', 'integrated_voltage_vs', 'voltage_v']
>>> len(rec)
1600
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from .geometry import marker_positions_px, tip_angle_deg
from .study import COLUMNS, StudyMeta, checked_sample_rate_hz, write_study

__all__ = ["ProgrammeConfig", "ActuatorConfig", "PiezoConfig", "ElectronicsConfig",
           "CameraConfig", "RestartRanges", "TwinConfig", "Restart", "draw_restart",
           "Programme", "draw_programme", "pressure_programme", "simulate_recording", "simulate_study", "SCENARIOS",
           "with_experiments", "with_sample_rate"]


@dataclass(frozen=True)
class ProgrammeConfig:
    """Inflation pulses with staircase peak heights (what the operator programmed)."""

    pulse_periods_s: tuple = (5.0, 6.5)    # the operator's two settings: ~150 or ~195 samples at 30 Hz
    period_probabilities: tuple = (0.67, 0.33)  # 6 of the authors' 9 experiments ran the shorter one
    period_jitter_s: float = 0.08          # rms deviation from the setting (a hand-set timer)
    # The authors' angle pulses are symmetric triangles with 20-30 samples near rest, so the
    # valve vents nearly as slowly as the regulator inflates; the slow release adds the rest.
    rise_fraction: float = 0.46            # part of a period spent inflating (a linear ramp)
    fall_fraction: float = 0.34            # part spent venting; the rest is at 0 bar
    peak_min_deg: tuple = (8.0, 12.0)      # lowest step of a staircase
    peak_max_deg: tuple = (52.0, 112.0)    # highest step aimed at (the paper shows 47-111 deg;
                                           # the lag and the play keep the tip ~10 % below the aim)
    steps: tuple = (4, 6)                  # staircase levels before it repeats
    patterns: tuple = ("rising", "falling", "paired", "irregular")


@dataclass(frozen=True)
class ActuatorConfig:
    """Pneunet bending actuator (DragonSkin 30A, PET strain-limiting layer)."""

    saturation_angle_deg: float = 220.0    # bending the chambers approach at high pressure
    saturation_pressure_bar: float = 1.3   # pressure scale of the tanh map
    loading_lag_s: float = 0.38            # tip behind the chambers while the pressure drives it
    hysteresis_operators: int = 8          # play operators in the Prandtl-Ishlinskii sum


@dataclass(frozen=True)
class PiezoConfig:
    """Piezo wire (Piezola) behind a voltage follower."""

    strain_saturation_deg: float = 100.0   # bending scale of the wire's slow strain softening
    silicone_retardation_s: float = 0.8    # retardation time of the silicone around the wire


@dataclass(frozen=True)
class ElectronicsConfig:
    """Op-amp and Arduino Due ADC."""

    adc_bits: int = 12
    adc_reference_v: float = 3.3
    noise_v: float = 0.0012                # white noise at the ADC input (rms)
    random_walk_v_per_sqrt_s: float = 0.0006
    pressure_noise_bar: float = 0.002


@dataclass(frozen=True)
class CameraConfig:
    """Camera tracking two tip markers."""

    pixel_noise_px: float = 0.25           # centroid noise per marker and axis (rms)
    finger_length_px: float = 160.0
    marker_separation_px: float = 40.0
    slow_estimate_every: int = 10          # the auxiliary angle channel updates every N frames


@dataclass(frozen=True)
class RestartRanges:
    """Uniform ranges from which each restart of the rig draws its state."""

    offset_v: tuple = (-0.014, 0.016)              # resting voltage after power-up (op-amp offset
                                                   # plus the charge left on the wire); the authors'
                                                   # first quartiles run -0.008 to +0.040 V, 3 of 9 < 0
    sensitivity_v_per_deg: tuple = (0.0063, 0.0071)  # piezo charge / capacitance, per deg of strain
    leak_time_constant_s: tuple = (600.0, 3000.0)   # R_in * C of the follower input
    hysteresis_width_deg: tuple = (1.0, 4.0)       # largest play width of the tip
    release_lag_s: tuple = (0.45, 0.75)            # tip's relaxation time when the chambers vent
    silicone_coupling: tuple = (0.0, 0.25)         # how far the wire's strain overshoots the bending
    drift_rate_v_per_s: tuple = (-1.2e-4, 1.2e-4)  # bias-current drift
    rest_offset_deg: tuple = (0.0, 1.5)            # resting-pose shift, most restarts
    shifted_rest_offset_deg: tuple = (6.5, 9.0)    # ... and for a restart that seats it pre-bent
    shifted_rest_probability: float = 0.25
    # A finger seated pre-bent holds its wire pre-tensioned: no slack in the
    # wire's channel, so narrower play, a quicker release, a wire the
    # silicone around it hardly drags (its coupling x this factor too) and
    # more charge per degree (the authors' two experiments resting at ~8 deg
    # have the two smallest loop areas of nine and the steepest loading
    # branches; 1.25 keeps the restart-to-restart spread of the loading
    # branch at 4-9 % although their angles start 8 deg higher).
    pretension_hysteresis_factor: float = 0.35
    pretension_sensitivity_gain: float = 1.25
    # ... and adds bending stiffness: the angle a pressure reaches, x this (the authors'
    # pre-bent experiments peak at 65 and 68 deg, the others at a median of 80: 0.81-0.85).
    # A stiffer finger also relaxes faster on loading (a viscoelastic lag eta / k): x this too.
    pretension_bending_gain: float = 0.8


@dataclass(frozen=True)
class TwinConfig:
    """Everything the twin needs; the defaults are the named ``paper`` scenario."""

    n_experiments: int = 9
    n_samples: int = 1600
    sample_rate_hz: float = 30.0
    timing_jitter_s: float = 0.0015        # rms deviation of the sample clock
    programme: ProgrammeConfig = field(default_factory=ProgrammeConfig)
    actuator: ActuatorConfig = field(default_factory=ActuatorConfig)
    piezo: PiezoConfig = field(default_factory=PiezoConfig)
    electronics: ElectronicsConfig = field(default_factory=ElectronicsConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    restart: RestartRanges = field(default_factory=RestartRanges)


SCENARIOS = {
    "paper": TwinConfig(),                                   # 9 experiments x 1600 samples
    "small": TwinConfig(n_experiments=3, n_samples=400),     # for quick tests and demos
}


@dataclass(frozen=True)
class Restart:
    """The state of the rig after one restart (one experiment)."""

    offset_v: float
    sensitivity_v_per_deg: float
    leak_time_constant_s: float
    hysteresis_width_deg: float
    release_lag_s: float
    silicone_coupling: float
    drift_rate_v_per_s: float
    rest_offset_deg: float
    bending_gain: float = 1.0     # angle reached per pressure, against the nominal finger's


def _uniform(rng, bounds):
    return float(rng.uniform(*bounds))


def draw_restart(config: TwinConfig, seed) -> Restart:
    """Draw the rig's state after a restart from ``config.restart``."""
    rng = np.random.default_rng(seed)
    r = config.restart
    shifted = rng.random() < r.shifted_rest_probability
    slack = r.pretension_hysteresis_factor if shifted else 1.0
    gain = r.pretension_sensitivity_gain if shifted else 1.0
    return Restart(
        offset_v=_uniform(rng, r.offset_v),
        sensitivity_v_per_deg=gain * _uniform(rng, r.sensitivity_v_per_deg),
        leak_time_constant_s=_uniform(rng, r.leak_time_constant_s),
        hysteresis_width_deg=slack * _uniform(rng, r.hysteresis_width_deg),
        release_lag_s=slack * _uniform(rng, r.release_lag_s),
        silicone_coupling=slack * _uniform(rng, r.silicone_coupling),
        drift_rate_v_per_s=_uniform(rng, r.drift_rate_v_per_s),
        rest_offset_deg=_uniform(rng, r.shifted_rest_offset_deg if shifted else r.rest_offset_deg),
        bending_gain=r.pretension_bending_gain if shifted else 1.0,
    )


@dataclass(frozen=True)
class Programme:
    """What the operator programmed for one experiment: pulse period and peak angles.

    ``peaks_deg`` is one full cycle of the staircase, repeated as long as a
    recording lasts; the training and test recordings of an experiment run
    the same programme, each starting at its own pulse of the cycle.
    """

    period_s: float
    peaks_deg: tuple
    start_pulse: int = 0

    def starting_at(self, pulse: int) -> "Programme":
        return replace(self, start_pulse=int(pulse) % len(self.peaks_deg))

    def peaks(self, n_pulses: int) -> np.ndarray:
        cycle = np.asarray(self.peaks_deg, float)
        return np.roll(cycle, -self.start_pulse)[np.arange(n_pulses) % len(cycle)]


def draw_programme(config: TwinConfig, seed) -> Programme:
    """A staircase programme: rising, falling, paired (each level twice) or irregular."""
    rng = np.random.default_rng(seed)
    cfg = config.programme
    weights = np.asarray(cfg.period_probabilities, float)
    setting = rng.choice(len(cfg.pulse_periods_s), p=weights / weights.sum())
    period_s = float(cfg.pulse_periods_s[setting] + rng.normal(0.0, cfg.period_jitter_s))
    n_pulses = int(np.ceil(config.n_samples / config.sample_rate_hz / period_s))
    low, high = _uniform(rng, cfg.peak_min_deg), _uniform(rng, cfg.peak_max_deg)
    steps = int(rng.integers(cfg.steps[0], cfg.steps[1] + 1))
    pattern = cfg.patterns[int(rng.integers(len(cfg.patterns)))]
    if pattern == "paired":
        steps = max(2, min(steps, n_pulses // 2))  # every level is visited twice in one recording
    # Steps grow slightly faster than linearly, as in the authors' programmes (9, 20, 32, 45, 61, 79).
    levels = low + (high - low) * (np.arange(steps) / (steps - 1)) ** 1.2
    if pattern == "rising":
        cycle = levels
    elif pattern == "falling":
        cycle = levels[::-1]
    elif pattern == "paired":
        cycle = np.repeat(levels[::-1], 2)
    else:
        cycle = rng.permutation(np.tile(levels, -(-n_pulses // steps)))
    return Programme(period_s=round(period_s, 6), peaks_deg=tuple(np.round(cycle, 6).tolist()))


def pressure_programme(config: TwinConfig, programme: Programme) -> tuple[np.ndarray, np.ndarray]:
    """Commanded pressure (bar) on the nominal sample grid, and the pulses' peak angles."""
    cfg, act = config.programme, config.actuator
    dt = 1.0 / config.sample_rate_hz
    period_s = programme.period_s
    n_pulses = int(np.ceil(config.n_samples * dt / period_s))
    peaks_deg = programme.peaks(n_pulses)
    # Invert the actuator's tanh map so a pulse aims at its staircase angle.
    peaks_bar = act.saturation_pressure_bar * np.arctanh(peaks_deg / act.saturation_angle_deg)
    t = np.arange(config.n_samples) * dt
    phase = (t / period_s) % 1.0
    cycle = np.minimum((t / period_s).astype(int), n_pulses - 1)
    rise, fall = cfg.rise_fraction, cfg.fall_fraction
    # The regulator ramps the pressure up linearly; the valve then vents it in a shorter ramp.
    shape = np.where(phase < rise, phase / rise,
                     np.where(phase < rise + fall, 1.0 - (phase - rise) / fall, 0.0))
    return peaks_bar[cycle] * shape, peaks_deg


def _first_order_lag(x: np.ndarray, tau_s: float, dt_s: float) -> np.ndarray:
    alpha = 1.0 - np.exp(-dt_s / tau_s)
    y = np.empty_like(x)
    acc = x[0]
    for i, xi in enumerate(x):
        acc += alpha * (xi - acc)
        y[i] = acc
    return y


def _loading_release_lag(x: np.ndarray, loading_s: float, release_s: float, dt_s: float) -> np.ndarray:
    """First-order lag that is quicker while ``x`` pushes the output up than when it lets it go.

    Inflating, the chambers drive the finger; venting, only the silicone's
    elastic recovery brings it back, slowed by its viscosity.
    """
    up, down = 1.0 - np.exp(-dt_s / loading_s), 1.0 - np.exp(-dt_s / release_s)
    y = np.empty_like(x)
    acc = x[0]
    for i, xi in enumerate(x):
        acc += (up if xi > acc else down) * (xi - acc)
        y[i] = acc
    return y


def _prandtl_ishlinskii(x: np.ndarray, max_width: float, n_operators: int) -> np.ndarray:
    """Mean of play operators with widths 0..max_width (rate-independent hysteresis).

    Each operator starts as if just unloaded to ``x[0]``, so the record
    begins in the cyclic steady state rather than with a virgin curve.
    """
    radii = np.linspace(0.0, max_width / 2.0, n_operators)
    state = x[0] + radii
    out = np.empty_like(x)
    for i, xi in enumerate(x):
        state = np.clip(state, xi - radii, xi + radii)
        out[i] = state.mean()
    return out


def simulate_recording(restart: Restart, config: TwinConfig, rng_seed,
                       programme: Programme | None = None) -> pd.DataFrame:
    """One recording (train or test) of a restarted rig, in the study's columns.

    ``programme`` is drawn from ``rng_seed`` when not given.
    """
    rng = np.random.default_rng(rng_seed)
    n, dt = config.n_samples, 1.0 / config.sample_rate_hz
    act, ele, cam = config.actuator, config.electronics, config.camera

    if programme is None:
        programme = draw_programme(config, rng.integers(2**63))
    command_bar, _ = pressure_programme(config, programme)
    # The regulator tracks the command with a short pneumatic lag.
    pressure_bar = _first_order_lag(command_bar, 0.08, dt)
    # The programme aims at angles through the nominal finger's map; a stiffer finger bends less.
    bending_deg = restart.bending_gain * act.saturation_angle_deg \
        * np.tanh(pressure_bar / act.saturation_pressure_bar)

    # Tip: viscoelastic lag (slower on release), then rate-independent hysteresis, then the rest pose.
    lagged_deg = _loading_release_lag(bending_deg, act.loading_lag_s * restart.bending_gain,
                                      restart.release_lag_s, dt)
    tip_deg = _prandtl_ishlinskii(lagged_deg, restart.hysteresis_width_deg, act.hysteresis_operators)
    true_angle_deg = tip_deg + restart.rest_offset_deg

    # Piezo: leaky integrator of the strain rate, discretised exactly for a
    # strain that changes linearly within a sample interval.
    pz = config.piezo
    strain_deg = pz.strain_saturation_deg * np.tanh(bending_deg / pz.strain_saturation_deg)
    # The wire is held by viscoelastic silicone: it is stretched ahead of the
    # bending while loading and pushed into compression by a fast release,
    # relaxing with the silicone's retardation time (the undershoot).
    strain_deg = strain_deg + restart.silicone_coupling * (
        strain_deg - _first_order_lag(strain_deg, pz.silicone_retardation_s, dt))
    d_strain = np.diff(strain_deg, prepend=strain_deg[0])
    tau = restart.leak_time_constant_s
    decay = np.exp(-dt / tau)
    gain = restart.sensitivity_v_per_deg * tau / dt * (1.0 - decay)
    piezo_v = np.empty(n)
    v = 0.0
    for i in range(n):
        v = v * decay + gain * d_strain[i]
        piezo_v[i] = v

    t_s = np.arange(n) * dt
    walk_v = np.cumsum(rng.normal(0.0, ele.random_walk_v_per_sqrt_s * np.sqrt(dt), n))
    analog_v = (piezo_v + restart.offset_v + restart.drift_rate_v_per_s * t_s + walk_v
                + rng.normal(0.0, ele.noise_v, n))
    # The follower is biased at mid-rail; the ADC reads 12 bits over 3.3 V and
    # the recorded voltage is (counts - midscale) * LSB.
    lsb_v = ele.adc_reference_v / 2 ** ele.adc_bits
    mid = 2 ** (ele.adc_bits - 1)
    counts = np.clip(np.round(analog_v / lsb_v) + mid, 0, 2 ** ele.adc_bits - 1)
    voltage_v = (counts - mid) * lsb_v

    a_px, b_px = marker_positions_px(true_angle_deg, finger_length_px=cam.finger_length_px,
                                     marker_separation_px=cam.marker_separation_px)
    a_px = a_px + rng.normal(0.0, cam.pixel_noise_px, a_px.shape)
    b_px = b_px + rng.normal(0.0, cam.pixel_noise_px, b_px.shape)
    angle_deg = tip_angle_deg(a_px, b_px, rest_vector_px=(0.0, 1.0))
    slow_idx = (np.arange(n) // cam.slow_estimate_every) * cam.slow_estimate_every

    time_s = t_s + 0.003 + np.abs(rng.normal(0.0, config.timing_jitter_s, n))
    integrated = np.concatenate([[0.0], np.cumsum(0.5 * (voltage_v[1:] + voltage_v[:-1]) * np.diff(time_s))])
    frame = pd.DataFrame({
        "time_s": np.round(time_s, 6),
        "pressure_bar": np.round(pressure_bar + rng.normal(0.0, ele.pressure_noise_bar, n), 5),
        "integrated_voltage_vs": np.round(integrated, 6),
        "voltage_v": np.round(voltage_v, 6),
        "angle_deg": np.round(angle_deg, 6),
        "angle_extra_deg": np.round(angle_deg[slow_idx], 6),
        "pressure_extra_bar": np.round(command_bar, 6),
    })
    return frame[list(COLUMNS)]


def simulate_study(config: TwinConfig = TwinConfig(), seed: int = 0, out: str | Path | None = None,
                   name: str = "twin"):
    """Simulate a whole study; write it to ``out`` when given.

    Returns ``(meta, train, test)``. The base experiment is chosen by the
    hysteresis analysis (lowest loop area on the training recordings), not
    fixed in advance.
    """
    from .hysteresis import select_base

    if config.n_experiments < 2:
        raise ValueError(f"n_experiments must be at least 2, got {config.n_experiments}")
    per_experiment = np.random.SeedSequence(seed).spawn(config.n_experiments)
    ids = [str(i) for i in range(config.n_experiments)]
    train, test, restarts = {}, {}, {}
    for exp_id, seq in zip(ids, per_experiment):
        restart_seed, programme_seed, train_seed, test_seed = seq.spawn(4)
        restart = draw_restart(config, restart_seed)
        programme = draw_programme(config, programme_seed)
        # The test recording runs the same programme from another pulse of its cycle.
        test_start = int(np.random.default_rng(test_seed).integers(len(programme.peaks_deg)))
        restarts[exp_id] = {**asdict(restart), "programme": asdict(programme),
                            "test_start_pulse": test_start}
        train[exp_id] = simulate_recording(restart, config, train_seed, programme)
        test[exp_id] = simulate_recording(restart, config, test_seed, programme.starting_at(test_start))
    meta = StudyMeta(experiments=ids, sample_rate_hz=config.sample_rate_hz, source="simulated",
                     name=name, twin={"seed": seed, "config": asdict(config), "restarts": restarts},
                     notes="Generated by `python -m driftlib twin`.")
    meta.base = select_base(train)
    if out is not None:
        write_study(out, meta, train, test)
    return meta, train, test


def with_experiments(config: TwinConfig, n_experiments: int) -> TwinConfig:
    """The same scenario with another number of experiments."""
    return replace(config, n_experiments=n_experiments)


def with_sample_rate(config: TwinConfig, sample_rate_hz: float) -> TwinConfig:
    """The same scenario sampled at ``sample_rate_hz``, its recordings as long in seconds.

    The rig's physics is in seconds (pulse periods, lags, time constants,
    drift per second), so only the clock and the number of samples change;
    the ADC's white noise stays per sample, as a real converter's does.

    >>> with_sample_rate(TwinConfig(), 90.0).n_samples
    4800
    """
    sample_rate_hz = checked_sample_rate_hz(sample_rate_hz)
    n_samples = int(round(config.n_samples * sample_rate_hz / config.sample_rate_hz))
    return replace(config, sample_rate_hz=sample_rate_hz, n_samples=n_samples)
