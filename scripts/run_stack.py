#!/usr/bin/env python3
"""The paper's evaluation of Section V, end to end, as a ROS 2 node graph.

    python scripts/run_stack.py [--cycles N] [--scenario FILE] [--out DIR] [--realtime]
                                [--keep-running] [--json PATH]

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

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import qg_env  # noqa: E402

if __name__ == '__main__':
    qg_env.ensure()

import argparse  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Dict, List, Optional  # noqa: E402

import yaml  # noqa: E402

from qg_stack.processes import ProcessGroup, get_node_parameters, ros_params  # noqa: E402

CASES = (('none', 'none'), ('conventional', 'conventional'), ('proposed', 'proposed'))
RECORDER_IDLE_S = 1.5
EXIT_FAILED = 1
EXIT_INTERRUPTED = 130


class StackError(RuntimeError):
    """A part of the graph failed; the message says which and where its log is."""


def say(text: str) -> None:
    print(text, flush=True)


def write_run_scenario(source: Path, out_dir: Path, cycles: Optional[int]) -> Path:
    """The scenario of this run, kept beside its results (with --cycles applied)."""
    from qg_common.scenario import load_scenario
    load_scenario(source)  # one-line ScenarioError before anything starts
    data = yaml.safe_load(source.read_text())
    if cycles is not None:
        data.setdefault('reference', {})['cycles'] = int(cycles)
    table = (data.get('controller') or {}).get('friction_table_file')
    if table and not os.path.isabs(table):
        data['controller']['friction_table_file'] = str((source.parent / table).resolve())
    path = out_dir / 'scenario.yaml'
    path.write_text(f'# run scenario, from {source}\n' + yaml.safe_dump(data, sort_keys=False))
    return path


class Monitor:
    """The orchestrator's own node: progress from /clock, and the controller's parameters."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock

        self.rclpy = rclpy
        from rclpy.signals import SignalHandlerOptions
        self.context = rclpy.context.Context()
        # run_stack handles SIGINT/SIGTERM itself (stop every node); rclpy must not take them.
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('run_stack', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_time_s = 0.0
        self.node.create_subscription(Clock, '/clock', self._on_clock, 10)
        self.injection_pub = None

    def _on_clock(self, msg) -> None:
        self.sim_time_s = msg.clock.sec + msg.clock.nanosec * 1e-9

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=max(0.0, min(0.05, deadline - time.monotonic())))

    def count(self, topic: str, publishers: bool) -> int:
        return (self.node.count_publishers(topic) if publishers
                else self.node.count_subscribers(topic))

    def controller_parameters(self, names: List[str], timeout_s: float = 10.0) -> Dict[str, float]:
        values = get_node_parameters(self.node, self.executor, names, timeout_s=timeout_s)
        if values is None:
            raise StackError('the controller does not answer /controller/get_parameters')
        return values

    def hold_step_injection(self, parameter_file: Path, source: str) -> None:
        """Keep the tuned step on /step_injection (transient local) while the stack runs, so
        a controller started later (or restarted) gets it too."""
        from qg_msgs.msg import StepInjection, StepInjectionSet
        from qg_common.qos import latched_qos
        from qg_common.topics import STEP_INJECTION_TOPIC
        params = yaml.safe_load(parameter_file.read_text())['controller']['ros__parameters']
        msg = StepInjectionSet(source=source)
        for name, direction in (('to_positive', 1), ('to_negative', -1)):
            entry = params['step_injection'].get(name)
            if entry:
                msg.injections.append(StepInjection(reversal_direction=direction,
                                                    tau_s=float(entry['tau_s']),
                                                    g_s_a=float(entry['g_s_a']), method='tuned'))
        self.injection_pub = self.node.create_publisher(StepInjectionSet, STEP_INJECTION_TOPIC,
                                                        latched_qos())
        self.injection_pub.publish(msg)

    def close(self) -> None:
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


class Stack:
    def __init__(self, args: argparse.Namespace, out_dir: Path, scenario_path: Path) -> None:
        from qg_common.scenario import load_scenario
        self.args = args
        self.out_dir = out_dir
        self.scenario_path = scenario_path
        self.scenario = load_scenario(scenario_path)
        self.steps = int(round(self.scenario.reference.duration_s / self.scenario.sample_period_s))
        domain = os.environ.get('ROS_DOMAIN_ID', '0') or '0'
        (out_dir / 'logs').mkdir(parents=True, exist_ok=True)
        self.group = ProcessGroup(out_dir / 'logs', domain_id=int(domain), force_localhost=False)
        os.environ.update({k: self.group.env[k] for k in ('ROS_DOMAIN_ID',
                                                         'ROS_AUTOMATIC_DISCOVERY_RANGE')})
        self.monitor = Monitor()
        self.bags: Dict[str, Path] = {}
        self.recorder_reports: Dict[str, List[str]] = {}

    # -- one case -------------------------------------------------------------------------
    def _wait_for(self, what: str, predicate, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                raise StackError(f'timed out waiting for {what}')
            self.monitor.spin(0.05)

    def _check_alive(self, *processes) -> None:
        for process in processes:
            if not process.alive() and process.proc.returncode != 0:
                raise StackError(f'{process.name} exited with code {process.proc.returncode}; '
                                 f'log: {process.log_path}')

    def run_case(self, case: str, mode: str, before_plant=None) -> Path:
        scenario_param = str(self.scenario_path)
        bag = self.out_dir / 'bags' / case
        bag.parent.mkdir(parents=True, exist_ok=True)
        # The recorder ends by itself once the graph has gone quiet, with everything drained.
        recorder = self.group.start('qg_tuner.recorder', *ros_params(
            output=str(bag), idle_timeout_s=RECORDER_IDLE_S), name=f'recorder_{case}')
        controller = self.group.start('qg_controller.node', *ros_params(
            scenario_file=scenario_param, mode=mode, stop_after_steps=self.steps - 1,
            min_command_subscribers=2, min_error_subscribers=1), name=f'controller_{case}')
        self._wait_for('the controller and the recorder', lambda: (
            self._check_alive(recorder, controller) is None
            and self.monitor.count('/tracking_error', publishers=True) >= 1
            and self.monitor.count('/tracking_error', publishers=False) >= 1))
        if before_plant is not None:
            before_plant()
        plant = self.group.start('qg_plant_sim.node', *ros_params(
            scenario_file=scenario_param, stop_after_steps=self.steps,
            mode='realtime' if self.args.realtime else 'lockstep',
            min_encoder_subscribers=2, min_clock_subscribers=2, min_diagnostics_subscribers=1),
            name=f'plant_{case}')
        self._progress(case, plant, controller, recorder)
        if plant.proc.returncode != 0:
            raise StackError(f'the plant exited with code {plant.proc.returncode}; log: '
                             f'{plant.log_path}')
        try:
            controller.wait(timeout=30)
        except subprocess.TimeoutExpired:
            raise StackError(f'the controller did not finish; log: {controller.log_path}') from None
        try:
            code = recorder.wait(timeout=60)
        except subprocess.TimeoutExpired:
            code = recorder.stop(signal.SIGINT, timeout=30)
        report = [line.split(']: ', 1)[-1] for line in recorder.log().splitlines()
                  if 'recorded' in line or 'missing' in line]
        self.recorder_reports[case] = report
        if code != 0:
            raise StackError(f'the recorder exited with code {code}; log: {recorder.log_path}')
        for line in report:
            say(f'    recorder: {line}')
        self.bags[case] = bag
        return bag

    def _progress(self, case: str, plant, *others) -> None:
        duration = self.scenario.reference.duration_s
        self.monitor.sim_time_s = 0.0
        wall0 = time.monotonic()
        sim0 = None
        last_print = wall0
        while plant.alive():
            self.monitor.spin(0.1)
            self._check_alive(*others)
            now = time.monotonic()
            if sim0 is None and self.monitor.sim_time_s > 0.0:
                sim0, wall0 = self.monitor.sim_time_s, now
            if now - last_print >= 1.0 and sim0 is not None and now - wall0 > 0.5:
                rate = (self.monitor.sim_time_s - sim0) / max(now - wall0, 1e-9)
                say(f'  [{case}] simulated {self.monitor.sim_time_s:6.3f} s of {duration:.3f} s '
                    f'({rate:.2f}x real time)')
                last_print = now
        if sim0 is not None:
            rate = (duration - sim0) / max(time.monotonic() - wall0, 1e-9)
            say(f'  [{case}] done: {duration:.3f} s simulated at {rate:.2f}x real time')

    # -- the evaluation --------------------------------------------------------------------
    def tune(self, publish: bool) -> dict:
        cmd = [sys.executable, '-m', 'qg_tuner.cli', str(self.bags['conventional']),
               '--scenario', str(self.scenario_path),
               '--output', str(self.out_dir / 'step_injection.yaml'),
               '--json', str(self.out_dir / 'tuning.json')]
        # Live: the controller and the recorder both subscribe to /step_injection.
        cmd += (['--require-subscriber', '--min-subscribers', '2', '--wait-s', '20'] if publish
                else ['--dry-run'])
        result = subprocess.run(cmd, env=self.group.env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, universal_newlines=True)
        for line in result.stdout.splitlines():
            say(f'    tuner: {line}')
        if result.returncode != 0:
            raise StackError(f'the tuner failed (exit {result.returncode})')
        return json.loads((self.out_dir / 'tuning.json').read_text())

    def apply_tuned_step_live(self, tuning: List[dict]) -> None:
        """Case (c): hand the tuned step to the running controller and check it took it."""
        self.tune(publish=True)
        names = [f'step_injection.{"to_positive" if row["direction"] > 0 else "to_negative"}.'
                 f'{field}' for row in tuning for field in ('tau_s', 'g_s_a')]
        wanted = [row[field] for row in tuning for field in ('tau_s', 'g_s_a')]
        deadline = time.monotonic() + 10.0
        while True:
            got = self.monitor.controller_parameters(names)
            if all(abs(got[n] - w) <= 1e-12 * max(1.0, abs(w)) for n, w in zip(names, wanted)):
                break
            if time.monotonic() > deadline:
                raise StackError(f'the controller did not apply the tuned step: {got}')
            self.monitor.spin(0.1)
        say('    controller: tuned step applied live (' + ', '.join(
            f'{n} = {got[n]:.6g}' for n in names) + ')')
        self.monitor.hold_step_injection(self.out_dir / 'step_injection.yaml',
                                         str(self.bags['conventional']))

    def keep_running(self) -> None:
        """After the evaluation: the graph on the proposed parameters until Ctrl-C."""
        long_run = self.out_dir / 'scenario_keep_running.yaml'
        data = yaml.safe_load(self.scenario_path.read_text())
        data['reference']['cycles'] = 10 ** 6
        long_run.write_text(yaml.safe_dump(data, sort_keys=False))
        self.group.start('qg_controller.node', '--ros-args', '--params-file',
                         str(self.out_dir / 'step_injection.yaml'), '-p',
                         f'scenario_file:={long_run}', name='controller_keep_running')
        self.group.start('qg_plant_sim.node', *ros_params(scenario_file=str(long_run),
                                                          mode='realtime'),
                         name='plant_keep_running')
        say('\nThe graph keeps running in real time on the proposed parameters (Ctrl-C ends it):')
        say('  ros2 topic echo /tracking_error        (where ROS 2 is installed)')
        say('  ros2 param set /controller mode conventional')
        while True:
            self.monitor.spin(1.0)

    def close(self) -> None:
        # A second Ctrl-C must not leave nodes behind: stopping is not interrupted.
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN), signal.signal(signal.SIGTERM,
                                                                                signal.SIG_IGN)
        try:
            self.group.stop_all()
            self.monitor.close()
        finally:
            signal.signal(signal.SIGINT, previous[0])
            signal.signal(signal.SIGTERM, previous[1])


def evaluate(stack: Stack, tuning: List[dict]) -> dict:
    from qg_tuner.bag import read_plant_diagnostics, read_tracking_error
    from qg_tuner.evaluation import metrics_table, reversal_metrics
    from qg_tuner.figures import CaseTrace, error_figure, friction_figure, overview_figure

    scenario = stack.scenario
    ts = scenario.sample_period_s
    traces, metrics = {}, {}
    for case, bag in stack.bags.items():
        trace = read_tracking_error(bag)
        diag = read_plant_diagnostics(bag)
        traces[case] = CaseTrace(
            t_s=trace.t_s, reference_m=trace.reference_m, error_m=trace.error_m,
            current_friction_compensation_a=trace.current_friction_compensation_a,
            current_step_injection_a=trace.current_step_injection_a,
            substep_t_s=diag.substep_t_s if diag is not None else None,
            substep_friction_a=diag.substep_friction_a if diag is not None else None)
        metrics[case] = reversal_metrics(trace.t_s, trace.error_m, trace.time_since_reversal_s,
                                         trace.reversal_direction, ts)
    say('\nPer reversal (glitch and inverse response as magnitudes; tau after the reversal):')
    say(metrics_table(metrics))

    figures = []
    fig_dir = stack.out_dir / 'figures'
    fig_dir.mkdir(exist_ok=True)
    reversals = [m.t_s for m in metrics['conventional']]
    figures.append(overview_figure(traces, reversals, fig_dir / 'overview.png'))
    for m in metrics['conventional']:
        if m.t_s < 1.0 / scenario.reference.frequency_hz - 1e-9 and len(reversals) > 2:
            continue  # the figures show reversals after the first cycle, as the metrics do
        stem = f'reversal_{m.t_s:.3f}s'.replace('.', 'p')
        figures.append(error_figure(traces, m.t_s, m.direction, fig_dir / f'error_{stem}.png'))
        friction = friction_figure({c: traces[c] for c in ('none', 'conventional', 'proposed')},
                                   m.t_s, fig_dir / f'friction_{stem}.png')
        if friction is not None:
            figures.append(friction)
        if len(figures) >= 5:
            break
    return {
        'scenario': scenario.name,
        'cases': {case: {'reversals': [m.as_json() for m in rows]} for case, rows in metrics.items()},
        'tuning': [{'direction': row['direction'], 'tau_s': row['tau_s'], 'g_s_a': row['g_s_a'],
                    'relaxed': row['relaxed'], 'relaxation': row['relaxation'],
                    'tau_q_s': row['tau_q_s'], 'e_q_um': row['e_q_m'] * 1e6,
                    'tau_i_s': row['tau_i_s'], 'method': row['method']} for row in tuning],
        'bags': {case: str(path) for case, path in stack.bags.items()},
        'figures': [str(p) for p in figures],
        'recorder': stack.recorder_reports,
        'steps_per_case': stack.steps,
    }


def parse_args(argv=None) -> argparse.Namespace:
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


def main(argv=None) -> int:
    from qg_common.scenario import ScenarioError, default_scenario_path

    args = parse_args(argv)
    stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
    out_dir = (args.out or Path(qg_env.REPO) / 'runs' / stamp).resolve()
    if out_dir.exists() and any(out_dir.iterdir()):
        print(f'error: {out_dir} exists and is not empty', file=sys.stderr)
        return 2
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        scenario_path = write_run_scenario(args.scenario or default_scenario_path(), out_dir,
                                           args.cycles)
    except (ScenarioError, OSError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2

    def terminate(signum, frame):
        raise KeyboardInterrupt  # SIGTERM ends the stack like Ctrl-C: every node is stopped

    signal.signal(signal.SIGTERM, terminate)
    started = time.monotonic()
    stack = Stack(args, out_dir, scenario_path)
    say(f'qg: scenario "{stack.scenario.name}", {stack.scenario.reference.cycles} cycle(s), '
        f'{stack.steps} steps per case, {"real time" if args.realtime else "lockstep"}, '
        f'ROS_DOMAIN_ID={stack.group.domain_id}; results in {out_dir}')
    try:
        say('\n(a) without compensation')
        stack.run_case('none', 'none')
        say('\n(b) conventional compensation')
        stack.run_case('conventional', 'conventional')
        say('\ntuning (tau_s, g_s) from the bag of (b)')
        tuning = stack.tune(publish=False)
        say('\n(c) proposed: the tuned step applied live to the running controller')
        stack.run_case('proposed', 'proposed', before_plant=lambda: stack.apply_tuned_step_live(tuning))
        summary = evaluate(stack, tuning)
        summary['wall_time_s'] = time.monotonic() - started
        say('\nTuned step per reversal direction (the paper: 0.1379 A at 9 ms in simulation, '
            'Section V-A; 1.73 A at 5 ms on the real stage, Section V-B):')
        for row in summary['tuning']:
            say(f'  {"+ to -" if row["direction"] < 0 else "- to +"}: tau_s = '
                f'{row["tau_s"] * 1e3:.0f} ms, g_s = {row["g_s_a"]:.4f} A, relaxed: '
                f'{row["relaxation"] if row["relaxed"] else "no"}')
        say(f'\nbags:    {out_dir / "bags"}')
        say(f'figures: {out_dir / "figures"}')
        say(f'tuned parameter file: {out_dir / "step_injection.yaml"}')
        if args.json:
            args.json.write_text(json.dumps(summary, indent=2) + '\n')
            say(f'summary: {args.json}')
        say(f'wall time {summary["wall_time_s"]:.1f} s')
        if args.keep_running:
            stack.keep_running()
        return 0
    except KeyboardInterrupt:
        say('\ninterrupted: stopping every node')
        return EXIT_INTERRUPTED
    except StackError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return EXIT_FAILED
    finally:
        stack.close()


if __name__ == '__main__':
    sys.exit(main())
