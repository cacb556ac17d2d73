"""qg identify: the controller's friction table from a recording of the identification motion.

    python -m qg_tuner.identify_cli BAG --out table.csv [--scenario FILE] [--figure PNG]
                                    [--json PATH]
    python -m qg_tuner.identify_cli TRACE.csv --csv [--csv-columns TIME,CURRENT,POSITION] ...
    python -m qg_tuner.identify_cli --print-motion [--scenario FILE]
    ros2 run qg_tuner identify ...                     (where ros2 exists)

On the machine: run the motion that ``--print-motion`` gives for the scenario (slow reversals
over a stroke of several pre-rolling widths, both directions, several repeats) with the
controller in mode ``none`` and record it (``ros2 bag record /encoder /current_command``, or
qg's recorder); then this command reads ONLY the commanded current (/current_command: step,
current_a, header stamp) and the encoder (/encoder: step, position_m), identifies the friction
torque against the displacement from the measured reversals
(``qg_tuner.friction_identification``), and writes the table file the controller reads
(``controller.friction_table_file`` of the scenario; ``qg_common.friction_table_file``), its
provenance in the header. A drive's CSV trace with the columns time [s], current [A] and
position [m] works too (``--csv``; the header row names them, or ``--csv-columns``).

The scenario gives K_T, J_n, D_n, R (``nominal_model``), the sample period and the table
resolution. Exit codes: 0 done; 2 a bad bag, trace, scenario or option, or a recording that
gives no table (one line ``error: ...`` on stderr, nothing written).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import tempfile
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from qg_common.errors import EXIT_USER_ERROR, QgError, one_line
from qg_common.friction_table_file import write_table_csv
from qg_common.scenario import Scenario, load_scenario
from qg_common.text_file import read_text
from qg_common.topics import CURRENT_COMMAND_TOPIC as _CURRENT
from qg_common.topics import ENCODER_TOPIC as _ENCODER
from qg_common.topics import absolute_topic
from qg_recording.bag import BagError, resolve_bag_path
from qg_recording.bag_types import CURRENT_COMMAND_TYPE, ENCODER_SAMPLE_TYPE, BagTypesError, qg_typestore

from .friction_identification import (
    IdentificationError,
    IdentificationModel,
    IdentificationOptions,
    IdentificationResult,
    MotionRecording,
    identification_motion,
    identify_friction,
    recording_from_samples,
)

ENCODER_TOPIC = absolute_topic(_ENCODER)             # as the recorder names it in a bag
CURRENT_COMMAND_TOPIC = absolute_topic(_CURRENT)

__all__ = ['read_identification_bag', 'read_identification_csv', 'identify_recording',
           'identification_figure', 'main', 'CSV_COLUMN_NAMES']

# Header names recognised in a CSV trace (case-insensitive), per column.
CSV_COLUMN_NAMES = {
    'time': ('time', 'time_s', 't', 't_s', 'timestamp', 'stamp'),
    'current': ('current', 'current_a', 'i', 'i_a', 'current_command', 'current_total_a', 'iq'),
    'position': ('position', 'position_m', 'x', 'x_m', 'encoder', 'encoder_m', 'x_encoder'),
}
# The sample period of the data must be the scenario's within this fraction.
PERIOD_TOLERANCE = 0.01


# -- reading a bag ---------------------------------------------------------------------------
def _one(text: object) -> str:
    return ' '.join(str(text).split()).rstrip('.') or 'unknown error'


def _stamp_s(msg) -> float:
    stamp = msg.header.stamp
    return (int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)) / 1e9


def _check_period(steps: np.ndarray, times: np.ndarray, sample_period_s: float,
                  source: str) -> None:
    """The stamps advance by Ts per step (a recording of another axis or rate is refused)."""
    order = np.argsort(steps, kind='stable')
    dk = np.diff(steps[order]).astype(float)
    dt = np.diff(times[order])
    ok = dk > 0
    if not ok.any() or not np.any(dt[ok] != 0.0):
        return   # a single sample, or stamps not filled in: the steps alone place the samples
    period = float(np.median(dt[ok] / dk[ok]))
    if abs(period - sample_period_s) > PERIOD_TOLERANCE * sample_period_s:
        raise IdentificationError(f'{source}: the samples are {period:.6g} s apart, the '
                                  f'scenario\'s sample period is {sample_period_s:g} s')


def read_identification_bag(path, sample_period_s: float, *,
                            encoder_topic: str = ENCODER_TOPIC,
                            current_topic: str = CURRENT_COMMAND_TOPIC) -> MotionRecording:
    """The encoder samples and current commands of a rosbag2 bag (folder, .mcap or .db3),
    joined by step. Raises BagError or IdentificationError (one line naming the bag)."""
    from rosbags.highlevel import AnyReader

    path = Path(path)
    target = resolve_bag_path(path)
    try:
        default_store = qg_typestore()
    except BagTypesError:
        default_store = None
    wanted = {encoder_topic: ENCODER_SAMPLE_TYPE, current_topic: CURRENT_COMMAND_TYPE}
    columns: Dict[str, Dict[str, List[float]]] = {
        topic: {'step': [], 't': [], 'value': []} for topic in wanted}
    try:
        with AnyReader([target], default_typestore=default_store) as reader:
            present = {c.topic: c.msgtype for c in reader.connections}
            for topic, msgtype in wanted.items():
                if topic not in present:
                    have = ', '.join(f'{t} ({m})' for t, m in sorted(present.items())) or 'none'
                    raise BagError(f'{path}: no topic {topic} in the bag (it has: {have})')
                if present[topic] != msgtype:
                    raise BagError(f'{path}: {topic} carries {present[topic]}, not {msgtype}')
            connections = [c for c in reader.connections if c.topic in wanted]
            for connection, _, raw in reader.messages(connections=connections):
                msg = reader.deserialize(raw, connection.msgtype)
                column = columns[connection.topic]
                column['step'].append(int(msg.step))
                column['t'].append(_stamp_s(msg))
                column['value'].append(float(msg.position_m if connection.topic == encoder_topic
                                             else msg.current_a))
    except QgError:
        raise
    except Exception as exc:  # noqa: BLE001 - rosbags raises many kinds for a bad bag
        raise BagError(f'{path}: cannot read the bag ({_one(exc)})') from None
    for topic in wanted:
        if not columns[topic]['step']:
            raise BagError(f'{path}: {topic} has no messages')
    enc, cmd = columns[encoder_topic], columns[current_topic]
    enc_steps = np.asarray(enc['step'], dtype=np.int64)
    enc_t = np.asarray(enc['t'], dtype=float)
    _check_period(enc_steps, enc_t, sample_period_s, str(path))
    first = int(min(enc_steps.min(), min(cmd['step'])))
    at_first = np.flatnonzero(enc_steps == enc_steps.min())[0]
    t0 = float(enc_t[at_first] - (enc_steps[at_first] - first) * sample_period_s)
    return recording_from_samples(enc_steps, enc['value'], cmd['step'], cmd['value'],
                                  sample_period_s, t0_s=t0, source=str(path))


# -- reading a CSV trace ---------------------------------------------------------------------
def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _column_index(spec: str, header: Optional[List[str]], what: str, source: str) -> int:
    spec = spec.strip()
    if header is not None:
        lowered = [h.strip().lower() for h in header]
        if spec.lower() in lowered:
            return lowered.index(spec.lower())
    if spec.isdigit():
        return int(spec)
    have = f' (the header has: {", ".join(header)})' if header else ' (the file has no header row)'
    raise IdentificationError(f'{source}: no {what} column "{spec}"{have}')


def read_identification_csv(path, sample_period_s: float,
                            columns: Optional[Sequence[str]] = None) -> MotionRecording:
    """A drive's trace: one row per control period with time [s], commanded current [A]
    (held until the next row) and encoder position [m]. ``columns``: the (time, current,
    position) column names or 0-based indices; default: from the header row
    (:data:`CSV_COLUMN_NAMES`), else the first three columns in that order. Lines starting
    with ``#`` and blank lines are skipped."""
    path = Path(path)
    source = str(path)
    text = read_text(path, 'trace', IdentificationError)
    lines = [(n, line) for n, line in enumerate(text.splitlines(), start=1)
             if line.strip() and not line.lstrip().startswith('#')]
    if not lines:
        raise IdentificationError(f'{path}: the trace is empty')
    dialect = csv.excel
    try:
        dialect = csv.Sniffer().sniff(lines[0][1], delimiters=',;\t ')
    except csv.Error:
        pass
    rows = list(csv.reader([line for _, line in lines], dialect))
    header: Optional[List[str]] = None
    if rows and not all(_is_number(c) for c in rows[0] if c.strip()):
        header = [c.strip() for c in rows[0]]
        rows = rows[1:]
        numbers = lines[1:]
    else:
        numbers = lines
    if columns is not None:
        if len(columns) != 3:
            raise IdentificationError('--csv-columns needs three columns: TIME,CURRENT,POSITION')
        index = [_column_index(spec, header, what, source)
                 for spec, what in zip(columns, ('time', 'current', 'position'))]
    elif header is not None:
        lowered = [h.lower() for h in header]
        index = []
        for what, names in CSV_COLUMN_NAMES.items():
            found = [lowered.index(name) for name in names if name in lowered]
            if not found:
                raise IdentificationError(
                    f'{path}: no {what} column in the header ({", ".join(header)}); name it '
                    f'{" or ".join(names[:3])}, or give --csv-columns TIME,CURRENT,POSITION')
            index.append(found[0])
    else:
        index = [0, 1, 2]
    values = np.empty((len(rows), 3))
    for r, (row, (number, _)) in enumerate(zip(rows, numbers)):
        try:
            values[r] = [float(row[c]) for c in index]
        except IndexError:
            raise IdentificationError(f'{path}: line {number}: {len(row)} columns, need column '
                                      f'{max(index)}') from None
        except ValueError:
            raise IdentificationError(f'{path}: line {number}: not a number') from None
    if values.shape[0] < 2:
        raise IdentificationError(f'{path}: too short: {values.shape[0]} sample(s)')
    t, current, position = values.T
    for name, column in (('time', t), ('current', current), ('position', position)):
        bad = ~np.isfinite(column)
        if bad.any():
            raise IdentificationError(f'{path}: {int(bad.sum())} {name} value(s) are NaN or '
                                      f'infinite (first on line {numbers[int(np.argmax(bad))][0]})')
    steps_f = (t - t[0]) / sample_period_s
    steps = np.round(steps_f).astype(np.int64)
    if np.any(np.diff(t) <= 0.0):
        raise IdentificationError(f'{path}: the time column does not increase')
    _check_period(steps, t, sample_period_s, source)
    if np.max(np.abs(steps_f - steps)) > 0.25:
        raise IdentificationError(f'{path}: the rows are not on a grid of the sample period '
                                  f'{sample_period_s:g} s (irregular sampling)')
    return recording_from_samples(steps, position, steps, current, sample_period_s,
                                  t0_s=float(t[0]), source=source)


# -- identification and outputs --------------------------------------------------------------
def identify_recording(recording: MotionRecording, scenario: Scenario,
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


def _write_outputs(result: IdentificationResult, scenario: Scenario, out: Path,
                   figure: Optional[Path], json_path: Optional[Path]) -> None:
    """Every output to a temporary file beside it first, then all renamed: either all are
    written or none."""
    provenance = result.provenance() + [
        f'scenario: {scenario.source_path or scenario.name}; nominal model K_T = '
        f'{scenario.nominal_model.torque_constant_nm_per_a!r} N m/A, J_n = '
        f'{scenario.nominal_model.inertia_kgm2!r} kg m2, D_n = '
        f'{scenario.nominal_model.viscosity_nms_per_rad!r} N m s/rad, R = '
        f'{scenario.nominal_model.lead_m_per_rad!r} m/rad, Ts = {scenario.sample_period_s!r} s']
    pending: List[Tuple[str, Path]] = []

    def temporary(final: Path) -> str:
        handle, name = tempfile.mkstemp(prefix=f'.{final.name}.', suffix=final.suffix or '.tmp',
                                        dir=str(final.parent if str(final.parent) else '.'))
        os.close(handle)
        pending.append((name, final))
        return name

    try:
        write_table_csv(temporary(out), result.displacement_m, result.torque_nm, provenance)
        if json_path is not None:
            summary = result.summary()
            summary['table_file'] = str(out)
            summary['table'] = {'displacement_m': result.displacement_m.tolist(),
                                'torque_nm': result.torque_nm.tolist()}
            Path(temporary(json_path)).write_text(json.dumps(summary, indent=2) + '\n')
        if figure is not None:
            identification_figure(result, temporary(figure))
        for name, final in pending:
            os.replace(name, final)
        pending.clear()
    finally:
        for name, _ in pending:
            try:
                os.unlink(name)
            except OSError:
                pass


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


def _fail(message: str) -> None:
    print(f'error: {message}', file=sys.stderr)
    sys.exit(EXIT_USER_ERROR)


def main(argv: Optional[Sequence[str]] = None) -> None:
    args = _parser().parse_args(argv)
    try:
        scenario = load_scenario(args.scenario or None, require_friction_table=False)
        if args.print_motion:
            motion = identification_motion(scenario)
            print(f'identification motion for scenario "{scenario.name}": {motion.describe()}')
            print('reference:   # run it with the controller in mode none, record '
                  f'{ENCODER_TOPIC} and {CURRENT_COMMAND_TOPIC}')
            print(f'  amplitude_m: {motion.amplitude_m!r}')
            print(f'  frequency_hz: {motion.frequency_hz!r}')
            print(f'  cycles: {motion.cycles}')
            sys.exit(0)
        if args.recording is None:
            raise IdentificationError('give the recording (a bag, or a CSV trace with --csv)')
        if args.out is None:
            raise IdentificationError('give the table file to write: --out table.csv')
        if args.min_repeats < 1:
            raise IdentificationError('--min-repeats must be >= 1')
        options = IdentificationOptions(min_repeats=args.min_repeats,
                                        smoother_window=args.smoother_window)
        period = scenario.sample_period_s
        as_csv = args.csv or args.csv_columns is not None or (
            args.recording.suffix.lower() in ('.csv', '.txt') and args.recording.is_file())
        if as_csv:
            if not args.recording.is_file():
                raise IdentificationError(f'{args.recording}: no such trace file')
            columns = args.csv_columns.split(',') if args.csv_columns else None
            recording = read_identification_csv(args.recording, period, columns)
        else:
            recording = read_identification_bag(args.recording, period,
                                                encoder_topic=args.encoder_topic,
                                                current_topic=args.current_topic)
        result = identify_recording(recording, scenario, options)
        for path in (args.out, args.figure, args.json):
            if path is not None and not path.parent.resolve().is_dir():
                raise IdentificationError(f'cannot write {path}: no folder {path.parent}')
    except QgError as exc:
        _fail(one_line(exc))
    except (ValueError, OSError) as exc:     # e.g. an option out of range deep in numpy/scipy
        _fail(one_line(exc))
    try:
        _write_outputs(result, scenario, args.out, args.figure, args.json)
    except OSError as exc:
        _fail(f'cannot write the result: {exc.strerror or one_line(exc)}')
    for line in report_lines(result, scenario):
        print(line)
    print(f'table file: {args.out}' + (f'; figure: {args.figure}' if args.figure else '')
          + (f'; JSON: {args.json}' if args.json else ''))
    nominal_tc = scenario.friction_model.coulomb_torque_nm
    if not math.isclose(result.coulomb_torque_nm, nominal_tc, rel_tol=0.05):
        print(f'the identified Tc differs by {result.coulomb_torque_nm / nominal_tc - 1:+.1%} from '
              f'the scenario\'s friction_model ({nominal_tc:g} N m)')
    sys.exit(0)


if __name__ == '__main__':
    main()
