"""Tune (tau_s, g_s) from any recording of an axis (no rclpy): the tuner's whole procedure.

    trace (AxisRecording: t, r, e, maybe x and the controller's bookkeeping)
      -> samples on a grid (trace.on_grid: the sample period from the times, short gaps filled)
      -> reversals of the reference (reversals.find_reversals), cross-checked against the
         controller's bookkeeping when the trace has it (a difference is a warning line)
      -> one window per reversal, up to the next one, mirrored e_m = -d e; it starts where
         the controller counts the step's tau_s from (below)
      -> windows averaged where the data say they agree: all of them (both directions) when
         they agree within the noise, else per direction
      -> Fig. 8 with eq. (10) (tuning.tune_mirrored), e_us of the loop at the data's period
      -> what averaging, encoder rounding and the other form of (10) do to g_s (reported).

The closed loop of eq. (9) comes from a LoopModel: the scenario's nominal model, bandwidth
and sample period, each overridable (the CLI's --inertia, --bandwidth-hz, ...). A recording
sampled at another period than the scenario's is tuned with the PID designed at the data's
period (the loop that made the recording runs at it); a loop period given explicitly that
differs from the data's is refused with both periods named.

Where a window starts. The controller switches the step at the first sample with tau >= tau_s,
tau counted from the reference's reversal: the k_s-th sample after its first sample of the
reversal, for tau_s = k_s Ts. Eq. (4) and e_us count from the window's first sample the same
way, so the window must start at that sample. On a reference whose reversals lie on samples
(the paper's cosine) it is the extreme sample of the reference, where reversals.find_reversals
puts tau = 0. A reversal between samples (any circle) has tau in [0, Ts) at the controller's
first sample, and the extreme sample of the reference may be the one before it. So, with
window_start 'auto', a recording with the controller's bookkeeping starts each window at the
controller's first sample of the reversal when that is within one sample of the reference's
(a line says how many moved); a reversal the bookkeeping disagrees about (a warning) and a
recording without bookkeeping start at the extreme sample, as window_start 'reference' does.

Defaults on a trace whose positions lie on the encoder's grid (quantized): noise floor one
count (or three times the noise estimated from the trace, if larger), rounding +-half a count
(tuning module docstring). On an unquantized trace: floor three times the estimated noise
(0 on a noiseless simulation) and no rounding interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from qg_common.scenario import NominalModel, Scenario
from qg_controller.design import DesignError, PidDesign, design_pid, solve_diophantine
from qg_recording.axis_recording import AxisRecording, GridTrace, describe_period, is_close_period, on_grid
from qg_recording.errors import TraceError

from .errors import TuningError
from .reversals import ReversalScan, cross_check, find_reversals
from .step_response import STEP_MODELS, StepResponseError, unit_step_error
from .tuning import EQ10_FORMS, RELAXATIONS, TuningResult, feature_indices, lobe_end_index, tune_mirrored

__all__ = ['TraceError', 'LoopModel', 'loop_from_scenario', 'TuneOptions', 'WindowInfo', 'TuningReport',
           'tune_recording', 'POOLING', 'WINDOW_STARTS']

POOLING = ('auto', 'per-direction', 'all')
WINDOW_STARTS = ('auto', 'reference')
_QUANTIZED_FRACTION = 0.99     # this share of positions on the grid: the trace is quantized
_ON_GRID_COUNTS = 1e-3         # a position within this many counts of the grid is on it
_ROUNDING_NOISE_COUNTS = 0.317  # what _noise_estimate gives for rounding alone [counts]
# The controller's tau is t - t_rev in floating point: a reversal on a sample gives tau a few
# ulps below 0 there, which is still that sample (this fraction of Ts).
_ON_SAMPLE_FRACTION = 1e-6


@dataclass(frozen=True)
class LoopModel:
    """The closed loop eq. (9) needs: P_n (R, K_T, J_n, D_n), the quadruple pole at
    -2 pi bandwidth_hz, the controller's sample period, and the encoder resolution.
    overrides: which values differ from the scenario (for the report)."""

    nominal_model: NominalModel
    bandwidth_hz: float
    sample_period_s: float
    encoder_resolution_m: float
    scenario_name: str = ''
    overrides: Tuple[str, ...] = ()

    def design(self, sample_period_s: Optional[float] = None,
               discrete: bool = True) -> PidDesign:
        """The controller's pole-placement PID (qg_controller.design). discrete=False skips
        the Tustin part (scipy.signal costs the tuner's start-up about 1-2 s), which eq. (9)
        does not use: the continuous gains come from the same Diophantine solution."""
        period = sample_period_s or self.sample_period_s
        wc = 2.0 * math.pi * self.bandwidth_hz
        try:
            if discrete:
                return design_pid(self.nominal_model, wc, period)
            a1, b0, b1, b2 = solve_diophantine(self.nominal_model, wc)
        except DesignError as exc:
            raise TuningError(f'the closed loop of eq. (9): {exc}') from None
        if a1 <= 0.0:
            raise TuningError(f'the closed loop of eq. (9): pole placement gives a1={a1:.6g} <= 0 '
                              '(bandwidth too low for D/J)')
        ki = b0 / a1
        kp = (b1 - ki) / a1
        return PidDesign(kp=kp, ki=ki, kd=(b2 - kp) / a1, T_f_s=1.0 / a1, a1=a1, b0=b0, b1=b1,
                         b2=b2, wc_rad_s=wc, sample_period_s=period, discrete_num=(),
                         discrete_den=())

    def describe(self) -> str:
        m = self.nominal_model
        text = (f'R = {m.lead_m_per_rad * 1e3:.6g} mm/rad, K_T = {m.torque_constant_nm_per_a:.6g} '
                f'Nm/A, J_n = {m.inertia_kgm2:.6g} kgm^2, D_n = {m.viscosity_nms_per_rad:.6g} '
                f'Nms/rad, 4 poles at -2 pi {self.bandwidth_hz:.6g} Hz')
        if self.overrides:
            text += f' (scenario "{self.scenario_name}" with {", ".join(self.overrides)})'
        else:
            text += f' (scenario "{self.scenario_name}")'
        return text


def loop_from_scenario(scenario: Scenario, *, lead_m_per_rad: Optional[float] = None,
                       torque_constant_nm_per_a: Optional[float] = None,
                       inertia_kgm2: Optional[float] = None,
                       viscosity_nms_per_rad: Optional[float] = None,
                       bandwidth_hz: Optional[float] = None,
                       sample_period_s: Optional[float] = None,
                       encoder_resolution_m: Optional[float] = None) -> LoopModel:
    """The scenario's loop, with any value replaced (None: the scenario's)."""
    given = {'lead': lead_m_per_rad, 'torque constant': torque_constant_nm_per_a,
             'inertia': inertia_kgm2, 'viscosity': viscosity_nms_per_rad,
             'bandwidth': bandwidth_hz, 'loop period': sample_period_s,
             'encoder resolution': encoder_resolution_m}
    for name, value in given.items():
        if value is not None and not (math.isfinite(value) and value >= 0.0):
            raise TuningError(f'the {name} must be a finite number >= 0, got {value!r}')
        if value is not None and value == 0.0 and name not in ('viscosity', 'encoder resolution'):
            raise TuningError(f'the {name} must be > 0')
    m = scenario.nominal_model
    model = NominalModel(
        lead_m_per_rad=m.lead_m_per_rad if lead_m_per_rad is None else lead_m_per_rad,
        torque_constant_nm_per_a=(m.torque_constant_nm_per_a if torque_constant_nm_per_a is None
                                  else torque_constant_nm_per_a),
        inertia_kgm2=m.inertia_kgm2 if inertia_kgm2 is None else inertia_kgm2,
        viscosity_nms_per_rad=(m.viscosity_nms_per_rad if viscosity_nms_per_rad is None
                               else viscosity_nms_per_rad))
    overrides = tuple(f'{name} {value:g}' for name, value in given.items() if value is not None)
    return LoopModel(
        nominal_model=model,
        bandwidth_hz=(scenario.controller.closed_loop_bandwidth_hz if bandwidth_hz is None
                      else bandwidth_hz),
        sample_period_s=scenario.sample_period_s if sample_period_s is None else sample_period_s,
        encoder_resolution_m=(scenario.plant.encoder_resolution_m if encoder_resolution_m is None
                              else encoder_resolution_m),
        scenario_name=scenario.name, overrides=overrides)


@dataclass(frozen=True)
class TuneOptions:
    """How to tune (the CLI's options). None: the default described in the module docstring.

    loop_period_s: the period the loop ran at, when it is known to differ from the scenario's
    (the data must then be sampled at it). sample_period_s: take the samples as consecutive at
    this period (the times only order them). pooling: 'auto' (windows averaged where they
    agree), 'per-direction' or 'all'. rounding: 'auto' (the rounding interval on a quantized
    trace) or 'off'. require_conventional: refuse a trace whose controller says another mode.
    window_start: 'auto' (the controller's first sample of each reversal where its bookkeeping
    agrees within one sample, else the reference's extreme sample) or 'reference' (always the
    extreme sample; module docstring). window_s [s]: the windows cut to this length at most.
    """

    step_model: str = 'continuous'
    relaxation: str = 'cutoff'
    glitch_tolerance: float = 0.05
    eq10: str = 'lobe'
    noise_floor_m: Optional[float] = None
    rounding: str = 'auto'
    window_s: Optional[float] = None
    max_gap_samples: int = 3
    sample_period_s: Optional[float] = None
    loop_period_s: Optional[float] = None
    hysteresis_m: Optional[float] = None
    pooling: str = 'auto'
    require_conventional: bool = True
    window_start: str = 'auto'

    def check(self) -> None:
        if self.step_model not in STEP_MODELS:
            raise TuningError(f'step model must be one of {", ".join(STEP_MODELS)}')
        if self.relaxation not in RELAXATIONS:
            raise TuningError(f'relaxation must be one of {", ".join(RELAXATIONS)}')
        if self.eq10 not in EQ10_FORMS:
            raise TuningError(f'the form of eq. (10) must be one of {", ".join(EQ10_FORMS)}')
        if self.pooling not in POOLING:
            raise TuningError(f'pooling must be one of {", ".join(POOLING)}')
        if self.rounding not in ('auto', 'off'):
            raise TuningError('rounding must be auto or off')
        if self.window_start not in WINDOW_STARTS:
            raise TuningError(f'window_start must be one of {", ".join(WINDOW_STARTS)}')
        for name in ('glitch_tolerance', 'noise_floor_m', 'window_s', 'sample_period_s',
                     'loop_period_s', 'hysteresis_m'):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value >= 0.0):
                raise TuningError(f'{name} must be a finite number >= 0, got {value!r}')
        for name in ('window_s', 'sample_period_s', 'loop_period_s'):
            if getattr(self, name) == 0.0:
                raise TuningError(f'{name} must be > 0')


@dataclass(frozen=True)
class WindowInfo:
    """One reversal of the recording: where, which way, how long, and whether it was used."""

    index: int               # grid sample where the window starts (tau = 0 of eq. (4))
    t_s: float               # its time from the first sample [s]
    direction: int
    length: int              # samples up to the next reversal (or the end of valid data)
    closed: bool             # ended by the next reversal (not by the end of the recording)
    used: bool
    reason: str = ''         # why not used
    g_s_alone_a: float = float('nan')   # the tuning of this window alone
    # samples from the reference's extreme to the window's first sample (the controller's
    # first sample of a reversal between samples: +1)
    shift_samples: int = 0


@dataclass(frozen=True, eq=False)
class TuningReport:
    """Results per direction (+1 / -1) and everything the tuner says about the recording."""

    results: Dict[int, TuningResult]
    sample_period_s: float
    loop: LoopModel
    windows: Tuple[WindowInfo, ...]
    pooled_directions: bool
    spread_m: Dict[str, float]
    agreement_tolerance_m: float
    quantized: bool
    resolution_m: float
    noise_floor_m: float
    noise_estimate_m: float
    rounding_m: float
    g_s_as_recorded_a: Dict[int, float]
    other_form: Dict[int, str]
    lines: Tuple[str, ...]
    warnings: Tuple[str, ...]
    time_origin_s: float
    start_of_motion_s: Optional[float]
    grid: Optional[GridTrace] = field(default=None, repr=False)

    def reversal_times_s(self, direction: Optional[int] = None) -> List[float]:
        return [w.t_s for w in self.windows
                if w.used and (direction is None or w.direction == direction)]


# -- pieces ----------------------------------------------------------------------------------

def _mode_filter(trace: AxisRecording, require: bool) -> Tuple[AxisRecording, List[str]]:
    if trace.modes is None:
        return trace, []
    modes = set(trace.modes) - {''}
    if not modes or modes == {'conventional'}:
        return trace, []
    where = trace.source or 'trace'
    if not require:
        return trace, [f'warning: the controller says mode(s) {", ".join(sorted(modes))}; tuned '
                       'anyway (--any-mode)']
    keep = np.array([m == 'conventional' for m in trace.modes], dtype=bool)
    if not keep.any():
        raise TuningError(f'{where}: the tuner needs e_c of the conventional compensation; the '
                          f'controller says mode(s) {", ".join(sorted(modes))} (--any-mode tunes '
                          'anyway)')
    return trace.select(keep), [
        f'warning: {int((~keep).sum())} sample(s) of the controller in mode(s) '
        f'{", ".join(sorted(modes - {"conventional"}))} left out (only conventional kept)']


def _grid_positions(trace: AxisRecording, grid: GridTrace) -> np.ndarray:
    """x on the grid (NaN where filled or missing): the recorded position, else r - e."""
    x_source = (trace.position_m if trace.position_m is not None
                else trace.reference_m - trace.error_m)
    out = np.full(len(grid), np.nan)
    have = grid.source_index >= 0
    out[have] = x_source[grid.source_index[have]]
    return out


def _is_quantized(x: np.ndarray, resolution_m: float) -> bool:
    finite = x[np.isfinite(x)]
    if resolution_m <= 0.0 or finite.size == 0:
        return False
    with np.errstate(over='ignore', invalid='ignore'):     # a huge position is off the grid
        counts = finite / resolution_m
        off = np.abs(counts - np.rint(counts))
    return float(np.mean(off <= _ON_GRID_COUNTS)) >= _QUANTIZED_FRACTION


def _noise_estimate(e: np.ndarray, valid: np.ndarray) -> float:
    """Standard deviation of the error's noise: a robust (MAD) spread of its second difference,
    divided by sqrt(6) (white noise), over the valid samples."""
    ok = valid[2:] & valid[1:-1] & valid[:-2]
    d2 = (e[2:] - 2.0 * e[1:-1] + e[:-2])[ok]
    if d2.size < 10:
        return 0.0
    mad = float(np.median(np.abs(d2 - np.median(d2))))
    return 1.4826 * mad / math.sqrt(6.0)


def _unit_step(loop: LoopModel, period: float, n: int, step_model: str) -> np.ndarray:
    try:
        return unit_step_error(loop.design(period, discrete=step_model == 'sampled'),
                               loop.nominal_model, period, n, step_model)
    except StepResponseError as exc:
        raise TuningError(str(exc)) from None


def _at(grid_t0: float, period: float):
    def describe(index: int) -> str:
        return f't = {grid_t0 + index * period:.6g} s'
    return describe


def _frame(result: TuningResult, direction: int) -> TuningResult:
    """The same tuning seen from a reversal of the other direction (arrays' signs flipped)."""
    if result.direction == direction:
        return result
    flipped = []
    for array in (result.e_c_m, result.e_p_m):
        copy = -array
        copy.setflags(write=False)
        flipped.append(copy)
    return replace(result, direction=direction, e_c_m=flipped[0], e_p_m=flipped[1])


def _spread(rows: np.ndarray) -> float:
    return float(np.max(rows.max(axis=0) - rows.min(axis=0))) if rows.shape[0] > 1 else 0.0


# -- the procedure, step by step -------------------------------------------------------------

@dataclass(frozen=True)
class _EncoderNoise:
    """What the positions say about the encoder and the noise [m]."""

    quantized: bool
    resolution_m: float
    noise_m: float
    floor_m: float
    rounding_m: float


def _split_notes(notes: Tuple[str, ...]) -> Tuple[List[str], List[str]]:
    """The trace's notes as (lines, warnings): the 'warning:' ones apart."""
    return ([line for line in notes if not line.startswith('warning:')],
            [line for line in notes if line.startswith('warning:')])


def _sample_grid(trace: AxisRecording, loop: LoopModel, options: TuneOptions, lines: List[str],
                 warnings: List[str]) -> GridTrace:
    """The samples on a grid (period from the times, short gaps filled); says so in lines."""
    consecutive = trace.time_source == 'bag receive time'
    grid = on_grid(trace, expected_period_s=options.loop_period_s or loop.sample_period_s,
                   sample_period_s=options.sample_period_s, max_gap_samples=options.max_gap_samples,
                   consecutive=consecutive and options.sample_period_s is None)
    period = grid.sample_period_s
    lines += list(grid.notes)
    lines.append(f'{len(grid)} samples at {describe_period(period)}, period from the '
                 f'{grid.period_source}' + (f'; time 0 = {trace.time_origin_s:.9g} s'
                                            if trace.time_origin_s else ''))
    if grid.n_filled:
        shown = ', '.join(f'{t:.6g}' for t in grid.filled_at_s[:3])
        lines.append(f'{grid.n_filled} missing sample(s) filled by interpolation (t = {shown}'
                     f'{" ..." if grid.n_filled > 3 else ""} s)')
    if grid.n_long_gaps:
        warnings.append(f'warning: {grid.n_long_gaps} gap(s) of more than '
                        f'{options.max_gap_samples} samples ({grid.missing_in_long_gaps} missing): '
                        'a reversal window with a gap is not used')
    return grid


def _check_loop_period(where: str, period: float, loop: LoopModel, options: TuneOptions,
                       lines: List[str]) -> None:
    """The loop period [s]: the scenario's unless the data say otherwise; a --loop-period-s
    other than the data's is refused."""
    if options.loop_period_s is not None and not is_close_period(options.loop_period_s, period):
        raise TuningError(f'{where}: the samples are {describe_period(period)} apart but the loop '
                          f'period is {describe_period(options.loop_period_s)} (--loop-period-s): '
                          'tau_s and e_us need the data at the loop period; resample the data')
    if not is_close_period(period, loop.sample_period_s):
        lines.append(f'the samples are {describe_period(period)} apart, the scenario\'s loop '
                     f'{describe_period(loop.sample_period_s)}: the PID and e_us are taken at '
                     f'{period * 1e3:.6g} ms, the period of the loop that made this recording '
                     '(--loop-period-s refuses data at another period)')


def _encoder_noise(trace: AxisRecording, grid: GridTrace, loop: LoopModel, options: TuneOptions,
                   lines: List[str]) -> _EncoderNoise:
    """Encoder grid, noise estimate, noise floor and rounding interval (module docstring)."""
    x = _grid_positions(trace, grid)
    resolution = loop.encoder_resolution_m
    quantized = _is_quantized(x, resolution)
    noise = _noise_estimate(np.asarray(grid.error_m), np.asarray(grid.valid))
    if options.noise_floor_m is not None:
        floor = options.noise_floor_m
        floor_why = 'given'
    elif quantized:
        # The estimate of pure rounding is 0.317 counts (MAD of the second difference of
        # uniform rounding errors); only the noise beyond it raises the floor.
        beyond = math.sqrt(max(noise ** 2 - (_ROUNDING_NOISE_COUNTS * resolution) ** 2, 0.0))
        floor = max(resolution, 3.0 * beyond)
        floor_why = ('one encoder count' if floor == resolution
                     else f'3 x the noise {beyond * 1e9:.3g} nm beyond the rounding')
    else:
        floor = 3.0 * noise
        floor_why = f'3 x the noise {noise * 1e9:.3g} nm estimated from the trace'
    rounding = 0.5 * resolution if (quantized and options.rounding == 'auto') else 0.0
    lines.append(
        (f'positions on the {resolution * 1e9:g} nm encoder grid: rounding +-{rounding * 1e9:g} nm '
         'taken into (10)' if rounding else
         f'positions on the {resolution * 1e9:g} nm encoder grid (rounding interval off)' if quantized
         else 'positions not on an encoder grid (no rounding interval)')
        + f'; noise floor {floor * 1e9:.3g} nm ({floor_why}); noise estimated {noise * 1e9:.3g} nm')
    return _EncoderNoise(quantized=quantized, resolution_m=resolution, noise_m=noise,
                         floor_m=floor, rounding_m=rounding)


def _bookkeeping_on_grid(trace: AxisRecording,
                         grid: GridTrace) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """The controller's tau [s] and direction on the grid (NaN / 0 where filled or missing), or
    None when the trace does not have them."""
    if not trace.has_bookkeeping:
        return None
    tau_grid = np.full(len(grid), np.nan)
    dir_grid = np.zeros(len(grid), dtype=np.int8)
    have = grid.source_index >= 0
    tau_grid[have] = trace.time_since_reversal_s[grid.source_index[have]]
    dir_grid[have] = trace.reversal_direction[grid.source_index[have]]
    return tau_grid, dir_grid


def _reversals(where: str, grid: GridTrace, booked: Optional[Tuple[np.ndarray, np.ndarray]],
               resolution_m: float, options: TuneOptions, lines: List[str],
               warnings: List[str]) -> ReversalScan:
    """The reversals of the reference, cross-checked against the controller's bookkeeping
    (booked: tau and direction on the grid) when the trace has it. Raises TuningError when
    there is none."""
    period = grid.sample_period_s
    r = np.asarray(grid.reference_m)
    scan: ReversalScan = find_reversals(r, grid.valid, options.hysteresis_m, resolution_m)
    describe = _at(0.0, period)
    if scan.first_direction == 0:
        raise TuningError(f'{where}: no reversal: the reference does not move (range '
                          f'{np.nanmax(r) - np.nanmin(r):.3g} m)')
    if not scan.reversals:
        raise TuningError(f'{where}: no reversal: the reference moves one way only '
                          f'({"+" if scan.first_direction > 0 else "-"}, from '
                          f'{describe(scan.start_index or 0)} to the end)')
    lines.append(f'{len(scan.reversals)} reversal(s) of the reference'
                 + (f'; it starts moving at {describe(scan.start_index)} (not a reversal)'
                    if scan.start_index is not None and scan.start_index > 0 else
                    '; the start of motion is not a reversal'))
    if booked is not None:
        warnings += cross_check(scan, booked[0], booked[1], period, describe)
    return scan


def _controller_first_samples(tau: np.ndarray, direction: np.ndarray,
                              period: float) -> Dict[int, int]:
    """{grid sample: direction} of the controller's first sample after each reversal it booked:
    where its tau falls back or its direction changes, less the whole periods its tau says have
    passed since the reversal (none when tau is in [0, Ts) there, as without missing samples)."""
    ok = np.isfinite(tau) & (direction != 0)
    fell_back = (tau[1:] < tau[:-1] - 0.5 * period) | (direction[1:] != direction[:-1])
    ks = np.flatnonzero(ok[1:] & ok[:-1] & fell_back) + 1
    return {int(k - math.floor(tau[k] / period + _ON_SAMPLE_FRACTION)): int(direction[k])
            for k in ks}


def _window_starts(scan: ReversalScan, booked: Optional[Tuple[np.ndarray, np.ndarray]],
                   period: float, options: TuneOptions, lines: List[str]) -> List[int]:
    """The first sample of each reversal's window (module docstring): the controller's first
    sample of the reversal where its bookkeeping has it within one sample of the reference's
    extreme (same direction), else the extreme sample."""
    extremes = [rev.index for rev in scan.reversals]
    if options.window_start == 'reference' or booked is None:
        return extremes
    first = _controller_first_samples(booked[0], booked[1], period)
    starts = []
    for rev in scan.reversals:
        near = [k for k in (rev.index, rev.index + 1, rev.index - 1)
                if first.get(k) == rev.direction]
        starts.append(near[0] if near else rev.index)
    if any(b <= a for a, b in zip(starts, starts[1:])):
        return extremes     # reversals a sample apart: no sample-exact count to keep
    moved = sum(s != e for s, e in zip(starts, extremes))
    unmatched = sum(first.get(s) != rev.direction for s, rev in zip(starts, scan.reversals))
    lines.append(f"windows start at the controller's first sample of each reversal, where it "
                 f'counts tau_s from (window_start {options.window_start}): {moved} of '
                 f"{len(starts)} one sample off the reference's extreme sample"
                 + (f', {unmatched} at the extreme (the bookkeeping disagrees)' if unmatched
                    else ''))
    return starts


def _unusable_reason(e_m: np.ndarray, floor_m: float, cut_by: str, after_ms: float) -> Optional[str]:
    """Why a mirrored window e_m [m] cannot be tuned (None if it can). cut_by: what ended it
    early ('' for the next reversal); after_ms: its length [ms]."""
    try:
        k_q, _, k_i = feature_indices(e_m)
        lobe_open = lobe_end_index(e_m, k_i, floor_m) is None
    except TuningError as exc:
        if cut_by:
            what = 'no glitch yet' if 'glitch' in str(exc) and 'zero-cross' not in str(exc) \
                else 'e_c has not crossed zero after the glitch yet'
            return f'too close to {cut_by} ({after_ms:.4g} ms of data after it: {what})'
        return str(exc)
    if lobe_open and cut_by:
        return (f'too close to {cut_by} ({after_ms:.4g} ms of data after it; '
                f'the inverse lobe has not returned below the noise floor '
                f'{floor_m * 1e9:.3g} nm)')
    # Closed by the next reversal, a lobe still above the floor (the feedforward's own error on
    # a plant unlike its model) runs to that reversal, as in the paper's eq. (10) over tau >= tau_i.
    return None


def _windows(grid: GridTrace, scan: ReversalScan, starts: List[int],
             floor_m: float) -> List[dict]:
    """One window per reversal, from its start (_window_starts) up to the next one or a gap:
    where, which way, how long, and whether it can be tuned (used, reason)."""
    period = grid.sample_period_s
    e = np.asarray(grid.error_m)
    valid = np.asarray(grid.valid)
    infos: List[dict] = []
    for i, (rev, start) in enumerate(zip(scan.reversals, starts)):
        nxt = starts[i + 1] if i + 1 < len(starts) else len(grid)
        bad = np.flatnonzero(~valid[start:nxt])
        end = start + int(bad[0]) if bad.size else nxt
        closed = end == nxt and i + 1 < len(starts)
        cut_by = ('the end of the recording' if end == len(grid) and not closed
                  else 'a gap in the recording' if bad.size else '')
        reason = _unusable_reason(-rev.direction * e[start:end], floor_m, cut_by,
                                  (end - start) * period * 1e3)
        infos.append(dict(index=start, t_s=start * period, direction=rev.direction,
                          length=end - start, closed=closed, used=reason is None,
                          reason=reason or '', shift=start - rev.index))
    return infos


def _usable(where: str, infos: List[dict], describe) -> List[dict]:
    """The usable windows; raises TuningError (with the reasons) when there is none."""
    used = [w for w in infos if w['used']]
    if not used:
        if len(infos) == 1:
            w = infos[0]
            raise TuningError(f'{where}: the only reversal, at {describe(w["index"])} '
                              f'({w["direction"]:+d}), is not usable: {w["reason"]}')
        reasons = '; '.join(f'{describe(w["index"])}: {w["reason"]}' for w in infos[:3])
        raise TuningError(f'{where}: no usable reversal window ({reasons}'
                          f'{"; ..." if len(infos) > 3 else ""})')
    return used


def _common_length(infos: List[dict], used: List[dict], options: TuneOptions, period: float,
                   lines: List[str], describe) -> Tuple[List[dict], int]:
    """(used windows, common length n [samples]); the literal window form keeps whole windows
    only. Says which reversals were left out."""
    closed_lengths = [w['length'] for w in used if w['closed']]
    if options.eq10 == 'window' and closed_lengths:
        shortest_closed = min(closed_lengths)
        for w in used:
            if not w['closed'] and w['length'] < shortest_closed:
                w['used'] = False
                w['reason'] = (f'shorter than the other windows ({w["length"] * period * 1e3:.4g} '
                               f'ms, the whole-window form needs {shortest_closed * period * 1e3:.4g})')
        used = [w for w in infos if w['used']]
    shortest = min(w['length'] for w in used)
    n = shortest
    if options.window_s is not None:
        n = min(n, max(int(round(options.window_s / period)), 2))
    lines.append(f'windows of {n} samples ({n * period * 1e3:.4g} ms: '
                 + ('the shortest usable window' if n == shortest else
                    f'window_s {options.window_s * 1e3:.4g} ms') + ')')
    for w in [w for w in infos if not w['used']]:
        lines.append(f'reversal at {describe(w["index"])} ({w["direction"]:+d}) left out: '
                     f'{w["reason"]}')
    return used, n


def _direction_name(direction: int) -> str:
    return '+ to -' if direction < 0 else '- to +'


def _pool_windows(used: List[dict], rows: Dict[int, np.ndarray], enc: _EncoderNoise,
                  options: TuneOptions, lines: List[str], warnings: List[str]):
    """The mirrored windows averaged where they agree: (groups {directions: rows}, spread [m]
    per name, agreement tolerance [m], whether both directions were pooled)."""
    all_rows = np.array([rows[id(w)] for w in used])
    by_direction = {d: np.array([rows[id(w)] for w in used if w['direction'] == d])
                    for d in (-1, 1) if any(w['direction'] == d for w in used)}
    e_q_guess = float(-all_rows.mean(axis=0).min())
    tolerance = (max(2.0 * enc.resolution_m if enc.quantized else 0.0, 6.0 * enc.noise_m)
                 + 2e-3 * max(e_q_guess, 0.0))
    spread = {'all': _spread(all_rows)}
    spread.update({_direction_name(d): _spread(v) for d, v in by_direction.items()})
    pool_all = (options.pooling == 'all' or (options.pooling == 'auto' and len(by_direction) == 2
                                             and spread['all'] <= tolerance))
    groups: Dict[Tuple[int, ...], np.ndarray] = {}
    if pool_all and len(by_direction) == 2:
        groups[(-1, 1)] = all_rows
        lines.append(f'both directions agree within {spread["all"] * 1e9:.3g} nm (tolerance '
                     f'{tolerance * 1e9:.3g} nm): {len(used)} windows averaged into one e_c'
                     if spread['all'] <= tolerance else
                     f'both directions averaged as asked (--pool all), although they differ by '
                     f'{spread["all"] * 1e9:.3g} nm (tolerance {tolerance * 1e9:.3g} nm)')
        return groups, spread, tolerance, True
    if len(by_direction) == 2:
        lines.append(f'the directions differ by up to {spread["all"] * 1e9:.3g} nm (more than '
                     f'the noise tolerance {tolerance * 1e9:.3g} nm): tuned per direction'
                     if options.pooling == 'auto' else 'tuned per direction (--pool per-direction)')
    for d, block in by_direction.items():
        groups[(d,)] = block
        name = _direction_name(d)
        if block.shape[0] > 1 and spread[name] > tolerance:
            warnings.append(f'warning: the {block.shape[0]} windows {name} differ by up to '
                            f'{spread[name] * 1e9:.3g} nm (noise tolerance '
                            f'{tolerance * 1e9:.3g} nm): tuned on their mean')
    return groups, spread, tolerance, False


def _tuner(options: TuneOptions, e_us: np.ndarray, period: float, enc: _EncoderNoise):
    """tune(e_m, direction, count, **changes): eq. (10) on a mirrored e_m [m] with the options."""
    def tune(e_m: np.ndarray, direction: int, count: int, **changes) -> TuningResult:
        kwargs = dict(step_model=options.step_model, relaxation=options.relaxation,
                      glitch_tolerance=options.glitch_tolerance, noise_floor_m=enc.floor_m,
                      rounding_m=enc.rounding_m, eq10=options.eq10, n_reversals=count)
        kwargs.update(changes)
        return tune_mirrored(e_m, e_us, direction, period, **kwargs)
    return tune


def _g_s_or_nan(tune, e_m: np.ndarray, direction: int, count: int, **changes) -> float:
    """g_s [A] of a tuning, NaN where it fails."""
    try:
        return tune(e_m, direction, count, **changes).g_s_a
    except TuningError:
        return float('nan')


def _other_form_text(tune, mean: np.ndarray, direction: int, count: int, eq10: str) -> str:
    """The line on what the other form of eq. (10) gives."""
    other = 'window' if eq10 == 'lobe' else 'lobe'
    over = 'whole window' if other == 'window' else 'inverse lobe'
    try:
        alt = tune(mean, direction, count, eq10=other)
    except TuningError as exc:
        return f'eq. (10) over the {over}: {exc}'
    return (f'eq. (10) over the {over}: '
            f'tau_s = {alt.tau_s * 1e3:.4g} ms, g_s = {alt.g_s_a:.4f} A, relaxed: '
            f'{alt.relaxation if alt.relaxed else "no"}')


def _group_lines(label: str, result: TuningResult, g_alone: List[float], n_members: int,
                 g_raw: Optional[float], rounding_m: float, other_text: str) -> List[str]:
    """What averaging, encoder rounding and the other form of (10) do to g_s of a group."""
    out = []
    if n_members > 1 and g_alone:
        move = (result.g_s_a / np.mean(g_alone) - 1.0) * 100.0 if np.mean(g_alone) else 0.0
        out.append(f'{label}: g_s of the {n_members} windows alone '
                   f'{min(g_alone):.4f}..{max(g_alone):.4f} A; averaged {result.g_s_a:.4f} A '
                   f'(averaging moves g_s by {move:+.1f} % from their mean)')
    if rounding_m and np.isfinite(g_raw) and result.g_s_a:
        out.append(f'{label}: encoder rounding: g_s {g_raw:.4f} A on the samples as recorded,'
                   f' {result.g_s_a:.4f} A with the rounding interval +-{rounding_m * 1e9:g} nm '
                   f'({(g_raw / result.g_s_a - 1.0) * 100.0:+.1f} %)')
    out.append(f'{label}: {other_text}')
    return out


def _tune_groups(where: str, groups: Dict[Tuple[int, ...], np.ndarray], used: List[dict],
                 rows: Dict[int, np.ndarray], tune, options: TuneOptions, rounding_m: float,
                 lines: List[str]):
    """Eq. (10) on each group's mean: (results, g_s as recorded, other form's line, per
    direction; g_s [A] of each window alone by id)."""
    results: Dict[int, TuningResult] = {}
    as_recorded: Dict[int, float] = {}
    other_form: Dict[int, str] = {}
    alone: Dict[int, float] = {}
    for directions, block in groups.items():
        mean, count = block.mean(axis=0), block.shape[0]
        label = ' and '.join(_direction_name(d) for d in directions)
        try:
            result = tune(mean, directions[0], count)
        except TuningError as exc:
            raise TuningError(f'{where}: {label}: {exc}') from None
        members = [w for w in used if w['direction'] in directions]
        for w in members:
            alone[id(w)] = _g_s_or_nan(tune, rows[id(w)], w['direction'], 1)
        g_raw = _g_s_or_nan(tune, mean, directions[0], count, rounding_m=0.0) if rounding_m else None
        text = _other_form_text(tune, mean, directions[0], count, options.eq10)
        for d in directions:
            results[d] = _frame(result, d)
            other_form[d] = text
            if rounding_m:
                as_recorded[d] = g_raw
        g_alone = [alone[id(w)] for w in members if np.isfinite(alone[id(w)])]
        lines += _group_lines(label, result, g_alone, len(members), g_raw, rounding_m, text)
    return results, as_recorded, other_form, alone


@dataclass
class _Read:
    """One recording as the procedure sees it: on its grid, its encoder, its reversal windows."""

    trace: AxisRecording
    grid: GridTrace
    enc: _EncoderNoise
    scan: ReversalScan
    infos: List[dict]


def _read(trace: AxisRecording, loop: LoopModel, options: TuneOptions, lines: List[str],
          warnings: List[str]) -> _Read:
    where = trace.source or 'trace'
    trace.require('reference_m', 'error_m', purpose='the tuner')
    trace, mode_lines = _mode_filter(trace, options.require_conventional)
    warnings += mode_lines
    grid = _sample_grid(trace, loop, options, lines, warnings)
    _check_loop_period(where, grid.sample_period_s, loop, options, lines)
    enc = _encoder_noise(trace, grid, loop, options, lines)
    booked = _bookkeeping_on_grid(trace, grid)
    scan = _reversals(where, grid, booked, enc.resolution_m, options, lines, warnings)
    starts = _window_starts(scan, booked, grid.sample_period_s, options, lines)
    infos = _windows(grid, scan, starts, enc.floor_m)
    e = np.asarray(grid.error_m)
    for w in infos:
        w['e_m'] = -w['direction'] * e[w['index']:w['index'] + w['length']]
    return _Read(trace, grid, enc, scan, infos)


def tune_recording(recording: Union[AxisRecording, Sequence[AxisRecording]], loop: LoopModel,
                   options: Optional[TuneOptions] = None) -> TuningReport:
    """Tune every reversal direction of a recording (module docstring), or of several
    recordings of one axis and loop together (their reversal windows pooled as one
    recording's: e.g. runs of equal acceleration). This is the project's one tuner: the CLI,
    run_stack, the sweep, the circle study's acceleration table, the time-offset cases and the
    bench call it. Raises TraceError or TuningError with one line."""
    options = options or TuneOptions()
    options.check()
    traces = [recording] if isinstance(recording, AxisRecording) else list(recording)
    if not traces:
        raise TuningError('no recording to tune')
    where = traces[0].source or 'trace'
    lines, warnings = [], []
    read = []
    for trace in traces:
        own_lines, own_warnings = _split_notes(trace.notes)
        read.append(_read(trace, loop, options, own_lines, own_warnings))
        prefix = f'{trace.source}: ' if len(traces) > 1 else ''
        lines += [prefix + line for line in own_lines]
        warnings += own_warnings
    period = read[0].grid.sample_period_s
    for other in read[1:]:
        if not is_close_period(other.grid.sample_period_s, period):
            raise TuningError(f'{other.trace.source}: sampled at '
                              f'{describe_period(other.grid.sample_period_s)}, '
                              f'{where} at {describe_period(period)}: tune them apart')
    enc = max((r.enc for r in read), key=lambda e: e.floor_m)
    first = read[0]
    start_s = None if first.scan.start_index is None else first.scan.start_index * period
    describe = _at(0.0, period)
    infos = [w for r in read for w in r.infos]
    used, n = _common_length(infos, _usable(where, infos, describe), options, period, lines,
                             describe)
    tune = _tuner(options, _unit_step(loop, period, n, options.step_model), period, enc)
    rows = {id(w): w['e_m'][:n] for w in used}
    groups, spread, tolerance, pooled = _pool_windows(used, rows, enc, options, lines, warnings)
    results, as_recorded, other_form, alone = _tune_groups(where, groups, used, rows, tune,
                                                           options, enc.rounding_m, lines)
    windows = tuple(WindowInfo(index=w['index'], t_s=w['t_s'], direction=w['direction'],
                               length=w['length'], closed=w['closed'], used=w['used'],
                               reason=w['reason'], g_s_alone_a=alone.get(id(w), float('nan')),
                               shift_samples=w['shift'])
                    for w in infos)
    return TuningReport(
        results=results, sample_period_s=period, loop=loop, windows=windows,
        pooled_directions=pooled, spread_m=spread, agreement_tolerance_m=tolerance,
        quantized=enc.quantized, resolution_m=enc.resolution_m, noise_floor_m=enc.floor_m,
        noise_estimate_m=enc.noise_m, rounding_m=enc.rounding_m, g_s_as_recorded_a=as_recorded,
        other_form=other_form, lines=tuple(lines), warnings=tuple(warnings),
        time_origin_s=first.trace.time_origin_s, start_of_motion_s=start_s, grid=first.grid)
