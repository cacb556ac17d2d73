"""The controller of Fig. 4 as a ROS 2 node: one current command per encoder sample.

Subscribes /encoder (qg_msgs/EncoderSample) and /step_injection (qg_msgs/StepInjectionSet,
transient local); publishes /current_command (qg_msgs/CurrentCommand) with the step of the
sample it answers, and /tracking_error (qg_msgs/TrackingError) with every part of the current.
All control is in ``qg_controller.law``; this node converts messages and parameters.

Parameters (settable live with ``ros2 param set`` except those marked read-only):
  scenario_file (read-only), mode (none | conventional | proposed),
  step_injection.to_negative.tau_s / .g_s_a, step_injection.to_positive.tau_s / .g_s_a,
  step_waveform (read-only: square | step), stop_after_steps (read-only),
  following_error_limit_m (read-only, default 1 mm, 0 disables), wait_for_step_injection
  (read-only, default false: do not answer the first sample before a step injection arrived on
  /step_injection and was applied; the plant re-sends it), min_command_subscribers and
  min_error_subscribers (read-only).

A set from outside (``ros2 param set``, the SetParameters services, /step_injection) is
validated as a whole and refused with a reason, keeping every old value: a value of the wrong
type, a read-only parameter, tau_s outside [0, 10] s, |g_s| above the current limit, NaN or
inf, an unknown mode. On the command line the same mistakes end the node with one line
``error: ...`` and exit code 2.

Faults (every dropped sample is counted; the first 10 of each kind are logged, then every
1000th):
* An encoder sample with a NaN or +-inf position: dropped, ``dropped a non-finite encoder
  sample at step K``; beyond 1e6 m: ``dropped encoder sample K: ...``; the PID is not touched.
* A sample for a step already answered: the same sample again (the plant re-sent it) is
  answered again with the same command; another position for that step is dropped,
  ``dropped a repeated sample for step K ...``; an older step is dropped, ``dropped an old
  sample for step K: already at step N``.
* A sample ahead of the next step (K > N + 1): dropped, ``dropped a sample for step K while
  at step N ...``; if the next sample continues from it (K + 1: samples were really lost) the
  controller follows the plant there, ``encoder resumed at step K + 1 after a gap ...``.
* The first sample may be any step: a controller started in a run in progress (e.g. restarted
  after a crash) starts at the plant's step N and logs ``joining the run at step N ...``. Its
  PID starts from rest, so the feedback current is not the one the old controller had: expect
  a transient (largest where the integrator held much, e.g. friction in mode none).
* The current limit: every command is within +-current_limit_a of the scenario (the first clip
  and every 1000th are logged, ``current limit 20 A clipped the command at step K``).
* The following-error limit: the first sample with |e| > following_error_limit_m stops the
  motion: the controller logs one error line ``following error |e| = ... mm at step K (...)
  exceeds the limit 1 mm: motion stopped, 0 A commanded from now on (latched)`` and from then
  answers every sample with 0 A (current_limited true on /tracking_error, every part of the
  current 0), like a servo drive whose following-error alarm disabled it: a lockstep plant
  runs on with the drive off. The alarm stays latched until the node is restarted; the node
  then exits with code 4 (at stop_after_steps, or on SIGINT/SIGTERM).

Exit codes: 0 done (stop_after_steps) or SIGINT/SIGTERM; 2 a bad scenario or parameter at
start; 4 the following-error alarm latched during the run.
"""

from __future__ import annotations

import math
import sys
from typing import List, Optional

from qg_msgs.msg import CurrentCommand, EncoderSample
from qg_msgs.msg import StepInjectionSet as StepInjectionSetMsg, TrackingError
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter

from qg_common.errors import NodeConfigError
from qg_common.node_runner import DropReporter, declare_scenario, run_node
from qg_common.qos import latched_qos, loop_qos
from qg_common.topics import CURRENT_COMMAND_TOPIC, ENCODER_TOPIC, STEP_INJECTION_TOPIC, TRACKING_ERROR_TOPIC

from .following_error import DEFAULT_FOLLOWING_ERROR_LIMIT_M, validate_following_error_limit
from .law import MODES, Controller, ControllerError
from .step_injection import WAVEFORMS, StepInjection, validate_step_injection

DIRECTIONS = {'to_positive': 1, 'to_negative': -1}
MAX_TAU_S = 10.0
MAX_FOLLOWING_ERROR_LIMIT_M = 1.0
EXIT_FOLLOWING_ERROR = 4


def injection_parameter(direction_name: str, field: str) -> str:
    return f'step_injection.{direction_name}.{field}'


class ControllerNode(Node):
    def __init__(self) -> None:
        super().__init__('controller')
        self.scenario = declare_scenario(self)
        limit = self.scenario.controller.current_limit_a
        mode = self.declare_parameter('mode', 'conventional', ParameterDescriptor(
            description='none: no friction compensation; conventional: friction table; '
                        'proposed: friction table + injected step',
            additional_constraints='one of: ' + ', '.join(MODES))).value
        if mode not in MODES:
            raise NodeConfigError(f'parameter mode must be one of {", ".join(MODES)}, got "{mode}"')
        for name in DIRECTIONS:
            self.declare_parameter(injection_parameter(name, 'tau_s'), 0.0, ParameterDescriptor(
                description=f'time after a reversal {name.replace("_", " ")} velocity at which '
                            'the step is injected [s]',
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=MAX_TAU_S)]))
            self.declare_parameter(injection_parameter(name, 'g_s_a'), 0.0, ParameterDescriptor(
                description='size of the injected step [A]; the current applied is '
                            f'{"-" if DIRECTIONS[name] > 0 else "+"}g_s',
                floating_point_range=[FloatingPointRange(from_value=-limit, to_value=limit)]))
        waveform = self.declare_parameter('step_waveform', 'square', ParameterDescriptor(
            read_only=True,
            description='square: each tau_s switches the injected level to -d g_s/2 (no release '
                        'step at the next reversal); step: Fig. 7 literally, released at the '
                        'next reversal',
            additional_constraints='one of: ' + ', '.join(WAVEFORMS))).value
        if waveform not in WAVEFORMS:
            raise NodeConfigError(f'parameter step_waveform must be one of {", ".join(WAVEFORMS)}, '
                                  f'got "{waveform}"')
        self.stop_after_steps = self.declare_parameter(
            'stop_after_steps', 0, ParameterDescriptor(
                read_only=True, description='exit after answering this step (0: run until stopped)',
                integer_range=[IntegerRange(from_value=0, to_value=2**62, step=1)])).value

        # A recorder must be matched before the first command, or it would miss it.
        self.min_command_subscribers, self.min_error_subscribers = (
            self.declare_parameter(f'min_{name}_subscribers', default, ParameterDescriptor(
                read_only=True, description=f'do not answer a sample before {topic} has this '
                'many matched subscribers (the plant re-sends it)',
                integer_range=[IntegerRange(from_value=0, to_value=100, step=1)])).value
            for name, topic, default in (('command', CURRENT_COMMAND_TOPIC, 1),
                                         ('error', TRACKING_ERROR_TOPIC, 0)))
        # Dynamically typed so that ``-p following_error_limit_m:=0`` (an integer) disables it;
        # the value is checked here instead.
        following_error_limit_m = self.declare_parameter(
            'following_error_limit_m', DEFAULT_FOLLOWING_ERROR_LIMIT_M, ParameterDescriptor(
                read_only=True, dynamic_typing=True,
                description='stop the motion (0 A from then on, latched) when |e| exceeds this '
                            f'[m], at most {MAX_FOLLOWING_ERROR_LIMIT_M:g} m; 0 disables',
                floating_point_range=[FloatingPointRange(
                    from_value=0.0, to_value=MAX_FOLLOWING_ERROR_LIMIT_M)])).value
        reason = validate_following_error_limit(following_error_limit_m)
        if reason is None and following_error_limit_m > MAX_FOLLOWING_ERROR_LIMIT_M:
            reason = (f'following_error_limit_m must be at most {MAX_FOLLOWING_ERROR_LIMIT_M:g} m, '
                      f'got {following_error_limit_m!r}')
        if reason is not None:
            raise NodeConfigError(f'parameter {reason}')
        following_error_limit_m = float(following_error_limit_m)
        self.wait_for_step_injection = self.declare_parameter(
            'wait_for_step_injection', False, ParameterDescriptor(
                read_only=True, description='do not answer the first sample before a step '
                'injection from /step_injection was applied (the plant re-sends it)')).value
        self.controller = Controller(self.scenario, mode, step_waveform=waveform,
                                     following_error_limit_m=following_error_limit_m)
        self._apply_injections_from_parameters()
        self.get_logger().info(self.controller.design.describe())
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.command_pub = self.create_publisher(CurrentCommand, CURRENT_COMMAND_TOPIC, loop_qos())
        self.error_pub = self.create_publisher(TrackingError, TRACKING_ERROR_TOPIC, loop_qos())
        self.create_subscription(EncoderSample, ENCODER_TOPIC, self._on_sample, loop_qos(10))
        self.create_subscription(StepInjectionSetMsg, STEP_INJECTION_TOPIC, self._on_step_injection,
                                 latched_qos())
        self.sample_period_s = self.scenario.sample_period_s
        self.last_step: Optional[int] = None
        self.last_position_m: Optional[float] = None
        self.last_command: Optional[CurrentCommand] = None
        self._dropped_ahead: Optional[int] = None   # the last sample dropped as ahead of the next
        self.step_injection_applied = False
        self._waiting_reported = False
        self.clip_count = 0
        self.drops = DropReporter(self.get_logger())
        self.done = False
        self.exit_code = 0
        # Stopped by the alarm, the plant and a recorder are still there: deliver before exiting.
        self.deliver_before_exit = True
        self.get_logger().info(
            f'mode {mode}, current limit {limit:g} A, following-error limit '
            + (f'{following_error_limit_m * 1e3:g} mm' if following_error_limit_m else 'off'))

    # -- parameters --------------------------------------------------------------
    def _injection_from_parameters(self, direction_name: str, overrides: dict) -> StepInjection:
        def value(field: str) -> float:
            name = injection_parameter(direction_name, field)
            return float(overrides.get(name, self.get_parameter(name).value))
        return StepInjection(value('tau_s'), value('g_s_a'))

    def _apply_injections_from_parameters(self, overrides: Optional[dict] = None) -> None:
        for name, direction in DIRECTIONS.items():
            injection = self._injection_from_parameters(name, overrides or {})
            # g_s = 0 is no injection for that direction: the other one is then a plain step
            # of its full size, not half of a square wave (qg_controller.step_injection).
            self.controller.set_step_injection(direction, injection if injection.g_s_a else None)

    def _on_set_parameters(self, params: List[Parameter]) -> SetParametersResult:
        """Validate every change first; apply all or nothing, so the last good values stay."""
        overrides = {}
        new_mode = None
        for param in params:
            if param.name == 'mode':
                if param.value not in MODES:
                    return SetParametersResult(
                        successful=False, reason=f'mode must be one of {", ".join(MODES)}')
                new_mode = param.value
            elif param.name.startswith('step_injection.'):
                if param.type_ not in (Parameter.Type.DOUBLE, Parameter.Type.INTEGER):
                    return SetParametersResult(successful=False,
                                               reason=f'{param.name} must be a number')
                overrides[param.name] = float(param.value)
        limit = self.scenario.controller.current_limit_a
        for name in DIRECTIONS:
            tau = overrides.get(injection_parameter(name, 'tau_s'),
                                self.get_parameter(injection_parameter(name, 'tau_s')).value)
            g_s = overrides.get(injection_parameter(name, 'g_s_a'),
                                self.get_parameter(injection_parameter(name, 'g_s_a')).value)
            reason = validate_step_injection(float(tau), float(g_s), limit)
            if reason is not None:
                return SetParametersResult(successful=False, reason=f'{name}: {reason}')
        if overrides:
            self._apply_injections_from_parameters(overrides)
            self.get_logger().info('step injection: ' + ', '.join(
                f'{k} = {v:.6g}' for k, v in sorted(overrides.items())))
        if new_mode is not None and new_mode != self.controller.mode:
            self.controller.set_mode(new_mode)
            self.get_logger().info(f'mode {new_mode}')
        return SetParametersResult(successful=True)

    def _on_step_injection(self, msg: StepInjectionSetMsg) -> None:
        """The tuner's result: applied through the parameters, so ``ros2 param get`` shows it."""
        params = []
        for entry in msg.injections:
            name = {1: 'to_positive', -1: 'to_negative'}.get(entry.reversal_direction)
            if name is None:
                self.get_logger().warning(
                    f'ignored a step injection with reversal_direction {entry.reversal_direction}')
                continue
            params += [Parameter(injection_parameter(name, 'tau_s'), value=float(entry.tau_s)),
                       Parameter(injection_parameter(name, 'g_s_a'), value=float(entry.g_s_a))]
        if not params:
            return
        result = self.set_parameters_atomically(params)
        if result.successful:
            self.step_injection_applied = True
            at = ('before the first sample' if self.last_step is None
                  else f'after step {self.last_step}')
            self.get_logger().info(
                f'step injection from {msg.source or "the step-injection topic"} applied {at}')
        else:
            self.get_logger().error(f'rejected the step injection from {msg.source or "topic"}: '
                                    f'{result.reason}; keeping the last good values')

    # -- loop --------------------------------------------------------------------
    def _on_sample(self, msg: EncoderSample) -> None:
        if self.done:
            return
        step = msg.step
        position = msg.position_m
        last = self.last_step
        if last is not None and step <= last:
            if step < last:
                self.drops.drop('old', f'dropped an old sample for step {step}: already at '
                                f'step {last}')
            elif position == self.last_position_m:
                self.command_pub.publish(self.last_command)  # the plant re-sent it: answer again
            else:
                self.drops.drop('repeated', f'dropped a repeated sample for step {step} with '
                                f'another position ({position!r} m, answered '
                                f'{self.last_position_m!r} m)')
            return
        if last is None and not self._ready_to_start():
            return
        if not math.isfinite(position):
            self.drops.drop('non-finite', f'dropped a non-finite encoder sample at step {step} '
                            f'({position!r} m)')
            return
        if last is None:
            if step:
                self.get_logger().warning(
                    f'joining the run at step {step} (t = {step * self.sample_period_s:g} s): the '
                    'PID starts from rest (integrator zero), expect a transient')
        elif step != last + 1:
            if self._dropped_ahead is None or step != self._dropped_ahead + 1:
                self._dropped_ahead = step
                self.drops.drop('ahead', f'dropped a sample for step {step} while at step {last} '
                                f'(expected {last + 1})')
                return
            self.get_logger().warning(f'encoder resumed at step {step} after a gap from step '
                                      f'{last}: following it, the PID continues')
        self._dropped_ahead = None
        try:
            out = self.controller.update(step, position)
        except ControllerError as exc:
            self.drops.drop('invalid', f'dropped encoder sample {step}: {exc}')
            return
        stamp = msg.header.stamp
        command = CurrentCommand()
        command.header.stamp = stamp
        command.step = step
        command.current_a = out.current_total_a
        self.command_pub.publish(command)
        self.last_step = step
        self.last_position_m = position
        self.last_command = command
        if out.stopped:
            if self.exit_code != EXIT_FOLLOWING_ERROR:
                self.exit_code = EXIT_FOLLOWING_ERROR
                self.get_logger().error(self.controller.following_error_alarm.describe())
        elif out.limited:
            self.clip_count += 1
            if self.clip_count == 1 or self.clip_count % 1000 == 0:
                self.get_logger().warning(
                    f'current limit {self.controller.current_limit_a:g} A clipped the command at '
                    f'step {step} ({self.clip_count} samples so far)')
        self.error_pub.publish(self._tracking_error(step, stamp, out))
        if self.stop_after_steps and step >= self.stop_after_steps:
            self.done = True
            if self.controller.stopped:
                self.get_logger().error(f'stopping after step {step} with the following-error '
                                        f'alarm latched since step '
                                        f'{self.controller.following_error_alarm.step}')

    def _ready_to_start(self) -> bool:
        if (self.command_pub.get_subscription_count() < self.min_command_subscribers
                or self.error_pub.get_subscription_count() < self.min_error_subscribers):
            return False
        if self.wait_for_step_injection and not self.step_injection_applied:
            if not self._waiting_reported:
                self._waiting_reported = True
                self.get_logger().info('waiting for a step injection on /step_injection before '
                                       'answering the first sample')
            return False
        return True

    def _tracking_error(self, step: int, stamp, out) -> TrackingError:
        msg = TrackingError()
        msg.header.stamp = stamp
        msg.header.frame_id = 'x_axis'
        msg.step = step
        msg.reference_m = out.reference_m
        msg.position_m = out.position_m
        msg.error_m = out.error_m
        msg.current_feedforward_a = out.current_feedforward_a
        msg.current_feedback_a = out.current_feedback_a
        msg.current_friction_compensation_a = out.current_friction_compensation_a
        msg.current_step_injection_a = out.current_step_injection_a
        msg.current_total_a = out.current_total_a
        msg.current_limited = out.limited
        msg.time_since_reversal_s = out.time_since_reversal_s
        msg.reversal_direction = out.reversal_direction
        msg.mode = self.controller.mode
        return msg


def main(args=None) -> None:
    sys.exit(run_node(ControllerNode, args))


if __name__ == '__main__':
    main()
