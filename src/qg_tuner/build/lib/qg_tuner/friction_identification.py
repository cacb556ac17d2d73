"""Identification of the data-based friction table (ref. [6], Fig. 3(c), Fig. 5) from a recording.

What a user runs on a machine, with nothing from inside the plant:

1. a motion made for it (:func:`identification_motion`): the reference r = A (1 - cos 2 pi f t)
   of the scenario, slow and over a stroke of several pre-rolling widths, so that the stage
   reverses from the rolling region in both directions, several times, while the inertia and
   viscosity torques stay a fraction of a percent of Tc;
2. run by the controller in mode ``none`` (no friction compensation) and recorded: the
   commanded current (held by the drive over each period, ZOH) and the encoder position, an
   ``AxisRecording`` with ``position_m`` and ``current_total_a`` (a bag's /encoder and
   /current_command joined by step: ``qg_recording.bag.read_motion_recording``; a drive's CSV
   trace: ``qg_recording.csv_reader.read_csv_motion``; arrays: :func:`recording_from_samples`),
   placed on the control grid by its steps, else by its times;
3. :func:`identify_friction`: the friction torque of eq. (1),

       T_rf = K_T i - J_n theta'' - D_n theta',   theta = x / R,

   evaluated per control period [t_k, t_k + Ts] where the current i_k is constant: averaged
   over the period, J_n (theta'(t_k+1) - theta'(t_k)) / Ts + D_n (theta(t_k+1) - theta(t_k)) / Ts
   = K_T i_k - mean T_rf exactly, so the estimate is the period mean of the friction, at the
   period's mid-point. theta and theta' at the samples come from a Savitzky-Golay smoother
   of the encoder (scipy.signal.savgol_filter);
4. against the displacement d from the last reversal of the MEASURED motion (the extremum of
   the smoothed position, to a fraction of a sample), per direction: a reversal to -x is
   mirrored (d = x_rev - x, T -> -T) so that both run from about -Tc to +Tc; the start of
   motion from rest (no reversal: the friction state before it is unknown) and the period
   holding a reversal are rejected;
5. the repeats are averaged by a local quadratic regression on the table's grid; the two
   directions are averaged into the controller's odd-symmetric table, and their difference is
   reported (a direction-dependent Tc shows as a constant offset, Tc_pos - Tc_neg);
6. the pre-rolling width is where the curve reaches its plateau (within a tolerance above the
   noise); the table holds the curve at the scenario's resolution (0.1 um) over it, and the
   plateau (the saturated value) beyond.

Sign conventions (the README's): friction opposes motion, J theta'' + D theta' = K_T i - T_rf;
the table is for a reversal to +x, from about -Tc at d = 0 to +Tc.

Pure numerics (numpy, scipy): no rclpy, nothing of the simulator. Every problem with the data
is an :class:`IdentificationError` with one line a user can act on.
"""

from __future__ import annotations

import datetime
import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from scipy.signal import savgol_filter

from qg_common.errors import QgError
from qg_common.scenario import Scenario
from qg_recording.axis_recording import AxisRecording, join_by_step

__all__ = [
    'IdentificationError', 'IdentificationMotion', 'identification_motion',
    'recording_from_samples', 'IdentificationModel', 'IdentificationOptions', 'Reversal',
    'BranchSamples', 'IdentificationResult', 'identify_friction', 'local_quadratic',
    'DIRECTION_NAMES', 'PERIOD_TOLERANCE',
]

DIRECTION_NAMES = {1: 'to +x', -1: 'to -x'}
# The sample period of the data must be the model's within this fraction.
PERIOD_TOLERANCE = 0.01
# More samples than this between the first and the last step is not one recording.
_MAX_GRID_SAMPLES = 100_000_000


class IdentificationError(QgError, ValueError):
    """The recording cannot give a friction table (too short, no reversal, ...); one line."""


# -- the motion ------------------------------------------------------------------------------
@dataclass(frozen=True)
class IdentificationMotion:
    """The reference of the identification run, r = A (1 - cos 2 pi f t) over ``cycles``.

    The figures of merit of the motion for the scenario's nominal model (at the reversal,
    where the friction is identified): the inertia torque J_n a / R (a = A (2 pi f)^2 the
    acceleration at the reversal), the viscous torque D_n v / R at the end of the pre-rolling
    region (v = sqrt(2 d_pr a)) and at the peak velocity A 2 pi f, the samples taken while the
    stage crosses the pre-rolling region, the run time, and the reversals per direction.
    """

    amplitude_m: float
    frequency_hz: float
    cycles: int
    inertia_torque_nm: float = math.nan
    viscous_torque_pre_rolling_nm: float = math.nan
    viscous_torque_peak_nm: float = math.nan
    samples_over_pre_rolling: float = math.nan
    coulomb_torque_nm: float = math.nan

    @property
    def duration_s(self) -> float:
        return self.cycles / self.frequency_hz

    @property
    def reversals_per_direction(self) -> Dict[int, int]:
        """Reversals of the cosine: m = 1 .. 2 cycles - 1, odd m to -x (cycles), even to +x."""
        return {1: self.cycles - 1, -1: self.cycles}

    def as_reference(self) -> Dict[str, object]:
        """The reference fields, for ``scenario.with_reference(**motion.as_reference())``."""
        return {'amplitude_m': self.amplitude_m, 'frequency_hz': self.frequency_hz,
                'cycles': self.cycles}

    def apply(self, scenario: Scenario) -> Scenario:
        """``scenario`` with this motion as its reference (any scenario: the plant is kept)."""
        return scenario.with_reference(**self.as_reference())

    def describe(self) -> str:
        text = (f'r = A (1 - cos 2 pi f t), A = {self.amplitude_m * 1e6:.4g} um, '
                f'f = {self.frequency_hz:.4g} Hz, {self.cycles} cycles ({self.duration_s:.4g} s, '
                f'reversals {self.reversals_per_direction[1]} to +x, '
                f'{self.reversals_per_direction[-1]} to -x)')
        if math.isfinite(self.inertia_torque_nm) and self.coulomb_torque_nm > 0.0:
            tc = self.coulomb_torque_nm
            text += (f'; at the reversal J_n a / R = {self.inertia_torque_nm / tc:.2%} of Tc, '
                     f'D_n v / R = {self.viscous_torque_pre_rolling_nm / tc:.2%} of Tc at the end '
                     f'of pre-rolling ({self.viscous_torque_peak_nm / tc:.2%} at peak velocity), '
                     f'{self.samples_over_pre_rolling:.0f} samples over pre-rolling')
        return text


def _round_down(value: float, digits: int = 2) -> float:
    """``value`` > 0 rounded down to ``digits`` significant digits (0.503 -> 0.5)."""
    exponent = math.floor(math.log10(value)) - digits + 1
    scale = 10.0 ** exponent
    return math.floor(value / scale + 1e-9) * scale


def motion_figures(scenario: Scenario, amplitude_m: float, frequency_hz: float,
                   cycles: int) -> IdentificationMotion:
    """The motion and its figures of merit for the scenario's nominal model."""
    nominal = scenario.nominal_model
    width = scenario.friction_model.pre_rolling_displacement_m
    omega = 2.0 * math.pi * frequency_hz
    accel = amplitude_m * omega ** 2
    v_pre_rolling = math.sqrt(2.0 * width * accel)
    return IdentificationMotion(
        amplitude_m=amplitude_m, frequency_hz=frequency_hz, cycles=int(cycles),
        inertia_torque_nm=nominal.inertia_kgm2 * accel / nominal.lead_m_per_rad,
        viscous_torque_pre_rolling_nm=(nominal.viscosity_nms_per_rad * v_pre_rolling
                                       / nominal.lead_m_per_rad),
        viscous_torque_peak_nm=(nominal.viscosity_nms_per_rad * amplitude_m * omega
                                / nominal.lead_m_per_rad),
        samples_over_pre_rolling=math.sqrt(2.0 * width / accel) / scenario.sample_period_s,
        coulomb_torque_nm=scenario.friction_model.coulomb_torque_nm)


def identification_motion(scenario: Scenario, *, samples_over_pre_rolling: float = 200.0,
                          stroke_widths: float = 10.0, repeats: int = 3) -> IdentificationMotion:
    """The motion for identifying the friction of ``scenario``'s axis (apply it with ``.apply``).

    * stroke 2A = ``stroke_widths`` x the nominal pre-rolling width (10 x 10 um = 100 um): the
      stage reverses from the rolling region, and the plateau is seen over several widths;
    * the acceleration at the reversal a = A (2 pi f)^2 such that the stage takes
      ``samples_over_pre_rolling`` samples to cross the pre-rolling region from the reversal
      (d = a t^2 / 2): a = 2 d_pr / (N Ts)^2; f is then rounded down to two significant digits
      (0.503 -> 0.5 Hz at Ts = 1 ms). With the paper's constants the inertia torque at the
      reversal is 0.1 % of Tc and the viscous torque 0.2 %: errors of 20 % in J_n or D_n
      cost less than 0.05 % of Tc (the paper's 5 mm, 1 Hz motion: 46 % and 60 %, 10 samples);
    * ``repeats`` reversals to +x (cycles = repeats + 1; one more to -x).
    """
    if not samples_over_pre_rolling > 0.0 or not stroke_widths > 2.0:
        raise IdentificationError('identification motion: samples_over_pre_rolling must be > 0 '
                                  'and stroke_widths > 2')
    if int(repeats) < 1:
        raise IdentificationError(f'identification motion: repeats must be >= 1, got {repeats!r}')
    width = scenario.friction_model.pre_rolling_displacement_m
    amplitude = 0.5 * stroke_widths * width
    accel = 2.0 * width / (samples_over_pre_rolling * scenario.sample_period_s) ** 2
    frequency = _round_down(math.sqrt(accel / amplitude) / (2.0 * math.pi))
    return motion_figures(scenario, amplitude, frequency, int(repeats) + 1)


# -- the recording ---------------------------------------------------------------------------
def _check_finite(name: str, values: np.ndarray, source: str) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        raise IdentificationError(f'{source}: {int(bad.sum())} {name} value(s) are NaN or infinite '
                                  f'(first at sample {int(np.argmax(bad))})')


def recording_from_samples(encoder_steps: Sequence[int], encoder_position_m: Sequence[float],
                           command_steps: Sequence[int], command_current_a: Sequence[float],
                           sample_period_s: float, *, t0_s: float = 0.0,
                           source: str = 'the recording') -> AxisRecording:
    """The encoder samples and the current commands joined by their step (a command answers
    the encoder sample of its step; ``qg_recording.axis_recording.join_by_step``): one sample per step
    either has, position_m or current_total_a NaN where the other lacks it; a repeated step
    keeps its last value. t_s = (k - k_first) Ts from ``t0_s``, the time of the first step."""
    enc_k = np.asarray(encoder_steps, dtype=np.int64)
    cmd_k = np.asarray(command_steps, dtype=np.int64)
    enc_x = np.asarray(encoder_position_m, dtype=float)
    cmd_i = np.asarray(command_current_a, dtype=float)
    if enc_k.size == 0 or cmd_k.size == 0:
        raise IdentificationError(f'{source}: no {"encoder" if enc_k.size == 0 else "current"} '
                                  'samples')
    _check_finite('encoder position', enc_x, source)
    _check_finite('current', cmd_i, source)
    steps, (position, current) = join_by_step((enc_k, enc_x), (cmd_k, cmd_i))
    return AxisRecording(t_s=(steps - steps[0]) * float(sample_period_s), step=steps,
                         position_m=position, current_total_a=current, time_origin_s=float(t0_s),
                         time_source='step x sample period', source=source)


def _check_period(period_s: float, sample_period_s: float, source: str) -> None:
    """A recording of another axis or rate is refused."""
    if abs(period_s - sample_period_s) > PERIOD_TOLERANCE * sample_period_s:
        raise IdentificationError(f'{source}: the samples are {period_s:.6g} s apart, the '
                                  f'scenario\'s sample period is {sample_period_s:g} s')


def _period_of_steps(steps: np.ndarray, times: np.ndarray) -> Optional[float]:
    """The time per step [s] (median), or None when the times do not advance (a single
    sample, or stamps not filled in: the steps alone place the samples then)."""
    order = np.argsort(steps, kind='stable')
    dk = np.diff(steps[order]).astype(float)
    dt = np.diff(times[order])
    ok = (dk > 0) & np.isfinite(dt)
    if not ok.any() or not np.any(dt[ok] != 0.0):
        return None
    return float(np.median(dt[ok] / dk[ok]))


def _grid_steps(recording: AxisRecording, sample_period_s: float, source: str) -> np.ndarray:
    """Each sample's index k on the control grid (k = 0 at the first): its step when the
    recording has steps (the times then only check the period), else its time / Ts."""
    t = np.asarray(recording.t_s, dtype=float)
    if recording.step is not None:
        k = recording.step - recording.step.min()
        period = _period_of_steps(k, t)
        if period is not None:
            _check_period(period, sample_period_s, source)
        return k
    _check_finite('time', t, source)
    if np.any(np.diff(t) <= 0.0):
        raise IdentificationError(f'{source}: the time column does not increase')
    # The spacing itself: steps rounded from the times would follow any rate.
    if t.size > 1:
        _check_period(float(np.median(np.diff(t))), sample_period_s, source)
    k_float = (t - t[0]) / sample_period_s
    k = np.round(k_float).astype(np.int64)
    if np.max(np.abs(k_float - k)) > 0.25:
        raise IdentificationError(f'{source}: the samples are not on a grid of the sample period '
                                  f'{sample_period_s:g} s (irregular sampling)')
    return k


def _on_control_grid(recording: AxisRecording, sample_period_s: float, source: str
                     ) -> Tuple[float, np.ndarray, np.ndarray]:
    """(t0 [s], position [m], current [A]) on the control grid t_k = t0 + k Ts, k = 0 .. n-1:
    position[k] the encoder at t_k, current[k] the current held over [t_k, t_k + Ts); NaN
    where the recording has no sample."""
    lacking = [name for name in ('position_m', 'current_total_a')
               if getattr(recording, name) is None]
    if lacking:
        raise IdentificationError(f'{source}: no {" and no ".join(lacking)} (the identification '
                                  'needs the encoder position and the commanded current)')
    if len(recording) == 0:
        raise IdentificationError(f'{source}: no samples')
    k = _grid_steps(recording, sample_period_s, source)
    n = int(k.max()) + 1
    if n > _MAX_GRID_SAMPLES:
        raise IdentificationError(f'{source}: steps span {n} samples: not one recording')
    position = np.full(n, np.nan)
    current = np.full(n, np.nan)
    position[k] = recording.position_m
    current[k] = recording.current_total_a
    t0_s = recording.time_origin_s + float(recording.t_s[int(np.argmin(k))])
    return t0_s, position, current


# -- the model and the options ---------------------------------------------------------------
@dataclass(frozen=True)
class IdentificationModel:
    """What the identification knows of the axis: the nominal model of eq. (1) and Ts."""

    torque_constant_nm_per_a: float
    inertia_kgm2: float
    viscosity_nms_per_rad: float
    lead_m_per_rad: float
    sample_period_s: float
    table_resolution_m: float = 1e-7
    # The pre-rolling width the motion was designed for (the scenario's friction_model): it
    # bounds the analysed displacement (IdentificationOptions.analysis_widths); None: no bound.
    nominal_pre_rolling_m: Optional[float] = None

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> 'IdentificationModel':
        nominal = scenario.nominal_model
        return cls(torque_constant_nm_per_a=nominal.torque_constant_nm_per_a,
                   inertia_kgm2=nominal.inertia_kgm2,
                   viscosity_nms_per_rad=nominal.viscosity_nms_per_rad,
                   lead_m_per_rad=nominal.lead_m_per_rad,
                   sample_period_s=scenario.sample_period_s,
                   table_resolution_m=scenario.controller.friction_table_resolution_m,
                   nominal_pre_rolling_m=scenario.friction_model.pre_rolling_displacement_m)


@dataclass(frozen=True)
class IdentificationOptions:
    """Knobs of the identification, with defaults measured on the simulated stage.

    smoother_window / smoother_order: the Savitzky-Golay filter of the encoder (samples, odd).
    reversal_hysteresis_m: the motion must retreat this far from an extremum for it to count
    as a reversal (noise and nested micro-reversals do not). min_travel_fraction: a reversal
    is used when the travel before and after it is at least this fraction of the median
    travel between reversals (the stage reversed from the rolling region and left the
    pre-rolling region again). min_repeats: reversals needed per direction.
    min_samples_per_fit: the local regression at each grid point uses at least this many
    samples (its bandwidth grows until it does), never a bandwidth below the resolution.
    plateau_tolerance: the curve is on its plateau within max(this x Tc, 3 x its noise).
    The displacement analysed after each reversal: max_displacement_m, else 0.9 x the shortest
    travel used, at most analysis_widths x the nominal pre-rolling width (the plateau is
    taken from the second half of it, so the width found may be up to half of it).
    """

    smoother_window: int = 15
    smoother_order: int = 3
    reversal_hysteresis_m: float = 1e-6
    min_travel_fraction: float = 0.5
    min_repeats: int = 2
    min_samples_per_fit: int = 24
    plateau_tolerance: float = 0.0025
    max_displacement_m: Optional[float] = None
    analysis_widths: float = 5.0


# -- the result ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Reversal:
    """A reversal of the measured motion: time [s], position [m], direction after it, and
    whether it was used (reason when not)."""

    time_s: float
    position_m: float
    direction: int
    travel_before_m: float
    travel_after_m: float
    used: bool
    reason: str = ''


@dataclass(frozen=True, eq=False)
class BranchSamples:
    """The samples of the used branches, mirrored to a reversal to +x."""

    displacement_m: np.ndarray      # d >= 0 from the reversal [m] (mid-period)
    torque_nm: np.ndarray           # direction x T_rf estimate [N m] (period mean)
    direction: np.ndarray           # +1 / -1: the reversal the sample follows
    branch: np.ndarray              # index of its reversal in IdentificationResult.reversals
    period: np.ndarray              # its period k (from sample k to k + 1) in the recording
    inertia_torque_nm: np.ndarray   # J_n theta'' removed [N m] (direction x)
    viscous_torque_nm: np.ndarray   # D_n theta' removed [N m] (direction x)


@dataclass(frozen=True, eq=False)
class IdentificationResult:
    """The identified table and how well the data support it."""

    displacement_m: np.ndarray          # table grid 0 .. width [m]
    torque_nm: np.ndarray               # table values (odd-symmetric average), reversal to +x
    coulomb_torque_nm: float            # the plateau (saturated value) Tc [N m]
    pre_rolling_width_m: float          # where the curve reaches its plateau [m]
    grid_m: np.ndarray                  # analysis grid 0 .. max displacement [m]
    curves_nm: Dict[int, np.ndarray]    # per direction (mirrored) on grid_m
    curve_nm: np.ndarray                # their average on grid_m
    samples: BranchSamples
    reversals: Tuple[Reversal, ...]
    residual_rms_nm: float              # RMS of the samples about the table
    residual_rms_per_direction_nm: float  # RMS of the samples about their direction's curve
    direction_offset_nm: float          # mean of curve(+x) - curve(-x) over the plateau
    direction_difference_max_nm: float  # max |curve(+x) - curve(-x)| over 0 .. width
    max_inertia_torque_nm: float        # max |J_n theta''| removed over 0 .. width
    max_viscous_torque_nm: float        # max |D_n theta'| removed over 0 .. width
    missing_samples: int
    source: str
    stroke_m: float = math.nan              # median travel between reversals [m]
    reversal_interval_s: float = math.nan   # median time between reversals [s]
    peak_speed_m_per_s: float = math.nan    # max |velocity| of the measured motion
    notes: Tuple[str, ...] = field(default=())

    def measured_motion(self) -> str:
        """The motion as the recording shows it (one line)."""
        repeats = self.repeats()
        text = (f'measured stroke {self.stroke_m * 1e6:.4g} um, {len(self.reversals)} reversals '
                f'({repeats[1]} to +x and {repeats[-1]} to -x used)')
        if math.isfinite(self.reversal_interval_s):
            text += f' every {self.reversal_interval_s:.4g} s'
        return text + f', peak speed {self.peak_speed_m_per_s * 1e3:.4g} mm/s'

    @property
    def residual_fraction(self) -> float:
        return self.residual_rms_nm / self.coulomb_torque_nm

    def repeats(self) -> Dict[int, int]:
        counts = {1: 0, -1: 0}
        for r in self.reversals:
            if r.used:
                counts[r.direction] += 1
        return counts

    def table_at(self, displacement_m) -> np.ndarray:
        """The table (reversal to +x) at displacement(s) d, held beyond its end, as the
        controller reads it."""
        d = np.asarray(displacement_m, dtype=float)
        return np.interp(d, self.displacement_m, self.torque_nm)

    def summary(self) -> Dict[str, object]:
        """Plain numbers (JSON)."""
        repeats = self.repeats()
        return {
            'source': self.source,
            'coulomb_torque_nm': self.coulomb_torque_nm,
            'pre_rolling_width_m': self.pre_rolling_width_m,
            'table_points': int(self.displacement_m.size),
            'reversals_used': {'to_positive': repeats[1], 'to_negative': repeats[-1]},
            'reversals_rejected': [
                {'time_s': r.time_s, 'direction': r.direction, 'reason': r.reason}
                for r in self.reversals if not r.used],
            'samples': int(self.samples.displacement_m.size),
            'residual_rms_nm': self.residual_rms_nm,
            'residual_fraction_of_tc': self.residual_fraction,
            'residual_rms_per_direction_nm': self.residual_rms_per_direction_nm,
            'direction_offset_nm': self.direction_offset_nm,
            'direction_difference_max_nm': self.direction_difference_max_nm,
            'max_inertia_torque_nm': self.max_inertia_torque_nm,
            'max_viscous_torque_nm': self.max_viscous_torque_nm,
            'missing_samples': self.missing_samples,
            'stroke_m': self.stroke_m,
            'reversal_interval_s': self.reversal_interval_s,
            'peak_speed_m_per_s': self.peak_speed_m_per_s,
            'notes': list(self.notes),
        }

    def provenance(self, motion: str = '', date: Optional[str] = None) -> List[str]:
        """Header lines of the table file: source, motion, date, plateau, residual."""
        date = date or datetime.datetime.now().astimezone().isoformat(timespec='seconds')
        repeats = self.repeats()
        tc = self.coulomb_torque_nm
        lines = [f'source: identified from {self.source} by qg_tuner.identify_cli, {date}',
                 'method: T_rf = K_T i - J_n theta\'\' - D_n theta\' per period (mode none), '
                 'vs displacement from the measured reversal; both directions mirrored and averaged']
        if motion:
            lines.append(f'motion: {motion}')
        lines.append(f'motion recorded: {self.measured_motion()}')
        lines += [
            f'reversals used: {repeats[1]} to +x, {repeats[-1]} to -x; '
            f'{self.samples.displacement_m.size} samples',
            f'plateau Tc = {tc:.5g} N m, pre-rolling width {self.pre_rolling_width_m * 1e6:.4g} um '
            f'(where the curve reaches its plateau)',
            f'residual RMS {self.residual_rms_nm:.4g} N m = {self.residual_fraction:.2%} of Tc '
            f'({self.residual_rms_per_direction_nm:.4g} N m about each direction\'s curve)',
            f'direction difference (+x minus mirrored -x): offset {self.direction_offset_nm:+.4g} '
            f'N m on the plateau, max {self.direction_difference_max_nm:.4g} N m over pre-rolling',
        ]
        return lines


# -- numerics --------------------------------------------------------------------------------
def _contiguous_runs(valid: np.ndarray) -> List[Tuple[int, int]]:
    """[(start, stop), ...] of the runs of True in ``valid``."""
    padded = np.concatenate(([False], valid, [False]))
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist()))


def _smooth(position: np.ndarray, window: int, order: int,
            period: float) -> Tuple[np.ndarray, np.ndarray]:
    """Smoothed position and velocity at the samples (NaN where a run of recorded samples
    is shorter than the window, and over the half window at each end of a run)."""
    xs = np.full(position.shape, np.nan)
    vs = np.full(position.shape, np.nan)
    for start, stop in _contiguous_runs(np.isfinite(position)):
        if stop - start < window:
            continue
        chunk = position[start:stop]
        # Relative to the first sample: the filter's arithmetic is then at the nm scale.
        offset = chunk[0]
        xs[start:stop] = savgol_filter(chunk - offset, window, order) + offset
        vs[start:stop] = savgol_filter(chunk, window, order, deriv=1, delta=period)
        # The filter's edges extrapolate a polynomial: not measured, dropped.
        half = window // 2
        for a in (xs, vs):
            a[start:start + half] = np.nan
            a[stop - half:stop] = np.nan
    return xs, vs


def _turning_points(x: np.ndarray, hysteresis: float) -> List[int]:
    """Indices of the extrema of ``x`` (NaN skipped) from which the motion retreats by more
    than ``hysteresis``; the start and end of the data are not extrema."""
    idx = np.flatnonzero(np.isfinite(x))
    if idx.size == 0:
        return []
    points: List[int] = []
    direction = 0
    anchor = idx[0]          # start, or the running extremum
    lo = hi = idx[0]
    for k in idx[1:]:
        v = x[k]
        if direction == 0:
            if v > x[hi]:
                hi = k
            if v < x[lo]:
                lo = k
            if x[hi] - x[lo] > hysteresis:
                # The first move from rest: its start is not a reversal.
                direction = 1 if hi > lo else -1
                anchor = hi if direction > 0 else lo
            continue
        if direction > 0:
            if v >= x[anchor]:
                anchor = k
            elif x[anchor] - v > hysteresis:
                points.append(int(anchor))
                direction, anchor = -1, k
        else:
            if v <= x[anchor]:
                anchor = k
            elif v - x[anchor] > hysteresis:
                points.append(int(anchor))
                direction, anchor = 1, k
    return points


def _refine_extremum(x: np.ndarray, k: int) -> Tuple[float, float]:
    """(sub-sample index, value) of the extremum of the parabola through x[k-1 .. k+1]."""
    if k <= 0 or k >= x.size - 1 or not np.isfinite(x[k - 1:k + 2]).all():
        return float(k), float(x[k])
    a, b, c = x[k - 1], x[k], x[k + 1]
    curvature = a - 2.0 * b + c
    if curvature == 0.0:
        return float(k), float(b)
    shift = 0.5 * (a - c) / curvature
    shift = min(max(shift, -0.5), 0.5)
    return k + shift, float(b - 0.25 * (a - c) * shift)


def local_quadratic(x: np.ndarray, y: np.ndarray, grid: np.ndarray, min_samples: int,
                    min_bandwidth: float) -> Tuple[np.ndarray, np.ndarray]:
    """Local quadratic regression of y(x) at each grid point (tricube weights).

    The bandwidth at a point is the distance to its ``min_samples``-th nearest sample, at
    least ``min_bandwidth``. Unbiased for a curve that is quadratic over the bandwidth (the
    steep start of a pre-rolling branch is not flattened, as a bin average would). Returns
    (estimate, standard error) per grid point, NaN where fewer than 4 samples fall inside.
    """
    order = np.argsort(x, kind='stable')
    xs = np.asarray(x, dtype=float)[order]
    ys = np.asarray(y, dtype=float)[order]
    est = np.full(grid.shape, np.nan)
    err = np.full(grid.shape, np.nan)
    n = xs.size
    if n < 4:
        return est, err
    k = min(int(min_samples), n)
    for j, g in enumerate(np.asarray(grid, dtype=float)):
        # The k nearest samples lie among the 2k sorted samples around g.
        centre = int(np.searchsorted(xs, g))
        lo = max(0, min(centre - k, n - 2 * k))
        dist = np.partition(np.abs(xs[lo:lo + 2 * k] - g), k - 1)[k - 1]
        h = max(float(dist) * 1.0001, min_bandwidth)
        a = int(np.searchsorted(xs, g - h, side='left'))
        b = int(np.searchsorted(xs, g + h, side='right'))
        if b - a < 4:
            continue
        u = (xs[a:b] - g) / h
        w = (1.0 - np.abs(u) ** 3) ** 3
        design = np.stack([np.ones_like(u), u, u * u])          # 3 x m
        normal = (design * w) @ design.T
        try:
            inverse = np.linalg.inv(normal)
        except np.linalg.LinAlgError:
            continue
        coef = inverse @ ((design * w) @ ys[a:b])
        resid = ys[a:b] - coef @ design
        dof = max(float(w.sum()) - 3.0, 1.0)
        sigma2 = float(np.sum(w * resid ** 2)) / dof
        sandwich = inverse @ ((design * w * w) @ design.T) @ inverse
        est[j] = coef[0]
        err[j] = math.sqrt(max(sigma2 * float(sandwich[0, 0]), 0.0))
    return est, err


# -- the identification ----------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class _PeriodTorque:
    """Per control period k = [t_k, t_k+1] (n - 1 of them): mid-point position [m], the J_n and
    D_n torques removed [N m] and the friction estimate T_rf [N m] (period means); valid where
    both the estimate and the position are finite."""

    x_mid_m: np.ndarray
    inertia_nm: np.ndarray
    viscous_nm: np.ndarray
    torque_nm: np.ndarray
    valid: np.ndarray


def _smoother(position_m: np.ndarray, current_a: np.ndarray, options: IdentificationOptions,
              source: str) -> Tuple[int, int]:
    """(window, order) of the smoother [samples], after checking the samples on the grid,
    position [m] and current [A], against them."""
    window, order = int(options.smoother_window), int(options.smoother_order)
    if window % 2 == 0 or window <= order + 1:
        raise IdentificationError(f'smoother window must be odd and > order + 1, got {window}')
    minimum = 4 * window
    recorded = int(np.count_nonzero(np.isfinite(position_m) & np.isfinite(current_a)))
    if recorded < minimum:
        raise IdentificationError(f'{source}: too short: {recorded} samples with both position and '
                                  f'current, need at least {minimum}')
    return window, order


def _period_torque(current_a: np.ndarray, model: IdentificationModel, xs: np.ndarray,
                   vs: np.ndarray) -> _PeriodTorque:
    """Eq. (1) per period from the smoothed position xs [m] and velocity vs [m/s]: the current
    i_k [A] held over the period; exact period means of theta'' and theta'."""
    ts = model.sample_period_s
    r_lead = model.lead_m_per_rad
    acc_mid = (vs[1:] - vs[:-1]) / ts
    vel_mid = 0.5 * (vs[1:] + vs[:-1])
    x_mid = 0.5 * (xs[1:] + xs[:-1])
    inertia = model.inertia_kgm2 * acc_mid / r_lead
    viscous = model.viscosity_nms_per_rad * vel_mid / r_lead
    torque = model.torque_constant_nm_per_a * current_a[:-1] - inertia - viscous
    valid = np.isfinite(torque) & np.isfinite(x_mid)
    return _PeriodTorque(x_mid_m=x_mid, inertia_nm=inertia, viscous_nm=viscous, torque_nm=torque,
                         valid=valid)


def _reversals(t0_s: float, xs: np.ndarray, ts: float, options: IdentificationOptions,
               source: str):
    """The reversals of the measured motion xs [m] on the grid t0_s + k ts [s], each used or
    not (too little travel before or after it): (reversals, used ranges (index, sub-sample
    index, the next one's, direction, position [m]), typical stroke [m], minimum travel [m])."""
    turning = _turning_points(xs, options.reversal_hysteresis_m)
    if not turning:
        raise IdentificationError(
            f'{source}: no velocity reversal in the recording (the motion must go back and '
            f'forth by more than {options.reversal_hysteresis_m * 1e6:g} um)')
    finite_idx = np.flatnonzero(np.isfinite(xs))
    first_k, last_k = int(finite_idx[0]), int(finite_idx[-1])
    refined = [_refine_extremum(xs, k) for k in turning]
    positions = [first_k] + turning + [last_k]
    values = [float(xs[first_k])] + [v for _, v in refined] + [float(xs[last_k])]
    travels = np.abs(np.diff(values))
    typical = float(np.median(travels[1:-1])) if len(turning) >= 2 else float(np.max(travels))
    min_travel = options.min_travel_fraction * typical
    reversals: List[Reversal] = []
    used_ranges: List[Tuple[int, float, float, int, float]] = []
    for j in range(len(turning)):
        k_sub, x_rev = refined[j]
        before, after = float(travels[j]), float(travels[j + 1])
        direction = 1 if values[j + 2] > x_rev else -1
        reason = ''
        if before < min_travel:
            reason = (f'travel before it {before * 1e6:.3g} um < {min_travel * 1e6:.3g} um '
                      '(not from the rolling region)')
        elif after < min_travel:
            reason = f'travel after it {after * 1e6:.3g} um < {min_travel * 1e6:.3g} um'
        next_sub = float(positions[j + 2]) if j == len(turning) - 1 or reason else refined[j + 1][0]
        reversals.append(Reversal(time_s=t0_s + k_sub * ts,
                                  position_m=x_rev, direction=direction, travel_before_m=before,
                                  travel_after_m=after, used=not reason, reason=reason))
        if not reason:
            used_ranges.append((j, k_sub, next_sub, direction, x_rev))
    return reversals, used_ranges, typical, min_travel


def _check_repeats(reversals: List[Reversal], used_ranges: list, min_travel: float,
                   options: IdentificationOptions, source: str) -> None:
    """Refuses a recording without options.min_repeats usable reversals in each direction."""
    counts = {1: 0, -1: 0}
    for r in reversals:
        if r.used:
            counts[r.direction] += 1
    if not used_ranges:
        raise IdentificationError(f'{source}: no usable velocity reversal (every reversal lacks '
                                  f'{min_travel * 1e6:.3g} um of travel before or after it)')
    for direction in (1, -1):
        if counts[direction] < options.min_repeats:
            raise IdentificationError(
                f'{source}: too few repeats: {counts[direction]} usable reversal(s) '
                f'{DIRECTION_NAMES[direction]}, need {options.min_repeats} (run more cycles)')


def _analysed_displacement(reversals: List[Reversal], used_ranges: list, typical: float,
                           model: IdentificationModel, options: IdentificationOptions,
                           source: str) -> float:
    """The displacement analysed after each reversal, d_max [m]: given, else 0.9 of the
    shortest travel after a used reversal (at most analysis_widths nominal widths)."""
    travel_used = min(min(reversals[j].travel_after_m for j, *_ in used_ranges), typical)
    if options.max_displacement_m is not None:
        d_max = float(options.max_displacement_m)
    else:
        d_max = 0.9 * travel_used
        if model.nominal_pre_rolling_m is not None:
            d_max = min(d_max, options.analysis_widths * model.nominal_pre_rolling_m)
    if not d_max > 20 * model.table_resolution_m:
        raise IdentificationError(f'{source}: the motion is too short after its reversals '
                                  f'({d_max * 1e6:.3g} um analysed)')
    return d_max


def _branch_samples(used_ranges: list, periods: _PeriodTorque, d_max: float, n: int) -> BranchSamples:
    """Branch samples: periods that start at or after the reversal and end before the next,
    up to d_max [m] from it, mirrored to a reversal to +x. n: samples in the recording."""
    k_period = np.arange(n - 1, dtype=float)
    parts: Dict[str, List[np.ndarray]] = {name: [] for name in (
        'd', 'T', 'dir', 'branch', 'period', 'inertia', 'viscous')}
    for j, k_sub, next_sub, direction, x_rev in used_ranges:
        sel = (k_period >= k_sub) & (k_period + 1.0 <= next_sub) & periods.valid
        d = direction * (periods.x_mid_m - x_rev)
        sel &= d <= d_max
        idx = np.flatnonzero(sel)
        parts['d'].append(np.maximum(d[idx], 0.0))
        parts['T'].append(direction * periods.torque_nm[idx])
        parts['dir'].append(np.full(idx.size, direction, dtype=np.int8))
        parts['branch'].append(np.full(idx.size, j, dtype=np.int64))
        parts['period'].append(idx.astype(np.int64))
        parts['inertia'].append(direction * periods.inertia_nm[idx])
        parts['viscous'].append(direction * periods.viscous_nm[idx])
    cat = {name: np.concatenate(values_) for name, values_ in parts.items()}
    return BranchSamples(displacement_m=cat['d'], torque_nm=cat['T'], direction=cat['dir'],
                         branch=cat['branch'], period=cat['period'], inertia_torque_nm=cat['inertia'],
                         viscous_torque_nm=cat['viscous'])


def _direction_curves(samples: BranchSamples, grid: np.ndarray, options: IdentificationOptions,
                      resolution_m: float, source: str
                      ) -> Tuple[Dict[int, np.ndarray], Dict[int, np.ndarray]]:
    """The repeats averaged on the grid [m], per direction, by local quadratic regression:
    (curves, their standard errors) [N m]."""
    curves: Dict[int, np.ndarray] = {}
    errors: Dict[int, np.ndarray] = {}
    for direction in (1, -1):
        mask = samples.direction == direction
        curves[direction], errors[direction] = local_quadratic(
            samples.displacement_m[mask], samples.torque_nm[mask], grid,
            options.min_samples_per_fit, resolution_m)
        if not np.isfinite(curves[direction]).all():
            bad = grid[~np.isfinite(curves[direction])]
            raise IdentificationError(
                f'{source}: too few samples {DIRECTION_NAMES[direction]} near d = '
                f'{bad[0] * 1e6:.3g} um to estimate the friction there')
    return curves, errors


def _plateau(grid: np.ndarray, curve: np.ndarray, curve_err: np.ndarray, d_max: float,
             options: IdentificationOptions, source: str, notes: List[str]
             ) -> Tuple[float, np.ndarray, int]:
    """The plateau: (its level Tc [N m] from the tail, the tail's mask, the index on the grid
    of the pre-rolling width: where the curve stays within tolerance of the level)."""
    tail = grid >= 0.5 * d_max
    t_sat = float(np.mean(curve[tail]))
    if not t_sat > 0.0:
        raise IdentificationError(f'{source}: the identified friction does not rise to a positive '
                                  f'plateau after the reversals (mean {t_sat:.3g} N m): the '
                                  'current or position sign, or K_T, is wrong')
    noise = float(np.sqrt(np.mean(curve_err[tail] ** 2)))
    spread = float(np.std(curve[tail]))
    tolerance = max(options.plateau_tolerance * t_sat, 3.0 * noise, 3.0 * spread)
    on_plateau = curve >= t_sat - tolerance
    if on_plateau[0]:
        raise IdentificationError(f'{source}: the friction shows no pre-rolling region (the '
                                  'curve is on its plateau from the reversal on)')
    # The first point from which the curve stays on the plateau over a stretch (5 % of the
    # range analysed): noise does not end the pre-rolling region early, nor a slow trend of
    # the plateau (a viscosity D_n off) move its end late.
    stretch = max(5, grid.size // 20)
    staying = np.flatnonzero(np.convolve(on_plateau.astype(float), np.ones(stretch),
                                         mode='valid') == stretch)
    width_index = int(staying[0]) if staying.size else grid.size - 1
    if grid[width_index] > 0.5 * d_max:
        raise IdentificationError(
            f'{source}: no plateau: the friction settles within {tolerance:.3g} N m of its final '
            f'{t_sat:.4g} N m only {grid[width_index] * 1e6:.3g} um after the reversals, past half '
            f'of the {d_max * 1e6:.3g} um analysed (use a longer stroke, or a slower motion if the '
            'inertia torque removed is large)')
    rise = np.polyfit(grid[tail], curve[tail], 1)[0] * (grid[tail][-1] - grid[tail][0])
    if abs(rise) > 0.05 * t_sat:
        notes.append(f'the plateau is not flat: it changes by {rise:+.3g} N m over '
                     f'{grid[tail][0] * 1e6:.3g}..{grid[tail][-1] * 1e6:.3g} um (viscosity D_n?)')
    return t_sat, tail, width_index


def _table(grid: np.ndarray, curve: np.ndarray, width_index: int,
           t_sat: float) -> Tuple[np.ndarray, np.ndarray]:
    """The table (displacement [m], torque [N m]): the curve over the pre-rolling width, its
    last point the plateau Tc."""
    table_d = grid[:width_index + 1].copy()
    table_t = curve[:width_index + 1].copy()
    table_t[-1] = t_sat
    return table_d, table_t


def _fit_figures(samples: BranchSamples, table_d: np.ndarray, table_t: np.ndarray,
                 grid: np.ndarray, curves: Dict[int, np.ndarray], tail: np.ndarray,
                 width_index: int) -> Dict[str, float]:
    """Residuals [N m] about the table and per direction, the direction difference [N m]."""
    fitted = np.interp(samples.displacement_m, table_d, table_t)
    per_dir = np.empty_like(fitted)
    for direction in (1, -1):
        mask = samples.direction == direction
        per_dir[mask] = np.interp(samples.displacement_m[mask], grid, curves[direction])
    difference = curves[1] - curves[-1]
    return dict(
        residual_rms_nm=float(np.sqrt(np.mean((samples.torque_nm - fitted) ** 2))),
        residual_rms_per_direction_nm=float(np.sqrt(np.mean((samples.torque_nm - per_dir) ** 2))),
        direction_offset_nm=float(np.mean(difference[tail])),
        direction_difference_max_nm=float(np.max(np.abs(difference[:width_index + 1]))))


def _model_terms(samples: BranchSamples, width_m: float, t_sat: float,
                 notes: List[str]) -> Tuple[float, float]:
    """The largest inertia and viscous torques removed [N m] over the pre-rolling width
    width_m [m]; a note when one exceeds 10 % of Tc."""
    pre = samples.displacement_m <= width_m
    max_inertia = float(np.max(np.abs(samples.inertia_torque_nm[pre]), initial=0.0))
    max_viscous = float(np.max(np.abs(samples.viscous_torque_nm[pre]), initial=0.0))
    for name, value in (('inertia J_n theta\'\'', max_inertia),
                        ('viscous D_n theta\'', max_viscous)):
        if value > 0.1 * t_sat:
            notes.append(f'the {name} torque removed reaches {value / t_sat:.0%} of Tc: the table '
                         'depends on the nominal model (use a slower motion)')
    return max_inertia, max_viscous


def identify_friction(recording: AxisRecording, model: IdentificationModel,
                      options: Optional[IdentificationOptions] = None) -> IdentificationResult:
    """Identify the friction table from a recording of the identification motion in mode none:
    its encoder ``position_m`` and commanded ``current_total_a`` (held over the period after
    each sample), placed on the control grid by ``step``, else by ``t_s``.

    Raises IdentificationError (one line) when the recording cannot give a table: no position
    or current, sample period not the model's, too short, no reversal, too few repeats, no
    plateau.
    """
    options = options or IdentificationOptions()
    source = recording.source or 'the recording'
    t0_s, position_m, current_a = _on_control_grid(recording, model.sample_period_s, source)
    window, order = _smoother(position_m, current_a, options, source)
    notes: List[str] = []
    missing_samples = int(np.count_nonzero(np.isnan(position_m) | np.isnan(current_a)))
    if missing_samples:
        notes.append(f'{missing_samples} sample(s) missing (position or current): the '
                     'periods around them are not used')
    xs, vs = _smooth(position_m, window, order, model.sample_period_s)
    periods = _period_torque(current_a, model, xs, vs)
    reversals, used_ranges, typical, min_travel = _reversals(t0_s, xs, model.sample_period_s,
                                                             options, source)
    _check_repeats(reversals, used_ranges, min_travel, options, source)
    d_max = _analysed_displacement(reversals, used_ranges, typical, model, options, source)
    samples = _branch_samples(used_ranges, periods, d_max, position_m.size)
    res = model.table_resolution_m
    grid = np.arange(0.0, d_max + 0.5 * res, res)
    curves, errors = _direction_curves(samples, grid, options, res, source)
    curve = 0.5 * (curves[1] + curves[-1])
    t_sat, tail, width_index = _plateau(grid, curve, 0.5 * np.hypot(errors[1], errors[-1]), d_max,
                                        options, source, notes)
    table_d, table_t = _table(grid, curve, width_index, t_sat)
    figures = _fit_figures(samples, table_d, table_t, grid, curves, tail, width_index)
    max_inertia, max_viscous = _model_terms(samples, float(table_d[-1]), t_sat, notes)
    return IdentificationResult(
        displacement_m=table_d, torque_nm=table_t, coulomb_torque_nm=t_sat,
        pre_rolling_width_m=float(table_d[-1]), grid_m=grid, curves_nm=curves, curve_nm=curve,
        samples=samples, reversals=tuple(reversals), **figures, max_inertia_torque_nm=max_inertia,
        max_viscous_torque_nm=max_viscous, missing_samples=missing_samples,
        source=source, stroke_m=typical,
        reversal_interval_s=(float(np.median(np.diff([r.time_s for r in reversals])))
                             if len(reversals) >= 2 else math.nan),
        peak_speed_m_per_s=float(np.nanmax(np.abs(vs))), notes=tuple(notes))
