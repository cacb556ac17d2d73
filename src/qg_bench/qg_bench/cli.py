"""Benchmark of the qg node graph: lockstep and real-time loops, the cores, the tuner, the recorder.

    python scripts/bench.py [--seconds S] [--rt-seconds S] [--recorder-seconds S]
                            [--skip-realtime] [--skip-main-job] [--skip-sweep] [--json PATH]
                            [--out DIR] [--keep-bags] [--what-if] [--profile] [--quick]

Prints, with the machine's core count and load at start and end:
  1. the lockstep node graph (plant + controller [+ recorder] as separate processes over DDS,
     default scenario, --seconds simulated, default 10): simulated s per wall s, the median /
     p99 wall time of one control step (interval between consecutive /clock publications),
     each process's CPU per step, and as the ceiling the bare two-process round trip of the
     same two messages with the same QoS and executor (qg_bench.pingpong);
  2. the same closed loop in one process through the cores (closed_loop.simulate, no ROS),
     and what one step's messages cost to build, serialize and publish in this process;
  3. real-time mode (plant mode:=realtime, --rt-seconds at 1 kHz, default 60, with the
     controller): achieved rate, period jitter, missed deadlines, drift; then 3b, the same for
     --rt-tricks-seconds (default 20) with each real-time trick (qg_bench.whatif: SCHED_FIFO,
     CPU affinity, the garbage collector off, mlockall; each refused one is said);
  4. the tuner on bags of 1 s, 10 s and 60 s (closed_loop.simulate written with rosbags'
     Writer): the CLI as a subprocess, and in-process the bag reading vs the tuning;
  5. the recorder at 1 kHz for --recorder-seconds (default 60; real time, lockstep with
     --skip-realtime): published vs recorded per topic, its peak memory, memory over time;
  6. every process's peak resident memory (VmHWM of /proc/PID/status, sampled until it exits);
  the main job, ``scripts/run_stack.py`` and ``--composed``, each as a whole process from a
     warm set-up, with the simulated seconds it ran and its phases (qg_bench.main_job);
  6b. the circular test on the XY node graph, ``scripts/circle_test.py --graph --quick`` (its
     nodes in one process) and with ``--processes`` (five), each as a whole process;
  7. the quick sweep serially and on a Dask LocalCluster of 1 and 2 workers (qg_bench.sweep_section);
  and the headline figures, from this run (qg_bench.headline; the JSON's top level).
--quick runs every section at a small size (a test of the bench, about a minute; the same JSON
keys, its figures not comparable with a full run's): qg_bench.sizes says each size; a duration
given on the command line wins over its. Which sections run is ``plan`` (the --skip-* and
--only-* switches).
Each figure is printed next to its target (goals, not assertions). Nothing is asserted.
The lockstep section runs the graph as separate processes and composed in one process
(qg_stack.composed), each beside its ceiling: the bare round trip between two processes, and
within one process on one executor.
--what-if adds lockstep runs with proposed changes applied at run time (qg_bench.whatif);
--profile adds a lockstep run with py-spy on the plant, the controller and the recorder (py-spy
must be installed in the venv: .venv/bin/pip install py-spy).

Per-step times come from a probe in this process: a raw, reliable subscriber to /clock that
reads the DDS source time stamp of each message (the wall time at which the plant wrote it),
taking messages in batches without an executor. It is one more subscriber the plant publishes
to, so the graph is also run without it, its rate then read from the plant's log time stamps.
Published counts come from the publication sequence number of each topic's last message
(a depth-1 reader per topic). Every process gets a ROS_DOMAIN_ID of its own, on which no other
node was seen, and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; every process started is ended
(on Ctrl-C and SIGTERM too). Logs (and with --keep-bags the bags) stay in --out.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shutil
import signal
import sys
import time
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

from qg_stack.graph import GraphError

from . import graph_sections, inprocess
from .headline import headline, print_headline
from .main_job import circle_graph, main_job
from .report_lockstep import print_core, print_costs, print_lockstep
from .report_main import print_circle_graph, print_main_job, print_sweep
from .report_realtime import print_realtime, print_realtime_tricks, print_recorder
from .report_tuner import print_memory, print_tuner
from .runner import BenchError, BenchRunner
from .sizes import FULL, QUICK
from .sweep_section import sweep
from .text import describe_load, load_line, progress, say
from .tuner_section import tuner

__all__ = ['SECTIONS', 'parse_args', 'plan', 'run_sections', 'main']

EXIT_FAILED = 1
EXIT_INTERRUPTED = 130


def _defaults(name: str) -> str:
    return f' (default {FULL.durations[name]:g}; --quick: {QUICK.durations[name]:g})'


def parse_args(argv: Optional[Sequence[str]] = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--seconds', type=float, default=None,
                   help='simulated seconds of the lockstep runs and the core loop' + _defaults('seconds'))
    p.add_argument('--rt-seconds', type=float, default=None,
                   help='wall seconds of the real-time run' + _defaults('rt_seconds'))
    p.add_argument('--rt-tricks-seconds', type=float, default=None,
                   help='wall seconds of each real-time run with a trick (SCHED_FIFO, CPU '
                        'affinity, gc off, mlockall)' + _defaults('rt_tricks_seconds'))
    p.add_argument('--recorder-seconds', type=float, default=None,
                   help='seconds at 1 kHz of the recorder run' + _defaults('recorder_seconds'))
    p.add_argument('--skip-realtime', action='store_true',
                   help='no real-time run; the recorder run in lockstep')
    p.add_argument('--skip-main-job', action='store_true',
                   help='no run of scripts/run_stack.py (section 6)')
    p.add_argument('--skip-sweep', action='store_true', help='no sweep runs (section 7)')
    p.add_argument('--only-main-job', action='store_true',
                   help='only the main job, as separate processes and composed (section 6)')
    p.add_argument('--skip-circle', action='store_true',
                   help='no run of scripts/circle_test.py --graph --quick (section 6b)')
    p.add_argument('--only-circle', action='store_true',
                   help='only the circular test on the XY graph, in one process and in five '
                        '(section 6b)')
    p.add_argument('--profile', action='store_true',
                   help='also a lockstep run with py-spy record on the plant, controller and recorder '
                        '(py-spy must be installed in the venv)')
    p.add_argument('--what-if', action='store_true',
                   help='also lockstep runs with proposed changes applied at run time '
                        '(qg_bench.whatif: spin_until_future_complete loop; no diagnostics) and '
                        'the bare round trip with those variants')
    p.add_argument('--quick', action='store_true',
                   help='every section at a small size, about a minute (the same JSON keys; '
                        'the defaults of --seconds, --rt-seconds, --rt-tricks-seconds and '
                        '--recorder-seconds are qg_bench.sizes.QUICK\'s)')
    p.add_argument('--json', type=Path, default=None, help='write every figure as JSON here')
    p.add_argument('--out', type=Path, default=None,
                   help='folder for logs, bags and profiles (default: runs/bench-<timestamp>)')
    p.add_argument('--keep-bags', action='store_true', help='keep the bags (deleted by default)')
    args = p.parse_args(argv)
    sizes = QUICK if args.quick else FULL
    for name, value in sizes.durations.items():
        if getattr(args, name) is None:         # what the user gave wins over --quick's
            setattr(args, name, value)
    if not all(getattr(args, name) > 0 for name in FULL.durations):
        p.error('--seconds, --rt-seconds, --rt-tricks-seconds and --recorder-seconds must be > 0')
    return args


# The sections of a whole run, in order (SECTION_RUNS: what runs each; its keys in the JSON:
# core and message_costs, lockstep, realtime and realtime_tricks, tuner, recorder, main_job and
# main_job_composed, circle_graph and circle_graph_processes, sweep).
SECTIONS = ('core', 'lockstep', 'realtime', 'tuner', 'recorder', 'main_job', 'circle_graph',
            'sweep')


def plan(args: argparse.Namespace) -> Tuple[str, ...]:
    """The sections the options run, in order (``run_sections`` runs exactly these):
    --only-main-job or --only-circle that one alone, else every one but the skipped."""
    if args.only_main_job:
        return ('main_job',)
    if args.only_circle:
        return ('circle_graph',)
    skipped = {'realtime': args.skip_realtime, 'main_job': args.skip_main_job,
               'circle_graph': args.skip_circle, 'sweep': args.skip_sweep}
    return tuple(s for s in SECTIONS if not skipped.get(s, False))


def run_sections(runner: BenchRunner, args: argparse.Namespace,
                 results: Dict[str, object]) -> List[str]:
    """The sections of ``plan(args)``, each printed once measured, into ``results``; then the
    headline figures; the verdicts."""
    verdicts: List[str] = []
    for section in plan(args):
        verdicts += SECTION_RUNS[section](runner, args, results)
    figures = headline(results, runner.ts)
    results.update(figures)
    return verdicts + print_headline(figures, results['load_start'])


def _core(runner: BenchRunner, args: argparse.Namespace, results: Dict[str, object]) -> List[str]:
    progress('core loop')
    results['core'] = inprocess.core(runner.scenario(args.seconds), args.seconds)
    progress('per-message costs')
    results['message_costs'] = inprocess.message_costs(runner.new_group('message_costs').domain_id)
    return []


def _lockstep(runner: BenchRunner, args: argparse.Namespace,
              results: Dict[str, object]) -> List[str]:
    results['lockstep'] = graph_sections.lockstep(runner, args)
    verdicts = print_lockstep(results['lockstep'])
    if 'core' in results:         # measured first (section 2), said after section 1
        verdicts += print_core(results['core'])
        print_costs(results['message_costs'])
    if args.skip_realtime:
        say('\n3. Real time: skipped (--skip-realtime)')
    return verdicts


def _realtime(runner: BenchRunner, args: argparse.Namespace,
              results: Dict[str, object]) -> List[str]:
    results['realtime'] = graph_sections.realtime(runner, args)
    verdicts = print_realtime(results['realtime'], args.rt_seconds)
    results['realtime_tricks'] = graph_sections.realtime_tricks(runner, args)
    print_realtime_tricks(results['realtime_tricks'], args.rt_tricks_seconds)
    return verdicts


def _tuner(runner: BenchRunner, args: argparse.Namespace, results: Dict[str, object]) -> List[str]:
    results['tuner'] = tuner(runner)
    return print_tuner(results['tuner'])


def _recorder(runner: BenchRunner, args: argparse.Namespace,
              results: Dict[str, object]) -> List[str]:
    results['recorder'] = graph_sections.recorder(runner, args)
    verdicts = print_recorder(results['recorder'])
    print_memory(results)
    return verdicts


def _sweep(runner: BenchRunner, args: argparse.Namespace, results: Dict[str, object]) -> List[str]:
    results['sweep'] = sweep(cases=runner.sizes.sweep_cases)
    print_sweep(results['sweep'])
    return []


def _main_jobs(runner: BenchRunner, args: argparse.Namespace,
               results: Dict[str, object]) -> List[str]:
    for key, composed in (('main_job', False), ('main_job_composed', True)):
        results[key] = main_job(runner, args.repo, composed=composed)
        print_main_job(results[key])
    return []


def _circle_graphs(runner: BenchRunner, args: argparse.Namespace,
                   results: Dict[str, object]) -> List[str]:
    if args.repo is None:
        say('\n6b. The circular test on the XY graph: skipped (scripts/circle_test.py is a '
            'checkout\'s script)')
        return []
    for key, processes in (('circle_graph', False), ('circle_graph_processes', True)):
        results[key] = circle_graph(runner, args.repo, processes=processes)
        print_circle_graph(results[key])
    return []


SECTION_RUNS = {'core': _core, 'lockstep': _lockstep, 'realtime': _realtime, 'tuner': _tuner,
                'recorder': _recorder, 'main_job': _main_jobs, 'circle_graph': _circle_graphs,
                'sweep': _sweep}


def main(argv: Optional[Sequence[str]] = None, runs_dir: Optional[Path] = None,
         repo: Optional[Path] = None) -> int:
    """The bench; logs in --out, else ``runs_dir`` (default ./runs) / bench-<timestamp>.
    ``repo``: the checkout (its scripts/run_stack.py is the main job)."""
    args = parse_args(argv)
    args.repo = repo
    stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
    out_dir = (args.out or (runs_dir or Path.cwd() / 'runs') / f'bench-{stamp}').resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

    def terminate(signum, frame):
        raise KeyboardInterrupt   # SIGTERM ends the bench like Ctrl-C: every process is stopped

    signal.signal(signal.SIGTERM, terminate)
    # Ctrl-C raises KeyboardInterrupt even when started from a shell that ignores SIGINT in
    # background jobs, so that every process started is ended.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    load_start = load_line()
    wall0 = time.monotonic()
    say(f'qg bench, {datetime.datetime.now().isoformat(timespec="seconds")}: Python '
        f'{platform.python_version()}, {platform.machine()}, RMW '
        f'{os.environ.get("RMW_IMPLEMENTATION", "?")}, logs in {out_dir}')
    say(f'at start: {describe_load(load_start)}')
    runner = BenchRunner(out_dir, QUICK if args.quick else FULL)
    results: Dict[str, object] = {'load_start': load_start, 'args': {
        k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}}
    verdicts: List[str] = []
    code = 0
    try:
        verdicts = run_sections(runner, args, results)
    except KeyboardInterrupt:
        say('\ninterrupted: stopping every process')
        code = EXIT_INTERRUPTED
    except (BenchError, GraphError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        code = EXIT_FAILED
    finally:
        runner.close()
    finish(results, verdicts, wall0, out_dir, args)
    return code


def finish(results: Dict[str, object], verdicts: List[str], wall0: float, out_dir: Path,
           args: argparse.Namespace) -> None:
    """The verdicts, the load at the end, the bags removed (unless --keep-bags), the JSON."""
    load_end = load_line()
    results['load_end'] = load_end
    results['wall_time_s'] = time.monotonic() - wall0
    if verdicts:
        say('\nTargets (goals, not assertions):')
        for line in verdicts:
            say(f'  - {line}')
    say(f'\nat end: {describe_load(load_end)}; bench wall time {results["wall_time_s"]:.0f} s')
    if not args.keep_bags and (out_dir / 'bags').exists():
        shutil.rmtree(out_dir / 'bags', ignore_errors=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2, default=str) + '\n')
        say(f'JSON: {args.json}')
