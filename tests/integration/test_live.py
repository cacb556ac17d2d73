"""A live graph: paced lockstep, the start handshake, clean stops.

1. Start handshake: a real-time and a paced-lockstep graph started N times: no alarm, no
   0 A command before the reference moves (the command of step 0 closes the loop first), no
   missed deadline at the start: the lockstep numbers until the real-time plant's deadlines
   start, after its warm-up.
2. Paced lockstep at real-time factor 1: simulated time follows the wall clock, never a missed
   deadline; /plant/status reports the achieved factor.
3. Clean stops: SIGINT and SIGTERM to each node in each mode end it within 2 s with exit code
   0, its summary line, no traceback; the plant 20 times in a loop.
(The real ros2 command line against a paced graph is test_readme_watching's: the guide's lines
against run_stack's kept graph, a paced one.)
"""

from __future__ import annotations

import os
import re
import signal
import time
import warnings

import pytest

rclpy = pytest.importorskip('rclpy')

from graph_probe import GraphProbe  # noqa: E402
from stop_time import STOP_S, assert_stopped_in_time  # noqa: E402

from qg_common.scenario import load_scenario  # noqa: E402
from qg_msgs.msg import PlantStatus  # noqa: E402
from qg_plant_sim.node import MAX_LAG_S, PLANT_STATUS_TOPIC, STATUS_PERIOD_S  # noqa: E402
from qg_stack.closed_loop import simulate  # noqa: E402
from qg_stack.processes import ProcessGroup, ros_params, wait_until  # noqa: E402
from qg_stack.run_scenario import write_run_scenario  # noqa: E402

pytestmark = pytest.mark.integration

STARTS = 3                   # starts per mode in the handshake test
PLANT_STOPS = 20             # the loop test of the plant's clean stop
DEADLINES_FROM = re.compile(r'deadlines from step (\d+)')
MODES = {'realtime': dict(mode='realtime'),
         'paced': dict(mode='lockstep', real_time_factor=1.0),
         'lockstep': dict(mode='lockstep')}


class LiveProbe(GraphProbe):
    def __init__(self, domain_id: int) -> None:
        super().__init__(domain_id)
        self.status = []
        self.node.create_subscription(PlantStatus, PLANT_STATUS_TOPIC, self.status.append, 10)


@pytest.fixture
def long_run(tmp_path):
    return write_run_scenario(tmp_path / 'long.yaml', cycles=1000)


def start_graph(group, scenario_file, plant_mode, **controller_args):
    """Controller (waiting for the probe on /tracking_error, so step 0 is seen) and plant."""
    controller_args.setdefault('min_error_subscribers', 1)
    controller = group.start('qg_controller.node', *ros_params(
        scenario_file=str(scenario_file), mode='proposed', **controller_args), name='controller')
    plant = group.start('qg_plant_sim.node', *ros_params(scenario_file=str(scenario_file),
                                                         **MODES[plant_mode]), name='plant')
    return controller, plant


def before_loop_closed(errors) -> bool:
    """The alarm or the limit within the first 20 steps: the start, not the machine's load."""
    return any((m.mode == 'stopped' or m.current_limited) and m.step < 20 for m in errors)


def assert_clean_stop(process, sig, what, codes=(0,)):
    started = time.monotonic()
    process.proc.send_signal(sig)
    try:
        code = process.proc.wait(timeout=STOP_S + 3)
    except Exception:  # noqa: BLE001
        code = None
    took = time.monotonic() - started
    log = process.log()
    assert code in codes, f'{what}: exit {code}\n{log[-3000:]}'
    assert_stopped_in_time(took, what)
    assert 'Traceback' not in log and 'RCLError' not in log, f'{what}\n{log[-3000:]}'
    return took, log


@pytest.mark.parametrize('plant_mode', ['realtime', 'paced'])
def test_start_handshake_no_alarm_no_zero_commands(ros_processes, long_run, plant_mode):
    # The lockstep numbers of the same scenario: a paced run is them throughout, a real-time
    # one until its deadlines start (its warm-up is paced lockstep).
    lockstep_error_m = simulate(load_scenario(long_run), 'proposed', steps=1500).error_m
    for attempt in range(STARTS):
        probe = LiveProbe(ros_processes.domain_id)
        try:
            controller, plant = start_graph(ros_processes, long_run, plant_mode)
            assert probe.spin_until(lambda p=probe: len(p.errors) >= 1500, 40.0), plant.log()[-2000:]
            errors = [probe.errors[k] for k in sorted(probe.errors)]
            assert errors[0].step == 0, f'attempt {attempt}: first step {errors[0].step}'
            lockstep_steps = len(errors)
            if plant_mode == 'realtime':
                warm = DEADLINES_FROM.search(plant.log())
                assert warm, plant.log()[-2000:]
                # Deadlines from step N: the commands of steps 0..N came in lockstep, so the
                # samples up to N + 1 are lockstep's; at least the default 50 commands.
                assert int(warm.group(1)) >= 49, warm.group(0)
                lockstep_steps = min(int(warm.group(1)) + 2, len(errors))
            assert [m.error_m for m in errors[:lockstep_steps]] == \
                list(lockstep_error_m[:lockstep_steps]), f'attempt {attempt}'
            stopped = [m.step for m in errors if m.mode == 'stopped']
            limited = [m.step for m in errors if m.current_limited]
            worst = max(abs(m.error_m) for m in errors)
            degraded = bool(stopped or limited or worst >= 20e-6)
            if plant_mode == 'realtime' and degraded and before_loop_closed(errors):
                raise AssertionError(f'attempt {attempt}: alarm or limit before the loop closed')
            if plant_mode == 'paced' or not degraded:
                assert not stopped, f'attempt {attempt}: alarm at steps {stopped[:5]}'
                assert not limited, f'attempt {attempt}: current limit at steps {limited[:5]}'
                assert worst < 20e-6, f'attempt {attempt}: |e| up to {worst * 1e6:.2f} um'
                assert 'following error' not in controller.log()
            # After the warm-up, in real time: a machine that cannot keep the 1 ms deadlines
            # (late samples, held commands: a real following error of the plant) may show
            # errors, clips or the alarm; then the plant must have counted missed deadlines,
            # and the controller's stop is its documented alarm exit (4).
            codes = (0, 4) if stopped else (0,)
            assert_clean_stop(plant, signal.SIGINT, f'{plant_mode} attempt {attempt} plant')
            assert_clean_stop(controller, signal.SIGINT,
                              f'{plant_mode} attempt {attempt} controller', codes)
            if plant_mode == 'realtime' and degraded:
                missed = re.search(r'real time: \d+ steps, (\d+) missed deadlines', plant.log())
                assert missed and int(missed.group(1)) > 0, plant.log()[-2000:]
            if plant_mode == 'paced':
                assert ', 0 missed deadlines' in plant.log()
        finally:
            probe.close()
            for p in list(ros_processes.processes):
                p.stop()
            ros_processes.processes.clear()


def test_paced_lockstep_holds_the_wall_clock(ros_processes, long_run):
    probe = LiveProbe(ros_processes.domain_id)
    try:
        controller, plant = start_graph(ros_processes, long_run, 'paced')
        assert probe.spin_until(lambda: len(probe.status) >= 6, 30.0), plant.log()[-2000:]
        running = [s for s in probe.status[2:] if s.step > 0]
        assert running, [s.step for s in probe.status]
        # Never ahead of the wall clock; behind it only when the machine cannot keep up (a
        # loaded 2-core machine runs the free lockstep loop below 1x).
        floor = 0.9 if os.getloadavg()[0] < os.cpu_count() else 0.1
        for s in running:
            # One second's factor may exceed 1 while the plant catches up a lag (at most
            # MAX_LAG_S of it: beyond that it drops the lag instead); the run's may not.
            assert 0.0 < s.real_time_factor <= 1.0 + MAX_LAG_S / STATUS_PERIOD_S + 0.01, s
            assert s.real_time_factor_run <= 1.01, s
            assert s.missed_deadlines == 0 and s.target_real_time_factor == 1.0
        # Behind the wall clock over the run only as far as the machine's load explains (one
        # second may dip lower: a neighbour's burst on a 2-core machine).
        assert floor <= running[-1].real_time_factor_run, running[-1]
        took, log = assert_clean_stop(plant, signal.SIGTERM, 'paced plant')
        m = re.search(r'lockstep: (\d+) steps, 0 missed deadlines.*real-time factor ([\d.]+)', log)
        assert m and floor * 0.9 <= float(m.group(2)) <= 1.01, log[-1000:]
        assert_clean_stop(controller, signal.SIGTERM, 'controller')
    finally:
        probe.close()


@pytest.mark.parametrize('plant_mode', ['realtime', 'paced', 'lockstep'])
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_each_node_stops_cleanly(ros_processes, long_run, plant_mode, sig):
    probe = LiveProbe(ros_processes.domain_id)
    try:
        controller, plant = start_graph(ros_processes, long_run, plant_mode)
        assert probe.spin_until(lambda: len(probe.errors) >= 200, 30.0), plant.log()[-2000:]
        # The controller first: the plant must then report the loss, not die.
        first, second = (controller, plant) if sig == signal.SIGINT else (plant, controller)
        # In real time on a loaded machine the controller's alarm may latch (late samples, held
        # commands): then its documented exit code is 4; the stop must be clean either way.
        codes = {'controller': (0, 4) if plant_mode == 'realtime' else (0,), 'plant': (0,)}
        assert_clean_stop(first, sig, f'{plant_mode} {first.name}', codes[first.name])
        _, log = assert_clean_stop(second, sig, f'{plant_mode} {second.name}', codes[second.name])
        if second is plant:
            assert re.search(r'(real time|lockstep): \d+ steps, \d+ missed deadlines', log), log
    finally:
        probe.close()


def fresh_start(log_dir, scenario_file, mode):
    """A graph on a domain of its own, its probe first (the controller waits for it)."""
    log_dir.mkdir(parents=True)
    group = ProcessGroup(log_dir)
    probe = LiveProbe(group.domain_id)
    controller, plant = start_graph(group, scenario_file, mode)
    return group, probe, controller, plant


def test_plant_stops_cleanly_in_a_loop(tmp_path, long_run):
    """The intermittent race: start, first samples answered, SIGINT, exit 0 within 2 s, 20 times
    (alternately real time and paced lockstep; a fresh controller each time, at step 0).

    Each start on a domain of its own: on the domain the last graph had just left, a start was
    at times deaf both ways (both readers matched, nothing heard, readers made again no
    better; 3 of 20 once, in a fresh-clone CI run on the shared machine), a fault of the start
    (the closing note of the deaf start), not of the stop this test is about."""
    times = []
    failed_starts = []
    remade = []
    for i in range(PLANT_STOPS):
        mode = 'realtime' if i % 2 else 'paced'
        group, probe, controller, plant = fresh_start(tmp_path / f'start_{i}', long_run, mode)
        try:
            if not wait_until(lambda p=plant: 'loop closed' in p.log(), 30.0):
                # A deaf start the nodes could not mend (qg_common.deaf_start): reported and
                # started again; a third fails.
                failed_starts.append(f'start {i} ({mode}):\n{plant.log()[-1500:]}\n'
                                     f'{controller.log()[-1500:]}')
                assert len(failed_starts) <= 2, '\n'.join(failed_starts)
                warnings.warn(f'a start whose loop did not close, started again: '
                              f'{failed_starts[-1]}', stacklevel=1)
                probe.close()
                group.stop_all()
                group, probe, controller, plant = fresh_start(tmp_path / f'start_{i}_again',
                                                              long_run, mode)
                assert wait_until(lambda p=plant: 'loop closed' in p.log(), 60.0), \
                    plant.log() + controller.log()
            assert probe.spin_until(lambda p=probe: len(p.errors) >= 20, 30.0), \
                plant.log()[-2000:]
            remade += [f'start {i} ({mode}): {line}' for p in (plant, controller)
                       for line in p.log().splitlines() if 'subscription made again' in line]
            took, _ = assert_clean_stop(plant, signal.SIGINT, f'plant stop {i} ({mode})')
            times.append(took)
            controller.stop(signal.SIGTERM)
        finally:
            probe.close()
            group.stop_all()
    print(f'plant stops: max {max(times):.3f} s, mean {sum(times) / len(times):.3f} s; '
          f'{len(failed_starts)} start(s) started again, {len(remade)} subscription(s) made '
          'again' + ''.join(f'\n  {r}' for r in remade))
