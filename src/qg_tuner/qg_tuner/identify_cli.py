"""qg identify: the controller's friction table from a recording of the identification motion.

    python -m qg_tuner.identify_cli BAG --out table.csv [--scenario FILE] [--figure PNG]
                                    [--json PATH] [--report FILE.html]
    python -m qg_tuner.identify_cli TRACE.csv --csv [--csv-columns TIME,CURRENT,POSITION] ...
    python -m qg_tuner.identify_cli --print-motion [--scenario FILE]
    ros2 run qg_tuner identify ...                     (where ros2 exists)

On the machine: run the motion that ``--print-motion`` gives for the scenario (slow reversals
over a stroke of several pre-rolling widths, both directions, several repeats) with the
controller in mode ``none`` and record it (``ros2 bag record /encoder /current_command``, or
qg's recorder); then this command reads ONLY the commanded current (/current_command: step,
current_a, header stamp) and the encoder (/encoder: step, position_m), joined by step
(``qg_recording.bag.read_motion_recording``), identifies the friction torque against the
displacement from the measured reversals (``qg_tuner.friction_identification``), and writes
the table file the controller reads (``controller.friction_table_file`` of the scenario;
``qg_common.friction_table_file``), its provenance in the header. A drive's CSV trace with the
columns time [s], current [A] and position [m] works too (``--csv``; the header row names them,
with their units, or ``--csv-columns``; read by ``qg_recording.csv_reader.read_csv_motion``).

The scenario gives K_T, J_n, D_n, R (``nominal_model``), the sample period and the table
resolution. Exit codes: 0 done; 2 a bad bag, trace, scenario or option, or a recording that
gives no table (one line ``error: ...`` on stderr, nothing written).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Union

import numpy as np

from qg_common.atomic_files import Content, write_all
from qg_common.errors import EXIT_USER_ERROR, QgError, one_line
from qg_common.friction_table_file import write_table_csv
from qg_common.scenario import Scenario, load_scenario
from qg_recording.axis_recording import AxisRecording
from qg_recording.bag import CURRENT_COMMAND_TOPIC, ENCODER_TOPIC, read_motion_recording
from qg_recording.csv_reader import CsvColumns, looks_like_csv, read_csv_motion

from .friction_identification import (
    IdentificationError,
    IdentificationModel,
    IdentificationOptions,
    IdentificationResult,
    identification_motion,
    identify_friction,
)

__all__ = ['read_identification_recording', 'identify_recording', 'identification_figure',
           'report_lines', 'IdentifyFiles', 'IdentifyWriteError', 'identify', 'main']


# -- reading ---------------------------------------------------------------------------------
def _csv_columns(spec: Optional[str]) -> Optional[CsvColumns]:
    """``--csv-columns TIME,CURRENT,POSITION`` (header names or 0-based indices)."""
    if spec is None:
        return None
    names = spec.split(',')
    if len(names) != 3:
        raise IdentificationError('--csv-columns needs three columns: TIME,CURRENT,POSITION')
    return CsvColumns(time=names[0], current=names[1], position=names[2])


def read_identification_recording(path: Path, *, csv: bool = False,
                                  csv_columns: Optional[str] = None,
                                  encoder_topic: str = ENCODER_TOPIC,
                                  current_topic: str = CURRENT_COMMAND_TOPIC) -> AxisRecording:
    """The recording of an identification run: a CSV trace (``csv``, ``csv_columns``, or a
    .csv, .tsv, .txt or .dat file), else a bag's encoder and current command topics. Raises a
    QgError (one line)."""
    if csv or csv_columns is not None or (looks_like_csv(path) and path.is_file()):
        if not path.is_file():
            raise IdentificationError(f'{path}: no such trace file')
        return read_csv_motion(path, _csv_columns(csv_columns))
    return read_motion_recording(path, encoder_topic, current_topic)


# -- identification and outputs --------------------------------------------------------------
def identify_recording(recording: AxisRecording, scenario: Scenario,
                       options: Optional[IdentificationOptions] = None) -> IdentificationResult:
    """The identification of ``recording`` with the scenario's nominal model."""
    return identify_friction(recording, IdentificationModel.from_scenario(scenario),
                             options or IdentificationOptions())


def identification_figure(result: IdentificationResult, path, title: str = '') -> Path:
    """The samples (mirrored to a reversal to +x) and the identified curves against the
    displacement from the reversal, and the residual about the table (matplotlib Agg)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    samples = result.samples
    limit = min(float(result.grid_m[-1]), 2.5 * result.pre_rolling_width_m)
    shown = samples.displacement_m <= limit
    fig, (ax, ax_res) = plt.subplots(2, 1, figsize=(9, 7.5), sharex=True,
                                     gridspec_kw={'height_ratios': [3, 1]})
    colours = {1: 'tab:blue', -1: 'tab:orange'}
    for direction, name in ((1, 'reversal to +x'), (-1, 'reversal to -x, mirrored (T -> -T)')):
        mask = shown & (samples.direction == direction)
        ax.plot(samples.displacement_m[mask] * 1e6, samples.torque_nm[mask], '.', ms=2,
                alpha=0.35, color=colours[direction], label=f'samples, {name}')
        grid = result.grid_m <= limit
        ax.plot(result.grid_m[grid] * 1e6, result.curves_nm[direction][grid], '-', lw=1.0,
                color=colours[direction])
    table_d = np.append(result.displacement_m, limit)
    table_t = np.append(result.torque_nm, result.torque_nm[-1])
    ax.plot(table_d * 1e6, table_t, 'k-', lw=2.0, label='identified table (odd-symmetric)')
    ax.axvline(result.pre_rolling_width_m * 1e6, color='grey', ls='--', lw=0.8)
    ax.set_ylabel('friction torque T_rf [N m]')
    ax.set_title(title or f'friction identified from {Path(result.source).name}: '
                 f'Tc = {result.coulomb_torque_nm:.4g} N m, pre-rolling '
                 f'{result.pre_rolling_width_m * 1e6:.3g} um')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='lower right', fontsize=8)
    for direction in (1, -1):
        mask = shown & (samples.direction == direction)
        fitted = result.table_at(samples.displacement_m[mask])
        ax_res.plot(samples.displacement_m[mask] * 1e6, samples.torque_nm[mask] - fitted, '.',
                    ms=2, color=colours[direction], alpha=0.4)
    ax_res.axhline(0.0, color='grey', lw=0.8)
    ax_res.set_xlabel('displacement from the reversal d [um]')
    ax_res.set_ylabel('about the table [N m]')
    ax_res.set_title(f'residual RMS {result.residual_rms_nm:.3g} N m '
                     f'({result.residual_fraction:.2%} of Tc)', fontsize=9)
    ax_res.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def report_lines(result: IdentificationResult, scenario: Scenario) -> List[str]:
    tc = result.coulomb_torque_nm
    repeats = result.repeats()
    lines = [
        f'identified from {result.source} (scenario "{scenario.name}": K_T '
        f'{scenario.nominal_model.torque_constant_nm_per_a:g} N m/A, J_n '
        f'{scenario.nominal_model.inertia_kgm2:g} kg m2, D_n '
        f'{scenario.nominal_model.viscosity_nms_per_rad:g} N m s/rad, R '
        f'{scenario.nominal_model.lead_m_per_rad:g} m/rad, Ts {scenario.sample_period_s:g} s)',
        f'motion: {result.measured_motion()}',
        f'reversals used: {repeats[1]} to +x, {repeats[-1]} to -x'
        + ''.join(f'; rejected at {r.time_s:.3f} s: {r.reason}' for r in result.reversals
                  if not r.used),
        f'plateau Tc = {tc:.5g} N m; pre-rolling width {result.pre_rolling_width_m * 1e6:.4g} um '
        f'(table: {result.displacement_m.size} points)',
        f'residual RMS {result.residual_rms_nm:.4g} N m = {result.residual_fraction:.3%} of Tc',
        f'direction difference (+x minus mirrored -x): offset {result.direction_offset_nm:+.4g} N m '
        f'({result.direction_offset_nm / tc:+.2%} of Tc) on the plateau, max '
        f'{result.direction_difference_max_nm:.4g} N m over the pre-rolling region',
        f'model terms removed over pre-rolling: inertia up to {result.max_inertia_torque_nm:.3g} '
        f'N m ({result.max_inertia_torque_nm / tc:.2%} of Tc), viscosity up to '
        f'{result.max_viscous_torque_nm:.3g} N m ({result.max_viscous_torque_nm / tc:.2%})',
    ]
    lines += [f'note: {note}' for note in result.notes]
    return lines


class IdentifyWriteError(IdentificationError):
    """The identification's files could not be written (nothing was)."""


@dataclass(frozen=True)
class IdentifyFiles:
    """What to write: the table file the controller reads, and (None: not written) a figure
    (PNG), the JSON summary, the HTML report."""

    table: Path
    figure: Optional[Path] = None
    json: Optional[Path] = None
    report: Optional[Path] = None


def _write_outputs(result: IdentificationResult, scenario: Scenario, files: IdentifyFiles,
                   report: Optional[Callable[[str], str]] = None) -> None:
    """Every output written, or none (qg_common.atomic_files). report(text of the table file)
    gives the HTML report's text."""
    provenance = result.provenance() + [
        f'scenario: {scenario.source_path or scenario.name}; nominal model K_T = '
        f'{scenario.nominal_model.torque_constant_nm_per_a!r} N m/A, J_n = '
        f'{scenario.nominal_model.inertia_kgm2!r} kg m2, D_n = '
        f'{scenario.nominal_model.viscosity_nms_per_rad!r} N m s/rad, R = '
        f'{scenario.nominal_model.lead_m_per_rad!r} m/rad, Ts = {scenario.sample_period_s!r} s']
    table: List[Path] = []

    def write_table(tmp: Path) -> None:
        write_table_csv(tmp, result.displacement_m, result.torque_nm, provenance)
        table.append(tmp)

    contents: Dict[Path, Content] = {files.table: write_table}
    if files.json is not None:
        summary = result.summary()
        summary['table_file'] = str(files.table)
        summary['table'] = {'displacement_m': result.displacement_m.tolist(),
                            'torque_nm': result.torque_nm.tolist()}
        contents[files.json] = json.dumps(summary, indent=2) + '\n'
    if files.figure is not None:
        contents[files.figure] = lambda tmp: identification_figure(result, tmp)
    if report is not None and files.report is not None:
        contents[files.report] = lambda tmp: tmp.write_text(report(table[0].read_text()))
    try:
        write_all(contents)
    except (OSError, ValueError) as exc:
        raise IdentifyWriteError('cannot write the result: '
                                 f'{getattr(exc, "strerror", None) or one_line(exc)}') from None


def identify(recording: Path, files: IdentifyFiles, *, scenario: Union[Scenario, str, Path] = '',
             options: Optional[IdentificationOptions] = None, csv: bool = False,
             csv_columns: Optional[str] = None, encoder_topic: str = ENCODER_TOPIC,
             current_topic: str = CURRENT_COMMAND_TOPIC,
             say: Callable[[str], None] = print) -> IdentificationResult:
    """The identification as a function: read ``recording`` (a bag's encoder and current
    command topics, or a CSV trace), identify the table with the scenario's nominal model,
    write ``files`` (all or none) and say what was found, one line each. Raises a QgError
    (one line), or ValueError / OSError from deep in the numerics or the file system."""
    loaded = (scenario if isinstance(scenario, Scenario)
              else load_scenario(scenario or None, require_friction_table=False))
    data = read_identification_recording(recording, csv=csv, csv_columns=csv_columns,
                                         encoder_topic=encoder_topic, current_topic=current_topic)
    result = identify_recording(data, loaded, options)
    for path in (files.table, files.figure, files.json, files.report):
        if path is not None and not path.parent.resolve().is_dir():
            raise IdentificationError(f'cannot write {path}: no folder {path.parent}')
    lines = report_lines(result, loaded)
    nominal_tc = loaded.friction_model.coulomb_torque_nm
    tc_note = ([] if math.isclose(result.coulomb_torque_nm, nominal_tc, rel_tol=0.05) else [
        f'the identified Tc differs by {result.coulomb_torque_nm / nominal_tc - 1:+.1%} from '
        f'the scenario\'s friction_model ({nominal_tc:g} N m)'])

    def report(table_text: str) -> str:
        from .html_report import identification_report_html
        return identification_report_html(
            recording, data, result, lines + tc_note, table_text, files.table,
            lambda path: identification_figure(result, path))

    _write_outputs(result, loaded, files, report)
    for line in lines:
        say(line)
    say(f'table file: {files.table}' + (f'; figure: {files.figure}' if files.figure else '')
        + (f'; JSON: {files.json}' if files.json else '')
        + (f'; report: {files.report}' if files.report else ''))
    for line in tc_note:
        say(line)
    return result


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='qg-identify', description='Identify the friction table (torque vs displacement '
        'from the last reversal) from a recording of the identification motion in mode none.')
    p.add_argument('recording', nargs='?', type=Path,
                   help='rosbag2 folder (or its .mcap / .db3 file), or a CSV trace with --csv')
    p.add_argument('--out', type=Path, help='the table file to write (CSV, the controller reads it)')
    p.add_argument('--scenario', default='', help='scenario file (default: the default scenario)')
    p.add_argument('--figure', type=Path, help='also plot the samples and the identified curve (PNG)')
    p.add_argument('--json', type=Path, help='also write the figures of the identification as JSON')
    p.add_argument('--report', type=Path, metavar='FILE.html',
                   help='also write one self-contained HTML report (figure embedded): what was '
                   'read, the reversals, the identified curve and the table file\'s text')
    p.add_argument('--csv', action='store_true',
                   help='the recording is a CSV trace (time [s], current [A], position [m])')
    p.add_argument('--csv-columns', metavar='TIME,CURRENT,POSITION',
                   help='the CSV columns, by header name or 0-based index')
    p.add_argument('--encoder-topic', default=ENCODER_TOPIC)
    p.add_argument('--current-topic', default=CURRENT_COMMAND_TOPIC)
    p.add_argument('--min-repeats', type=int, default=IdentificationOptions.min_repeats,
                   help='reversals needed per direction')
    p.add_argument('--smoother-window', type=int, default=IdentificationOptions.smoother_window,
                   help='Savitzky-Golay window of the encoder [samples, odd]')
    p.add_argument('--print-motion', action='store_true',
                   help='print the identification motion for the scenario and exit')
    return p


def run(args: argparse.Namespace, *, say: Callable[[str], None] = print,
        warn: Optional[Callable[[str], None]] = None) -> int:
    """The identification as the command runs it, from its parsed options (``identify``): its
    exit code. ``say`` / ``warn``: the output and the error line (default stdout, stderr); a
    user's mistake is one ``error:`` line and exit 2."""
    warn = warn or (lambda line: print(line, file=sys.stderr))
    try:
        scenario = load_scenario(args.scenario or None, require_friction_table=False)
        if args.print_motion:
            motion = identification_motion(scenario)
            say(f'identification motion for scenario "{scenario.name}": {motion.describe()}')
            say('reference:   # run it with the controller in mode none, record '
                f'{ENCODER_TOPIC} and {CURRENT_COMMAND_TOPIC}')
            say(f'  amplitude_m: {motion.amplitude_m!r}')
            say(f'  frequency_hz: {motion.frequency_hz!r}')
            say(f'  cycles: {motion.cycles}')
            return 0
        if args.recording is None:
            raise IdentificationError('give the recording (a bag, or a CSV trace with --csv)')
        if args.out is None:
            raise IdentificationError('give the table file to write: --out table.csv')
        if args.min_repeats < 1:
            raise IdentificationError('--min-repeats must be >= 1')
        identify(args.recording, IdentifyFiles(table=args.out, figure=args.figure,
                                               json=args.json, report=args.report),
                 scenario=scenario, options=IdentificationOptions(
                     min_repeats=args.min_repeats, smoother_window=args.smoother_window),
                 csv=args.csv, csv_columns=args.csv_columns, encoder_topic=args.encoder_topic,
                 current_topic=args.current_topic, say=say)
    except (QgError, ValueError, OSError) as exc:   # e.g. an option out of range in numpy/scipy
        warn(f'error: {one_line(exc)}')
        return EXIT_USER_ERROR
    return 0


def parse_args(argv: Optional[Sequence[str]] = None) -> argparse.Namespace:
    """The command's options (a mistake: one error line, exit 2)."""
    return _parser().parse_args(argv)


def main(argv: Optional[Sequence[str]] = None) -> None:
    sys.exit(run(parse_args(argv)))


if __name__ == '__main__':
    main()
