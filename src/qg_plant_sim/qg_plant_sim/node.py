"""The simulated stage as a ROS 2 node: publishes the encoder at 1 kHz of simulated time.

Lockstep (default): the node owns simulated time. It publishes ``/clock`` and the
encoder sample of step k, and advances to k + 1 only when the current command for
step k has arrived, so a run gives the same numbers whatever the load.
Real time: the node is paced by the wall clock at 1/Ts, holds the last command
(ZOH) when the one for this step is late, and counts those missed deadlines.

The rules (which command is applied, when to re-send, when the controller is lost) are in
``qg_plant_sim.lockstep``, the messages in ``qg_plant_sim.messages``, the parameters in
``PARAMETERS`` (all read-only); this node moves messages to and from them and the simulator.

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
from typing import List

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from qg_common.node_runner import DropReporter, declare_scenario, run_node, spin_until_done
from qg_common.parameters import ParameterSpec, ParameterTable
from qg_common.qos import loop_qos
from qg_common.stamps import step_stamp
from qg_common.topics import CLOCK_TOPIC, CURRENT_COMMAND_TOPIC, ENCODER_TOPIC, PLANT_DIAGNOSTICS_TOPIC
from qg_msgs.msg import CurrentCommand, EncoderSample, PlantDiagnostics

from .factory import simulator_from_scenario
from .lockstep import (
    MODES,
    ON_CONTROLLER_LOSS,
    WATCHDOG_PERIOD_S,
    CommandGate,
    SubscriberCount,
    Watchdog,
    start_line,
    subscribers_ready,
)
from .messages import clock_msg, encoder_sample_msg, plant_diagnostics_msg

__all__ = ['PARAMETERS', 'PlantNode', 'main']

# (parameter name part, topic, default): a recorder must be matched before step 0, or it
# would miss the first samples.
_MIN_SUBSCRIBERS = (('encoder', ENCODER_TOPIC, 1), ('clock', CLOCK_TOPIC, 0),
                    ('diagnostics', PLANT_DIAGNOSTICS_TOPIC, 0))

# Every parameter of the plant; all read-only (set on the command line).
PARAMETERS = (
    ParameterSpec('mode', 'lockstep', 'lockstep: advance on each command; realtime: paced by '
                  'the wall clock, hold the last command', read_only=True, choices=MODES),
    ParameterSpec('stop_after_steps', 0, 'exit after this many control steps (0: run until '
                  'stopped)', read_only=True, integer_range=(0, 2**62)),
    ParameterSpec('command_timeout_s', 5.0, 'lockstep: wall time without a command before the '
                  'plant reports a lost controller [s]', read_only=True, float_range=(0.1, 3600.0)),
    ParameterSpec('on_controller_loss', 'wait', 'after command_timeout_s: wait for a new '
                  'controller, or exit non-zero', read_only=True, choices=ON_CONTROLLER_LOSS),
    ParameterSpec('publish_diagnostics', True, 'publish the true friction of each period',
                  read_only=True),
    *(ParameterSpec(f'min_{name}_subscribers', default, f'do not start before {topic} has this '
                    'many matched subscribers', read_only=True, integer_range=(0, 100))
      for name, topic, default in _MIN_SUBSCRIBERS),
)


class PlantNode(Node):
    def __init__(self) -> None:
        super().__init__('plant')
        self.scenario = declare_scenario(self)
        params = ParameterTable(PARAMETERS).declare(self)
        self.mode = params['mode']
        self.stop_after_steps = params['stop_after_steps']
        self.publish_diagnostics = params['publish_diagnostics']
        self.min_subscribers = {topic: params[f'min_{name}_subscribers']
                                for name, topic, _ in _MIN_SUBSCRIBERS}

        self.sim = simulator_from_scenario(self.scenario)
        self.sample_period_s = self.scenario.sample_period_s
        self.torque_constant = self.scenario.plant.torque_constant_nm_per_a
        self.substep_period_s = self.sample_period_s / self.scenario.plant.substeps_per_sample
        self._create_topics()

        self.done = False
        self.exit_code = 0
        self.missed_deadlines = 0
        self.drops = DropReporter(self.get_logger())
        self.commands = CommandGate(realtime=self.mode == 'realtime')
        self.watchdog = Watchdog(params['command_timeout_s'], params['on_controller_loss'],
                                 time.monotonic())
        self.started = False
        self._try_start(time.monotonic())
        if self.mode == 'lockstep':
            # Wall-clock watchdog: re-sends the sample (a controller may have joined late) and
            # reports a lost controller. The plant's own clock is the wall clock; it *is* /clock.
            self.create_timer(WATCHDOG_PERIOD_S, self._watchdog)
        self.get_logger().info(
            f'{self.mode} plant ready: Ts = {self.sample_period_s * 1e3:g} ms, '
            f'{self.scenario.plant.substeps_per_sample} substeps, encoder '
            f'{self.scenario.plant.encoder_resolution_m * 1e9:g} nm')

    def _create_topics(self) -> None:
        qos = loop_qos()
        self.encoder_pub = self.create_publisher(EncoderSample, ENCODER_TOPIC, qos)
        self.clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, qos)
        self.diag_pub = self.create_publisher(PlantDiagnostics, PLANT_DIAGNOSTICS_TOPIC, qos)
        self.create_subscription(CurrentCommand, CURRENT_COMMAND_TOPIC, self._on_command, loop_qos(10))
        self._publishers_by_topic = {ENCODER_TOPIC: self.encoder_pub, CLOCK_TOPIC: self.clock_pub,
                                     PLANT_DIAGNOSTICS_TOPIC: self.diag_pub}

    @property
    def dropped_commands(self) -> int:
        return self.drops.total

    def _subscriber_counts(self) -> List[SubscriberCount]:
        return [SubscriberCount(topic, self._publishers_by_topic[topic].get_subscription_count(),
                                required) for topic, required in self.min_subscribers.items()]

    def _try_start(self, now_s: float) -> bool:
        """Publish sample 0 once every required subscriber is matched."""
        if not self.started:
            counts = self._subscriber_counts()
            if subscribers_ready(counts):
                self.started = True
                self.watchdog.restart(now_s)
                self.get_logger().info(start_line(counts, self.sim.step_index))
                self._publish_sample()
        return self.started

    # -- messages ----------------------------------------------------------------
    def _publish_sample(self) -> None:
        stamp = step_stamp(self.sim.step_index, self.sample_period_s)
        self.encoder_pub.publish(encoder_sample_msg(self.sim, stamp))
        self.clock_pub.publish(clock_msg(stamp))

    def _advance(self, current_a: float) -> None:
        """One control period with ``current_a`` held, then the next sample."""
        step = self.sim.step_index
        self.sim.step(current_a)
        # The sample first: the controller computes while this process publishes the rest.
        self._publish_sample()
        if self.publish_diagnostics:
            self.diag_pub.publish(plant_diagnostics_msg(
                self.sim, step, step_stamp(step, self.sample_period_s), self.substep_period_s,
                current_a, self.torque_constant, self.missed_deadlines))
        if self.stop_after_steps and self.sim.step_index >= self.stop_after_steps:
            self.get_logger().info(f'stopping after {self.sim.step_index} steps '
                                   f'(missed deadlines: {self.missed_deadlines}, '
                                   f'dropped commands: {self.dropped_commands})')
            self.done = True

    def _on_command(self, msg: CurrentCommand) -> None:
        if self.done:
            return
        at_step = self.sim.step_index
        decision = self.commands.offer(msg.step, msg.current_a, at_step)
        if not decision.accepted:
            self.drops.drop(decision.kind, decision.text, level=decision.level)
        elif self.mode == 'lockstep':
            resumed = self.watchdog.progress(time.monotonic(), at_step)
            if resumed is not None:
                self.get_logger().info(resumed)
            self._advance(msg.current_a)

    def _watchdog(self) -> None:
        if self.done:
            return
        now = time.monotonic()
        started = self._try_start(now)
        action = self.watchdog.check(now, self.sim.step_index, started,
                                     () if started else self._subscriber_counts())
        if action.error is not None:
            self.get_logger().error(action.error)
        if action.exit_code is not None:
            self.exit_code = action.exit_code
            self.done = True
        elif action.resend:
            self._publish_sample()   # a controller may have missed it while discovering

    # -- loops -------------------------------------------------------------------
    def run(self, executor) -> int:
        if self.mode == 'lockstep':
            spin_until_done(self, executor, lambda: self.done)
            return self.exit_code
        return self._run_realtime(executor)

    def _run_realtime(self, executor) -> int:
        """Sleep to absolute deadlines (no drift); between them, take in commands."""
        while not self._try_start(time.monotonic()):
            executor.spin_once(timeout_sec=0.05)
        period = self.sample_period_s
        next_deadline = time.monotonic() + period
        while not self.done:
            while True:
                remaining = next_deadline - time.monotonic()
                if remaining <= 0.0:
                    break
                if self.commands.has_command_for(self.sim.step_index):
                    time.sleep(remaining)  # the command is in: sleeping costs less than waiting
                    break
                executor.spin_once(timeout_sec=remaining)
            if not self.commands.has_command_for(self.sim.step_index):
                self.missed_deadlines += 1  # hold the last good command (ZOH)
            self._advance(self.commands.held_current_a)
            next_deadline += period
        self.get_logger().info(f'real time: {self.sim.step_index} steps, '
                               f'{self.missed_deadlines} missed deadlines, '
                               f'{self.dropped_commands} dropped commands')
        return 0


def main(args=None) -> None:
    sys.exit(run_node(PlantNode, args))


if __name__ == '__main__':
    main()
