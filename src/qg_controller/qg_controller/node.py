"""The controller of Fig. 4 as a ROS 2 managed node: one current command per encoder sample.

Subscribes /encoder and /step_injection (transient local); publishes /current_command (the step
of the sample it answers), /tracking_error (every part of the current) and /diagnostics; or, by
parameters, ROS's joint interfaces instead of /encoder and /current_command (JointState in,
Float64MultiArray or JointState out: ``qg_common.joint_interface``). An adapter: the law is
``law``, which sample is answered ``sample_sequencing``, the parameters and their checks
``settings``, start, end and exit code ``supervision``, the messages ``messages``, the
transitions ``qg_common.managed``. With ``episodes`` true it serves episodes
(``qg_common.episodes``): ``~/start_episode`` builds the law afresh from the episode's scenario
and the live parameters and answers samples 0 .. steps - 1, until stopped.
"""

from __future__ import annotations

if __name__ == '__main__':
    from qg_common.early_stop import exit_on_stop_during_imports
    exit_on_stop_during_imports()       # before the seconds of rclpy's imports

import sys
import time
from typing import Any, List, Optional

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.parameter import Parameter

from qg_common.cdr import CdrError
from qg_common.deaf_start import CHECK_PERIOD_S as DEAF_CHECK_PERIOD_S
from qg_common.deaf_start import DeafStart
from qg_common.diagnostics import HealthThresholds, LoopCounts, LoopView
from qg_common.diagnostics_ros import DiagnosticsPublisher
from qg_common.episodes import EpisodeEndpoint, EpisodeRequest
from qg_common.errors import QgError
from qg_common.graph_guard import discovery_hint, refuse_if_taken
from qg_common.managed import ManagedNode
from qg_common.node_runner import DropReporter, declare_scenario, report_realtime_scheduling, run_node
from qg_common.qos import latched_qos, loop_qos
from qg_common.realtime import CONTROLLER_CPU
from qg_common.scenario import Scenario
from qg_common.topics import STEP_INJECTION_TOPIC, TRACKING_ERROR_TOPIC, absolute_topic
from qg_msgs.msg import StepInjectionSet as StepInjectionSetMsg
from qg_msgs.msg import TrackingError

from .errors import StepInjectionError
from .law import ControllerError
from .messages import ControllerCdr, loop_endpoints, tuned_step_injections_from_msg
from .sample_sequencing import SampleAction, SampleSequencer
from .settings import (
    DIRECTIONS,
    PARAMETERS,
    STEP_INJECTION_TABLE_FILE,
    ControllerSettings,
    controller_from_parameters,
    episode_settings,
    injection_parameter,
    parameter_table,
    step_injection_changes,
)
from .supervision import PeerWait, RunMonitor, StartGate, step_injection_refused

__all__ = ['DIRECTIONS', 'PARAMETERS', 'STEP_INJECTION_TABLE_FILE', 'ControllerNode',
           'injection_parameter', 'main', 'parameter_table']


class ControllerNode(ManagedNode):
    """Parameters declared here; the law, topics and services made at ``configure``. Inactive,
    it runs no law and answers each sample with 0 A (once it answered one; before, nothing);
    the law's time waits meanwhile: activated, the motion resumes where it was left."""

    def __init__(self, **node_options: Any) -> None:
        # node_options (rclpy Node keywords, e.g. cli_args): a composed graph gives each
        # node of its one process its own parameters (qg_stack.composed).
        super().__init__('controller', **node_options)
        refuse_if_taken(self)        # started alone: not a second one of its name on the domain
        self.scenario = declare_scenario(self)
        self.table = parameter_table(self.scenario.controller.current_limit_a)
        params = self.table.declare(self)
        self.settings: Optional[ControllerSettings] = None
        self.add_pre_set_parameters_callback(self.table.coerce)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # The 1 kHz messages as CDR bytes, their layouts built once (qg_common.cdr: why).
        self.cdr, self.counts = ControllerCdr(), LoopCounts()
        self.drops = DropReporter(self.get_logger())
        self.notices = DropReporter(self.get_logger())   # rate-limited warnings, not drops
        self.episodes: Optional[EpisodeEndpoint] = None
        # Stopped by the alarm, the plant and a recorder are still there: deliver before exiting.
        self.deliver_before_exit = True
        self.start_managed(params['autostart'])

    def configure(self) -> None:
        log = self.get_logger()
        params = self.table.values(self)
        self.settings = ControllerSettings(controller_from_parameters(self.scenario, params),
                                           self.table, params, log)
        log.info(self.controller.design.describe())
        self.loop_io = io = loop_endpoints(self.scenario, params, self.cdr)
        self.command_pub = self.create_publisher(io.command_type, io.command_topic, loop_qos())
        self.error_pub = self.create_publisher(TrackingError, TRACKING_ERROR_TOPIC, loop_qos())
        self.samples_in = DeafStart(
            lambda on_message: self.create_subscription(io.state_type, io.state_topic,
                                                        on_message, loop_qos(10), raw=True),
            self.destroy_subscription, lambda: self.count_publishers(io.state_topic),
            self._on_sample, log, absolute_topic(io.state_topic))
        self.create_subscription(StepInjectionSetMsg, STEP_INJECTION_TOPIC, self._on_step_injection,
                                 latched_qos())
        self.gate = StartGate(params['min_command_subscribers'], params['min_error_subscribers'],
                              params['wait_for_step_injection'], log)
        self._begin(self.scenario, params['stop_after_steps'])
        self.episodes = (EpisodeEndpoint(self, self._start_episode) if params['episodes']
                         else None)
        report_realtime_scheduling(self, params['realtime_priority'], CONTROLLER_CPU)
        log.info(self.settings.describe())
        # Said once when no plant is discovered (another host, another range): wall time.
        self.peer_wait = PeerWait(time.monotonic(), discovery_hint(), log,
                                  topic='/' + io.state_topic.lstrip('/'))
        self._peer_timer = self.create_timer(1.0, self._check_peers,
                                             clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self._deaf_timer = self.create_timer(DEAF_CHECK_PERIOD_S, self._check_deaf_start,
                                             clock=RosClock(clock_type=ClockType.STEADY_TIME))
        self.health = DiagnosticsPublisher(self, HealthThresholds.from_parameters(params),
                                           self.counts, self._health_view)

    def release(self) -> None:
        super().release()
        self.settings = self.episodes = None

    def _health_view(self) -> LoopView:
        self.counts.late_commands = self.drops.total      # the samples it could not answer
        monitor = self.monitor
        return LoopView(self.lifecycle_state, self.count_publishers(self.loop_io.state_topic),
                        self.active and self.sequencer.started and not monitor.done
                        and (self.episodes is None or self.episodes.running), fault=monitor.fault)

    # What run_node reads: the end of the run and its exit code (qg_controller.supervision).
    done = property(lambda self: self.settings is not None and self.episodes is None
                    and self.monitor.done,
                    doc='True once stop_after_steps was answered (serving episodes: never)')
    exit_code = property(lambda self: self.monitor.exit_code if self.settings else 0,
                         doc='0, or 4: the alarm latched')
    controller = property(lambda self: self.settings.controller, doc='the control law')

    # -- episodes ----------------------------------------------------------------
    def _begin(self, scenario: Scenario, stop_after_steps: int) -> None:
        """The bookkeeping of a run from its first sample (the law is ``settings``')."""
        self.sequencer = SampleSequencer(scenario.sample_period_s)
        self.monitor = RunMonitor(self.controller, stop_after_steps, self.get_logger())
        self.last_command: Optional[bytes] = None   # the command of the last answered (CDR)
        self.paused_steps = 0        # answered inactive: the law's time (its reference) waited

    def _start_episode(self, request: EpisodeRequest) -> Optional[str]:
        """The law built afresh from ``request``'s scenario and the live parameters."""
        started = episode_settings(request, self.get_parameter('scenario_file').value,
                                   self.scenario, self.settings, self.get_logger())
        if isinstance(started, str):
            return started
        scenario, self.settings = started
        self.loop_io = loop_endpoints(scenario, self.settings.values, self.cdr)  # lead, K_T
        self._begin(scenario, max(request.steps - 1, 0))
        return None

    def _check_deaf_start(self) -> None:
        if self.episodes is not None and not self.episodes.running:
            self.samples_in.not_due()      # the plant sends once an episode is started
        elif self.samples_in.check():
            self._deaf_timer.cancel()

    def _check_peers(self) -> None:
        self.peer_wait.check(time.monotonic(), self.count_publishers(self.loop_io.state_topic))
        if self.peer_wait.done:
            self._peer_timer.cancel()

    # -- parameters --------------------------------------------------------------
    def _on_set_parameters(self, params: List[Parameter]) -> SetParametersResult:
        """rclpy has checked read-only, type and range by now; the settings check the rest
        (unconfigured: ``configure`` does)."""
        reason = (self.settings.change(params) if self.settings is not None
                  else self.table.reason(params))
        return SetParametersResult(successful=reason is None, reason=reason or '')

    def _on_step_injection(self, msg: StepInjectionSetMsg) -> None:
        """The tuner's result: applied through the parameters, so ``ros2 param get`` shows it."""
        try:
            changes = step_injection_changes(tuned_step_injections_from_msg(msg))
        except StepInjectionError as exc:
            self.get_logger().error(step_injection_refused(msg.source, str(exc)))
            return
        if not changes:
            return
        result = self.set_parameters_atomically([Parameter(name, value=value)
                                                 for name, value in changes])
        if not result.successful:
            self.get_logger().error(step_injection_refused(msg.source, result.reason))
            return
        self.gate.applied_step_injection(msg.source, self.sequencer.last_step)

    # -- loop --------------------------------------------------------------------
    def _on_sample(self, raw: bytes) -> None:
        self.counts.heard(time.monotonic())
        if (not (self.active or self.sequencer.started) or self.monitor.done
                or (self.episodes is not None and not self.episodes.running)):
            return
        try:
            sample = self.loop_io.read_sample(raw)     # (sec, nanosec, step, position [m])
        except (QgError, CdrError) as exc:             # a JointState without the joint
            self.drops.drop('malformed', f'dropped a sample: {exc}')
            return
        if not self.active:      # the drive's safe state, held: 0 A, the plant's loop goes on
            self.command_pub.publish(self.loop_io.command(sample[2], *sample[:2], 0.0))
            self.paused_steps += sample[2] - self.sequencer.last_step   # the reference waits
            self.sequencer.answered(sample[2], sample[3])   # activated: the law from the next
            return
        if self.episodes is not None and not self.sequencer.started and sample[2] != 0:
            return                           # the last episode's, taken after the reset
        # The readiness check is only needed (and only made) before the first answer.
        ready = self.sequencer.started or self.gate.ready(
            self.command_pub.get_subscription_count(), self.error_pub.get_subscription_count())
        decision = self.sequencer.decide(sample[2], sample[3], ready)
        if decision.runs_the_law:          # first: the path of (nearly) every sample
            if decision.text is not None:   # joining, or resumed after a gap: rate-limited
                self.notices.drop(decision.action.value, decision.text)
            self._answer(*sample)
        elif decision.action is SampleAction.REPEAT:
            self.command_pub.publish(self.last_command)  # the plant re-sent it: answer again
        elif decision.action is SampleAction.DROP:
            self.drops.drop(decision.kind, decision.text)

    def _answer(self, sec: int, nanosec: int, step: int, position_m: float) -> None:
        """Run the law on the sample (stamped (sec, nanosec)), publish its command and its
        tracking error, stamped like the sample."""
        try:
            out = self.controller.update(step - self.paused_steps, position_m)
        except ControllerError as exc:
            self.drops.drop('invalid', f'dropped encoder sample {step}: {exc}')
            return
        command = self.loop_io.command(step, sec, nanosec, out.current_total_a)
        self.command_pub.publish(command)
        self.sequencer.answered(step, position_m)
        self.last_command = command
        mode = self.monitor.answered(step, out)
        self.counts.answered(out.error_m, out.limited)
        self.error_pub.publish(self.cdr.tracking_error(step, sec, nanosec, out, mode))
        if self.monitor.done and self.episodes is not None:
            self.episodes.finished(step + 1, self.monitor.exit_code,
                                   f'answered samples 0 .. {step}')

    def ready_but_for_the_plant(self) -> bool:
        """Ready to answer the first sample but for the plant's own subscription to the
        commands (StartGate); a composed graph creates its plant then (qg_stack.composed)."""
        return self.gate.ready_but_for_the_plant(self.command_pub.get_subscription_count(),
                                                 self.error_pub.get_subscription_count())


def main(args=None) -> None:
    sys.exit(run_node(ControllerNode, args))


if __name__ == '__main__':
    main()
