"""The paper's evaluation of Section V, end to end, as a ROS 2 node graph.

    python scripts/run_stack.py [--cycles N] [--scenario FILE] [--out DIR] [--realtime]
                                [--keep-running] [--json PATH]
    ros2 run qg_stack run_stack ...                          (where ros2 exists)

Starts the plant, the controller and the recorder as separate processes (no launch) and runs,
on simulated time (lockstep; --realtime: the plant paced by the wall clock at 1 kHz):
  (a) without compensation, (b) the conventional compensation, recorded to a bag; then the
  tuner on that bag; (c) the proposed compensation: the tuned step published to the running
  controller (transient local) and applied live, recorded to a bag.
Every case is recorded (rosbag2, MCAP). At the end: a table per case and reversal, the tuned
(tau_s, g_s), figures like Fig. 6 and Fig. 9, and with --json a machine-readable summary.
The nodes use the caller's ROS_DOMAIN_ID; discovery stays on this host unless the caller's
environment sets ROS_AUTOMATIC_DISCOVERY_RANGE. Every process it started is ended, on
Ctrl-C too.
"""

from __future__ import annotations

import argparse
import datetime
import json
import signal
import sys
import time
from pathlib import Path
from typing import List, Optional, Sequence

from qg_common.errors import ScenarioError

from .cases import Stack, StackError, say
from .graph import GraphError
from .run_scenario import write_run_scenario
from .stack_figures import draw_figures
from .stack_report import metrics_text, read_cases, summary, tuned_step_text

__all__ = ['parse_args', 'run_cases', 'report', 'main']

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def parse_args(argv: Optional[Sequence[str]] = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--cycles', type=int, default=None,
                   help='cycles of the reference (default: the scenario\'s)')
    p.add_argument('--scenario', type=Path, default=None, help='scenario file')
    p.add_argument('--out', type=Path, default=None,
                   help='output folder (default: runs/<timestamp>)')
    p.add_argument('--realtime', action='store_true',
                   help='plant paced by the wall clock at 1 kHz instead of lockstep')
    p.add_argument('--keep-running', action='store_true',
                   help='afterwards keep the graph running on the proposed parameters')
    p.add_argument('--json', type=Path, default=None, help='write a JSON summary here')
    args = p.parse_args(argv)
    if args.cycles is not None and args.cycles < 1:
        p.error('--cycles must be >= 1')
    return args


def run_cases(stack: Stack) -> List[dict]:
    """(a) none, (b) conventional, the tuner on (b), (c) proposed applied live; the tuning."""
    say('\n(a) without compensation')
    stack.run_case('none', 'none')
    say('\n(b) conventional compensation')
    stack.run_case('conventional', 'conventional')
    say('\ntuning (tau_s, g_s) from the bag of (b)')
    tuning = stack.tune(publish=False)
    say('\n(c) proposed: the tuned step applied live to the running controller')
    stack.run_case('proposed', 'proposed', before_plant=stack.apply_tuned_step_live)
    return tuning


def report(stack: Stack, tuning: List[dict], started: float, json_path: Optional[Path]) -> None:
    """The table, the figures, the tuned step, where everything is; the JSON summary."""
    traces, metrics = read_cases(stack.bags, stack.scenario.sample_period_s)
    say(metrics_text(metrics))
    figures = draw_figures(traces, metrics, stack.scenario, stack.out_dir / 'figures')
    result = summary(stack.scenario, metrics, tuning, stack.bags, figures,
                     stack.recorder_reports, stack.steps)
    result['wall_time_s'] = time.monotonic() - started
    say(tuned_step_text(tuning))
    say(f'\nbags:    {stack.out_dir / "bags"}')
    say(f'figures: {stack.out_dir / "figures"}')
    say(f'tuned parameter file: {stack.out_dir / "step_injection.yaml"}')
    if json_path:
        json_path.write_text(json.dumps(result, indent=2) + '\n')
        say(f'summary: {json_path}')
    say(f'wall time {result["wall_time_s"]:.1f} s')


def main(argv: Optional[Sequence[str]] = None, runs_dir: Optional[Path] = None) -> int:
    """run_stack; results in --out, else ``runs_dir`` (default ./runs) / <timestamp>."""
    args = parse_args(argv)
    stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
    out_dir = (args.out or (runs_dir or Path.cwd() / 'runs') / stamp).resolve()
    if out_dir.exists() and any(out_dir.iterdir()):
        print(f'error: {out_dir} exists and is not empty', file=sys.stderr)
        return EXIT_BAD_INPUT
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        scenario_path = write_run_scenario(out_dir / 'scenario.yaml', args.scenario,
                                           cycles=args.cycles)
    except (ScenarioError, OSError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return EXIT_BAD_INPUT

    def terminate(signum, frame):
        raise KeyboardInterrupt  # SIGTERM ends the stack like Ctrl-C: every node is stopped

    signal.signal(signal.SIGTERM, terminate)
    started = time.monotonic()
    stack = Stack(out_dir, scenario_path, realtime=args.realtime)
    say(f'qg: scenario "{stack.scenario.name}", {stack.scenario.reference.cycles} cycle(s), '
        f'{stack.steps} steps per case, {"real time" if args.realtime else "lockstep"}, '
        f'ROS_DOMAIN_ID={stack.group.domain_id}; results in {out_dir}')
    try:
        report(stack, run_cases(stack), started, args.json)
        if args.keep_running:
            return stack.keep_running()
        return 0
    except KeyboardInterrupt:
        say('\ninterrupted: stopping every node')
        return EXIT_INTERRUPTED
    except (StackError, GraphError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return EXIT_FAILED
    finally:
        stack.close()
