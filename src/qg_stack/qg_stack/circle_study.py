"""The circular test in process: feeds x directions x cases, a table over acceleration.

Per feed F of a list, at one radius R (reversal acceleration a = v^2 / R, v = F / 60) and per
direction (ccw, cw), both axes (``qg_stack.circle``) run the cases

* ``none``: no friction compensation;
* ``conventional``: the friction table read with the reference (the paper's Section III);
* ``proposed``: the paper's step, one (tau_s, g_s) per axis and reversal direction,
  tuned at the tuning feed (the middle one) and used at every feed;
* ``proposed_table``: the step read at each reversal from a table over the reversal
  acceleration (``qg_controller.step_injection.StepInjectionTable``), whose points the tuner
  finds at every tuned feed (``qg_tuner.acceleration_table``: the paper's Fig. 8 on each axis'
  conventional error, ccw and cw runs together);
* ``time_offset``: the conventional compensation with the table read at the reference of
  t_k + delta (``friction_table_time_offset_s``), delta tuned per axis at the tuning feed from
  recorded runs at trial offsets (``qg_tuner.time_offset``, as run_stack's time_offset case);
* ``time_offset_and_step``: that offset and, on top, a step table over acceleration tuned as
  for ``proposed_table`` but from the time_offset runs' error;
* ``learned_correction`` (``StudyOptions.learned``): no step, a correction
  current learned over repeats of the circle on top of the conventional compensation at each
  tuned feed and interpolated over the acceleration at the others (``qg_stack.circle_learning``).

Feeds listed as check feeds are run but not tuned: the table interpolates there. The ramps of
the angular speed are given as an arc (``lead_arc_deg``, the same at every feed), so the peak
tangential acceleration of the lead-in stays a fixed multiple of v^2 / R.

Metrics (``qg_tuner.circular_test``, constant-feed part only): the circular deviation G about
the least-squares centre, the radial-deviation range about the nominal centre, and on each
axis' own error the largest quadrant glitch and inverse response over its reversals.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from qg_common.errors import QgError
from qg_controller.reference import circle_from_params
from qg_controller.step_injection import (
    StepInjection,
    StepInjectionSet,
    StepInjectionTable,
    save_step_injection_table,
)
from qg_recording.axis_recording import AxisRecording
from qg_tuner.acceleration_table import RecordingAtAcceleration, TablePoint, tune_acceleration_table
from qg_tuner.cases import Case, cases_for, run_cases
from qg_tuner.circular_test import (
    axis_reversal_metrics,
    circular_deviation,
    polar_figure,
    reversal_error_figure,
)
from qg_tuner.evaluation import DEFAULT_WINDOW_S
from qg_tuner.time_offset import OffsetSearch
from qg_tuner.tune_recording import TuneOptions, loop_from_scenario

from .circle import AXES, CircleRun, CircleScenarios, load_circle_scenarios, simulate_circle

__all__ = ['CASES', 'DIRECTIONS', 'CircleStudyError', 'StudyOptions', 'circle_at', 'case_metrics',
           'run_study', 'format_table']

CASE_TABLE = cases_for(several_accelerations=True)
CASES = tuple(case.name for case in CASE_TABLE)
_TUNED_FROM = ('conventional', 'time_offset')       # the cases whose error the tuner reads
DIRECTIONS = ('ccw', 'cw')
DEFAULT_RADIUS_M = 25e-3
DEFAULT_FEEDS_M_PER_MIN = (2.0, 3.0, 4.0)          # a = 0.044, 0.1, 0.178 m/s^2 at R = 25 mm
DEFAULT_LEAD_ARC_DEG = 22.5
# The error figure shows this much around a reversal [s].
_BEFORE_S, _AFTER_S = 0.01, 0.15
# The tuner's window after each reversal [s]: glitch, inverse lobe and the decay of e_us; the
# runs go on this long after the motion, so that the last reversal's window is complete too.
TUNING_WINDOW_S = 0.3


class CircleStudyError(QgError, ValueError):
    """Options of the circular test that cannot be run (one line)."""


@dataclass
class StudyOptions:
    """What to run. feeds_m_per_min are tuned; check_feeds_m_per_min only evaluated.
    tuning_feed_m_per_min: the feed of the proposed case's step (None: the middle tuned feed).
    runner: runs one circle with the arguments of ``simulate_circle`` and returns its CircleRun
    (None: ``simulate_circle``, in process; ``qg_stack.xy_graph.CircleGraphRunner``: through
    the XY node graph). learned: the case learned_correction too."""

    radius_m: float = DEFAULT_RADIUS_M
    feeds_m_per_min: Sequence[float] = DEFAULT_FEEDS_M_PER_MIN
    check_feeds_m_per_min: Sequence[float] = ()
    directions: Sequence[str] = DIRECTIONS
    turns: int = 2
    lead_arc_deg: float = DEFAULT_LEAD_ARC_DEG
    tuning_feed_m_per_min: Optional[float] = None
    out_dir: Optional[Path] = None
    figures: bool = True
    window_s: float = DEFAULT_WINDOW_S
    tuning_window_s: float = TUNING_WINDOW_S
    x_scenario: Optional[str] = None
    y_scenario: Optional[str] = None
    runner: Optional[Callable[..., CircleRun]] = None
    learned: bool = True
    tuned_feed_set: Tuple[float, ...] = field(init=False, default=())

    def __post_init__(self) -> None:
        self.feeds_m_per_min = tuple(float(f) for f in self.feeds_m_per_min)
        self.check_feeds_m_per_min = tuple(float(f) for f in self.check_feeds_m_per_min)
        if not self.feeds_m_per_min:
            raise CircleStudyError('at least one feed to tune')
        for feed in self.feeds_m_per_min + self.check_feeds_m_per_min:
            if not (math.isfinite(feed) and feed > 0.0):
                raise CircleStudyError(f'feeds must be finite and > 0, got {feed!r}')
        if not self.directions:
            raise CircleStudyError('at least one direction (ccw, cw)')
        for direction in self.directions:
            if direction not in DIRECTIONS:
                raise CircleStudyError(f'direction must be ccw or cw, got {direction!r}')
        if not 0.0 < self.lead_arc_deg < 45.0:
            raise CircleStudyError(f'lead_arc_deg must be within (0, 45) deg, got '
                                   f'{self.lead_arc_deg!r}')
        if self.tuning_feed_m_per_min is None:
            ordered = sorted(self.feeds_m_per_min)
            self.tuning_feed_m_per_min = ordered[(len(ordered) - 1) // 2]
        elif float(self.tuning_feed_m_per_min) not in self.feeds_m_per_min:
            raise CircleStudyError(f'the tuning feed {self.tuning_feed_m_per_min!r} m/min must '
                                   'be one of the tuned feeds')
        self.tuned_feed_set = tuple(self.feeds_m_per_min)


def circle_at(base: CircleScenarios, radius_m: float, feed_m_per_min: float, direction: str,
              turns: int, lead_arc_deg: float) -> CircleScenarios:
    """Both axes' scenarios on the circle (R, F, direction), ramps of lead_arc_deg."""
    omega = feed_m_per_min / 60.0 / radius_m
    ramp_s = 2.0 * math.radians(lead_arc_deg) / omega
    return base.with_circle(radius_m=radius_m, feed_m_per_min=feed_m_per_min,
                            direction=direction, turns=turns, lead_in_s=ramp_s,
                            lead_out_s=ramp_s)


def _largest(values) -> Optional[float]:
    known = [v for v in values if v is not None]
    return max(known) if known else None


def _um(value: Optional[float]) -> str:
    return f'{value:>6.3f}' if value is not None else f'{"-":>6}'


def case_metrics(run: CircleRun, window_s: float = DEFAULT_WINDOW_S) -> dict:
    """The JSON metrics of one run (micrometres): G, radial deviation, per-axis reversals."""
    path = run.path
    cf = run.constant_feed
    dev = circular_deviation(run.actual_m[cf, 0], run.actual_m[cf, 1], path.radius_m)
    axes = {}
    for axis in AXES:
        a = run.axes[axis]
        rows = axis_reversal_metrics(
            a, run.sample_period_s, constant_feed_s=(path.constant_feed_start_s, path.constant_feed_end_s),
            window_s=window_s)
        # None (JSON null) when no reversal window of the axis lies in the constant-feed part
        axes[axis] = {
            'max_glitch_um': max(m.glitch_m for m in rows) * 1e6 if rows else None,
            'max_inverse_um': max(m.inverse_peak_m for m in rows) * 1e6 if rows else None,
            'limited_samples': int(np.count_nonzero(a.current_limited)),
            'reversals': [m.as_json() for m in rows],
        }
    return {
        'circular_deviation_um': dev.circular_deviation_m * 1e6,
        'radial_deviation_range_um': dev.nominal_range_m * 1e6,
        'radial_deviation_min_um': dev.radial_min_m * 1e6,
        'radial_deviation_max_um': dev.radial_max_m * 1e6,
        'lsq_centre_offset_um': [dev.circle.centre_x_m * 1e6, dev.circle.centre_y_m * 1e6],
        'lsq_radius_error_um': (dev.circle.radius_m - path.radius_m) * 1e6,
        'max_glitch_um': _largest(axes[a]['max_glitch_um'] for a in AXES),
        'max_inverse_um': _largest(axes[a]['max_inverse_um'] for a in AXES),
        'axes': axes,
    }


@dataclass
class _Reduced:
    """What is kept of a run: metrics, the polar trace, the error around one reversal of each
    axis and direction, and (conventional) each axis' recording for the tuner."""

    metrics: dict
    polar: Tuple[np.ndarray, np.ndarray]
    windows: Dict[Tuple[str, int], Tuple[float, np.ndarray, np.ndarray]]
    traces: Dict[str, RecordingAtAcceleration] = field(default_factory=dict)


def _reduce(run: CircleRun, window_s: float, keep_traces: bool, label: str) -> _Reduced:
    cf = run.constant_feed
    windows = {}
    for axis in AXES:
        a = run.axes[axis]
        reference = circle_from_params(run.scenarios.axis(axis).reference)
        for rev in reference.reversals():
            key = (axis, rev.direction)
            if key in windows or rev.time_s < run.path.constant_feed_start_s \
                    or rev.time_s + _AFTER_S > run.path.constant_feed_end_s:
                continue
            sel = (run.t >= rev.time_s - _BEFORE_S) & (run.t <= rev.time_s + _AFTER_S)
            windows[key] = (rev.time_s, run.t[sel] - rev.time_s, a.error_m[sel].copy())
    traces = {}
    if keep_traces:
        acceleration = run.path.reversal_acceleration_mps2
        for axis in AXES:
            # renamed for the tuner's lines; the arrays are the run's own
            traces[axis] = RecordingAtAcceleration(
                acceleration, replace(run.axes[axis], source=f'{axis} {label}'))
    return _Reduced(case_metrics(run, window_s), (run.theta_rad[cf], run.radial_deviation_m[cf]),
                    windows, traces)


def _fixed_from(points: List[TablePoint], acceleration: float) -> StepInjectionSet:
    for point in points:
        if abs(point.acceleration_m_s2 - acceleration) <= 1e-12 * acceleration:
            inj = {d: StepInjection(r.tau_s, r.g_s_a) for d, r in point.results.items()}
            return StepInjectionSet(inj.get(1), inj.get(-1))
    raise CircleStudyError(f'no tuned point at {acceleration!r} m/s^2')


def _figures(out: Path, feed: float, acceleration: float, radius_m: float,
             reduced: Dict[Tuple[str, str], _Reduced], directions: Sequence[str]) -> List[Path]:
    stem = f'circle_F{feed * 1000:.0f}mm_min'
    title = (f'R = {radius_m * 1e3:g} mm, F = {feed * 1000:.0f} mm/min, '
             f'a = v²/R = {acceleration:.3g} m/s²')
    panels = []
    for direction in directions:
        panels.append((f'{direction}: without and with the conventional compensation', direction,
                       {c: reduced[(direction, c)].polar for c in ('none', 'conventional')}))
        panels.append((f'{direction}: conventional and the proposed steps (zoom)', direction,
                       {c: reduced[(direction, c)].polar
                        for c in ('conventional', 'proposed', 'proposed_table',
                                  'time_offset', 'time_offset_and_step')}))
    polar = polar_figure(panels, out / f'{stem}_polar.png',
                         suptitle=f'Radial deviation, magnified (ballbar plot): {title}')
    first = directions[0]
    error_panels = []
    for axis in AXES:
        for d in (-1, 1):
            rows = {c: reduced[(first, c)].windows.get((axis, d)) for c in CASES}
            if any(v is None for v in rows.values()):
                continue
            t_rev = rows['conventional'][0]
            kind = 'top, + to -' if d < 0 else 'bottom, - to +'
            error_panels.append((f'{axis.upper()} axis, reversal at {t_rev:.4f} s ({kind}), '
                                 f'{first}', {c: (v[1], v[2]) for c, v in rows.items()}))
    errors = reversal_error_figure(error_panels, out / f'{stem}_reversals.png',
                                   suptitle=f'Axis error around the reversals: {title}')
    return [polar, errors]


class CircleCases:
    """The case table (``qg_tuner.cases``) on the circle: a case runs at every feed and
    direction (``options.runner``, in process by default); its step is tuned on each axis'
    error of the case it is tuned from, every tuned feed and both directions together (a table
    over the reversal acceleration; the fixed step is the table's point at the tuning feed);
    the time offset per axis from trial runs at the tuning feed."""

    several_accelerations = True

    def __init__(self, options: StudyOptions, base: CircleScenarios,
                 circles: Dict[Tuple[float, str], CircleScenarios], feeds: Sequence[float],
                 out: Optional[Path], log: Callable[[str], None]) -> None:
        self.options, self.base, self.circles, self.feeds = options, base, circles, feeds
        self.out, self.log = out, log
        self.reduced: Dict[Tuple[float, str, str], _Reduced] = {}
        self.tables: Dict[str, Tuple[Dict[str, StepInjectionTable], Dict[str, List[TablePoint]]]] = {}
        self.points: Dict[str, List[TablePoint]] = {}
        self.table_files: Dict[str, str] = {}
        self.offsets: dict = {}
        self.chosen_offsets: Dict[str, float] = {}

    def _one(self, feed: float, direction: str, case: Case, **kw) -> None:
        options = self.options
        t0 = time.monotonic()
        result = (options.runner or simulate_circle)(self.circles[(feed, direction)], case.mode,
                                                     settle_s=options.tuning_window_s, **kw)
        self.reduced[(feed, direction, case.name)] = _reduce(
            result, options.window_s, case.name in _TUNED_FROM,
            f'{feed * 1000:.0f} mm/min {direction}')
        self.log(f'  {feed * 1000:6.0f} mm/min {direction:3s} {case.name:15s} '
                 f'{result.t[-1]:6.2f} s simulated in {time.monotonic() - t0:5.2f} s')

    def run(self, case: Case, step, offsets_s: Optional[Dict[str, float]]) -> None:
        kw: dict = {}
        if case.step == 'fixed':
            kw['step_injections'] = step
        elif case.step == 'per_acceleration':
            kw['step_injection_tables'] = step
        if offsets_s is not None:
            kw['friction_table_time_offsets_s'] = offsets_s
        for feed in self.feeds:
            for direction in self.options.directions:
                self._one(feed, direction, case, **kw)

    def _check_not_limited(self, case: str) -> None:
        for feed in self.options.feeds_m_per_min:
            for direction in self.options.directions:
                for axis, values in self.reduced[(feed, direction, case)].metrics['axes'].items():
                    if values['limited_samples']:
                        limit = self.base.axis(axis).controller.current_limit_a
                        raise CircleStudyError(
                            f'the {axis} axis reaches its current limit ({limit:g} A) in '
                            f'{values["limited_samples"]} samples of the {case} run at '
                            f'{feed * 1000:.0f} mm/min {direction}: no e_c to tune from; lower '
                            'the feed, raise the radius or lengthen the ramps (lead_arc_deg)')

    def _tables(self, case: str):
        """Each axis' table from the runs of ``case`` at every tuned feed (both directions
        together), tuned once per case."""
        if case in self.tables:
            return self.tables[case]
        self._check_not_limited(case)
        options = self.options
        tables: Dict[str, StepInjectionTable] = {}
        points: Dict[str, List[TablePoint]] = {}
        for axis in AXES:
            scenario = self.base.axis(axis)
            runs = [self.reduced[(f, d, case)].traces[axis]
                    for f in options.feeds_m_per_min for d in options.directions]
            tables[axis], points[axis] = tune_acceleration_table(
                runs, loop_from_scenario(scenario), TuneOptions(window_s=options.tuning_window_s),
                current_limit_a=scenario.controller.current_limit_a)
        if case == 'conventional':
            self.points = points
            if self.out is not None:
                for axis in AXES:
                    self.table_files[axis] = str(save_step_injection_table(
                        self.out / f'step_injection_table_{axis}.csv', tables[axis], comments=[
                            f'{axis} axis, tuned by qg_tuner.acceleration_table (Fig. 8, eqs. '
                            f'(10)-(12)) from the conventional runs of a circle R = '
                            f'{options.radius_m * 1e3:g} mm',
                            'feeds ' + ', '.join(f'{f * 1000:.0f}' for f in options.feeds_m_per_min)
                            + ' mm/min, ' + ' and '.join(options.directions)]))
        self.tables[case] = (tables, points)
        return self.tables[case]

    def tune_step(self, case: Case, tuned_on) -> object:
        tables, points = self._tables(case.step_from)
        if case.step == 'per_acceleration':
            return tables
        options = self.options
        tuning_acc = self.circles[(options.tuning_feed_m_per_min, options.directions[0])] \
            .circle.reversal_acceleration_m_s2
        return {axis: _fixed_from(points[axis], tuning_acc) for axis in AXES}

    def tune_time_offset(self, conventional) -> Tuple[Dict[str, float], None]:
        options = self.options
        at = (options.tuning_feed_m_per_min, options.directions[0])
        self.offsets = _tune_offsets(
            self.circles[at], options.tuning_window_s, options.runner or simulate_circle,
            {axis: trace.recording for axis, trace in
             self.reduced[(*at, 'conventional')].traces.items()}, self.log)
        self.chosen_offsets = {axis: tuning.offset_s for axis, tuning in self.offsets.items()}
        return self.chosen_offsets, None


def run_study(options: StudyOptions, base: Optional[CircleScenarios] = None,
              log: Callable[[str], None] = lambda _: None) -> dict:
    """Run everything; return the summary (the ``--json`` document of scripts/circle_test.py).

    Writes the tuned tables (``step_injection_table_x.csv``, ``..._y.csv``) and, with
    options.figures, per feed a polar plot and the error around the reversals, in out_dir.
    """
    started = time.monotonic()
    base = base or load_circle_scenarios(options.x_scenario, options.y_scenario)
    out = Path(options.out_dir) if options.out_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    feeds = sorted(set(options.feeds_m_per_min) | set(options.check_feeds_m_per_min))
    circles = {(f, d): circle_at(base, options.radius_m, f, d, options.turns, options.lead_arc_deg)
               for f in feeds for d in options.directions}
    runner = CircleCases(options, base, circles, feeds, out, log)
    run_cases(runner, CASE_TABLE)
    reduced = runner.reduced
    cases, learning = CASES, {}
    if options.learned:
        from .circle_learning import CASE, learned_runs
        log('learned correction: learning at the tuned feeds, interpolated at the others')
        runs, learned = learned_runs(circles, options.feeds_m_per_min, feeds, options.directions,
                                     options.tuning_window_s,
                                     runner=options.runner or simulate_circle)
        for (feed, direction), run in runs.items():
            reduced[(feed, direction, CASE)] = _reduce(run, options.window_s, False,
                                                       f'{feed * 1000:.0f} mm/min {direction}')
        cases = CASES + (CASE,)
        learning = {f'{feed * 1000:.0f}': {axis: ({'left_out': result} if isinstance(result, str)
                                                  else {k: v for k, v in result.as_json().items()
                                                        if k != 'rounds'})
                                           for axis, result in per_axis.items()}
                    for feed, per_axis in learned.items()}
    points, table_files, offsets = runner.points, runner.table_files, runner.offsets
    chosen = runner.chosen_offsets

    figures: List[str] = []
    entries = []
    for feed in feeds:
        acceleration = circles[(feed, options.directions[0])].circle.reversal_acceleration_m_s2
        for direction in options.directions:
            entries.append({
                'feed_mm_min': feed * 1000.0, 'acceleration_m_s2': acceleration,
                'direction': direction, 'tuned': feed in options.feeds_m_per_min,
                'cases': {c: reduced[(feed, direction, c)].metrics for c in cases}})
        if options.figures and out is not None:
            paths = _figures(out, feed, acceleration, options.radius_m,
                             {(d, c): reduced[(feed, d, c)] for d in options.directions
                              for c in CASES}, options.directions)
            figures += [str(p) for p in paths]
    tuning_rows = []
    for axis in AXES:
        for point in points[axis]:
            for d in (-1, 1):
                r = point.results.get(d)
                if r is None:
                    continue
                tuning_rows.append({
                    'axis': axis, 'direction': d, 'acceleration_m_s2': point.acceleration_m_s2,
                    'tau_s': r.tau_s, 'g_s_a': r.g_s_a, 'relaxation': r.relaxation,
                    'glitch_um': r.e_q_m * 1e6,
                    'predicted_inverse_um': max(r.e_p_max_m, 0.0) * 1e6,
                    'n_reversals': r.n_reversals})
    return {
        'radius_mm': options.radius_m * 1e3,
        'tuning_feed_mm_min': options.tuning_feed_m_per_min * 1000.0,
        'lead_arc_deg': options.lead_arc_deg, 'turns': options.turns,
        'feeds': entries, 'tuning_table': tuning_rows, 'table_files': table_files,
        'time_offset_s': chosen,
        'time_offset_trials': {axis: [{'offset_s': t.offset_s, 'glitch_um': t.glitch_m * 1e6,
                                       'inverse_um': t.inverse_m * 1e6} for t in tuning.trials]
                               for axis, tuning in offsets.items()},
        'learning': learning,
        'figures': figures, 'wall_time_s': time.monotonic() - started,
    }


def _tune_offsets(circle: CircleScenarios, settle_s: float, runner: Callable[..., CircleRun],
                  conventional: Dict[str, AxisRecording], log: Callable[[str], None]) -> dict:
    """{axis: OffsetTuning}: qg_tuner.time_offset on each axis' error, from ``conventional``
    (each axis' run of ``circle`` at offset 0) and conventional runs of ``circle`` (by
    ``runner``, as simulate_circle) at trial offsets. Both axes' searches share the runs: a
    run holds each axis' next trial (an axis whose search is done at 0), since an axis' error
    depends on its own offset only (the axes do not interact in the plants)."""
    searches = {axis: OffsetSearch(conventional[axis], circle.x.sample_period_s) for axis in AXES}
    while True:
        offsets = {axis: search.next_offset() for axis, search in searches.items()}
        trials = {axis: offset for axis, offset in offsets.items() if offset is not None}
        if not trials:
            break
        result = runner(circle, 'conventional', settle_s=settle_s,
                        friction_table_time_offsets_s=trials)
        for axis in trials:
            searches[axis].add(result.axes[axis])
    tunings = {axis: search.result() for axis, search in searches.items()}
    for axis, tuning in tunings.items():
        log(f'  {axis} axis: {tuning.describe()}')
    return tunings


def format_table(summary: dict) -> str:
    """The feeds x cases table: G, and the largest glitch and inverse response of X / Y."""
    short = {'none': 'none', 'conventional': 'conv', 'proposed': 'fixed',
             'proposed_table': 'table', 'time_offset': 'offset',
             'time_offset_and_step': 'offset + table', 'learned_correction': 'learned'}
    cases = list(summary['feeds'][0]['cases']) if summary['feeds'] else list(CASES)
    head1 = f'{"feed":>6} {"a":>7} {"dir":>4}  ' + ''.join(
        f'| {short[c]:^26}' for c in cases)
    head2 = f'{"mm/min":>6} {"m/s^2":>7} {"":>4}  ' + ''.join(
        f'| {"G":>6} {"glitch":>6} {"inv x":>6} {"inv y":>6}' for _ in cases)
    lines = [head1, head2, '-' * len(head2)]
    for entry in summary['feeds']:
        mark = '' if entry['tuned'] else '*'
        row = (f'{entry["feed_mm_min"]:>5.0f}{mark:1s} {entry["acceleration_m_s2"]:>7.4f} '
               f'{entry["direction"]:>4}  ')
        for c in cases:
            m = entry['cases'][c]
            row += (f'| {_um(m["circular_deviation_um"])} {_um(m["max_glitch_um"])} '
                    f'{_um(m["axes"]["x"]["max_inverse_um"])} '
                    f'{_um(m["axes"]["y"]["max_inverse_um"])}')
        lines.append(row)
    lines.append('G: circular deviation about the least-squares centre [um]; glitch: the larger '
                 'of X and Y [um]; inv x / y: inverse response of each axis [um]; * not tuned '
                 '(table interpolated)')
    return '\n'.join(lines)
