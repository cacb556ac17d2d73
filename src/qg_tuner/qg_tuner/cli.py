"""qg tune: tune the injected step (tau_s, g_s) from a recording of the conventional compensation.

    python -m qg_tuner.cli RECORDING [options]           (see --help)
    ros2 run qg_tuner tune RECORDING ...                 (where ros2 exists)

RECORDING is a rosbag2 bag (a folder with metadata.yaml, or a bare .mcap / .db3 file; MCAP or
sqlite3; from qg's recorder, ``ros2 bag record`` or rosbags' Writer) or a drive's CSV trace.
From a bag it reads /tracking_error (qg_msgs/TrackingError), or any topic and type with the
fields named by --topic, --reference-field, --error-field / --position-field, --time-field.
Reversals, the start of motion and the sample period come from the data themselves (the
reference and the stamps); the controller's bookkeeping fields, when the recording has them,
are only cross-checked. Each reversal direction is tuned by the procedure of Fig. 8 with eq.
(10) over the inverse lobe (qg_tuner.tuning, qg_tuner.tune_recording); the tool prints a table
and what averaging, encoder rounding and the other form of (10) do to g_s, writes a ROS
parameter file the controller loads (``--ros-args --params-file FILE``, key ``/**``), and
publishes the result on /step_injection (transient local) so that a running controller
applies it at once. ``--dry-run`` publishes nothing and writes only the files named;
``--report FILE.html`` writes one self-contained HTML report (qg_tuner.html_report). Where
rclpy (or qg_msgs) is not installed (a pip install without ROS) the parameter file is written
and one line says the step was not published, exit 0.

Exit codes: 0 done; 2 a bad recording, scenario or option (one line ``error: ...`` on stderr,
nothing written or published); 4 ``--require-subscriber`` and fewer than ``--min-subscribers``
subscribed in time.
This module is the command line only: its options become the typed options of
``qg_tuner.tuner.tune`` (the tuner as a function, which run_stack calls too); the rows and the
table are ``qg_tuner.tuner_rows``, the publishing ``qg_tuner.publish``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Callable, List, Optional, Sequence, Tuple

from qg_common.errors import QgError, one_line
from qg_common.scenario import load_scenario
from qg_common.topics import TRACKING_ERROR_TOPIC as TRACKING_ERROR
from qg_common.topics import absolute_topic
from qg_recording.axis_recording import AxisRecording
from qg_recording.bag import RECEIVE_TIME, TopicFields
from qg_recording.csv_reader import CsvColumns, parse_scale

from . import tuner
from .checks import check_numbers
from .loop_model import loop_from_scenario
from .parameter_file import DIRECTION_NAMES, parameter_file_text
from .publish import EXIT_NO_SUBSCRIBER, publish_results, ros_missing
from .step_response import STEP_MODELS
from .tune_options import POOLING, TuneOptions
from .tuner import ReadOptions, TunerFiles, TunerOptions, tune_bag
from .tuner_rows import result_table, results_as_dicts
from .tuning import EQ10_FORMS, RELAXATIONS

__all__ = ['tune_bag', 'read_recording', 'parameter_file_text', 'result_table',
           'results_as_dicts', 'ros_missing', 'main', 'DIRECTION_NAMES', 'EXIT_NO_SUBSCRIBER',
           'options_from_args']

EXIT_BAD_INPUT = 2
DEFAULT_OUTPUT = Path('step_injection.yaml')


class _Refused(Exception):
    """A bad option: one line, exit 2."""


# -- the command -----------------------------------------------------------------------------

class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:          # one line, exit 2 (not usage + error)
        print(f'error: {one_line(message)} (see --help)', file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)


EPILOG = """\
the closed loop of eq. (9): e_us comes from the nominal model P_n = R K_T / (J_n s^2 + D_n s)
and the pole-placement PID with a quadruple pole at -2 pi * bandwidth, as the controller
designs it. Each value is the scenario's unless given. A recording sampled at another period
than the scenario's is tuned with the PID and e_us at the data's period; --loop-period-s
states the loop's period and refuses data at another one.

eq. (10): --eq10 lobe (default) takes the max of e_c / -e_us over the inverse lobe, from tau_i
to where the lobe returns below the noise floor; --eq10 window over every tau >= tau_i of the
window, as the paper writes it. Samples below the noise floor are ignored, never shifted; on a
trace whose positions lie on the encoder grid each sample is taken at the lower edge of its
rounding interval (--rounding off: as recorded). Both directions are averaged into one e_c
when their windows agree within the noise (--pool).

examples:
  python -m qg_tuner.cli runs/x/bags/conventional
  python -m qg_tuner.cli my.mcap --topic /axis/state --reference-field setpoint \\
      --position-field actual --length-scale mm --inertia 0.02 --bandwidth-hz 30
  python -m qg_tuner.cli trace.csv --csv-time-column "Time [ms]" --dry-run --figure tune.png
"""


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog='qg-tune', formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EPILOG,
        description='Tune the injected step (tau_s, g_s) of Section IV from a recording of the '
        'conventional compensation (eqs. 9-12, Fig. 8), and hand it to the controller.')
    p.add_argument('bag', type=Path, metavar='RECORDING',
                   help='rosbag2 folder, .mcap or .db3 file, or a CSV trace (.csv .tsv .txt)')

    g = p.add_argument_group('what to read from a bag')
    g.add_argument('--topic', default=None,
                   help='topic of the samples (default /tracking_error, qg_msgs/TrackingError; '
                   'with --namespace NAME: /NAME/tracking_error)')
    g.add_argument('--namespace', default=None, metavar='NAME',
                   help='the graph\'s namespace (run_stack --namespace): the default --topic '
                   'and the /step_injection published are under it')
    g.add_argument('--reference-field', metavar='PATH',
                   help='field of the position reference r, e.g. reference_m, setpoint.data, '
                   'position[0]; /other_topic:PATH for a field of another topic (matched by time)')
    g.add_argument('--error-field', metavar='PATH', help='field of the tracking error e = r - x')
    g.add_argument('--position-field', metavar='PATH',
                   help='field of the measured position x (e = r - x is formed when no error field)')
    g.add_argument('--time-field', metavar='PATH',
                   help=f'field of the sample time (a builtin_interfaces/Time or seconds); '
                   f'"{RECEIVE_TIME}" for the bag\'s receive time (default: header.stamp, else '
                   'the receive time)')
    g.add_argument('--any-mode', action='store_true',
                   help='tune even where the controller says it was not in mode conventional')

    g = p.add_argument_group('units and time (bag and CSV)')
    g.add_argument('--length-scale', metavar='S',
                   help='metres per unit of every length field, or a unit: m, mm, um, nm (default '
                   'm; a CSV header unit such as "[mm]" is used when given)')
    for name in ('reference', 'position', 'error'):
        g.add_argument(f'--{name}-scale', metavar='S', help=f'the same for the {name} only')
    g.add_argument('--time-scale', metavar='S',
                   help='seconds per unit of the time field, or a unit: s, ms, us, ns')
    g.add_argument('--error-sign', type=float, choices=(1.0, -1.0), default=1.0,
                   help='-1 when the recording\'s error is x - r (default +1: e = r - x)')
    g.add_argument('--sample-period-s', type=float, metavar='TS',
                   help='take the samples as consecutive at this period (times only order them)')
    g.add_argument('--max-gap-samples', type=int, default=3,
                   help='fill gaps of up to this many missing samples by interpolation (default 3)')

    g = p.add_argument_group('CSV trace (columns by header name or 0-based index)')
    g.add_argument('--csv', action='store_true', help='read RECORDING as CSV whatever its suffix')
    g.add_argument('--csv-time-column', metavar='COL',
                   help='time column (default: a header named time, t, timestamp; "none" with '
                   '--sample-period-s)')
    g.add_argument('--csv-reference-column', metavar='COL',
                   help='reference column (default: reference, r, setpoint, command, target, ...)')
    g.add_argument('--csv-position-column', metavar='COL',
                   help='position column (default: position, x, actual, feedback, ...)')
    g.add_argument('--csv-error-column', metavar='COL',
                   help='error column (default: error, e, following error, tracking error, ...)')
    g.add_argument('--csv-delimiter', metavar='D', help="separator: , ; tab space (default: sniffed)")
    g.add_argument('--csv-decimal', choices=('.', ','),
                   help='decimal mark (default: "," for ;-separated files with decimal commas)')
    g.add_argument('--csv-skip-rows', type=int, default=0, metavar='N',
                   help='lines to skip before anything else')

    g = p.add_argument_group('the closed loop of eq. (9) (default: the scenario\'s)')
    g.add_argument('--scenario', default='', help='scenario file (default: the default scenario)')
    g.add_argument('--bandwidth-hz', type=float, metavar='F',
                   help='closed-loop bandwidth: the quadruple pole at -2 pi F')
    g.add_argument('--inertia', '--inertia-kgm2', dest='inertia', type=float, metavar='J',
                   help='nominal total inertia J_n [kg m^2]')
    g.add_argument('--torque-constant', '--torque-constant-nm-per-a', dest='torque_constant',
                   type=float, metavar='KT', help='torque constant K_T [N m/A]')
    g.add_argument('--lead', '--lead-m-per-rad', dest='lead', type=float, metavar='R',
                   help='rotation-to-translation ratio R [m/rad] (ball-screw lead / 2 pi)')
    g.add_argument('--viscosity', '--viscosity-nms-per-rad', dest='viscosity', type=float,
                   metavar='D', help='nominal viscosity D_n [N m s/rad]')
    g.add_argument('--loop-period-s', type=float, metavar='TS',
                   help='the period the loop ran at (default: the data\'s, with a note when it '
                   'differs from the scenario\'s); data at another period are refused')
    g.add_argument('--resolution-m', type=float, metavar='Q',
                   help='encoder resolution (default: the scenario\'s, 1 nm)')

    g = p.add_argument_group('tuning (Fig. 8, eqs. 10-12)')
    g.add_argument('--eq10', choices=EQ10_FORMS, default='lobe',
                   help='range of eq. (10): the inverse lobe (default) or the whole window')
    g.add_argument('--step-model', choices=STEP_MODELS, default='continuous',
                   help='e_us by eq. (9) (continuous, default) or by the sampled closed loop')
    g.add_argument('--relaxation', choices=RELAXATIONS, default='cutoff',
                   help='what to relax when (10)-(12) has no solution (Section V-B)')
    g.add_argument('--glitch-tolerance', type=float, default=0.05,
                   help='relative glitch growth allowed by --relaxation glitch')
    g.add_argument('--noise-floor-m', type=float, default=None,
                   help='samples below it are ignored by (10) and end the lobe (default: one '
                   'encoder count on a quantized trace, or 3 x the noise estimated from it)')
    g.add_argument('--rounding', choices=('auto', 'off'), default='auto',
                   help='auto: each sample at the lower edge of its +-half-count rounding '
                   'interval when the positions are on the encoder grid; off: as recorded')
    g.add_argument('--pool', choices=POOLING, default='auto',
                   help='auto: both directions averaged when their windows agree within the noise')
    g.add_argument('--window-s', type=float, default=None,
                   help='cut every window after the reversal to this length [s]')
    g.add_argument('--hysteresis-m', type=float, default=None,
                   help='motion back from an extreme that confirms a reversal (default: 2 counts '
                   'or 1e-6 of the stroke)')

    g = p.add_argument_group('output')
    g.add_argument('--output', type=Path, default=None,
                   help=f'ROS parameter file to write for the controller (default '
                   f'{DEFAULT_OUTPUT}; with --dry-run: none unless named)')
    g.add_argument('--node', default=None,
                   help='node key of the parameter file (default: /** for any controller name, '
                   'repeated under controller: for readers of the older layout)')
    g.add_argument('--json', type=Path, help='also write the result as JSON')
    g.add_argument('--figure', type=Path, help='also save a figure like Fig. 7/9 (PNG)')
    g.add_argument('--report', type=Path, metavar='FILE.html',
                   help='also write one self-contained HTML report (figures embedded): what was '
                   'read, the reversals, Fig. 7 / 9(c), the table, the parameter file\'s text')
    g.add_argument('--dry-run', action='store_true',
                   help='publish nothing and write only the files named (--output, --json, '
                   '--figure, --report)')
    g.add_argument('--wait-s', type=float, default=5.0,
                   help='how long to wait for a controller to subscribe')
    g.add_argument('--require-subscriber', action='store_true',
                   help='exit 4 when fewer than --min-subscribers subscribed in time')
    g.add_argument('--min-subscribers', type=int, default=1,
                   help='subscribers to wait for (a controller, and a recorder if one runs)')
    return p


def _check_args(args: argparse.Namespace) -> None:
    check_numbers({name: getattr(args, name) for name in (
        'glitch_tolerance', 'noise_floor_m', 'window_s', 'wait_s', 'bandwidth_hz', 'inertia',
        'torque_constant', 'lead', 'viscosity', 'loop_period_s', 'resolution_m', 'sample_period_s',
        'hysteresis_m')}, positive=('bandwidth_hz', 'inertia', 'torque_constant', 'lead',
                                    'loop_period_s', 'sample_period_s', 'window_s'),
        refuse=lambda name, what, value: _Refused(f'--{name.replace("_", "-")} {what}'))
    for name in ('max_gap_samples', 'csv_skip_rows', 'min_subscribers'):
        if getattr(args, name) < 0:
            raise _Refused(f'--{name.replace("_", "-")} must be >= 0')
    if (args.error_field or args.position_field) and not args.reference_field:
        raise _Refused('--error-field / --position-field need --reference-field')
    for path in (args.output, args.json, args.figure, args.report):
        if path is not None:
            parent = path.resolve().parent
            if not parent.is_dir():
                raise _Refused(f'{path}: the folder {parent} does not exist')
            if not os.access(parent, os.W_OK):
                raise _Refused(f'{path}: cannot write in {parent} (permission denied)')
            if path.is_dir():
                raise _Refused(f'{path} is a folder, not a file')


def _read_options(args: argparse.Namespace) -> List[str]:
    """The reading options given (fields, columns, scales, sign), one line each."""
    lines = []
    for name in ('topic', 'namespace', 'reference_field', 'error_field', 'position_field',
                 'time_field', 'length_scale', 'reference_scale', 'position_scale', 'error_scale',
                 'time_scale', 'sample_period_s', 'csv_time_column', 'csv_reference_column',
                 'csv_position_column', 'csv_error_column', 'csv_delimiter', 'csv_decimal'):
        if getattr(args, name) is not None:
            lines.append(f'--{name.replace("_", "-")} {getattr(args, name)}')
    if args.error_sign != 1.0:
        lines.append(f'--error-sign {args.error_sign:g} (the recording\'s error is x - r)')
    return lines


def _reading(args: argparse.Namespace) -> ReadOptions:
    """How to read RECORDING; a bad scale: QgError (one line)."""
    length = parse_scale(args.length_scale, '--length-scale')
    scales = {name: parse_scale(getattr(args, f'{name}_scale'), f'--{name}-scale') or length
              for name in ('reference', 'position', 'error')}
    time_scale = parse_scale(args.time_scale, '--time-scale')
    columns = CsvColumns(
        time=args.csv_time_column, reference=args.csv_reference_column,
        position=args.csv_position_column, error=args.csv_error_column,
        delimiter=args.csv_delimiter, decimal=args.csv_decimal,
        skip_rows=args.csv_skip_rows, time_scale=time_scale,
        reference_scale=scales['reference'], position_scale=scales['position'],
        error_scale=scales['error'], error_sign=args.error_sign)
    fields = TopicFields(
        topic=args.topic or absolute_topic(TRACKING_ERROR, getattr(args, 'namespace', None)),
        reference=args.reference_field, error=args.error_field,
        position=args.position_field, time=args.time_field,
        reference_scale=scales['reference'] or 1.0, position_scale=scales['position'] or 1.0,
        error_scale=scales['error'] or 1.0, time_scale=time_scale or 1.0,
        error_sign=args.error_sign)
    return ReadOptions(bag=fields, columns=columns, csv=args.csv, given=tuple(_read_options(args)))


def options_from_args(args: argparse.Namespace) -> Tuple[TunerOptions, TunerFiles]:
    """The tuner's typed options and files from the command's parsed options: the scenario
    read and the loop of eq. (9) with the values given (in this order: a bad scenario is said
    before a bad loop, a bad loop before a bad scale; QgError, one line)."""
    scenario = load_scenario(args.scenario or None)
    loop = loop_from_scenario(
        scenario, lead_m_per_rad=args.lead, torque_constant_nm_per_a=args.torque_constant,
        inertia_kgm2=args.inertia, viscosity_nms_per_rad=args.viscosity,
        bandwidth_hz=args.bandwidth_hz, sample_period_s=args.loop_period_s,
        encoder_resolution_m=args.resolution_m)
    tuning = TuneOptions(
        step_model=args.step_model, relaxation=args.relaxation,
        glitch_tolerance=args.glitch_tolerance, eq10=args.eq10, noise_floor_m=args.noise_floor_m,
        rounding=args.rounding, window_s=args.window_s, max_gap_samples=args.max_gap_samples,
        sample_period_s=args.sample_period_s, loop_period_s=args.loop_period_s,
        hysteresis_m=args.hysteresis_m, pooling=args.pool,
        require_conventional=not args.any_mode)
    output = args.output if args.output is not None else (None if args.dry_run else DEFAULT_OUTPUT)
    return (TunerOptions(scenario=scenario, loop=loop, reading=_reading(args), tuning=tuning),
            TunerFiles(parameters=output, node=args.node, json=args.json, figure=args.figure,
                       report=args.report))


def read_recording(path: Path, args: Optional[argparse.Namespace] = None) -> AxisRecording:
    """The AxisRecording of a bag or a CSV trace, as the command-line options say."""
    args = args or _parser().parse_args([str(path)])
    return tuner.read_recording(path, _reading(args))


def run(args: argparse.Namespace, *, say: Callable[[str], None] = print,
        warn: Optional[Callable[[str], None]] = None,
        publish: Optional[Callable[[List[dict], str], int]] = None) -> Tuple[int, List[dict]]:
    """The tuner as the command runs it, from its parsed options: ``qg_tuner.tuner.tune``
    (read, tune, print, write the files) and, without --dry-run, publish. Returns (exit code,
    the JSON rows per direction).

    ``say`` / ``warn`` get the output and the warnings, one line each (default: stdout,
    stderr); ``publish(rows, source) -> exit code`` hands the result to a graph (default: a
    node of this process on /step_injection, waiting for --min-subscribers). A user's mistake
    is one ``error:`` line to ``warn`` and exit 2.
    """
    warn = warn or (lambda line: print(line, file=sys.stderr))
    try:
        _check_args(args)
        options, files = options_from_args(args)
        result = tuner.tune(args.bag, options, files=files, say=say, warn=warn)
    except (QgError, _Refused) as exc:   # a bad recording, scenario, design, option; unwritable
        warn(f'error: {one_line(exc)}')
        return EXIT_BAD_INPUT, []
    except (OSError, MemoryError) as exc:
        warn(f'error: {args.bag}: {one_line(exc)}')
        return EXIT_BAD_INPUT, []
    rows = result.rows
    if args.dry_run:
        say('dry run: nothing published')
        return 0, rows
    if publish is not None:
        return publish(rows, result.source), rows
    missing = ros_missing()
    if missing:
        say(f'the step was not published: {missing}')
        return 0, rows
    return publish_results(result.results, result.source, args.wait_s, args.require_subscriber,
                           max(1, args.min_subscribers), args.namespace), rows


def parse_args(argv: Optional[Sequence[str]] = None) -> argparse.Namespace:
    """The command's options (a mistake: one error line, exit 2)."""
    return _parser().parse_args(argv)


def main(argv: Optional[Sequence[str]] = None) -> None:
    sys.exit(run(parse_args(argv))[0])


if __name__ == '__main__':
    main()
