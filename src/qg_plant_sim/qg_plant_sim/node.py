"""The simulated stage as a ROS 2 node: publishes the encoder at 1 kHz of simulated time.

Lockstep (default): the node owns simulated time. It publishes ``/clock`` and the
encoder sample of step k, and advances to k + 1 only when the current command for
step k has arrived, so a run gives the same numbers whatever the load. With
``real_time_factor`` > 0 (paced lockstep, Gazebo's real-time factor) it also sleeps to
absolute wall-clock deadlines (time.monotonic), so simulated time runs at most that many
times the wall clock: 1.0 is a live graph that never misses a deadline; 0 (default) is as
fast as possible.
Real time: the node is paced by the wall clock at 1/Ts, holds the last command
(ZOH) when the one for this step is late, and counts those missed deadlines. Its deadlines
start after a warm-up in paced lockstep, once ``realtime_warmup_steps`` commands in a row came
within a period of their sample (at most 5 s; logged ``deadlines from step N: ...``). After
``command_timeout_s`` without any command it takes the current to 0 A (logged, counted as a
fault, ``commands resumed`` when they come back), as a drive does when its master is gone.

Start handshake (every mode): the plant publishes sample 0 once its required subscribers are
matched and re-sends it every 0.2 s; the clock (real time, paced) starts only when the command
of step 0 arrived, i.e. when the controller has matched its topics and answered: the
reference does not move before the loop is closed.

Two axes of one machine (``other_axis_encoder_topic``, lockstep and paced lockstep): the plant
runs the period of step k only once the other axis' plant has sampled step k too (its /encoder
of step k seen; ``qg_plant_sim.lockstep.AxisBarrier``), so both axes advance together on one
simulated time; only one of them publishes /clock (``publish_clock``).

Status: plant/status (qg_msgs/PlantStatus; relative, under the node's namespace) once a second
of wall time: step, simulated time, the real-time factor achieved (last second and whole run),
missed deadlines, command timeouts, dropped commands. The watchdog and the status run on the
wall clock (``use_sim_time`` changes neither). SIGINT/SIGTERM end the node between two steps
with its summary line.

The rules (which command is applied, when to re-send, when the controller is lost) are in
``qg_plant_sim.lockstep``, the messages in ``qg_plant_sim.messages``, the parameters in
``PARAMETERS`` (all read-only); this node moves messages to and from them and the simulator.

Topics: publishes /encoder (qg_msgs/EncoderSample), /clock (rosgraph_msgs/Clock, unless
``publish_clock`` is false), /plant/diagnostics (qg_msgs/PlantDiagnostics), /plant/status
(qg_msgs/PlantStatus, 1 Hz); subscribes /current_command (qg_msgs/CurrentCommand) and the
``other_axis_encoder_topic`` (qg_msgs/EncoderSample).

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

if __name__ == '__main__':
    from qg_common.early_stop import exit_on_stop_during_imports
    exit_on_stop_during_imports()       # before the seconds of rclpy's imports

import sys
import time
from typing import List, Optional

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from qg_common.errors import NodeConfigError
from qg_common.graph_guard import refuse_if_taken
from qg_common.node_runner import (
    DropReporter,
    declare_scenario,
    report_realtime_scheduling,
    run_node,
    stop_requested,
)
from qg_common.parameters import ParameterSpec, ParameterTable
from qg_common.qos import loop_qos
from qg_common.realtime import MAX_PRIORITY, PLANT_CPU, REALTIME_PRIORITY
from qg_common.stamps import step_stamp
from qg_common.topics import (
    AXIS_FRAME_ID,
    CLOCK_TOPIC,
    CURRENT_COMMAND_TOPIC,
    ENCODER_TOPIC,
    PLANT_DIAGNOSTICS_TOPIC,
)
from qg_msgs.msg import CurrentCommand, EncoderSample, PlantDiagnostics, PlantStatus

from .factory import simulator_from_scenario
from .lockstep import (
    EXIT_CONTROLLER_LOST,
    MODES,
    ON_CONTROLLER_LOSS,
    WARMUP_MAX_S,
    WATCHDOG_PERIOD_S,
    AxisBarrier,
    CommandGate,
    LoopWarmUp,
    SubscriberCount,
    Watchdog,
    start_line,
    subscribers_ready,
)
from .messages import PlantCdr, command_from_cdr

__all__ = ['PARAMETERS', 'PLANT_STATUS_TOPIC', 'PlantNode', 'main']

# Relative, as the graph's topics: a namespaced plant (an axis of an XY stage) has its own.
PLANT_STATUS_TOPIC = 'plant/status'
STATUS_PERIOD_S = 1.0        # wall time between two /plant/status [s]
MAX_LAG_S = 0.1              # paced lockstep behind its deadlines by more: no catching up [s]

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
    ParameterSpec('real_time_factor', 0.0, 'lockstep: simulated time per wall time at most '
                  '(0: as fast as possible; 1.0: paced to the wall clock)', read_only=True,
                  float_range=(0.0, 100.0)),
    ParameterSpec('realtime_warmup_steps', 50, 'real time: paced lockstep until this many '
                  'commands in a row came within one period of their sample (at most '
                  f'{WARMUP_MAX_S:g} s), then deadlines (0: deadlines from the first command)',
                  read_only=True, integer_range=(0, 100000)),
    ParameterSpec('command_timeout_s', 5.0, 'wall time without a command before the plant '
                  'reports a lost controller (real time: and takes the current to 0 A) [s]',
                  read_only=True, float_range=(0.1, 3600.0)),
    ParameterSpec('on_controller_loss', 'wait', 'after command_timeout_s: wait for a new '
                  'controller, or exit non-zero', read_only=True, choices=ON_CONTROLLER_LOSS),
    ParameterSpec('publish_diagnostics', True, 'publish the true friction of each period',
                  read_only=True),
    ParameterSpec('realtime_priority', 0, 'real time: SCHED_FIFO priority of every thread '
                  f'of the process, on CPU {PLANT_CPU} (0: none, the default; refused by the '
                  f'system: none, said once; {REALTIME_PRIORITY} measured, qg_common.realtime)',
                  read_only=True, integer_range=(0, MAX_PRIORITY)),
    ParameterSpec('publish_clock', True, 'publish /clock (false: another axis\' plant of the '
                  'same machine publishes the one clock)', read_only=True),
    ParameterSpec('other_axis_encoder_topic', '', 'lockstep: the encoder topic of the other '
                  'axis\' plant of one machine; the period of step k runs only once it sampled '
                  'step k (empty: no other axis)', read_only=True),
    *(ParameterSpec(f'min_{name}_subscribers', default, f'do not start before {topic} has this '
                    'many matched subscribers', read_only=True, integer_range=(0, 100))
      for name, topic, default in _MIN_SUBSCRIBERS),
)


class PlantNode(Node):
    def __init__(self, **node_options) -> None:
        # node_options (rclpy Node keywords, e.g. cli_args): a composed graph gives each
        # node of its one process its own parameters (qg_stack.composed).
        super().__init__('plant', **node_options)
        refuse_if_taken(self)        # started alone: not a second one of its name on the domain
        self.scenario = declare_scenario(self)
        params = ParameterTable(PARAMETERS).declare(self)
        self.mode = params['mode']
        self.stop_after_steps = params['stop_after_steps']
        self.publish_diagnostics = params['publish_diagnostics']
        self.publish_clock = params['publish_clock']
        other_axis = params['other_axis_encoder_topic']
        if other_axis and params['mode'] != 'lockstep':
            raise NodeConfigError('parameter other_axis_encoder_topic needs mode lockstep (in '
                                  'real time the wall clock is the axes\' common time)')
        self.barrier = AxisBarrier(bool(other_axis))
        self.target_rtf = 1.0 if self.mode == 'realtime' else params['real_time_factor']
        self.command_timeout_s = params['command_timeout_s']
        self.realtime_priority = params['realtime_priority']
        # Real time only, and only until the deadlines start (then None: nothing on the 1 ms path).
        self.warm_up = (LoopWarmUp(params['realtime_warmup_steps'], self.scenario.sample_period_s)
                        if self.mode == 'realtime' else None)
        self._sample_sent_s = 0.0      # wall time of the last sample published
        self.min_subscribers = {topic: params[f'min_{name}_subscribers']
                                for name, topic, _ in _MIN_SUBSCRIBERS}

        self.sim = simulator_from_scenario(self.scenario)
        self.sample_period_s = self.scenario.sample_period_s
        self.torque_constant = self.scenario.plant.torque_constant_nm_per_a
        self.substep_period_s = self.sample_period_s / self.scenario.plant.substeps_per_sample
        # The 1 kHz messages as CDR bytes, their layouts built once (qg_common.cdr: why).
        self.cdr = PlantCdr(self.sample_period_s, self.substep_period_s, self.torque_constant)
        self._create_topics()

        self.done = False
        self.exit_code = 0
        self.missed_deadlines = 0
        self.command_timeouts = 0
        self.commanding = True         # real time: false while 0 A is held after a timeout
        self.drops = DropReporter(self.get_logger())
        self.commands = CommandGate(realtime=self.mode == 'realtime')
        now = time.monotonic()
        self.watchdog = Watchdog(params['command_timeout_s'], params['on_controller_loss'], now)
        self.started = False
        self.loop_closed = False       # the command of the first step arrived
        self._advance_on_command = False   # lockstep at full speed: step inside the callback
        self._next_watchdog_s = now
        self._next_status_s = now + STATUS_PERIOD_S
        self._status_mark = (now, 0)   # (wall time, step) of the last status
        self._run_mark: Optional[tuple] = None   # (wall time, step) when the loop closed
        self._last_command_s = now
        self.get_logger().info(
            f'{self.mode} plant ready: Ts = {self.sample_period_s * 1e3:g} ms, '
            f'{self.scenario.plant.substeps_per_sample} substeps, encoder '
            f'{self.scenario.plant.encoder_resolution_m * 1e9:g} nm'
            + (f', real-time factor {self.target_rtf:g}' if self.mode == 'lockstep' else ''))
        self._try_start(now)

    def _create_topics(self) -> None:
        qos = loop_qos()
        self.encoder_pub = self.create_publisher(EncoderSample, ENCODER_TOPIC, qos)
        # No publisher at all without the clock: one /clock per graph, one publisher on it.
        self.clock_pub = (self.create_publisher(Clock, CLOCK_TOPIC, qos) if self.publish_clock
                          else None)
        self.diag_pub = self.create_publisher(PlantDiagnostics, PLANT_DIAGNOSTICS_TOPIC, qos)
        self.status_pub = self.create_publisher(PlantStatus, PLANT_STATUS_TOPIC, 10)
        self.create_subscription(CurrentCommand, CURRENT_COMMAND_TOPIC, self._on_command,
                                 loop_qos(10), raw=True)
        if self.barrier.enabled:
            self.create_subscription(EncoderSample, self.get_parameter(
                'other_axis_encoder_topic').value, self._on_other_axis_sample, loop_qos(10))
        self._publishers_by_topic = {ENCODER_TOPIC: self.encoder_pub, CLOCK_TOPIC: self.clock_pub,
                                     PLANT_DIAGNOSTICS_TOPIC: self.diag_pub}

    @property
    def dropped_commands(self) -> int:
        return self.drops.total

    def _subscriber_counts(self) -> List[SubscriberCount]:
        return [SubscriberCount(topic, self._publishers_by_topic[topic].get_subscription_count(),
                                required) for topic, required in self.min_subscribers.items()
                if self._publishers_by_topic[topic] is not None]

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
        self.encoder_pub.publish(self.cdr.encoder_sample(self.sim))
        self._sample_sent_s = time.monotonic()
        if self.clock_pub is not None:
            self.clock_pub.publish(self.cdr.clock(self.sim.step_index))

    def _advance(self, current_a: float) -> None:
        """One control period with ``current_a`` held, then the next sample."""
        step = self.sim.step_index
        self.sim.step(current_a)
        # The sample first: the controller computes while this process publishes the rest.
        self._publish_sample()
        if self.publish_diagnostics:
            self.diag_pub.publish(self.cdr.diagnostics(self.sim, step, current_a,
                                                       self.missed_deadlines))
        if self.stop_after_steps and self.sim.step_index >= self.stop_after_steps:
            self.get_logger().info(f'stopping after {self.sim.step_index} steps '
                                   f'(missed deadlines: {self.missed_deadlines}, '
                                   f'dropped commands: {self.dropped_commands})')
            self.done = True

    def _on_command(self, raw: bytes) -> None:
        if self.done:
            return
        step, current_a = command_from_cdr(raw)
        at_step = self.sim.step_index
        decision = self.commands.offer(step, current_a, at_step)
        if not decision.accepted:
            self.drops.drop(decision.kind, decision.text, level=decision.level)
            return
        now = time.monotonic()
        self._last_command_s = now
        if self.warm_up is not None:
            self.warm_up.answered(now - self._sample_sent_s)
        if self.mode == 'lockstep' or not self.commanding:
            resumed = self.watchdog.progress(now, at_step)
            if resumed is not None:
                self.get_logger().info(resumed)
            if not self.commanding:
                self.commanding = True
        if self._advance_on_command and self.barrier.allows(at_step):
            self._advance(current_a)

    def _on_other_axis_sample(self, msg: EncoderSample) -> None:
        self.barrier.offer(msg.step)
        # The other axis sampled this step last: it releases the period waiting here.
        if self._advance_on_command and not self.done and self._may_advance():
            self._advance(self.commands.held_current_a)

    def _may_advance(self) -> bool:
        """Lockstep: the command of this step is in and every other axis sampled it."""
        step = self.sim.step_index
        return self.commands.has_command_for(step) and self.barrier.allows(step)

    # -- wall-clock housekeeping (called from the loops; use_sim_time changes nothing) ---
    def _housekeeping(self, now: float) -> None:
        if now >= self._next_status_s:
            self._publish_status(now)
        if now < self._next_watchdog_s:
            return
        self._next_watchdog_s = now + WATCHDOG_PERIOD_S
        if self.mode == 'realtime' and self.loop_closed:
            self._realtime_timeout(now)
            return
        started = self._try_start(now)
        action = self.watchdog.check(now, self.sim.step_index, started,
                                     () if started else self._subscriber_counts())
        if action.error is not None:
            self.get_logger().error(action.error)
            if started:
                self.command_timeouts += 1
        if action.exit_code is not None:
            self.exit_code = action.exit_code
            self.done = True
        elif action.resend:
            self._publish_sample()   # a controller may have missed it while discovering

    def _realtime_timeout(self, now: float) -> None:
        """Real time: no command for command_timeout_s: 0 A from now on (a drive's safe state)."""
        waited = now - self._last_command_s
        if self.commanding and waited >= self.command_timeout_s:
            self.commanding = False
            self.command_timeouts += 1
            self.watchdog.timeout_reported = True
            self.watchdog.last_progress_s = self._last_command_s
            self.get_logger().error(
                f'no current command for {waited:.1f} s at step {self.sim.step_index}: '
                'controller lost; current taken to 0 A until commands resume')
            if self.watchdog.exit_on_loss:
                self.exit_code = EXIT_CONTROLLER_LOST
                self.done = True

    def _rtf(self, mark: Optional[tuple], now: float) -> float:
        if mark is None or now <= mark[0]:
            return 0.0
        return (self.sim.step_index - mark[1]) * self.sample_period_s / (now - mark[0])

    def _publish_status(self, now: float) -> None:
        msg = PlantStatus()
        msg.header.stamp = step_stamp(self.sim.step_index, self.sample_period_s)
        msg.header.frame_id = AXIS_FRAME_ID
        msg.mode = self.mode
        msg.step = self.sim.step_index
        msg.sim_time_s = self.sim.step_index * self.sample_period_s
        msg.target_real_time_factor = float(self.target_rtf)
        msg.real_time_factor = self._rtf(self._status_mark, now) if self.loop_closed else 0.0
        msg.real_time_factor_run = self._rtf(self._run_mark, now)
        msg.missed_deadlines = self.missed_deadlines
        msg.command_timeouts = self.command_timeouts
        msg.dropped_commands = self.dropped_commands
        msg.commanding = self.commanding
        self.status_pub.publish(msg)
        self._status_mark = (now, self.sim.step_index)
        self._next_status_s = now + STATUS_PERIOD_S

    # -- loops -------------------------------------------------------------------
    def _stopping(self) -> bool:
        return self.done or stop_requested()

    def run(self, executor) -> int:
        """The handshake, then the mode's loop; the summary line however it ended."""
        self._close_the_loop(executor)
        if not self._stopping():
            if self.mode == 'realtime':
                report_realtime_scheduling(self, self.realtime_priority, PLANT_CPU)
                self._run_realtime(executor)
            elif self.target_rtf > 0.0:
                self._run_paced(executor)
            else:
                self._run_lockstep(executor)
        self.get_logger().info(self.summary())
        return self.exit_code

    def summary(self) -> str:
        """The last line: ``real time: N steps, M missed deadlines, ...`` (or ``lockstep: ...``)."""
        what = 'real time' if self.mode == 'realtime' else 'lockstep'
        why = 'stopped by a signal' if stop_requested() and not self.done else 'done'
        return (f'{what}: {self.sim.step_index} steps, {self.missed_deadlines} missed deadlines, '
                f'{self.dropped_commands} dropped commands, {self.command_timeouts} command '
                f'timeouts, real-time factor {self._rtf(self._run_mark, time.monotonic()):.3f} '
                f'(target {self.target_rtf:g}); {why}')

    def _close_the_loop(self, executor) -> None:
        """Sample 0 out (re-sent), until the command of the first step arrived."""
        first = self.sim.step_index
        while not self._stopping():
            self._housekeeping(time.monotonic())
            if self.started and self.commands.has_command_for(first):
                break
            executor.spin_once(timeout_sec=0.02)
        self.loop_closed = True
        now = time.monotonic()
        self._run_mark = self._status_mark = (now, first)
        self._last_command_s = now
        if not self._stopping():
            self.get_logger().info(f'loop closed: the command of step {first} arrived; '
                                   'the clock runs')

    def _run_lockstep(self, executor) -> None:
        """As fast as possible: the command's callback runs the period (or, with other axes,
        the callback of the last of them to sample the step)."""
        if self._may_advance():
            self._advance(self.commands.held_current_a)   # the first step, its command is in
        self._advance_on_command = True
        while not self._stopping():
            executor.spin_once(timeout_sec=0.05)
            self._housekeeping(time.monotonic())
        self._advance_on_command = False

    def _run_paced(self, executor, until=lambda: False) -> None:
        """Lockstep, each step no earlier than its wall-clock deadline (never a missed one)."""
        period = self.sample_period_s / self.target_rtf
        deadline = time.monotonic() + period
        while not self._stopping() and not until():
            if self._may_advance():
                now = time.monotonic()
                if deadline > now:
                    time.sleep(deadline - now)
                elif now - deadline > MAX_LAG_S:
                    deadline = now               # fell behind (a stall): no burst to catch up
                self._advance(self.commands.held_current_a)
                deadline += period
            else:
                executor.spin_once(timeout_sec=0.05)
            self._housekeeping(time.monotonic())

    def _warm_up(self, executor) -> None:
        """Real time, first: paced lockstep until the loop is warm (``lockstep.LoopWarmUp``),
        at most WARMUP_MAX_S or until the controller is lost."""
        warm_up = self.warm_up
        if not warm_up.warm:
            give_up_s = time.monotonic() + WARMUP_MAX_S
            self._run_paced(executor, until=lambda: (
                warm_up.warm or not self.commanding or time.monotonic() > give_up_s))
            if not self._stopping():
                log = self.get_logger()
                (log.info if warm_up.warm else log.warning)(warm_up.line(self.sim.step_index))
        self.warm_up = None

    def _run_realtime(self, executor) -> None:
        """Sleep to absolute deadlines (no drift); between them, take in commands."""
        self._warm_up(executor)
        period = self.sample_period_s
        next_deadline = time.monotonic() + period
        while not self._stopping():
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
            self._advance(self.commands.held_current_a if self.commanding else 0.0)
            next_deadline += period
            self._housekeeping(time.monotonic())


def main(args=None) -> None:
    sys.exit(run_node(PlantNode, args))


if __name__ == '__main__':
    main()
