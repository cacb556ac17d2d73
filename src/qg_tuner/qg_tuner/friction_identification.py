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
is an :class:`IdentificationError` with one line a user can act on. The motion's design is
``identification_motion``, the recording put on the control grid ``control_grid``, the generic
numerics (smoother, turning points, local regression) ``numerics``; this module holds the
identification itself (its model, options, result and procedure) and re-exports the rest.
"""

from __future__ import annotations

import datetime
import math
from dataclasses import dataclass, field
from typing import Dict, List, NamedTuple, Optional, Tuple

import numpy as np

from qg_common.notes import Notes
from qg_common.scenario import Scenario
from qg_recording.axis_recording import AxisRecording

from .control_grid import PERIOD_TOLERANCE, on_control_grid, recording_from_samples
from .errors import IdentificationError
from .identification_motion import IdentificationMotion, identification_motion, motion_figures
from .numerics import local_quadratic, refine_extremum, smooth, turning_points

__all__ = [
    'IdentificationError', 'IdentificationMotion', 'identification_motion',
    'recording_from_samples', 'IdentificationModel', 'IdentificationOptions', 'Reversal',
    'BranchSamples', 'IdentificationResult', 'identify_friction', 'local_quadratic',
    'DIRECTION_NAMES', 'PERIOD_TOLERANCE', 'motion_figures',
]

DIRECTION_NAMES = {1: 'to +x', -1: 'to -x'}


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


# -- the identification ----------------------------------------------------------------------
class _Branch(NamedTuple):
    """A used reversal's branch: the reversal's index among all, its sub-sample index, the
    sub-sample index where the branch ends (the next reversal's), its direction, and the
    position of the reversal [m]."""

    index: int
    k_sub: float
    next_sub: float
    direction: int
    x_rev_m: float


class _MotionReversals(NamedTuple):
    """Every reversal of the measured motion, the used ones' branches, the typical stroke [m]
    and the minimum travel [m] a used reversal has before and after it."""

    reversals: List[Reversal]
    used: List[_Branch]
    typical_stroke_m: float
    min_travel_m: float


class _Plateau(NamedTuple):
    """The friction's plateau: level Tc [N m], the tail it is taken from (mask on the grid),
    and the grid index of the pre-rolling width."""

    level_nm: float
    tail: np.ndarray
    width_index: int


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
               source: str) -> _MotionReversals:
    """The reversals of the measured motion xs [m] on the grid t0_s + k ts [s], each used or
    not (too little travel before or after it)."""
    turning = turning_points(xs, options.reversal_hysteresis_m)
    if not turning:
        raise IdentificationError(
            f'{source}: no velocity reversal in the recording (the motion must go back and '
            f'forth by more than {options.reversal_hysteresis_m * 1e6:g} um)')
    finite_idx = np.flatnonzero(np.isfinite(xs))
    first_k, last_k = int(finite_idx[0]), int(finite_idx[-1])
    refined = [refine_extremum(xs, k) for k in turning]
    positions = [first_k] + turning + [last_k]
    values = [float(xs[first_k])] + [v for _, v in refined] + [float(xs[last_k])]
    travels = np.abs(np.diff(values))
    typical = float(np.median(travels[1:-1])) if len(turning) >= 2 else float(np.max(travels))
    min_travel = options.min_travel_fraction * typical
    reversals: List[Reversal] = []
    used_ranges: List[_Branch] = []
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
            used_ranges.append(_Branch(j, k_sub, next_sub, direction, x_rev))
    return _MotionReversals(reversals, used_ranges, typical, min_travel)


def _check_repeats(reversals: List[Reversal], used_ranges: List[_Branch], min_travel: float,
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


def _analysed_displacement(reversals: List[Reversal], used_ranges: List[_Branch], typical: float,
                           model: IdentificationModel, options: IdentificationOptions,
                           source: str) -> float:
    """The displacement analysed after each reversal, d_max [m]: given, else 0.9 of the
    shortest travel after a used reversal (at most analysis_widths nominal widths)."""
    travel_used = min(min(reversals[b.index].travel_after_m for b in used_ranges), typical)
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


def _branch_samples(used_ranges: List[_Branch], periods: _PeriodTorque, d_max: float,
                    n: int) -> BranchSamples:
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
             options: IdentificationOptions, source: str, notes: Notes) -> _Plateau:
    """The plateau: its level Tc from the tail, the tail's mask, and the index on the grid of
    the pre-rolling width (where the curve stays within tolerance of the level)."""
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
        notes.say(f'the plateau is not flat: it changes by {rise:+.3g} N m over '
                     f'{grid[tail][0] * 1e6:.3g}..{grid[tail][-1] * 1e6:.3g} um (viscosity D_n?)')
    return _Plateau(t_sat, tail, width_index)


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
                 notes: Notes) -> Tuple[float, float]:
    """The largest inertia and viscous torques removed [N m] over the pre-rolling width
    width_m [m]; a note when one exceeds 10 % of Tc."""
    pre = samples.displacement_m <= width_m
    max_inertia = float(np.max(np.abs(samples.inertia_torque_nm[pre]), initial=0.0))
    max_viscous = float(np.max(np.abs(samples.viscous_torque_nm[pre]), initial=0.0))
    for name, value in (('inertia J_n theta\'\'', max_inertia),
                        ('viscous D_n theta\'', max_viscous)):
        if value > 0.1 * t_sat:
            notes.say(f'the {name} torque removed reaches {value / t_sat:.0%} of Tc: the table '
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
    t0_s, position_m, current_a = on_control_grid(recording, model.sample_period_s, source)
    window, order = _smoother(position_m, current_a, options, source)
    notes = Notes()
    missing_samples = int(np.count_nonzero(np.isnan(position_m) | np.isnan(current_a)))
    if missing_samples:
        notes.say(f'{missing_samples} sample(s) missing (position or current): the '
                     'periods around them are not used')
    xs, vs = smooth(position_m, window, order, model.sample_period_s)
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
        peak_speed_m_per_s=float(np.nanmax(np.abs(vs))), notes=tuple(notes.lines))
