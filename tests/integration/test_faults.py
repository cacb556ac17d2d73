"""The nodes under faults, as real processes over DDS (each test on its own ROS_DOMAIN_ID).

1. The controller killed (SIGKILL) mid-run in lockstep: the plant does not step, reports the
   loss after command_timeout_s and waits for a new controller (which takes over at the
   plant's step, with the last step injection and a fresh PID) or exits with code 3.
2. The recorder stopped by SIGINT or SIGTERM mid-run: the bag opens and holds every step
   from the first, contiguous; the run goes on unaffected.
3. Bad messages (NaN / inf, a future step, an old or repeated step) into a running plant and
   a running controller: dropped with a log line, the node runs on, the numbers are those of
   the undisturbed run.
4. Bad parameter sets from outside (the SetParameters services, as ``ros2 param set``) and on
   the command line: refused with a reason, the old values stay.
5. The current limit holds at the maximum injection, and the following-error limit stops the
   motion of a jammed axis (0 A from then on, latched, exit code 4).
"""

from __future__ import annotations

import math
import os
import re
import signal
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from graph_probe import GraphProbe  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402

from qg_common.qos import loop_qos  # noqa: E402
from qg_common.scenario import load_scenario  # noqa: E402
from qg_common.stamps import step_stamp  # noqa: E402
from qg_common.topics import (  # noqa: E402
    CURRENT_COMMAND_TOPIC,
    ENCODER_TOPIC,
    TRACKING_ERROR_TOPIC,  # noqa: E402
)
from qg_controller.design import design_from_scenario  # noqa: E402
from qg_controller.feedback import parallel_pid  # noqa: E402
from qg_controller.law import Controller  # noqa: E402
from qg_controller.step_injection import StepInjection as CoreInjection  # noqa: E402
from qg_controller.step_injection import StepInjectionSet as CoreInjectionSet  # noqa: E402
from qg_msgs.msg import CurrentCommand, EncoderSample  # noqa: E402
from qg_plant_sim.factory import simulator_from_scenario  # noqa: E402
from qg_recording.bag import read_tracking_error  # noqa: E402
from qg_stack.closed_loop import simulate  # noqa: E402
from qg_stack.processes import ros_params, wait_until  # noqa: E402
from qg_stack.run_scenario import write_run_scenario  # noqa: E402

pytestmark = pytest.mark.integration

STEPS = 2000                     # the whole reference: reversals at 0.5, 1.0 and 1.5 s
LONG_CYCLES = 10                 # runs in which a controller is killed mid-run
LONG_STEPS = 1000 * LONG_CYCLES


def long_scenario(tmp_path):
    """The default scenario with LONG_CYCLES of the reference, and its file for the nodes."""
    path = write_run_scenario(tmp_path / 'long.yaml', cycles=LONG_CYCLES)
    return load_scenario(path), path
TS = 1e-3
PAPER_INJECTION = (0.009, 0.1379)   # to-negative (tau_s, g_s) of the paper's simulation
TO_POSITIVE = (0.004, 0.2)          # one for the other direction, so a level is always held
TIMEOUT_S = 2.0                     # command_timeout_s of the plant (also before its start)
EXIT_TIMEOUT_S = 5.0                # the default: discovery on a busy machine may take seconds


@pytest.fixture(scope='module')
def scenario():
    return load_scenario()


# -- helpers ------------------------------------------------------------------------------------

class FaultProbe(GraphProbe):
    """The graph probe, plus /encoder and /current_command seen, and the parameter services."""

    observed = {TRACKING_ERROR_TOPIC: 1, ENCODER_TOPIC: 1, CURRENT_COMMAND_TOPIC: 1}

    def __init__(self, domain_id: int) -> None:
        super().__init__(domain_id)
        self.encoder_steps = []               # every sample's step, in arrival order
        self.commands = {}                    # step -> current of the first command seen
        self.node.create_subscription(EncoderSample, ENCODER_TOPIC,
                                      lambda m: self.encoder_steps.append(m.step), loop_qos())
        self.command_sub = self.node.create_subscription(
            CurrentCommand, CURRENT_COMMAND_TOPIC, self._on_command, loop_qos())

    def wait_for_controller(self, timeout: float = 30.0) -> bool:
        """Both of the controller's topics matched on this side (no first message lost)."""
        return self.spin_until(lambda: self.error_sub.get_publisher_count() > 0
                               and self.command_sub.get_publisher_count() > 0, timeout)

    def _on_command(self, msg: CurrentCommand) -> None:
        self.commands.setdefault(msg.step, msg.current_a)

    def has_steps(self, steps: int) -> bool:
        """/tracking_error and /current_command of every step 0 .. steps - 1 seen."""
        return (len(self.errors) >= steps and len(self.commands) >= steps
                and all(k in self.errors and k in self.commands for k in range(steps)))

    def describe(self) -> str:
        def span(keys):
            return f'{len(keys)} steps {min(keys)}..{max(keys)}' if keys else 'none'
        return (f'\nprobe: /tracking_error {span(self.errors)}, /current_command '
                f'{span(self.commands)}, /encoder {span(self.encoder_steps)}')



INJECTION_PARAMETERS = ['step_injection.to_negative.tau_s', 'step_injection.to_negative.g_s_a',
                        'step_injection.to_positive.tau_s', 'step_injection.to_positive.g_s_a']


LOST_WAITING = re.compile(r'no current command for step (\d+) in [\d.]+ s: controller lost; '
                          r'waiting for a new one')


def log_of(process) -> str:
    return process.log_path.read_text()


def core_injections(to_negative=None, to_positive=None) -> CoreInjectionSet:
    return CoreInjectionSet(to_positive and CoreInjection(*to_positive),
                            to_negative and CoreInjection(*to_negative))


def restarted_run(scenario, mode, injections, restart_step, steps):
    """The run the graph must give: controller A up to restart_step - 1, then a fresh B."""
    plant = simulator_from_scenario(scenario)
    a = Controller(scenario, mode, step_injections=injections)
    b = Controller(scenario, mode, step_injections=injections)
    outs = []
    for k in range(steps):
        out = (a if k < restart_step else b).update(k, plant.encoder_position_m)
        plant.step(out.current_total_a)
        outs.append(out)
    return outs


# -- 1. the controller killed mid-run -----------------------------------------------------------

def test_killed_controller_plant_waits_and_a_restarted_one_takes_over(ros_processes, tmp_path):
    # A run long enough that the kill lands mid-run even on an idle machine (the loop runs at
    # several kHz there): LONG_CYCLES of the reference, read by every node from one file.
    scenario, scenario_file = long_scenario(tmp_path)
    STEPS = LONG_STEPS  # noqa: N806 - the run length of this test
    probe = FaultProbe(ros_processes.domain_id)
    # No stop_after_steps: the second controller is asked for its parameters after the run.
    common = dict(mode='proposed', wait_for_step_injection=True, min_command_subscribers=2,
                  min_error_subscribers=1, scenario_file=str(scenario_file))
    try:
        # A tuner's result, published before any controller and kept alive (transient local).
        probe.publish_injection('fault test', to_negative=PAPER_INJECTION,
                                to_positive=TO_POSITIVE)
        first = ros_processes.start('qg_controller.node', *ros_params(**common),
                                    name='controller_a')
        assert probe.wait_for_controller(), log_of(first)
        plant = ros_processes.start('qg_plant_sim.node', *ros_params(
            stop_after_steps=STEPS, command_timeout_s=TIMEOUT_S, on_controller_loss='wait',
            min_encoder_subscribers=2, scenario_file=str(scenario_file)), name='plant')
        # Kill mid-run (the probe lags the loop: the plant is further on by then).
        assert probe.spin_until(lambda: len(probe.errors) >= 300, 120), log_of(plant)
        os.killpg(first.proc.pid, signal.SIGKILL)
        killed_at = time.monotonic()
        assert first.wait(timeout=10) == -signal.SIGKILL

        assert probe.spin_until(lambda: LOST_WAITING.search(log_of(plant)), 30), log_of(plant)
        reported_after = time.monotonic() - killed_at
        reported = int(LOST_WAITING.search(log_of(plant)).group(1))
        # The plant goes on re-sending that sample, not stepping; the probe, which lags the loop
        # on a loaded machine, catches up with it.
        assert probe.spin_until(lambda: probe.encoder_steps.count(reported) >= 3, 60), \
            log_of(plant) + probe.describe()
        at = max(probe.encoder_steps)
        assert at == reported, log_of(plant) + probe.describe()       # re-sent, never advanced
        assert reported_after >= TIMEOUT_S - 0.05      # command_timeout_s after the last command
        assert plant.alive() and at < STEPS - 400, f'killed at step {at}: too late a kill'

        second = ros_processes.start('qg_controller.node', *ros_params(**common),
                                     name='controller_b')
        assert probe.spin_until(lambda: STEPS - 1 in probe.errors
                                and probe.encoder_steps[-1] == STEPS, 120), \
            log_of(plant) + log_of(second)
        assert plant.wait(timeout=30) == 0, log_of(plant)
        params = probe.controller_parameters(INJECTION_PARAMETERS)
        assert second.stop(signal.SIGINT) == 0, log_of(second)
    finally:
        probe.close()

    plant_log, second_log = log_of(plant), log_of(second)
    assert f'commands resumed at step {at}' in plant_log, plant_log
    assert f'joining the run at step {at}' in second_log, second_log
    assert 'step injection from fault test applied before the first sample' in second_log
    assert params == {'step_injection.to_negative.tau_s': PAPER_INJECTION[0],
                      'step_injection.to_negative.g_s_a': PAPER_INJECTION[1],
                      'step_injection.to_positive.tau_s': TO_POSITIVE[0],
                      'step_injection.to_positive.g_s_a': TO_POSITIVE[1]}
    # The plant resumed exactly where it was: each step in order to the end, none skipped
    # (a step seen several times in a row is the plant re-sending the sample it waits on).
    steps_seen = [s for i, s in enumerate(probe.encoder_steps)
                  if i == 0 or s != probe.encoder_steps[i - 1]]
    assert steps_seen == list(range(steps_seen[0], STEPS + 1)) and steps_seen[0] < at

    # B started at the plant's step with its PID at rest: its first feedback current is the
    # first output of a fresh PID for that error.
    first_b = probe.errors[at]
    fresh = parallel_pid(design_from_scenario(scenario))   # the controller's own form
    assert first_b.current_feedback_a == fresh.step(first_b.error_m)
    # B had the tuner's injection (and applied it: the numbers below include it).
    injections = core_injections(to_negative=PAPER_INJECTION, to_positive=TO_POSITIVE)
    expected = restarted_run(scenario, 'proposed', injections, at, STEPS)
    got = [probe.errors[k] for k in range(STEPS) if k in probe.errors]
    missing = [k for k in range(STEPS) if k not in probe.errors]
    # A's last messages may have died with it; B's first may miss a probe whose reader matched
    # B's writer after the writer matched it (what B's start waits on). Seen once under the
    # suite's load: 49 lost, where that run did not say (this one names them). None elsewhere.
    assert len([k for k in missing if k < at]) <= 5, missing[:20]
    joined = [k for k in missing if k >= at]
    assert joined == list(range(at, at + len(joined))), joined[:20]
    for msg in got:
        out = expected[msg.step]
        assert (msg.error_m, msg.current_total_a) == (out.error_m, out.current_total_a), msg.step
        assert msg.current_step_injection_a == out.current_step_injection_a
    # The physics of the restart: lockstep froze the plant, so nothing moved while no controller
    # ran; but B's integrator starts from zero where A's held the current that cancelled the
    # injected square-wave level (+-g_s / 2: -0.1 A from 4 ms, +0.069 A from 0.509 s, ...; the
    # friction itself is compensated by the table), so after the restart the error departs from
    # the uninterrupted run by a transient of a few tenths of a um, which B's own integrator
    # removes within ~0.3 s (the 25 Hz loop).
    uninterrupted = simulate(scenario, 'proposed', steps=STEPS, step_injections=injections)
    deviation = np.array([o.error_m for o in expected]) - uninterrupted.error_m
    assert np.all(deviation[:at] == 0.0)
    assert 0.1e-6 < np.abs(deviation[at:]).max() < 2e-6
    assert np.abs(deviation[-100:]).max() <= 2e-9     # gone at the end of the run


def test_killed_controller_plant_exits_non_zero(ros_processes):
    probe = FaultProbe(ros_processes.domain_id)
    try:
        controller = ros_processes.start('qg_controller.node', *ros_params(
            mode='conventional', min_command_subscribers=2))
        assert probe.wait_for_controller(), log_of(controller)
        plant = ros_processes.start('qg_plant_sim.node', *ros_params(
            stop_after_steps=LONG_STEPS, command_timeout_s=EXIT_TIMEOUT_S,
            on_controller_loss='exit', min_encoder_subscribers=2))
        assert probe.spin_until(lambda: len(probe.errors) >= 300, 120), log_of(plant)
        os.killpg(controller.proc.pid, signal.SIGKILL)
        killed_at = time.monotonic()
        assert probe.spin_until(lambda: not plant.alive(), 30), log_of(plant)
        exited_after = time.monotonic() - killed_at
        probe.spin_until(lambda: False, 0.2)
    finally:
        probe.close()
    assert plant.wait(timeout=10) == 3, log_of(plant)
    log = log_of(plant)
    lost = re.search(r'no current command for step (\d+) in [\d.]+ s: controller lost; exiting', log)
    assert lost, log
    at = int(lost.group(1))
    # The plant stood at that step (it re-sent it, never advanced); a loaded probe may lag behind.
    assert max(probe.encoder_steps) <= at, log
    assert 'Traceback' not in log
    assert exited_after >= EXIT_TIMEOUT_S - 0.05 and 300 <= at < LONG_STEPS
    steps_seen = [s for i, s in enumerate(probe.encoder_steps)    # never stepped past it
                  if i == 0 or s != probe.encoder_steps[i - 1]]
    assert steps_seen == list(range(steps_seen[0], at + 1))


# -- 2. the recorder stopped mid-run ------------------------------------------------------------

@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_recorder_signalled_mid_run_leaves_a_complete_bag(ros_processes, scenario, tmp_path, sig):
    bag = tmp_path / 'bag'
    probe = GraphProbe(ros_processes.domain_id)
    try:
        # No idle timeout: the recorder ends by the signal only.
        graph = probe.graph(ros_processes, steps=STEPS, bag=bag, recorder_idle_timeout_s=None)

        def recorder_matched() -> None:
            assert probe.spin_until(lambda: '/tracking_error: matched 1 publisher'
                                    in log_of(graph.recorder), 60), log_of(graph.recorder)
        graph.start(before_plant=recorder_matched)
        recorder, plant = graph.recorder, graph.plant
        assert probe.spin_until(lambda: len(probe.errors) >= 800, 120), log_of(plant)
        recorder.proc.send_signal(sig)
        seen_at_signal = len(probe.errors)
        assert recorder.wait(timeout=30) == 0, log_of(recorder)
        # The graph does not depend on the recorder: the run goes on to the end, unchanged.
        graph.wait_plant(timeout_s=120)
        graph.finish().check('plant', 'controller')
        assert probe.spin_until(lambda: len(probe.errors) >= STEPS and all(
            k in probe.errors for k in range(STEPS)), 30), log_of(plant)
    finally:
        probe.close()
    log = log_of(recorder)
    assert 'Traceback' not in log

    # Each topic of the bag holds every message from its first up to where the recorder was:
    # contiguous steps, nothing missing, the run's values. (Not all topics end at the same step:
    # on a busy machine one DDS reader of the recorder may lag the others by hundreds of steps,
    # seen here: /encoder up to step 218 while /tracking_error was at 801, and the recorder
    # closes with what DDS holds then.)
    trace = read_tracking_error(bag)
    steps = trace.step.tolist()
    assert steps == list(range(len(steps))), 'not contiguous from step 0'
    # (After the signal it takes what DDS already holds, for at most 5 s: a recorder lagging
    # the loop may so reach the end of this short run.)
    assert 100 <= len(steps) <= STEPS, (seen_at_signal, len(steps), log)
    assert f'/tracking_error: recorded {len(steps)} of {len(steps)} published ' \
           f'(steps 0..{len(steps) - 1}, 0 missing)' in log, log
    assert ', 0 missing' in log.splitlines()[-1], log
    offline = simulate(scenario, 'conventional', steps=STEPS)
    np.testing.assert_array_equal(trace.error_m, offline.error_m[:len(steps)])
    np.testing.assert_array_equal([probe.errors[k].error_m for k in range(STEPS)], offline.error_m)
    with AnyReader([bag]) as reader:
        for topic in ('/encoder', '/clock', '/current_command'):
            connections = [c for c in reader.connections if c.topic == topic]
            assert connections, topic
            messages = list(reader.messages(connections))
            assert messages, (topic, log)
            if topic != '/clock':
                got = [reader.deserialize(raw, c.msgtype).step for c, _, raw in messages]
                # A plant that hears no command in time re-sends its sample (lockstep), and the
                # recorder keeps what was published: a repeat of the step before is real traffic
                # (the log counts it), a gap or a step back is not.
                distinct = [k for i, k in enumerate(got) if i == 0 or k != got[i - 1]]
                assert distinct == list(range(got[0], got[0] + len(distinct))), (topic, log)


# -- 3. bad messages ----------------------------------------------------------------------------

class _Driver:
    """An in-test node on its own context that plays one side of the loop."""

    def __init__(self, domain_id: int, name: str) -> None:
        from rclpy.executors import SingleThreadedExecutor
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate, timeout: float, every=None) -> bool:
        last = [time.monotonic()]

        def spun() -> bool:
            self.executor.spin_once(timeout_sec=0.01)
            if every is not None and time.monotonic() - last[0] > 0.3:
                last[0] = time.monotonic()
                every()
            return predicate()
        return wait_until(spun, timeout, interval=0.0)

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


# (DropReporter itself: tests/unit/test_drop_reporter.py.)

BAD_AT = 100          # the step at which the bad messages come
SHORT = 300           # steps of the bad-message runs


class ControllerDriver(_Driver):
    """Plays the controller for a real plant: the core law answers each sample; at BAD_AT bad
    commands come first, on the same publisher (so in this order, before the real one)."""

    def __init__(self, domain_id: int, scenario) -> None:
        super().__init__(domain_id, 'fault_controller_driver')
        self.law = Controller(scenario, 'conventional')
        self.answers = {}
        self.samples = {}
        self.pub = self.node.create_publisher(CurrentCommand, CURRENT_COMMAND_TOPIC, loop_qos(10))
        self.sub = self.node.create_subscription(EncoderSample, ENCODER_TOPIC, self.on_sample,
                                                 loop_qos())

    def command(self, step: int, current: float) -> None:
        msg = CurrentCommand()
        msg.header.stamp = step_stamp(step, TS)
        msg.step = step
        msg.current_a = current
        self.pub.publish(msg)

    def on_sample(self, msg: EncoderSample) -> None:
        k = msg.step
        if k in self.answers:                      # re-sent by the plant: answer again
            self.command(k, self.answers[k])
            return
        if k >= SHORT:
            self.samples.setdefault(k, msg.position_m)
            return
        self.samples[k] = msg.position_m
        current = self.law.update(k, msg.position_m).current_total_a
        if k == BAD_AT:
            self.command(k, float('nan'))                   # NaN current
            self.command(k, float('-inf'))                  # -inf current
            self.command(k + 1, 1.0)                        # a step in the future
            self.command(k - 1, 7.0)                        # an old step, another current
            self.command(k - 1, self.answers[k - 1])        # the last command again (benign)
        self.answers[k] = current
        self.command(k, current)


def test_plant_drops_bad_commands_and_runs_on(ros_processes, scenario):
    driver = ControllerDriver(ros_processes.domain_id, scenario)
    try:
        plant = ros_processes.start('qg_plant_sim.node', *ros_params(stop_after_steps=SHORT))
        assert driver.spin_until(lambda: SHORT in driver.samples, 60), log_of(plant)
        assert plant.wait(timeout=30) == 0, log_of(plant)
    finally:
        driver.close()
    log = log_of(plant)
    assert f'dropped a non-finite current command for step {BAD_AT} (nan A) while at step ' \
           f'{BAD_AT}' in log, log
    assert f'dropped a non-finite current command for step {BAD_AT} (-inf A)' in log
    assert f'dropped a command for step {BAD_AT + 1} while at step {BAD_AT} (a step the ' \
           'plant has not sampled yet)' in log
    assert f'dropped a command for step {BAD_AT - 1} while at step {BAD_AT} (a step already ' \
           'done' in log
    dropped = int(log.split('dropped commands: ')[1].split(')')[0])
    assert dropped >= 5 and 'Traceback' not in log     # (+1 if discovery made it re-send 0)
    # Nothing of them reached the stage: the positions are those of the undisturbed run.
    offline = simulate(scenario, 'conventional', steps=SHORT + 1)
    assert [driver.samples[k] for k in range(SHORT + 1)] == list(offline.position_m)


class PlantDriver(_Driver):
    """Plays the plant for a real controller (the core simulator, lockstep); bad samples come on
    the same publisher around step BAD_AT."""

    def __init__(self, domain_id: int, scenario) -> None:
        super().__init__(domain_id, 'fault_plant_driver')
        self.sim = simulator_from_scenario(scenario)
        self.commands = {}
        self.duplicates = []
        self.pub = self.node.create_publisher(EncoderSample, ENCODER_TOPIC, loop_qos(10))
        self.sub = self.node.create_subscription(CurrentCommand, CURRENT_COMMAND_TOPIC,
                                                 self.on_command, loop_qos())

    def sample(self, step: int, position_m: float) -> None:
        msg = EncoderSample()
        msg.header.stamp = step_stamp(step, TS)
        msg.step = step
        msg.position_m = position_m
        msg.resolution_m = 1e-9
        self.pub.publish(msg)

    def current_sample(self) -> None:
        self.sample(self.sim.step_index, self.sim.encoder_position_m)

    def on_command(self, msg: CurrentCommand) -> None:
        k = msg.step
        if k in self.commands or k != self.sim.step_index:
            self.duplicates.append((k, msg.current_a))
            return
        self.commands[k] = msg.current_a
        if k == BAD_AT:
            x = self.sim.encoder_position_m
            self.sample(k, x + 1e-6)                         # the same step, another position
            self.sample(k, x)                                # the same sample again (a re-send)
            self.sample(k - 50, 0.0)                         # an old step
            self.sample(10**6, 0.0)                          # a step far ahead
        self.sim.step(msg.current_a)
        if self.sim.step_index == BAD_AT:
            self.sample(BAD_AT, float('nan'))                # NaN, then the real sample
            self.sample(BAD_AT, float('inf'))
        if self.sim.step_index < SHORT:
            self.current_sample()


def test_controller_drops_bad_samples_and_runs_on(ros_processes, scenario):
    driver = PlantDriver(ros_processes.domain_id, scenario)
    try:
        controller = ros_processes.start('qg_controller.node', *ros_params(
            mode='conventional', stop_after_steps=SHORT - 1))
        # Like the plant: send sample 0 until it is answered (discovery may lose the first).
        assert driver.spin_until(lambda: 0 in driver.commands, 60,
                                 every=lambda: 0 not in driver.commands and driver.current_sample()
                                 ), log_of(controller)
        assert driver.spin_until(lambda: SHORT - 1 in driver.commands, 60), log_of(controller)
        assert controller.wait(timeout=30) == 0, log_of(controller)
    finally:
        driver.close()
    log = log_of(controller)
    assert f'dropped a non-finite encoder sample at step {BAD_AT} (nan m)' in log, log
    assert f'dropped a non-finite encoder sample at step {BAD_AT} (inf m)' in log
    assert f'dropped a repeated sample for step {BAD_AT} with another position' in log
    assert f'dropped an old sample for step {BAD_AT - 50}: already at step {BAD_AT}' in log
    assert f'dropped a sample for step {10**6} while at step {BAD_AT} (expected ' \
           f'{BAD_AT + 1})' in log
    assert 'Traceback' not in log
    # The re-sent sample got the same answer again; nothing else was answered twice.
    assert [d for d in driver.duplicates if d[0] != 0] == [(BAD_AT, driver.commands[BAD_AT])]
    offline = simulate(scenario, 'conventional', steps=SHORT)
    assert [driver.commands[k] for k in range(SHORT)] == list(offline.current_total_a)


# -- 4. bad parameters --------------------------------------------------------------------------

def test_bad_parameter_sets_are_refused_and_old_values_stay(ros_processes, scenario):
    limit = scenario.controller.current_limit_a
    probe = FaultProbe(ros_processes.domain_id)
    try:
        controller = ros_processes.start('qg_controller.node', *ros_params(mode='proposed'))
        assert probe.wait_for_controller(), log_of(controller)
        # An integer for a double, as ``ros2 param set`` sends ``1``: accepted as 1.0; ``-1``
        # then refused for its range, which the reason names.
        (as_integer,) = probe.set_parameters(step_injection__to_negative__tau_s=1)
        assert as_integer.successful, as_integer.reason
        assert probe.controller_parameters(['step_injection.to_negative.tau_s']) == \
            {'step_injection.to_negative.tau_s': 1.0}
        (negative,) = probe.set_parameters(step_injection__to_negative__tau_s=-1)
        assert not negative.successful and 'Min: 0.0, Max: 10.0' in negative.reason, negative.reason
        good = probe.set_parameters(step_injection__to_negative__tau_s=0.009,
                                    step_injection__to_negative__g_s_a=0.1379)
        assert [r.successful for r in good] == [True, True], good
        (offset,) = probe.set_parameters(friction_table_time_offset_s=0.0005)   # settable live
        assert offset.successful, offset.reason
        before = probe.controller_parameters(INJECTION_PARAMETERS + ['mode', 'step_waveform',
                                                                     'following_error_limit_m',
                                                                     'friction_table_time_offset_s'])
        refused = {
            'NaN g_s': ({'step_injection__to_negative__g_s_a': math.nan}, 'g_s_a'),
            'inf g_s': ({'step_injection__to_positive__g_s_a': -math.inf}, 'g_s_a'),
            'negative tau_s': ({'step_injection__to_negative__tau_s': -0.001}, 'tau_s'),
            '|g_s| over the limit': ({'step_injection__to_negative__g_s_a': 1.01 * limit},
                                     str(limit)),
            'string tau_s': ({'step_injection__to_negative__tau_s': '0.01'}, 'type'),
            'unknown mode': ({'mode': 'turbo'}, 'mode must be one of'),
            'mode of the wrong type': ({'mode': 2}, 'type'),
            'read-only waveform': ({'step_waveform': 'step'}, 'read-only'),
            'read-only following-error limit': ({'following_error_limit_m': 0.0}, 'read-only'),
            'read-only scenario': ({'scenario_file': '/tmp/x.yaml'}, 'read-only'),
            'time offset above 10 ms': ({'friction_table_time_offset_s': 0.011}, 'Max: 0.01'),
            'negative time offset': ({'friction_table_time_offset_s': -0.001}, 'Min: 0.0'),
        }
        for what, (values, why) in refused.items():
            (result,) = probe.set_parameters(**values)
            assert not result.successful, what
            assert why in result.reason and '\n' not in result.reason, (what, result.reason)
        # All or nothing: a good tau_s with a bad g_s leaves both.
        (result,) = probe.set_parameters(atomically=True,
                                         step_injection__to_negative__tau_s=0.02,
                                         step_injection__to_negative__g_s_a=2 * limit)
        assert not result.successful and result.reason
        # A bad tuner result on the topic is refused as well (no core value holds a NaN).
        bad = probe.injection_message('bad tuner', to_negative=(0.0, 0.1))
        bad.injections[0].tau_s = math.nan
        probe.injection_pub.publish(bad)
        assert probe.spin_until(lambda: 'rejected the step injection from bad tuner' in
                                log_of(controller), 20), log_of(controller)
        after = probe.controller_parameters(list(before))
        assert controller.alive(), log_of(controller)
    finally:
        probe.close()
    assert after == before
    assert before['step_injection.to_negative.tau_s'] == 0.009
    assert before['step_injection.to_negative.g_s_a'] == 0.1379
    assert before['mode'] == 'proposed' and before['following_error_limit_m'] == 1e-3
    assert before['friction_table_time_offset_s'] == 0.0005


@pytest.mark.parametrize('module, params, what', [
    ('qg_controller.node', {'following_error_limit_m': -0.001}, 'following_error_limit_m'),
    ('qg_controller.node', {'following_error_limit_m': 'off'}, 'following_error_limit_m'),
    ('qg_controller.node', {'step_injection.to_negative.g_s_a': '.nan'}, 'g_s_a'),
    ('qg_controller.node', {'mode': 'turbo'}, 'mode'),
    ('qg_plant_sim.node', {'command_timeout_s': 0.0}, 'command_timeout_s'),
    ('qg_plant_sim.node', {'stop_after_steps': 'many'}, 'stop_after_steps'),
    ('qg_controller.node', {'step_injection_table_file': '/nonexistent/table.csv'},
     'step_injection_table_file: cannot read step-injection table /nonexistent/table.csv'),
    ('qg_plant_sim.node', {'mode': 'realtime', 'other_axis_encoder_topic': '/y/encoder'},
     'other_axis_encoder_topic needs mode lockstep'),
], ids=['negative-limit', 'string-limit', 'nan-g_s', 'unknown-mode', 'zero-timeout', 'string-steps',
        'missing-table', 'barrier-in-real-time'])
def test_bad_command_line_parameter_is_one_line_error(ros_processes, module, params, what):
    process = ros_processes.start(module, *ros_params(**params))
    assert process.wait(timeout=30) == 2, log_of(process)
    log = log_of(process)
    errors = [line for line in log.splitlines() if line.startswith('error:')]
    assert len(errors) == 1 and what in errors[0], log
    assert 'Traceback' not in log


def test_following_error_limit_zero_disables_it(ros_processes):
    """``-p following_error_limit_m:=0`` (an integer on the command line) is accepted."""
    controller = ros_processes.start('qg_controller.node', *ros_params(following_error_limit_m=0))
    assert wait_until(lambda: 'following-error limit off' in log_of(controller)
                      or not controller.alive(), 30), log_of(controller)
    assert controller.stop(signal.SIGINT) == 0, log_of(controller)


# -- 5. current limit and following-error limit -------------------------------------------------

def test_current_stays_within_the_limit_at_the_maximum_injection(ros_processes, scenario):
    limit = scenario.controller.current_limit_a
    probe = FaultProbe(ros_processes.domain_id)
    try:
        # The largest injection the controller accepts, in both directions, Fig. 7's waveform
        # (the full g_s, not half of it): with the feedforward and the friction compensation the
        # total asks for more than the limit.
        probe.publish_injection('maximum', to_negative=(0.0, limit), to_positive=(0.0, limit))
        graph = probe.graph(ros_processes, steps=STEPS, mode='proposed', controller_params={
            'step_waveform': 'step', 'wait_for_step_injection': True})
        graph.run(timeout_s=120, check=('plant', 'controller'))
        assert probe.spin_until(lambda: probe.has_steps(STEPS), 30), \
            log_of(graph.plant) + log_of(graph.controller) + probe.describe()
        controller = graph.controller
    finally:
        probe.close()
    currents = np.array([probe.commands[k] for k in range(STEPS)])
    assert np.all(np.abs(currents) <= limit)
    assert np.sum(np.abs(currents) == limit) >= 5            # the limit did cut the total
    errors = [probe.errors[k] for k in range(STEPS)]
    for msg in errors:
        parts = (msg.current_feedforward_a + msg.current_feedback_a
                 + msg.current_friction_compensation_a + msg.current_step_injection_a)
        assert msg.current_limited == (abs(parts) > limit)
        assert msg.current_total_a == probe.commands[msg.step]
    assert max(abs(m.current_step_injection_a) for m in errors) == limit
    assert f'current limit {limit:g} A clipped the command at step' in log_of(controller)
    offline = simulate(scenario, 'proposed', steps=STEPS, step_waveform='step',
                       step_injections=core_injections((0.0, limit), (0.0, limit)))
    np.testing.assert_array_equal(currents, offline.current_total_a)


def test_following_error_stops_a_jammed_axis(ros_processes, tmp_path):
    """A jammed axis: plant friction 34 N m, ten times the controller's table and more than the
    20 A limit can drive (14.3 N m). The stage cannot follow; at |e| > 1 mm (the default limit)
    the controller stops the motion: 0 A from then on, latched, and exit code 4 at the end."""
    path = write_run_scenario(tmp_path / 'jammed_axis.yaml', name='jammed_axis',
                              sections={'plant': {'friction': {'coulomb_torque_nm': 34.0}}})
    jammed = load_scenario(path)
    steps = 400
    probe = FaultProbe(ros_processes.domain_id)
    try:
        graph = probe.graph(ros_processes, steps=steps, scenario_file=path)
        graph.start()
        graph.wait_plant(timeout_s=120, others_may_fail=True)   # the controller ends with 4
        result = graph.finish()
        controller = graph.controller
        # The plant ran on, drive off; the controller reports the alarm by its exit code.
        assert result.exit_codes == {'plant': 0, 'controller': 4}, \
            log_of(graph.plant) + log_of(controller)
        assert probe.spin_until(lambda: probe.has_steps(steps), 30), \
            log_of(graph.plant) + log_of(controller) + probe.describe()
    finally:
        probe.close()
    expected = Controller(jammed, 'conventional', following_error_limit_m=1e-3)
    sim = simulator_from_scenario(jammed)
    for k in range(steps):
        out = expected.update(k, sim.encoder_position_m)
        sim.step(out.current_total_a)
    alarm = expected.following_error_alarm
    assert alarm is not None and 50 < alarm.step < steps
    log = log_of(controller)
    lines = [line for line in log.splitlines() if 'following error |e| = ' in line]
    assert len(lines) == 1 and '[ERROR]' in lines[0], log
    assert f'at step {alarm.step} ' in lines[0] and 'exceeds the limit 1 mm' in lines[0]
    assert 'latched' in lines[0]
    assert f'following-error alarm latched since step {alarm.step}' in log
    for k in range(steps):
        msg = probe.errors[k]
        if k < alarm.step:
            assert abs(msg.error_m) <= 1e-3 and probe.commands[k] != 0.0
        else:
            assert probe.commands[k] == 0.0 and msg.current_total_a == 0.0
            assert msg.current_limited and msg.current_feedback_a == 0.0
    assert abs(probe.errors[alarm.step].error_m) > 1e-3
    assert probe.errors[alarm.step].error_m == alarm.error_m
