"""The kept-running graph measured as a user runs it: ``run_stack.py --keep-running`` for minutes.

What it measures, from one run (nothing is asserted; the figures are printed):

* the real-time factor the paced lockstep achieved (steps seen on /tracking_error per wall
  second, and the lowest 1 Hz /plant/status value), missed deadlines, command timeouts;
* alarms: samples whose mode is ``stopped`` or whose current was limited;
* every reversal's quadrant glitch and inverse response against the same reversal of the
  in-process core run on the same scenario file and step-injection file (the lockstep run's
  numbers): the largest difference [m], and the largest per-sample error difference;
* Ctrl-C: the wall time from SIGINT to run_stack's exit, and run_stack's processes left.

The probe is one more /tracking_error subscriber; a sample it did not get (its queue overran on
a busy machine) is counted, not compared.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from array import array
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import List, Optional

import numpy as np

__all__ = ['SoakResult', 'soak_keep_running', 'child_pids', 'compare_with_core']

MODES = ('none', 'conventional', 'proposed', 'stopped')
KEPT_LINE = 'The graph keeps running'


@dataclass
class SoakResult:
    wall_s: float                   # probe time, first to last sample [s]
    steps_seen: int                 # /tracking_error samples the probe got
    steps_missed_by_probe: int      # gaps in what the probe got (its queue overran)
    real_time_factor: float         # (last step - first step) * Ts / wall_s
    lowest_status_real_time_factor: Optional[float]
    missed_deadlines: Optional[int]
    command_timeouts: Optional[int]
    alarm_samples: int              # mode 'stopped' or current_limited
    reversals_compared: int
    max_glitch_difference_m: float
    max_inverse_difference_m: float
    max_error_difference_m: float
    stop_s: Optional[float]         # SIGINT to run_stack's exit [s]
    stop_exit_code: Optional[int]
    processes_left: int             # run_stack's child processes alive after it exited


def child_pids(pid: int) -> List[int]:
    """Every descendant of ``pid`` now (from /proc's parent ids)."""
    parents = {}
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            try:
                with open(f'/proc/{entry}/stat') as handle:
                    fields = handle.read().rsplit(')', 1)[1].split()
                parents[int(entry)] = int(fields[1])
            except (OSError, IndexError, ValueError):
                continue
    found, frontier = [], [pid]
    while frontier:
        parent = frontier.pop()
        kids = [p for p, pp in parents.items() if pp == parent]
        found += kids
        frontier += kids
    return found


def _alive(pid: int) -> bool:
    try:
        with open(f'/proc/{pid}/stat') as handle:
            return handle.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


def compare_with_core(out_dir: Path, steps: np.ndarray, error_m: np.ndarray):
    """(reversals compared, max |glitch diff|, max |inverse diff|, max |e diff| [m], the
    sample period [s]) of the
    graph's samples (``steps`` increasing, ``error_m`` theirs) against the in-process core on
    the kept graph's scenario file and step-injection file in ``out_dir``. A reversal is
    compared where the probe has every sample of its window."""
    from qg_common.scenario import load_scenario
    from qg_controller.step_injection import StepInjection, StepInjectionSet
    from qg_stack.closed_loop import simulate
    from qg_tuner.evaluation import DEFAULT_WINDOW_S, reversal_metrics, window_metrics
    from qg_tuner.parameter_file import read_parameter_file

    scenario = load_scenario(out_dir / 'scenario_keep_running.yaml')
    tuned = read_parameter_file(out_dir / 'step_injection.yaml').steps
    injections = StepInjectionSet(
        to_positive=StepInjection(*tuned[1]) if 1 in tuned else None,
        to_negative=StepInjection(*tuned[-1]) if -1 in tuned else None)
    n = int(steps[-1]) + 1
    core = simulate(scenario, 'proposed', steps=n, step_injections=injections)
    error_difference = float(np.max(np.abs(error_m - core.error_m[steps])))
    ts = scenario.sample_period_s
    graph_e = np.full(n, np.nan)
    graph_e[steps] = error_m
    window = int(round(DEFAULT_WINDOW_S / ts))
    glitch = inverse = 0.0
    compared = 0
    for m in reversal_metrics(core, ts):
        start = int(round(m.t_s / ts))
        mine = graph_e[start:start + window]
        if mine.size < window or np.isnan(mine).any():
            continue
        got_glitch, _, got_inverse, _ = window_metrics(mine, m.direction, ts)
        compared += 1
        glitch = max(glitch, abs(got_glitch - m.glitch_m))
        inverse = max(inverse, abs(got_inverse - m.inverse_peak_m))
    return compared, glitch, inverse, error_difference, ts


class _Probe:
    """/tracking_error into flat arrays, /plant/status's lowest real-time factor."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from qg_common.qos import loop_qos
        from qg_common.topics import TRACKING_ERROR_TOPIC
        from qg_msgs.msg import PlantStatus, TrackingError
        from qg_plant_sim.node import PLANT_STATUS_TOPIC

        self.rclpy = rclpy
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('soak_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.step, self.mode, self.error_m = array('q'), array('b'), array('d')
        self.limited = 0
        self.first_wall = self.last_wall = None
        self.status = None
        self.lowest_factor = None
        self.node.create_subscription(TrackingError, TRACKING_ERROR_TOPIC, self._on_error,
                                      loop_qos(10000))
        self.node.create_subscription(PlantStatus, PLANT_STATUS_TOPIC, self._on_status, 10)

    def _on_error(self, msg) -> None:
        now = time.monotonic()
        self.first_wall = self.first_wall or now
        self.last_wall = now
        self.step.append(msg.step)
        self.error_m.append(msg.error_m)
        self.mode.append(MODES.index(msg.mode) if msg.mode in MODES else -1)
        self.limited += bool(msg.current_limited)

    def _on_status(self, msg) -> None:
        self.status = msg
        if msg.step > 0:
            factor = msg.real_time_factor
            self.lowest_factor = factor if self.lowest_factor is None else min(self.lowest_factor,
                                                                              factor)

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def soak_keep_running(repo: Path, out_dir: Path, seconds: float, domain_id: int,
                      say=print) -> SoakResult:
    """Run ``python scripts/run_stack.py --keep-running --out OUT_DIR`` on ``domain_id``, watch
    its graph for ``seconds`` once it keeps running, Ctrl-C it, and compare with the core."""
    from qg_stack.processes import ros_env, wait_until

    out_dir.mkdir(parents=True, exist_ok=True)
    env = ros_env(domain_id, force_localhost=False)
    log_path = out_dir / 'run_stack.log'
    with open(log_path, 'w') as log:
        stack = subprocess.Popen([sys.executable, str(repo / 'scripts' / 'run_stack.py'),
                                  '--keep-running', '--out', str(out_dir / 'run')],
                                 cwd=repo, env=env, stdout=log, stderr=subprocess.STDOUT,
                                 start_new_session=True)
    stop_s = code = None
    probe = None
    try:
        if not wait_until(lambda: KEPT_LINE in log_path.read_text() or stack.poll() is not None,
                          1800.0, interval=1.0) or stack.poll() is not None:
            raise RuntimeError(f'run_stack did not reach --keep-running; see {log_path}')
        say(f'kept running; watching for {seconds:g} s (log {log_path})')
        probe = _Probe(domain_id)
        probe.spin(seconds)
        children = child_pids(stack.pid)
        started = time.monotonic()
        stack.send_signal(signal.SIGINT)
        code = stack.wait(timeout=60)
        stop_s = time.monotonic() - started
        left = sum(_alive(p) for p in children)
    finally:
        if stack.poll() is None:
            os.killpg(stack.pid, signal.SIGKILL)
            stack.wait()
        if probe is not None:
            probe.close()
    steps = np.frombuffer(probe.step, dtype=np.int64)
    if steps.size < 2:
        raise RuntimeError('the probe got no /tracking_error samples')
    order = np.argsort(steps, kind='stable')
    steps, unique = np.unique(steps[order], return_index=True)
    pick = order[unique]

    def column(values, dtype):
        return np.frombuffer(values, dtype=dtype)[pick]
    compared, glitch, inverse, error, ts = compare_with_core(
        out_dir / 'run', steps, column(probe.error_m, np.float64))
    mode = column(probe.mode, np.int8)
    wall = probe.last_wall - probe.first_wall
    status = probe.status
    return SoakResult(
        wall_s=wall, steps_seen=int(steps.size),
        steps_missed_by_probe=int(steps[-1] - steps[0] + 1 - steps.size),
        real_time_factor=(steps[-1] - steps[0]) * ts / wall if wall > 0 else float('nan'),
        lowest_status_real_time_factor=probe.lowest_factor,
        missed_deadlines=None if status is None else int(status.missed_deadlines),
        command_timeouts=None if status is None else int(status.command_timeouts),
        alarm_samples=int((mode == MODES.index('stopped')).sum()) + probe.limited,
        reversals_compared=compared, max_glitch_difference_m=glitch,
        max_inverse_difference_m=inverse, max_error_difference_m=error,
        stop_s=stop_s, stop_exit_code=code, processes_left=left)


def report(result: SoakResult) -> str:
    r = result
    return '\n'.join([
        f'watched {r.wall_s:.1f} s: {r.steps_seen} samples ({r.steps_missed_by_probe} not '
        f'received by the probe), real-time factor {r.real_time_factor:.4f} (lowest 1 Hz '
        f'status {r.lowest_status_real_time_factor}), missed deadlines {r.missed_deadlines}, '
        f'command timeouts {r.command_timeouts}, alarm samples {r.alarm_samples}',
        f'{r.reversals_compared} reversals against the in-process core: glitch within '
        f'{r.max_glitch_difference_m * 1e9:.3g} nm, inverse response within '
        f'{r.max_inverse_difference_m * 1e9:.3g} nm, every sample within '
        f'{r.max_error_difference_m * 1e9:.3g} nm',
        f'Ctrl-C: run_stack exited {r.stop_exit_code} after {r.stop_s:.2f} s; '
        f'{r.processes_left} of its processes left running'])


def as_json(result: SoakResult) -> dict:
    return asdict(result)
