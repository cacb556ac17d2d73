"""The controller of Fig. 4 as a ROS 2 node: one current command per encoder sample.

Subscribes /encoder (qg_msgs/EncoderSample) and /step_injection (qg_msgs/StepInjectionSet,
transient local); publishes /current_command (qg_msgs/CurrentCommand) with the step of the
sample it answers, and /tracking_error (qg_msgs/TrackingError) with every part of the current.
All control is in ``qg_controller.law``, the rules of which sample is answered in
``qg_controller.sample_sequencing``, the messages in ``qg_controller.messages``; this node
moves messages and parameters (declared from ``PARAMETERS``) to and from them.

Parameters (settable live with ``ros2 param set`` except those marked read-only):
  scenario_file (read-only), mode (none | conventional | proposed),
  step_injection.to_negative.tau_s / .g_s_a, step_injection.to_positive.tau_s / .g_s_a,
  step_injection_table_file (a table of (tau_s, g_s) over the reversal's acceleration, the
  CSV of ``qg_controller.step_injection``; empty: the fixed step above),
  step_waveform (read-only: square | step), stop_after_steps (read-only),
  following_error_limit_m (read-only, default 1 mm, 0 disables), wait_for_step_injection
  (read-only, default false: do not answer the first sample before a step injection arrived on
  /step_injection and was applied; the plant re-sends it), min_command_subscribers and
  min_error_subscribers (read-only).

Every parameter is declared from one table (``PARAMETERS``, ``qg_common.parameters``). A set
from outside (``ros2 param set``, the SetParameters services, /step_injection) is validated as
a whole and refused with a reason, keeping every old value: a value of the wrong type, a
read-only parameter, tau_s outside [0, 10] s, |g_s| above the current limit, NaN or inf, an
unknown mode, a step-injection table file that cannot be read or holds a bad point (the
reason names the file and line) or a g_s above the current limit. A double parameter takes
an integer as a person types it (``ros2 param set /controller
step_injection.to_negative.tau_s 1`` sets 1.0; ``... -1`` is refused for its
range, the reason names it). On the command line the same mistakes end the node with one line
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

if __name__ == '__main__':
    from qg_common.early_stop import exit_on_stop_during_imports
    exit_on_stop_during_imports()       # before the seconds of rclpy's imports

import sys
from dataclasses import replace
from typing import Dict, Iterator, List, Optional, Tuple, Union

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from qg_common.errors import NodeConfigError
from qg_common.graph_guard import refuse_if_taken
from qg_common.node_runner import DropReporter, declare_scenario, report_realtime_scheduling, run_node
from qg_common.parameters import ParameterSpec, ParameterTable
from qg_common.qos import latched_qos, loop_qos
from qg_common.realtime import CONTROLLER_CPU, MAX_PRIORITY
from qg_common.topics import CURRENT_COMMAND_TOPIC, ENCODER_TOPIC, STEP_INJECTION_TOPIC, TRACKING_ERROR_TOPIC
from qg_msgs.msg import CurrentCommand, EncoderSample, TrackingError
from qg_msgs.msg import StepInjectionSet as StepInjectionSetMsg

from .errors import StepInjectionError
from .following_error import DEFAULT_FOLLOWING_ERROR_LIMIT_M
from .law import MAX_FRICTION_TABLE_TIME_OFFSET_S, MODES, Controller, ControllerError, ControlOutput
from .messages import ControllerCdr, sample_from_cdr, tuned_step_injections_from_msg
from .sample_sequencing import SampleAction, SampleSequencer
from .step_injection import (
    WAVEFORMS,
    StepInjection,
    StepInjectionTable,
    load_step_injection_table,
    validate_step_injection,
)

__all__ = ['PARAMETERS', 'STEP_INJECTION_TABLE_FILE', 'ControllerNode', 'parameter_table',
           'injection_parameter', 'main']

DIRECTIONS = {'to_positive': 1, 'to_negative': -1}
DIRECTION_NAMES = {d: name for name, d in DIRECTIONS.items()}
MAX_TAU_S = 10.0
MAX_FOLLOWING_ERROR_LIMIT_M = 1.0
EXIT_FOLLOWING_ERROR = 4


def injection_parameter(direction_name: str, field: str) -> str:
    """``step_injection.<to_positive|to_negative>.<tau_s|g_s_a>``."""
    return f'step_injection.{direction_name}.{field}'


def _injection_specs(name: str) -> Iterator[ParameterSpec]:
    yield ParameterSpec(
        injection_parameter(name, 'tau_s'), 0.0, f'time after a reversal {name.replace("_", " ")} '
        'velocity at which the step is injected [s]', float_range=(0.0, MAX_TAU_S))
    # Its range, +-current_limit_a, is the scenario's: set by parameter_table.
    yield ParameterSpec(
        injection_parameter(name, 'g_s_a'), 0.0, 'size of the injected step [A]; the current '
        f'applied is {"-" if DIRECTIONS[name] > 0 else "+"}g_s')


STEP_INJECTION_TABLE_FILE = 'step_injection_table_file'

# Every parameter of the controller (besides scenario_file); mode, the step injection, its
# table and the friction-table time offset are settable live, the others only on the command line.
PARAMETERS = (
    ParameterSpec('mode', 'conventional', 'none: no friction compensation; conventional: '
                  'friction table; proposed: friction table + injected step', choices=MODES),
    *(spec for name in DIRECTIONS for spec in _injection_specs(name)),
    # Industrial quadrant compensations adapt the pulse to the acceleration at the quadrant;
    # when set, this table wins over the fixed step above (mode proposed).
    ParameterSpec(STEP_INJECTION_TABLE_FILE, '', 'CSV table of (tau_s [s], g_s [A]) per reversal '
                  'direction over the reversal acceleration [m/s^2], read at each reversal from '
                  'the reference\'s acceleration (linear in a, held at the ends); empty: the '
                  'fixed step_injection.* values'),
    ParameterSpec('friction_table_time_offset_s', 0.0, 'read the friction table at the reference '
                  'of t + offset [s] (0: the paper\'s conventional compensation)',
                  float_range=(0.0, MAX_FRICTION_TABLE_TIME_OFFSET_S)),
    ParameterSpec('step_waveform', 'square', 'square: each tau_s switches the injected level to '
                  '-d g_s/2 (no release step at the next reversal); step: Fig. 7 literally, '
                  'released at the next reversal', read_only=True, choices=WAVEFORMS),
    ParameterSpec('stop_after_steps', 0, 'exit after answering this step (0: run until stopped)',
                  read_only=True, integer_range=(0, 2**62)),
    # A recorder must be matched before the first command, or it would miss it.
    *(ParameterSpec(f'min_{name}_subscribers', default, f'do not answer a sample before {topic} '
                    'has this many matched subscribers (the plant re-sends it)', read_only=True,
                    integer_range=(0, 100))
      for name, topic, default in (('command', CURRENT_COMMAND_TOPIC, 1),
                                   ('error', TRACKING_ERROR_TOPIC, 0))),
    ParameterSpec('following_error_limit_m', DEFAULT_FOLLOWING_ERROR_LIMIT_M, 'stop the motion '
                  '(0 A from then on, latched) when |e| exceeds this [m], at most '
                  f'{MAX_FOLLOWING_ERROR_LIMIT_M:g} m; 0 disables', read_only=True,
                  float_range=(0.0, MAX_FOLLOWING_ERROR_LIMIT_M)),
    ParameterSpec('wait_for_step_injection', False, 'do not answer the first sample before a '
                  'step injection from /step_injection was applied (the plant re-sends it)',
                  read_only=True),
    ParameterSpec('realtime_priority', 0, 'for a real-time plant: SCHED_FIFO priority of every '
                  f'thread of the process, on CPU {CONTROLLER_CPU} (0: none; refused by the '
                  'system: none, said once)', read_only=True, integer_range=(0, MAX_PRIORITY)),
)


def parameter_table(current_limit_a: float) -> ParameterTable:
    """PARAMETERS with |g_s| bounded by the scenario's current limit [A]."""
    return ParameterTable(
        replace(spec, float_range=(-current_limit_a, current_limit_a))
        if spec.name.endswith('.g_s_a') else spec for spec in PARAMETERS)


class ControllerNode(Node):
    def __init__(self, **node_options) -> None:
        # node_options (rclpy Node keywords, e.g. cli_args): a composed graph gives each
        # node of its one process its own parameters (qg_stack.composed).
        super().__init__('controller', **node_options)
        refuse_if_taken(self)        # started alone: not a second one of its name on the domain
        self.scenario = declare_scenario(self)
        self.parameters = parameter_table(self.scenario.controller.current_limit_a)
        params = self.parameters.declare(self)
        self.stop_after_steps = params['stop_after_steps']
        self.min_command_subscribers = params['min_command_subscribers']
        self.min_error_subscribers = params['min_error_subscribers']
        self.wait_for_step_injection = params['wait_for_step_injection']
        self.controller = Controller(self.scenario, params['mode'],
                                     step_waveform=params['step_waveform'],
                                     following_error_limit_m=params['following_error_limit_m'],
                                     friction_table_time_offset_s=params['friction_table_time_offset_s'])
        self._apply_injections_from_parameters()
        table = self._step_injection_table(params[STEP_INJECTION_TABLE_FILE])
        if isinstance(table, str):
            raise NodeConfigError(f'parameter {table}')
        self._apply_step_injection_table(table, params[STEP_INJECTION_TABLE_FILE])
        self.get_logger().info(self.controller.design.describe())
        self.add_pre_set_parameters_callback(self.parameters.coerce)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.command_pub = self.create_publisher(CurrentCommand, CURRENT_COMMAND_TOPIC, loop_qos())
        self.error_pub = self.create_publisher(TrackingError, TRACKING_ERROR_TOPIC, loop_qos())
        # The 1 kHz messages as CDR bytes, their layouts built once (qg_common.cdr: why).
        self.cdr = ControllerCdr()
        self.create_subscription(EncoderSample, ENCODER_TOPIC, self._on_sample, loop_qos(10),
                                 raw=True)
        self.create_subscription(StepInjectionSetMsg, STEP_INJECTION_TOPIC, self._on_step_injection,
                                 latched_qos())
        self.sequencer = SampleSequencer(self.scenario.sample_period_s)
        self.last_command: Optional[bytes] = None   # the command of the last answered (CDR)
        self.step_injection_applied = False
        self._waiting_reported = False
        self.clip_count = 0
        self.drops = DropReporter(self.get_logger())
        self.notices = DropReporter(self.get_logger())   # rate-limited warnings, not drops
        self.done = False
        self.exit_code = 0
        # Stopped by the alarm, the plant and a recorder are still there: deliver before exiting.
        self.deliver_before_exit = True
        report_realtime_scheduling(self, params['realtime_priority'], CONTROLLER_CPU)
        limit_m = params['following_error_limit_m']
        self.get_logger().info(
            f'mode {params["mode"]}, current limit {self.controller.current_limit_a:g} A, '
            'following-error limit ' + (f'{limit_m * 1e3:g} mm' if limit_m else 'off'))

    # -- parameters --------------------------------------------------------------
    def _injections(self, overrides: Dict[str, float]) -> Dict[str, Tuple[float, float]]:
        """(tau_s [s], g_s [A]) per direction name: the parameters, ``overrides`` applied."""
        def value(name: str) -> float:
            return float(overrides.get(name, self.get_parameter(name).value))
        return {name: (value(injection_parameter(name, 'tau_s')),
                       value(injection_parameter(name, 'g_s_a'))) for name in DIRECTIONS}

    def _apply_injections_from_parameters(self, overrides: Optional[Dict[str, float]] = None) -> None:
        for name, (tau_s, g_s_a) in self._injections(overrides or {}).items():
            # g_s = 0 is no injection for that direction: the other one is then a plain step
            # of its full size, not half of a square wave (qg_controller.step_injection).
            self.controller.set_step_injection(DIRECTIONS[name],
                                               StepInjection(tau_s, g_s_a) if g_s_a else None)

    def _injections_reason(self, overrides: Dict[str, float]) -> Optional[str]:
        """Why the step injections with ``overrides`` applied are not usable, or None."""
        for name, (tau_s, g_s_a) in self._injections(overrides).items():
            reason = validate_step_injection(tau_s, g_s_a, self.controller.current_limit_a)
            if reason is not None:
                return f'{name}: {reason}'
        return None

    def _step_injection_table(self, path: str) -> Union[StepInjectionTable, None, str]:
        """The table the file ``path`` holds (None for ''), or the one-line reason it is not
        usable: unreadable, a bad point, a g_s above this controller's current limit."""
        if not path:
            return None
        try:
            table = load_step_injection_table(path)
        except StepInjectionError as exc:
            return f'{STEP_INJECTION_TABLE_FILE}: {exc}'
        reason = table.check(self.controller.current_limit_a)
        return table if reason is None else f'{STEP_INJECTION_TABLE_FILE}: {path}: {reason}'

    def _apply_step_injection_table(self, table: Optional[StepInjectionTable], path: str) -> None:
        self.controller.set_step_injection_table(table)   # checked by _step_injection_table
        if table is None:
            return
        self.get_logger().info(f'step-injection table {path}: ' + '; '.join(
            f'{DIRECTION_NAMES[d]} ' + ', '.join(f'{a:.4g} m/s^2 -> ({tau * 1e3:.4g} ms, '
                                                 f'{g:.4g} A)' for a, tau, g in table.points(d))
            for d in (-1, 1) if table.points(d)))

    def _on_set_parameters(self, params: List[Parameter]) -> SetParametersResult:
        """Validate every change first; apply all or nothing, so the last good values stay.

        rclpy has checked read-only, type and range by now (after ParameterTable.coerce made
        an integer for a double a double); the table adds the choices, this the injections.
        """
        reason = self.parameters.reason(params)
        if reason is None:
            overrides = {p.name: float(p.value) for p in params
                         if p.name.startswith('step_injection.')}
            reason = self._injections_reason(overrides)
        table_files = [p.value for p in params if p.name == STEP_INJECTION_TABLE_FILE]
        if reason is None and table_files:
            table = self._step_injection_table(table_files[-1])   # read once, here
            if isinstance(table, str):
                reason = table
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        if table_files:
            self._apply_step_injection_table(table, table_files[-1])
            if table is None:
                self.get_logger().info('step-injection table off: the fixed step_injection.* '
                                       'values apply')
        if overrides:
            self._apply_injections_from_parameters(overrides)
            self.get_logger().info('step injection: ' + ', '.join(
                f'{k} = {v:.6g}' for k, v in sorted(overrides.items())))
        for p in params:   # range-checked by its descriptor; the law checks it again
            if p.name == 'friction_table_time_offset_s':
                self.controller.set_friction_table_time_offset(float(p.value))
        modes = [p.value for p in params if p.name == 'mode']
        if modes and modes[-1] != self.controller.mode:
            self.controller.set_mode(modes[-1])
            self.get_logger().info(f'mode {modes[-1]}')
        return SetParametersResult(successful=True)

    def _on_step_injection(self, msg: StepInjectionSetMsg) -> None:
        """The tuner's result: applied through the parameters, so ``ros2 param get`` shows it."""
        source = msg.source or 'the step-injection topic'
        try:
            steps = tuned_step_injections_from_msg(msg)
        except StepInjectionError as exc:
            self._reject_step_injection(msg, str(exc))
            return
        params = []
        for step in steps:
            name = DIRECTION_NAMES.get(step.direction)
            if name is None:
                self.get_logger().warning(
                    f'ignored a step injection with reversal_direction {step.direction}')
                continue
            params += [Parameter(injection_parameter(name, 'tau_s'), value=step.injection.tau_s),
                       Parameter(injection_parameter(name, 'g_s_a'), value=step.injection.g_s_a)]
        if not params:
            return
        result = self.set_parameters_atomically(params)
        if not result.successful:
            self._reject_step_injection(msg, result.reason)
            return
        self.step_injection_applied = True
        last = self.sequencer.last_step
        at = 'before the first sample' if last is None else f'after step {last}'
        self.get_logger().info(f'step injection from {source} applied {at}')

    def _reject_step_injection(self, msg: StepInjectionSetMsg, reason: str) -> None:
        self.get_logger().error(f'rejected the step injection from {msg.source or "topic"}: '
                                f'{reason}; keeping the last good values')

    # -- loop --------------------------------------------------------------------
    def _on_sample(self, raw: bytes) -> None:
        if self.done:
            return
        sample = sample_from_cdr(raw)        # (sec, nanosec, step, position [m])
        # The readiness check is only needed (and only made) before the first answer.
        ready = self.sequencer.started or self._ready_to_start()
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
            out = self.controller.update(step, position_m)
        except ControllerError as exc:
            self.drops.drop('invalid', f'dropped encoder sample {step}: {exc}')
            return
        command = self.cdr.command(step, sec, nanosec, out.current_total_a)
        self.command_pub.publish(command)
        self.sequencer.answered(step, position_m)
        self.last_command = command
        self._report_limits(step, out)
        # Once the alarm latched the drive is off: the topic says so, not the last mode.
        mode = 'stopped' if out.stopped else self.controller.mode
        self.error_pub.publish(self.cdr.tracking_error(step, sec, nanosec, out, mode))
        if self.stop_after_steps and step >= self.stop_after_steps:
            self.done = True
            if self.controller.stopped:
                self.get_logger().error(f'stopping after step {step} with the following-error '
                                        f'alarm latched since step '
                                        f'{self.controller.following_error_alarm.step}')

    def _report_limits(self, step: int, out: ControlOutput) -> None:
        """The following-error alarm once (and exit code 4), the current limit's clips sparsely."""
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

    def _ready_to_start(self) -> bool:
        return (self.command_pub.get_subscription_count() >= self.min_command_subscribers
                and self.ready_but_for_the_plant())

    def ready_but_for_the_plant(self) -> bool:
        """Ready to answer the first sample but for the plant's own subscription to the
        commands: the other subscribers (a recorder, observers) matched, the step injection
        applied when waited for. A composed graph creates its plant then (qg_stack.composed)."""
        if (self.command_pub.get_subscription_count() < self.min_command_subscribers - 1
                or self.error_pub.get_subscription_count() < self.min_error_subscribers):
            return False
        if self.wait_for_step_injection and not self.step_injection_applied:
            if not self._waiting_reported:
                self._waiting_reported = True
                self.get_logger().info('waiting for a step injection on /step_injection before '
                                       'answering the first sample')
            return False
        return True


def main(args=None) -> None:
    sys.exit(run_node(ControllerNode, args))


if __name__ == '__main__':
    main()
