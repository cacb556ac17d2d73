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
The pieces, one job each: ``loop_model`` (the loop of eq. (9)), ``tune_options`` (the
options), ``tune_prepare`` (mode, grid, loop period, encoder and noise), ``tune_windows`` (the
reversals and their windows), ``tune_pooling`` (windows averaged and tuned); this module puts
them together and says what it found (``TuningReport``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from qg_common.notes import Notes
from qg_recording.axis_recording import AxisRecording, GridTrace, describe_period, is_close_period
from qg_recording.errors import TraceError

from .errors import TuningError
from .loop_model import LoopModel, loop_from_scenario
from .reversals import ReversalScan
from .step_response import StepResponseError, unit_step_error
from .tune_options import POOLING, WINDOW_STARTS, TuneOptions
from .tune_pooling import pool_windows, tune_groups, window_tuner
from .tune_prepare import EncoderNoise, check_loop_period, encoder_noise, mode_filter, sample_grid
from .tune_windows import (
    Window,
    at_time,
    bookkeeping_on_grid,
    common_length,
    reversal_windows,
    reversals,
    usable,
    window_starts,
)
from .tuning import TuningResult

__all__ = ['TraceError', 'LoopModel', 'loop_from_scenario', 'TuneOptions', 'WindowInfo', 'TuningReport',
           'tune_recording', 'POOLING', 'WINDOW_STARTS']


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


def _unit_step(loop: LoopModel, period: float, n: int, step_model: str) -> np.ndarray:
    try:
        return unit_step_error(loop.design(period),
                               loop.nominal_model, period, n, step_model)
    except StepResponseError as exc:
        raise TuningError(str(exc)) from None


@dataclass
class _Read:
    """One recording as the procedure sees it: on its grid, its encoder, its reversal windows."""

    trace: AxisRecording
    grid: GridTrace
    enc: EncoderNoise
    scan: ReversalScan
    infos: List[Window]


def _read(trace: AxisRecording, loop: LoopModel, options: TuneOptions, notes: Notes) -> _Read:
    where = trace.source or 'trace'
    trace.require('reference_m', 'error_m', purpose='the tuner')
    trace, mode_lines = mode_filter(trace, options.require_conventional)
    for line in mode_lines:
        notes.warn(line)
    grid = sample_grid(trace, loop, options, notes)
    check_loop_period(where, grid.sample_period_s, loop, options, notes)
    enc = encoder_noise(trace, grid, loop, options, notes)
    booked = bookkeeping_on_grid(trace, grid)
    scan = reversals(where, grid, booked, enc.resolution_m, options, notes)
    starts = window_starts(scan, booked, grid.sample_period_s, options, notes)
    return _Read(trace, grid, enc, scan, reversal_windows(grid, scan, starts, enc.floor_m))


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
    notes = Notes()
    read = []
    for trace in traces:
        own = Notes(trace.notes)
        read.append(_read(trace, loop, options, own))
        notes.extend(own, f'{trace.source}: ' if len(traces) > 1 else '')
    period = read[0].grid.sample_period_s
    for other in read[1:]:
        if not is_close_period(other.grid.sample_period_s, period):
            raise TuningError(f'{other.trace.source}: sampled at '
                              f'{describe_period(other.grid.sample_period_s)}, '
                              f'{where} at {describe_period(period)}: tune them apart')
    enc = max((r.enc for r in read), key=lambda e: e.floor_m)
    first = read[0]
    start_s = None if first.scan.start_index is None else first.scan.start_index * period
    describe = at_time(0.0, period)
    infos = [w for r in read for w in r.infos]
    used, n = common_length(infos, usable(where, infos, describe), options, period, notes,
                            describe)
    tune = window_tuner(options, _unit_step(loop, period, n, options.step_model), period, enc)
    for w in used:
        w.row = w.e_m[:n]
    pooled = pool_windows(used, enc, options, notes)
    tuned = tune_groups(where, pooled.groups, used, tune, options, enc.rounding_m, notes)
    windows = tuple(WindowInfo(index=w.index, t_s=w.t_s, direction=w.direction,
                               length=w.length, closed=w.closed, used=w.used,
                               reason=w.reason, g_s_alone_a=w.g_s_alone_a,
                               shift_samples=w.shift)
                    for w in infos)
    return TuningReport(
        results=tuned.results, sample_period_s=period, loop=loop, windows=windows,
        pooled_directions=pooled.both_directions, spread_m=pooled.spread_m,
        agreement_tolerance_m=pooled.tolerance_m, quantized=enc.quantized,
        resolution_m=enc.resolution_m, noise_floor_m=enc.floor_m, noise_estimate_m=enc.noise_m,
        rounding_m=enc.rounding_m, g_s_as_recorded_a=tuned.g_s_as_recorded_a,
        other_form=tuned.other_form, lines=tuple(notes.lines), warnings=tuple(notes.warnings),
        time_origin_s=first.trace.time_origin_s, start_of_motion_s=start_s, grid=first.grid)
