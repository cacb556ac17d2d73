"""The cases of run_stack on one node graph: (a) none, (b) conventional, the tuner, (c) proposed.

Each case is one ``qg_stack.graph`` run, recorded to ``<out>/bags/<case>``; the tuner runs on
the bag of (b) as a command (``python -m qg_tuner.cli``, as a user would); for (c) it
publishes its result to the controller already running in mode ``proposed``, which must
apply it live before the plant starts (checked through the controller's parameters).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Dict, List, Optional

from qg_common.errors import QgError
from qg_common.scenario import load_scenario
from qg_controller.step_injection import StepInjection, TunedStepInjection

from .closed_loop import default_steps
from .graph import Graph, GraphConfig
from .monitor import OBSERVED, Monitor
from .processes import ProcessGroup, ros_params
from .run_scenario import write_run_scenario

__all__ = ['StackError', 'Stack', 'say', 'tuned_steps']

KEEP_RUNNING_CYCLES = 100000   # the scenario schema's cap: about 28 h at 1 Hz
KEEP_RUNNING_STATUS_S = 5.0     # wall time between two status lines of a kept graph


class StackError(QgError, RuntimeError):
    """A step of the evaluation failed (the tuner, the live application)."""


def say(text: str) -> None:
    print(text, flush=True)


def direction_name(direction: int) -> str:
    return 'to_positive' if direction > 0 else 'to_negative'


def tuned_steps(rows: List[dict]) -> List[TunedStepInjection]:
    """The tuner's ``--json`` rows as the steps /step_injection carries (as the tuner
    publishes them: its method with the relaxation, the predicted e_p bounds)."""
    return [TunedStepInjection(
        direction=int(row['direction']), injection=StepInjection(row['tau_s'], row['g_s_a']),
        relaxed=bool(row['relaxed']), method=f'{row["method"]}; relaxation: {row["relaxation"]}',
        predicted_error_min_m=row['predicted_error_min_m'],
        predicted_error_max_m=row['predicted_error_max_m']) for row in rows]


def status_line(status) -> str:
    """One console line from a /plant/status message (None: none arrived yet)."""
    if status is None:
        return '[plant] no /plant/status yet'
    line = (f'[plant] t = {status.sim_time_s:9.3f} s simulated, real-time factor '
            f'{status.real_time_factor:.3f} (run {status.real_time_factor_run:.3f}, target '
            f'{status.target_real_time_factor:g}), missed deadlines {status.missed_deadlines}, '
            f'command timeouts {status.command_timeouts}')
    return line if status.commanding else line + ', NO COMMANDS: 0 A held'


class Progress:
    """The simulated time of a case about once a second, from the monitor's /clock."""

    def __init__(self, case: str, monitor: Monitor, duration_s: float) -> None:
        self.case, self.monitor, self.duration_s = case, monitor, duration_s
        monitor.sim_time_s = 0.0
        self.wall0 = self.last_print = time.monotonic()
        self.sim0: Optional[float] = None

    def __call__(self) -> None:
        self.monitor.spin(0.1)
        now, sim = time.monotonic(), self.monitor.sim_time_s
        if self.sim0 is None and sim > 0.0:
            self.sim0, self.wall0 = sim, now       # the rate from the first step on
        if now - self.last_print >= 1.0 and self.sim0 is not None and now - self.wall0 > 0.5:
            rate = (sim - self.sim0) / max(now - self.wall0, 1e-9)
            say(f'  [{self.case}] simulated {sim:6.3f} s of {self.duration_s:.3f} s '
                f'({rate:.2f}x real time)')
            self.last_print = now

    def done(self) -> None:
        if self.sim0 is not None:
            rate = (self.duration_s - self.sim0) / max(time.monotonic() - self.wall0, 1e-9)
            say(f'  [{self.case}] done: {self.duration_s:.3f} s simulated at {rate:.2f}x real time')


class Stack:
    """The graph of one run_stack call: its processes, its monitor node, its bags."""

    def __init__(self, out_dir: Path, scenario_path: Path, realtime: bool = False) -> None:
        self.out_dir = out_dir
        self.scenario_path = scenario_path
        self.realtime = realtime
        self.scenario = load_scenario(scenario_path)
        self.steps = default_steps(self.scenario)
        domain = os.environ.get('ROS_DOMAIN_ID', '0') or '0'
        (out_dir / 'logs').mkdir(parents=True, exist_ok=True)
        self.group = ProcessGroup(out_dir / 'logs', domain_id=int(domain), force_localhost=False)
        os.environ.update({k: self.group.env[k] for k in ('ROS_DOMAIN_ID',
                                                         'ROS_AUTOMATIC_DISCOVERY_RANGE')})
        self.monitor = Monitor()
        self.bags: Dict[str, Path] = {}
        self.recorder_reports: Dict[str, List[str]] = {}

    def run_case(self, case: str, mode: str,
                 before_plant: Optional[Callable[[], object]] = None) -> Path:
        """One case recorded to ``bags/<case>``; ``before_plant()`` once the controller and the
        recorder are up. GraphError if a node fails."""
        bag = self.out_dir / 'bags' / case
        graph = Graph(GraphConfig(
            steps=self.steps, mode=mode, scenario_file=self.scenario_path, bag=bag,
            plant_mode='realtime' if self.realtime else 'lockstep', observers=OBSERVED,
            name_suffix=f'_{case}'), self.group, self.monitor, idle=self.monitor.idle)
        progress = Progress(case, self.monitor, self.scenario.reference.duration_s)
        result = graph.run(before_plant=before_plant, idle=progress)
        progress.done()
        self.recorder_reports[case] = result.recorder_report
        for line in result.recorder_report:
            say(f'    recorder: {line}')
        self.bags[case] = bag
        return bag

    def tune(self, publish: bool) -> List[dict]:
        """The tuner command on the bag of (b); its ``--json`` rows. ``publish``: hand the
        result to the running controller (and the recorder) on /step_injection."""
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

    def apply_tuned_step_live(self) -> None:
        """Case (c): hand the tuned step to the running controller and check it took it; then
        keep it on /step_injection for a controller started later."""
        from qg_controller.node import injection_parameter
        tuning = self.tune(publish=True)
        wanted = {injection_parameter(direction_name(row['direction']), field): row[field]
                  for row in tuning for field in ('tau_s', 'g_s_a')}
        names = list(wanted)
        deadline = time.monotonic() + 10.0
        while True:
            got = self.monitor.controller_parameters(names)
            if all(abs(got[n] - w) <= 1e-12 * max(1.0, abs(w)) for n, w in wanted.items()):
                break
            if time.monotonic() > deadline:
                raise StackError(f'the controller did not apply the tuned step: {got}')
            self.monitor.spin(0.1)
        say('    controller: tuned step applied live (' + ', '.join(
            f'{n} = {got[n]:.6g}' for n in names) + ')')
        self.monitor.hold_step_injection(tuned_steps(tuning), str(self.bags['conventional']))

    def keep_running(self, max_wall_s: Optional[float] = None) -> int:
        """After the evaluation: the graph on the proposed parameters until Ctrl-C.

        Paced lockstep (real-time factor 1: deterministic, never a missed deadline) unless the
        stack runs in real time (then the deadline-paced plant, for timing studies). Every
        few seconds one line from the plant's 1 Hz /plant/status; a node that exits is reported
        at once with the last lines of its log. Returns 1 when a node exited, else runs until
        interrupted (or ``max_wall_s``, for tests).
        """
        long_run = write_run_scenario(self.out_dir / 'scenario_keep_running.yaml',
                                      self.scenario_path, cycles=KEEP_RUNNING_CYCLES)
        self.monitor.watch_plant_status()
        plant_params = (dict(mode='realtime') if self.realtime
                        else dict(mode='lockstep', real_time_factor=1.0))
        nodes = [
            self.group.start('qg_controller.node', '--ros-args', '--params-file',
                             str(self.out_dir / 'step_injection.yaml'), '-p',
                             f'scenario_file:={long_run}', name='controller_keep_running'),
            self.group.start('qg_plant_sim.node', *ros_params(scenario_file=str(long_run),
                                                              **plant_params),
                             name='plant_keep_running')]
        how = ('in real time (deadline-paced, 1 kHz of the wall clock)' if self.realtime
               else 'paced lockstep at real-time factor 1 (never a missed deadline)')
        say(f'\nThe graph keeps running {how} on the proposed parameters (Ctrl-C ends it).')
        say(f'ROS_DOMAIN_ID={self.group.domain_id}; logs in {self.group.log_dir}')
        say('  ros2 topic echo /tracking_error --once')
        say('  ros2 topic echo /plant/status')
        say('  ros2 param set /controller mode conventional')
        started = time.monotonic()
        next_line = started + KEEP_RUNNING_STATUS_S
        seen = {node.name: 0 for node in nodes}
        while max_wall_s is None or time.monotonic() - started < max_wall_s:
            self.monitor.spin(0.5)
            for node in nodes:
                # Its errors and warnings (the alarm, a lost controller) on the console at once.
                lines = node.log().splitlines()
                for line in lines[seen[node.name]:]:
                    if '[ERROR]' in line or '[WARN]' in line:
                        say(f'  {node.name}: {line}')
                seen[node.name] = len(lines)
            for node in nodes:
                if not node.alive():
                    say(f'\n{node.name} exited with code {node.returncode}; its last lines:')
                    for line in node.log().splitlines()[-10:]:
                        say(f'    {line}')
                    return 1
            if time.monotonic() >= next_line:
                next_line += KEEP_RUNNING_STATUS_S
                say('  ' + status_line(self.monitor.plant_status))
        return 0

    def close(self) -> None:
        """Every node stopped, the monitor shut down; a second Ctrl-C does not interrupt it
        (it must not leave nodes behind)."""
        previous = (signal.signal(signal.SIGINT, signal.SIG_IGN),
                    signal.signal(signal.SIGTERM, signal.SIG_IGN))
        try:
            self.group.stop_all()
            self.monitor.close()
        finally:
            signal.signal(signal.SIGINT, previous[0])
            signal.signal(signal.SIGTERM, previous[1])
