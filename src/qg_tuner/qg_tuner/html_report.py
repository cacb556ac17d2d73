"""One self-contained HTML report of a tuning or an identification (``--report FILE.html``).

Everything is in the one file: the figures as base64 PNG (drawn by ``qg_tuner.figures`` and
``qg_tuner.identify_cli.identification_figure``, matplotlib Agg), the tables, the tool's own
report lines and the text of the file it writes for the controller. No script, style sheet,
font or image outside the file, nothing fetched from the network: an engineer can mail it or
file it with the machine's records. Units are in every heading: lengths in um or nm, times in
ms or s, currents in A, torques in N m.
"""

from __future__ import annotations

import base64
import datetime
import html
import tempfile
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

from qg_common.directions import direction_label
from qg_recording.axis_recording import AxisRecording

from .evaluation import window_metrics
from .time_offset import FIRST_TRIAL_FRACTION
from .tune_recording import TuningReport

__all__ = ['HtmlReport', 'tuning_report_html', 'identification_report_html']

_STYLE = ('body{font-family:sans-serif;max-width:62em;margin:2em auto;padding:0 1em;color:#222}'
          'table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #bbb;'
          'padding:2px 8px;text-align:right}th{background:#eee}.l{text-align:left}'
          'pre{background:#f5f5f5;padding:.6em;overflow-x:auto}img{max-width:100%}'
          'figcaption{font-size:90%;color:#555}')


class HtmlReport:
    """An HTML page built section by section; every text is escaped."""

    def __init__(self, title: str) -> None:
        self.title = title
        self._parts: List[str] = [f'<h1>{html.escape(title)}</h1>']

    def heading(self, text: str) -> None:
        self._parts.append(f'<h2>{html.escape(text)}</h2>')

    def paragraph(self, text: str) -> None:
        self._parts.append(f'<p>{html.escape(text)}</p>')

    def preformatted(self, lines: Sequence[str]) -> None:
        self._parts.append('<pre>' + html.escape('\n'.join(lines)) + '</pre>')

    def items(self, pairs: Sequence[tuple]) -> None:
        """A two-column table of (what, value)."""
        rows = ''.join(f'<tr><th class="l">{html.escape(str(k))}</th>'
                       f'<td class="l">{html.escape(str(v))}</td></tr>' for k, v in pairs)
        self._parts.append(f'<table>{rows}</table>')

    def table(self, header: Sequence[str], rows: Sequence[Sequence[object]]) -> None:
        head = ''.join(f'<th>{html.escape(h)}</th>' for h in header)
        body = ''.join('<tr>' + ''.join(f'<td>{html.escape(str(c))}</td>' for c in row) + '</tr>'
                       for row in rows)
        self._parts.append(f'<table><tr>{head}</tr>{body}</table>')

    def figure(self, draw: Callable[[Path], object], caption: str) -> None:
        """``draw(path)`` saves a PNG at path; the PNG is embedded (base64), the file removed."""
        with tempfile.TemporaryDirectory(prefix='qg-report-') as folder:
            path = Path(folder) / 'figure.png'
            draw(path)
            data = base64.b64encode(path.read_bytes()).decode('ascii')
        self._parts.append(f'<figure><img alt="{html.escape(caption)}" '
                           f'src="data:image/png;base64,{data}"><figcaption>'
                           f'{html.escape(caption)}</figcaption></figure>')

    def text(self) -> str:
        stamp = datetime.datetime.now(datetime.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')
        return ('<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
                f'<title>{html.escape(self.title)}</title><style>{_STYLE}</style></head><body>\n'
                + '\n'.join(self._parts)
                + f'\n<p><small>written {stamp} by qg</small></p></body></html>\n')


def _um(value: Optional[float]) -> str:
    return '-' if value is None or not np.isfinite(value) else f'{value * 1e6:.4f}'


def _ms(value: Optional[float]) -> str:
    return '-' if value is None or not np.isfinite(value) else f'{value * 1e3:.4g}'


def _amperes(value: Optional[float]) -> str:
    return '-' if value is None or not np.isfinite(value) else f'{value:.5f}'


def _what_was_read(page: HtmlReport, source: Path, trace: AxisRecording,
                   sample_period_s: float, units: str, read_options: Sequence[str] = ()) -> None:
    page.heading('What was read')
    duration = float(trace.t_s[-1] - trace.t_s[0]) if len(trace) else 0.0
    pairs = [('file', str(Path(source).resolve())),
             ('topic' if trace.topic else 'kind', trace.topic or 'CSV trace'),
             ('samples', f'{len(trace)} over {duration:.6g} s'),
             ('sample period', f'{sample_period_s * 1e3:.6g} ms ({1.0 / sample_period_s:.6g} Hz)'),
             ('time', f'{trace.time_source or "as recorded"}; t = 0 at {trace.time_origin_s:.9g} s'),
             ('units', units)]
    pairs += [('option', line) for line in read_options]
    page.items(pairs)
    if trace.notes:
        page.preformatted(trace.notes)


def _overview_figure(page: HtmlReport, report: TuningReport, trace: AxisRecording) -> None:
    from .figures import overview_figure
    grid = report.grid
    shown = (AxisRecording(t_s=grid.t_s, reference_m=grid.reference_m, error_m=grid.error_m,
                           source=trace.source) if grid is not None else trace)
    used = [w.t_s for w in report.windows if w.used]
    page.figure(lambda path: overview_figure(
        {'recorded': shown}, used, path,
        title='The recording: reference r and tracking error e = r - x; the reversals used dashed'),
        'the recording on the tuner\'s sample grid (t = 0 at its first sample)')


def _averaging_rounding_other_form(page: HtmlReport, report: TuningReport) -> None:
    page.heading('What averaging, encoder rounding and the other form of eq. (10) do')
    rows = []
    for direction in sorted(report.results, reverse=True):
        result = report.results[direction]
        alone = [w.g_s_alone_a for w in report.windows
                 if w.used and (w.direction == direction or report.pooled_directions)
                 and np.isfinite(w.g_s_alone_a)]
        spread = f'{min(alone):.5f} .. {max(alone):.5f}' if alone else '-'
        rows.append([direction_label(direction), len(alone), spread, _amperes(result.g_s_a),
                     _amperes(report.g_s_as_recorded_a.get(direction)),
                     report.other_form.get(direction, '-')])
    page.table(['reversal', 'windows', 'g_s of each window alone [A]', 'g_s averaged [A]',
                'g_s without the rounding interval [A]', 'the other form of eq. (10)'], rows)
    page.paragraph(
        f'Both directions pooled into one e_c: {"yes" if report.pooled_directions else "no"}. '
        f'Encoder resolution {report.resolution_m * 1e9:.4g} nm, positions on its grid: '
        f'{"yes" if report.quantized else "no"}; rounding interval taken into (10): '
        f'+-{report.rounding_m * 1e9:.4g} nm; noise floor {report.noise_floor_m * 1e9:.4g} nm; '
        f'noise estimated {report.noise_estimate_m * 1e9:.4g} nm.')


def _time_offset(page: HtmlReport, report: TuningReport) -> None:
    """The recording as the offset-0 trial of qg_tuner.time_offset, where its windows allow."""
    page.heading('The time-offset alternative (friction_table_time_offset_s)')
    grid, period = report.grid, report.sample_period_s
    measured = []
    for w in report.windows:
        if grid is None or not w.used:
            continue
        e = grid.error_m[w.index:w.index + w.length]
        if e.size >= 2 and np.all(np.isfinite(e)):
            measured.append((w, window_metrics(e, w.direction, period)))
    if not measured:
        page.paragraph('Not measured: the recording has no complete reversal window without gaps.')
        return
    page.table(['reversal at [s]', 'reversal', 'glitch [um]', 'at [ms]', 'inverse response [um]',
                'at [ms]'],
               [[f'{w.t_s:.6g}', direction_label(w.direction), _um(g), _ms(tq), _um(inv), _ms(tp)]
                for w, (g, tq, inv, tp) in measured])
    if max(m[2] for _, m in measured) <= 0.0:
        page.paragraph('The recording shows no inverse response: there is no time offset to tune.')
        return
    trial = FIRST_TRIAL_FRACTION * period
    page.paragraph(
        'Instead of (or before) the step, the conventional compensation can read its friction '
        'table ahead of the sample (qg_tuner.time_offset): this recording is the offset-0 trial. '
        f'Record one more conventional run at friction_table_time_offset_s = {trial:.6g} s '
        f'({FIRST_TRIAL_FRACTION:g} Ts; e.g. ros2 param set /controller '
        f'friction_table_time_offset_s {trial:.6g}); the procedure takes the secant of the '
        'inverse lobe through the trials (at most 3 runs) and keeps the offset with the '
        'smallest inverse response whose glitch is not larger than this one.')


def tuning_report_html(source: Path, trace: AxisRecording, report: TuningReport,
                       rows: Sequence[Dict[str, object]], printed: Sequence[str],
                       parameter_text: str, parameter_file: Optional[Path],
                       read_options: Sequence[str] = ()) -> str:
    """The report of ``tune``: what was read, the reversals, Fig. 7 / 9(c), the table per
    direction, averaging / rounding / the other form of (10), the parameter file's text and the
    time-offset alternative. rows: ``qg_tuner.tuner_rows.results_as_dicts``; printed: the command's
    output lines; parameter_file: where the text was written (None: not written)."""
    from .figures import tuning_figure
    page = HtmlReport(f'qg tune: the injected step from {Path(source).name}')
    page.paragraph('Tuned: ' + '; '.join(
        f'{direction_label(int(r["direction"]))}: tau_s = {_ms(r["tau_s"])} ms, '
        f'g_s = {_amperes(r["g_s_a"])} A' for r in rows) + '.')
    _what_was_read(page, source, trace, report.sample_period_s,
                   'lengths in m (after the scales given), e = r - x; time in s', read_options)
    page.paragraph(f'Closed loop of eq. (9): {report.loop.describe()}.')

    page.heading('The reversals found on the trace')
    page.table(['#', 'at t [s]', 'reversal', 'samples', 'closed by the next', 'used',
                'g_s of this window alone [A]', 'why not used'],
               [[n + 1, f'{w.t_s:.6g}', direction_label(w.direction),
                 w.length, 'yes' if w.closed else 'no', 'yes' if w.used else 'no',
                 _amperes(w.g_s_alone_a), w.reason or '']
                for n, w in enumerate(report.windows)])
    _overview_figure(page, report, trace)

    page.heading('e_c, the step\'s error and the predicted e_p (Fig. 7 / Fig. 9(c))')
    page.figure(lambda path: tuning_figure(report.results, path),
                'paper frame: the glitch negative, the - to + reversal mirrored')

    page.heading('The tuned step per direction')
    page.table(['reversal', 'windows', 'tau_q [ms]', 'e_q [um]', 'tau_i [ms]', 'tau_s [ms]',
                'g_s [A]', 'e_p min [um]', 'e_p max [um]', 'relaxed', 'eq. (10)'],
               [[direction_label(int(r['direction'])), r['n_reversals'], _ms(r['tau_q_s']),
                 _um(r['e_q_m']), _ms(r['tau_i_s']), _ms(r['tau_s']), _amperes(r['g_s_a']),
                 _um(r['e_p_min_m']), _um(r['e_p_max_m']),
                 r['relaxation'] if r['relaxed'] else 'no', r['eq10']] for r in rows])
    _averaging_rounding_other_form(page, report)

    page.heading('The tuner\'s report')
    page.preformatted(printed)

    page.heading('The parameter file')
    page.paragraph(f'written to {parameter_file}' if parameter_file is not None else
                   'not written (--dry-run without --output): this is what it would hold')
    page.preformatted(parameter_text.splitlines())
    _time_offset(page, report)
    return page.text()


def identification_report_html(source: Path, recording: AxisRecording, result,
                               printed: Sequence[str], table_text: str, table_file: Path,
                               figure: Callable[[Path], object]) -> str:
    """The report of ``identify``: what was read, the reversals of the motion, the identified
    curve (figure(path) draws it), the table and the table file's text. result: an
    ``IdentificationResult``; printed: the command's output lines."""
    page = HtmlReport(f'qg identify: the friction table from {Path(source).name}')
    period = float(np.median(np.diff(recording.t_s))) if len(recording) > 1 else float('nan')
    _what_was_read(page, source, recording, period, 'time in s, current in A, position in m')

    page.heading('The reversals of the motion')
    page.table(['at t [s]', 'to', 'position [um]', 'travel before [um]', 'travel after [um]',
                'used', 'why not used'],
               [[f'{r.time_s:.6g}', '+x' if r.direction > 0 else '-x', _um(r.position_m),
                 _um(r.travel_before_m), _um(r.travel_after_m), 'yes' if r.used else 'no',
                 r.reason or ''] for r in result.reversals])

    page.heading('The identified friction torque against the displacement from the reversal')
    page.figure(figure, 'samples of both directions (mirrored) and the identified table')
    page.table(['displacement [um]', 'friction torque [N m]'],
               [[f'{d * 1e6:.4g}', f'{t:.6g}'] for d, t in zip(result.displacement_m,
                                                                result.torque_nm)])

    page.heading('The identification\'s report')
    page.preformatted(printed)
    page.heading('The table file')
    page.paragraph(f'written to {table_file}')
    page.preformatted(table_text.splitlines())
    return page.text()
