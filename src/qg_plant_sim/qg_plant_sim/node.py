"""The simulated stage as a ROS 2 node: publishes the encoder at 1 kHz of simulated time.

Lockstep (default): the node owns simulated time. It publishes ``/clock`` and the
encoder sample of step k, and advances to k + 1 only when the current command for
step k has arrived, so a run gives the same numbers whatever the load.
Real time: the node is paced by the wall clock at 1/Ts, holds the last command
(ZOH) when the one for this step is late, and counts those missed deadlines.

Topics: publishes /encoder (qg_msgs/EncoderSample), /clock (rosgraph_msgs/Clock),
/plant/diagnostics (qg_msgs/PlantDiagnostics); subscribes /current_command
(qg_msgs/CurrentCommand).

Faults (every dropped message is counted; the first 10 of each kind are logged, then every
1000th, and the total is in the line at the end of the run):
* A command whose current is NaN or +-inf: dropped,
  ``dropped a non-finite current command for step K (nan A) while at step N``.
* A command for a step other than the current one: dropped. A future step (the plant never
  runs ahead of its commands) and, in lockstep, an old step that is not a repeat of the command
  just applied (e.g. a second controller) log ``dropped a command for step K while at step N
  (...)``; a repeat of the last applied command (the controller answering a re-sent sample
  twice) and, in real time, a late command (a missed deadline, counted as such) only at debug.
  Nothing of a dropped command reaches the plant: the run's numbers do not change.
* Lockstep without a command (the controller died or never came): the plant does not step; it
  re-sends the current sample every 0.2 s after 0.5 s, and after ``command_timeout_s`` logs once
  ``no current command for step N in T s: controller lost; waiting for a new one`` (or
  ``...; exiting``). With ``on_controller_loss:=wait`` it goes on re-sending the sample, so a
  restarted controller takes over at step N (``commands resumed at step N after T s``: the
  plant resumes exactly where it was). With ``exit`` it exits with code 3. The same timeout
  applies before the start (``not every required subscriber matched (...)``).

Exit codes: 0 after ``stop_after_steps`` or on SIGINT/SIGTERM; 2 a bad scenario or parameter
(one line ``error: ...``); 3 controller lost with ``on_controller_loss:=exit``.
"""

from __future__ import annotations

import sys
import time

from qg_msgs.msg import CurrentCommand, EncoderSample, PlantDiagnostics
from rcl_interfaces.msg import IntegerRange, FloatingPointRange, ParameterDescriptor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from .factory import simulator_from_scenario
from qg_common.errors import NodeConfigError
from qg_common.node_runner import DropReporter, declare_scenario, is_finite, run_node, spin_until_done
from qg_common.qos import loop_qos
from qg_common.stamps import step_stamp
from qg_common.topics import CLOCK_TOPIC, CURRENT_COMMAND_TOPIC, ENCODER_TOPIC, PLANT_DIAGNOSTICS_TOPIC

MODES = ('lockstep', 'realtime')
ON_CONTROLLER_LOSS = ('wait', 'exit')
EXIT_CONTROLLER_LOST = 3


class PlantNode(Node):
    def __init__(self) -> None:
        super().__init__('plant')
        self.scenario = declare_scenario(self)
        self.mode = self._declare('mode', 'lockstep', 'lockstep: advance on each command; '
                                  'realtime: paced by the wall clock, hold the last command')
        if self.mode not in MODES:
            raise NodeConfigError(f'parameter mode must be one of {", ".join(MODES)}, got "{self.mode}"')
        self.stop_after_steps = self._declare(
            'stop_after_steps', 0, 'exit after this many control steps (0: run until stopped)',
            integer_range=(0, 2**62))
        self.command_timeout_s = self._declare(
            'command_timeout_s', 5.0, 'lockstep: wall time without a command before the plant '
            'reports a lost controller', float_range=(0.1, 3600.0))
        self.on_controller_loss = self._declare(
            'on_controller_loss', 'wait', 'after command_timeout_s: wait for a new controller, '
            'or exit non-zero')
        if self.on_controller_loss not in ON_CONTROLLER_LOSS:
            raise NodeConfigError('parameter on_controller_loss must be wait or exit, '
                                  f'got "{self.on_controller_loss}"')
        self.publish_diagnostics = self._declare(
            'publish_diagnostics', True, 'publish the true friction of each period')
        # A recorder must be matched before step 0, or it would miss the first samples.
        self.min_subscribers = {
            topic: self._declare(f'min_{name}_subscribers', default,
                                 f'do not start before {topic} has this many matched subscribers',
                                 integer_range=(0, 100))
            for name, topic, default in (('encoder', ENCODER_TOPIC, 1), ('clock', CLOCK_TOPIC, 0),
                                         ('diagnostics', PLANT_DIAGNOSTICS_TOPIC, 0))}

        self.sim = simulator_from_scenario(self.scenario)
        self.sample_period_s = self.scenario.sample_period_s
        self.torque_constant = self.scenario.plant.torque_constant_nm_per_a
        self.substep_period_s = self.sample_period_s / self.scenario.plant.substeps_per_sample

        qos = loop_qos()
        self.encoder_pub = self.create_publisher(EncoderSample, ENCODER_TOPIC, qos)
        self.clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, qos)
        self.diag_pub = self.create_publisher(PlantDiagnostics, PLANT_DIAGNOSTICS_TOPIC, qos)
        self.create_subscription(CurrentCommand, CURRENT_COMMAND_TOPIC, self._on_command, loop_qos(10))

        self.done = False
        self.exit_code = 0
        self.held_current_a = 0.0     # the ZOH value: last good command
        self.latest_command_step = -1
        self.missed_deadlines = 0
        self.drops = DropReporter(self.get_logger())
        self._last_progress_wall = time.monotonic()
        self._timeout_reported = False
        self.started = False
        self._publishers_by_topic = {ENCODER_TOPIC: self.encoder_pub, CLOCK_TOPIC: self.clock_pub,
                                     PLANT_DIAGNOSTICS_TOPIC: self.diag_pub}
        self._try_start()
        if self.mode == 'lockstep':
            # Wall-clock watchdog: re-sends the sample (a controller may have joined late) and
            # reports a lost controller. The plant's own clock is the wall clock; it *is* /clock.
            self.create_timer(0.2, self._watchdog)
        self.get_logger().info(
            f'{self.mode} plant ready: Ts = {self.sample_period_s * 1e3:g} ms, '
            f'{self.scenario.plant.substeps_per_sample} substeps, encoder '
            f'{self.scenario.plant.encoder_resolution_m * 1e9:g} nm')

    def _declare(self, name, default, description, integer_range=None, float_range=None):
        descriptor = ParameterDescriptor(description=description, read_only=True)
        if integer_range is not None:
            descriptor.integer_range = [IntegerRange(from_value=integer_range[0],
                                                     to_value=integer_range[1], step=1)]
        if float_range is not None:
            descriptor.floating_point_range = [FloatingPointRange(from_value=float_range[0],
                                                                  to_value=float_range[1])]
        return self.declare_parameter(name, default, descriptor).value

    def _subscribers_ready(self) -> bool:
        return all(self._publishers_by_topic[topic].get_subscription_count() >= count
                   for topic, count in self.min_subscribers.items())

    @property
    def dropped_commands(self) -> int:
        return self.drops.total

    def _try_start(self) -> bool:
        """Publish sample 0 once every required subscriber is matched."""
        if not self.started and self._subscribers_ready():
            self.started = True
            self._last_progress_wall = time.monotonic()
            self._timeout_reported = False   # a late start is no lost controller: this line says it
            self.get_logger().info('subscribers matched: ' + ', '.join(
                f'{topic} {self._publishers_by_topic[topic].get_subscription_count()}'
                for topic in self.min_subscribers) + f'; starting at step {self.sim.step_index}')
            self._publish_sample()
        return self.started

    # -- messages ----------------------------------------------------------------
    def _publish_sample(self) -> None:
        sim = self.sim
        stamp = step_stamp(sim.step_index, self.sample_period_s)
        msg = EncoderSample()
        msg.header.stamp = stamp
        msg.header.frame_id = 'x_axis'
        msg.step = sim.step_index
        msg.position_counts = sim.encoder_counts
        msg.position_m = sim.encoder_position_m
        msg.resolution_m = sim.encoder_resolution_m
        self.encoder_pub.publish(msg)
        clock = Clock()
        clock.clock = stamp
        self.clock_pub.publish(clock)

    def _publish_diagnostics(self, period_step: int, current_a: float) -> None:
        sim = self.sim
        msg = PlantDiagnostics()
        msg.header.stamp = step_stamp(period_step, self.sample_period_s)
        msg.header.frame_id = 'x_axis'
        msg.step = period_step
        msg.substep_period_s = self.substep_period_s
        msg.current_a = current_a
        msg.friction_torque_nm = sim.last_period_friction_nm
        msg.position_m = sim.position_m
        msg.velocity_mps = sim.velocity_mps
        msg.torque_constant_nm_per_a = self.torque_constant
        msg.missed_deadlines = self.missed_deadlines
        self.diag_pub.publish(msg)

    def _advance(self, current_a: float) -> None:
        """One control period with ``current_a`` held, then the next sample."""
        step = self.sim.step_index
        self.sim.step(current_a)
        # The sample first: the controller computes while this process publishes the rest.
        self._publish_sample()
        if self.publish_diagnostics:
            self._publish_diagnostics(step, current_a)
        if self.stop_after_steps and self.sim.step_index >= self.stop_after_steps:
            self.get_logger().info(f'stopping after {self.sim.step_index} steps '
                                   f'(missed deadlines: {self.missed_deadlines}, '
                                   f'dropped commands: {self.dropped_commands})')
            self.done = True

    def _on_command(self, msg: CurrentCommand) -> None:
        if self.done:
            return
        expected = self.sim.step_index
        if not is_finite(msg.current_a):
            self.drops.drop('non-finite', f'dropped a non-finite current command for step '
                            f'{msg.step} ({msg.current_a} A) while at step {expected}')
            return
        if msg.step != expected:
            if msg.step > expected:
                self.drops.drop('future', f'dropped a command for step {msg.step} while at step '
                                f'{expected} (a step the plant has not sampled yet)')
            elif self.mode == 'realtime':
                self.drops.drop('late', f'dropped a late command for step {msg.step} while at '
                                f'step {expected}', level='debug')
            elif msg.step == self.latest_command_step and msg.current_a == self.held_current_a:
                # The controller answered a re-sent sample twice: the same command again.
                self.drops.drop('repeated', f'dropped a repeated command for step {msg.step} '
                                f'while at step {expected}', level='debug')
            else:
                self.drops.drop('old', f'dropped a command for step {msg.step} while at step '
                                f'{expected} (a step already done; a second controller?)')
            return
        self.held_current_a = msg.current_a
        self.latest_command_step = msg.step
        if self.mode == 'lockstep':
            now = time.monotonic()
            if self._timeout_reported:
                self.get_logger().info(f'commands resumed at step {expected} after '
                                       f'{now - self._last_progress_wall:.1f} s')
                self._timeout_reported = False
            self._last_progress_wall = now
            self._advance(msg.current_a)

    def _watchdog(self) -> None:
        if self.done:
            return
        started = self._try_start()
        waited = time.monotonic() - self._last_progress_wall
        if waited < self.command_timeout_s:
            if started and waited > 0.5:
                self._publish_sample()  # a controller may have missed it while discovering
            return
        if not self._timeout_reported:
            self._timeout_reported = True
            what = (f'no current command for step {self.sim.step_index}' if started else
                    'not every required subscriber matched (' + ', '.join(
                        f'{topic} {self._publishers_by_topic[topic].get_subscription_count()}'
                        f' of {count}' for topic, count in self.min_subscribers.items()) + ')')
            action = 'waiting for a new one' if self.on_controller_loss == 'wait' else 'exiting'
            self.get_logger().error(f'{what} in {waited:.1f} s: controller lost; {action}')
            if self.on_controller_loss == 'exit':
                self.exit_code = EXIT_CONTROLLER_LOST
                self.done = True
                return
        if started:
            self._publish_sample()

    # -- loops -------------------------------------------------------------------
    def run(self, executor) -> int:
        if self.mode == 'lockstep':
            spin_until_done(self, executor, lambda: self.done)
            return self.exit_code
        return self._run_realtime(executor)

    def _run_realtime(self, executor) -> int:
        """Sleep to absolute deadlines (no drift); between them, take in commands."""
        while not self._try_start():
            executor.spin_once(timeout_sec=0.05)
        period = self.sample_period_s
        next_deadline = time.monotonic() + period
        while not self.done:
            while True:
                remaining = next_deadline - time.monotonic()
                if remaining <= 0.0:
                    break
                if self.latest_command_step == self.sim.step_index:
                    time.sleep(remaining)  # the command is in: sleeping costs less than waiting
                    break
                executor.spin_once(timeout_sec=remaining)
            if self.latest_command_step != self.sim.step_index:
                self.missed_deadlines += 1  # hold the last good command (ZOH)
            self._advance(self.held_current_a)
            next_deadline += period
        self.get_logger().info(f'real time: {self.sim.step_index} steps, '
                               f'{self.missed_deadlines} missed deadlines, '
                               f'{self.dropped_commands} dropped commands')
        return 0


def main(args=None) -> None:
    sys.exit(run_node(PlantNode, args))


if __name__ == '__main__':
    main()
