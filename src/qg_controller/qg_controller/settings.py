"""The controller node's parameters and how a set of them is checked and applied (no rclpy).

Every parameter of the node (besides scenario_file) is a row of :data:`PARAMETERS`, with its
description, range and choices (``qg_common.parameters.reference_table`` renders it). A set from
outside (``ros2 param set``, the SetParameters services, a /step_injection message) is checked
as a whole by :meth:`ControllerSettings.change` and applied all or nothing: a refusal has a
one-line reason and leaves the controller and every parameter as they were (the last good
values). Reasons: a value outside its row (type, range, choices, NaN or inf), a step injection
the controller cannot use, a step-injection table file that cannot be read or holds a bad point
(the reason names the file and line), a g_s above the current limit or above the tighter
``step_injection_limit_a``, a learned-correction file that cannot be read, was learned at
another sample period or exceeds the current limit, and any change at all on a controller
started with ``lock_live_changes:=true``.

Who may move the axis: on a network every participant on the ROS domain can call every
parameter service (DDS security, SROS2, is not available with the PyPI wheels: their Fast DDS is
built without it). A controller beside a real drive is started with ``lock_live_changes:=true``
(its mode, step, step table, learned correction and time offset then stay those it was started
with, whoever asks) and, where steps may still be tuned live, with a ``step_injection_limit_a`` well below the
current limit (a step of up to the 20 A current limit at the next reversal is otherwise allowed).
"""

from __future__ import annotations

import os
from dataclasses import replace
from typing import Any, Dict, Iterable, Iterator, List, Mapping, Optional, Protocol, Sequence, Tuple, Union

from qg_common.diagnostics import DIAGNOSTICS_PARAMETERS
from qg_common.drop_reporter import Logger
from qg_common.episodes import episode_scenario
from qg_common.errors import NodeConfigError, QgError
from qg_common.joint_interface import COMMAND_PARAMETERS, STATE_PARAMETERS
from qg_common.parameters import AUTOSTART, ParameterSpec, ParameterTable
from qg_common.realtime import CONTROLLER_CPU, MAX_PRIORITY
from qg_common.scenario import Scenario
from qg_common.topics import CURRENT_COMMAND_TOPIC, TRACKING_ERROR_TOPIC

from .errors import StepInjectionError
from .following_error import DEFAULT_FOLLOWING_ERROR_LIMIT_M
from .law import MAX_FRICTION_TABLE_TIME_OFFSET_S, MODES, Controller
from .learned_correction import LearnedCorrection, LearnedCorrectionError, load_learned_correction
from .step_injection import (
    WAVEFORMS,
    StepInjection,
    StepInjectionTable,
    TunedStepInjection,
    load_step_injection_table,
    validate_step_injection,
)

__all__ = ['DIRECTIONS', 'DIRECTION_NAMES', 'LEARNED_CORRECTION_FILE', 'LOCK_LIVE_CHANGES',
           'PARAMETERS', 'STEP_INJECTION_LIMIT', 'STEP_INJECTION_TABLE_FILE',
           'ControllerSettings', 'NamedValue', 'controller_from_parameters', 'injection_parameter',
           'parameter_table', 'step_injection_changes']

DIRECTIONS = {'to_positive': 1, 'to_negative': -1}
DIRECTION_NAMES = {d: name for name, d in DIRECTIONS.items()}
MAX_TAU_S = 10.0
MAX_FOLLOWING_ERROR_LIMIT_M = 1.0
STEP_INJECTION_TABLE_FILE = 'step_injection_table_file'
LOCK_LIVE_CHANGES = 'lock_live_changes'
STEP_INJECTION_LIMIT = 'step_injection_limit_a'
LEARNED_CORRECTION_FILE = 'learned_correction_file'


def injection_parameter(direction_name: str, field: str) -> str:
    """``step_injection.<to_positive|to_negative>.<tau_s|g_s_a>``."""
    return f'step_injection.{direction_name}.{field}'


def _injection_specs(name: str) -> Iterator[ParameterSpec]:
    yield ParameterSpec(
        injection_parameter(name, 'tau_s'), 0.0, f'time after a reversal {name.replace("_", " ")} '
        'velocity at which the step is injected [s]', float_range=(0.0, MAX_TAU_S))
    # Its range, +-current_limit_a, is the scenario's: set by parameter_table.
    yield ParameterSpec(
        injection_parameter(name, 'g_s_a'), 0.0, 'size of the injected step [A], |g_s| at most '
        'the scenario\'s current_limit_a; the current applied is '
        f'{"-" if DIRECTIONS[name] > 0 else "+"}g_s; 0: no injection for this direction')


# Mode, the step injection, its table and the friction-table time offset are settable live,
# the others only on the command line.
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
    # Iterative learning over repeats of the motion (qg_tuner.learning writes the file).
    ParameterSpec(LEARNED_CORRECTION_FILE, '', 'CSV of a correction current [A] per reversal '
                  'direction over the samples after a reversal, learned over repeats of the '
                  'motion (qg_tuner.learning), added to the injected step in mode proposed; '
                  'empty: none'),
    ParameterSpec('friction_table_time_offset_s', 0.0, 'read the friction table at the reference '
                  'of t + offset [s] (0: the paper\'s conventional compensation)',
                  float_range=(0.0, MAX_FRICTION_TABLE_TIME_OFFSET_S)),
    # Who may move the axis (module docstring): both only at start, so that no one on the
    # network can lift them with the same ros2 param set they guard against.
    ParameterSpec(LOCK_LIVE_CHANGES, False, 'refuse every live change of mode, '
                  'step_injection.*, step_injection_table_file and friction_table_time_offset_s '
                  '(ros2 param set, /step_injection, set_parameters services) with a reason, and '
                  'an episode on another scenario than its own: on a network any node on the '
                  'domain may set parameters (no DDS security with the PyPI wheels)',
                  read_only=True),
    # Its range, [0, current_limit_a], is the scenario's: set by parameter_table.
    ParameterSpec(STEP_INJECTION_LIMIT, 0.0, 'bound on |g_s| of every injected step (the fixed '
                  'step_injection.* values and every point of a step table), at start and live, '
                  'tighter than the current limit [A]; 0: the scenario\'s current_limit_a',
                  read_only=True),
    ParameterSpec('step_waveform', 'square', 'square: each tau_s switches the injected level to '
                  '-d g_s/2 (no release step at the next reversal); step: Fig. 7 literally, '
                  'released at the next reversal', read_only=True, choices=WAVEFORMS),
    ParameterSpec('stop_after_steps', 0, 'exit after answering this step (0: run until stopped)',
                  read_only=True, integer_range=(0, 2**62)),
    ParameterSpec('episodes', False, 'serve episodes: answer no sample before a '
                  '~/start_episode request, each from the initial state of its scenario with the '
                  'live parameters, its end on episode_status, until stopped (stop_after_steps '
                  'unused)', read_only=True),
    # A recorder must be matched before the first command, or it would miss it.
    *(ParameterSpec(f'min_{name}_subscribers', default, f'do not answer a sample before {topic} '
                    'has this many matched subscribers (the plant re-sends it)', read_only=True,
                    integer_range=(0, 100))
      for name, topic, default in (('command', CURRENT_COMMAND_TOPIC, 1),
                                   ('error', TRACKING_ERROR_TOPIC, 0))),
    ParameterSpec('following_error_limit_m', DEFAULT_FOLLOWING_ERROR_LIMIT_M, 'stop the motion '
                  '(0 A from then on, latched; exit code 4) when |e| exceeds this [m], at most '
                  f'{MAX_FOLLOWING_ERROR_LIMIT_M:g} m; 0 disables', read_only=True,
                  float_range=(0.0, MAX_FOLLOWING_ERROR_LIMIT_M)),
    ParameterSpec('wait_for_step_injection', False, 'do not answer the first sample before a '
                  'step injection from /step_injection was applied (the plant re-sends it)',
                  read_only=True),
    ParameterSpec('realtime_priority', 0, 'for a real-time plant: SCHED_FIFO priority of every '
                  f'thread of the process, on CPU {CONTROLLER_CPU} (0: none; refused by the '
                  'system: none, said once)', read_only=True, integer_range=(0, MAX_PRIORITY)),
    # ROS's standard joint interfaces instead of /encoder and /current_command.
    *STATE_PARAMETERS, *COMMAND_PARAMETERS,
    AUTOSTART, *DIAGNOSTICS_PARAMETERS,    # a managed node (qg_common.managed), /diagnostics
)


def parameter_table(current_limit_a: float) -> ParameterTable:
    """PARAMETERS with |g_s| and its tighter bound within the scenario's current limit [A]."""
    def bounded(spec: ParameterSpec) -> ParameterSpec:
        if spec.name.endswith('.g_s_a'):
            return replace(spec, float_range=(-current_limit_a, current_limit_a))
        if spec.name == STEP_INJECTION_LIMIT:
            return replace(spec, float_range=(0.0, current_limit_a))
        return spec
    return ParameterTable(bounded(spec) for spec in PARAMETERS)


def controller_from_parameters(scenario: Scenario, values: Mapping[str, Any]) -> Controller:
    """The control law as the node's start-up ``values`` (by name, checked) configure it."""
    return Controller(scenario, values['mode'], step_waveform=values['step_waveform'],
                      following_error_limit_m=values['following_error_limit_m'],
                      friction_table_time_offset_s=values['friction_table_time_offset_s'])


def step_injection_changes(steps: Iterable[TunedStepInjection]) -> List[Tuple[str, float]]:
    """The parameter changes (name, value) that set the tuned steps of a /step_injection
    message, so that ``ros2 param get`` shows what the controller applies."""
    changes = []
    for step in steps:
        name = DIRECTION_NAMES[step.direction]
        changes += [(injection_parameter(name, 'tau_s'), step.injection.tau_s),
                    (injection_parameter(name, 'g_s_a'), step.injection.g_s_a)]
    return changes


class NamedValue(Protocol):
    """One parameter of a set: an rclpy Parameter, or anything with a name and a value."""

    @property
    def name(self) -> str: ...

    @property
    def value(self) -> Any: ...


TableOrReason = Union[StepInjectionTable, None, str]


class ControllerSettings:
    """The live parameters of one controller: the last good value of each, applied to it.

    ``values``: every parameter of ``table`` as the node started with (checked by the table's
    declaration); the step injections and the table file they name are applied here, a table
    file that is not usable raises NodeConfigError (``parameter ...``). ``log`` gets one line
    per change applied (an rclpy logger, or anything with info).
    """

    def __init__(self, controller: Controller, table: ParameterTable,
                 values: Mapping[str, Any], log: Logger) -> None:
        self.controller = controller
        self.table = table
        self.values: Dict[str, Any] = dict(values)
        self._log = log
        reason = self._injections_reason({})
        if reason is not None:
            raise NodeConfigError(f'parameter {reason}')
        self._apply_injections()
        path = self.values[STEP_INJECTION_TABLE_FILE]
        step_table = self._step_injection_table(path)
        if isinstance(step_table, str):
            raise NodeConfigError(f'parameter {step_table}')
        self._apply_step_injection_table(step_table, path)
        path = self.values[LEARNED_CORRECTION_FILE]
        correction = self._learned_correction(path)
        if isinstance(correction, str):
            raise NodeConfigError(f'parameter {correction}')
        self._apply_learned_correction(correction, path)

    @property
    def locked(self) -> bool:
        """Started with lock_live_changes: no live change is taken."""
        return bool(self.values.get(LOCK_LIVE_CHANGES, False))

    @property
    def step_limit_a(self) -> float:
        """The bound on |g_s| [A]: step_injection_limit_a, or the current limit (0 / unset)."""
        limit = float(self.values.get(STEP_INJECTION_LIMIT, 0.0) or 0.0)
        return limit if limit > 0.0 else self.controller.current_limit_a

    def _limit_name(self) -> str:
        return (f'{STEP_INJECTION_LIMIT}' if self.step_limit_a < self.controller.current_limit_a
                else 'the current limit')

    def describe(self) -> str:
        """One line for the log: mode, current limit, step bound, following-error limit, lock."""
        limit_m = self.controller.following_error_limit_m
        step = (f', |g_s| at most {self.step_limit_a:g} A'
                if self.step_limit_a < self.controller.current_limit_a else '')
        return (f'mode {self.controller.mode}, current limit {self.controller.current_limit_a:g} '
                f'A{step}, following-error limit ' + (f'{limit_m * 1e3:g} mm' if limit_m else 'off')
                + (', live changes locked' if self.locked else ''))

    def _lock_reason(self, params: Sequence[NamedValue]) -> Optional[str]:
        """Why a locked controller refuses ``params`` (the first that changes a value), or
        None: unlocked, or every value the one it holds (a latched /step_injection repeated)."""
        if not self.locked:
            return None
        for p in params:
            if p.name in self.table.specs and p.value != self.values.get(p.name):
                return (f'{p.name} not changed: this controller was started with '
                        f'{LOCK_LIVE_CHANGES}:=true (no live change of mode, step, step table, '
                        'learned correction or time offset, whoever asks); restart it to change '
                        'it')
        return None

    def change(self, params: Sequence[NamedValue]) -> Optional[str]:
        """Check the whole set ``params``; apply all of it and return None, or apply nothing and
        return the reason (one line). The pre-set step made an integer for a double a double."""
        reason = self._lock_reason(params) or self.table.reason(params)
        if reason is not None:
            return reason
        overrides = {p.name: float(p.value) for p in params if p.name.startswith('step_injection.')}
        reason = self._injections_reason(overrides)
        if reason is not None:
            return reason
        table_files = [p.value for p in params if p.name == STEP_INJECTION_TABLE_FILE]
        step_table: TableOrReason = None
        if table_files:
            step_table = self._step_injection_table(table_files[-1])   # read once, here
            if isinstance(step_table, str):
                return step_table
        correction_files = [p.value for p in params if p.name == LEARNED_CORRECTION_FILE]
        correction: Union[LearnedCorrection, None, str] = None
        if correction_files:
            correction = self._learned_correction(correction_files[-1])
            if isinstance(correction, str):
                return correction
        # Every check passed: apply the whole set.
        if correction_files:
            self._apply_learned_correction(correction, correction_files[-1])
        if table_files:
            self._apply_step_injection_table(step_table, table_files[-1])
            if step_table is None:
                self._log.info('step-injection table off: the fixed step_injection.* values apply')
        if overrides:
            self._apply_injections(overrides)
            self._log.info('step injection: ' + ', '.join(
                f'{k} = {v:.6g}' for k, v in sorted(overrides.items())))
        for p in params:   # range-checked by its row; the law checks it again
            if p.name == 'friction_table_time_offset_s':
                self.controller.set_friction_table_time_offset(float(p.value))
        modes = [p.value for p in params if p.name == 'mode']
        if modes and modes[-1] != self.controller.mode:
            self.controller.set_mode(modes[-1])
            self._log.info(f'mode {modes[-1]}')
        self.values.update((p.name, p.value) for p in params if p.name in self.table.specs)
        return None

    def _injections(self, overrides: Mapping[str, float]) -> Dict[str, Tuple[float, float]]:
        """(tau_s [s], g_s [A]) per direction name: the last good values, ``overrides`` applied."""
        def value(name: str) -> float:
            return float(overrides.get(name, self.values[name]))
        return {name: (value(injection_parameter(name, 'tau_s')),
                       value(injection_parameter(name, 'g_s_a'))) for name in DIRECTIONS}

    def _apply_injections(self, overrides: Optional[Mapping[str, float]] = None) -> None:
        for name, (tau_s, g_s_a) in self._injections(overrides or {}).items():
            # g_s = 0 is no injection for that direction: the other one is then a plain step
            # of its full size, not half of a square wave (qg_controller.step_injection).
            self.controller.set_step_injection(DIRECTIONS[name],
                                               StepInjection(tau_s, g_s_a) if g_s_a else None)

    def _injections_reason(self, overrides: Mapping[str, float]) -> Optional[str]:
        """Why the step injections with ``overrides`` applied are not usable, or None."""
        for name, (tau_s, g_s_a) in self._injections(overrides).items():
            reason = validate_step_injection(tau_s, g_s_a, self.step_limit_a, self._limit_name())
            if reason is not None:
                return f'{name}: {reason}'
        return None

    def _step_injection_table(self, path: str) -> TableOrReason:
        """The table the file ``path`` holds (None for ''), or the one-line reason it is not
        usable: unreadable, a bad point, a g_s above this controller's step bound."""
        if not path:
            return None
        try:
            step_table = load_step_injection_table(path)
        except StepInjectionError as exc:
            return f'{STEP_INJECTION_TABLE_FILE}: {exc}'
        reason = step_table.check(self.step_limit_a, self._limit_name())
        return step_table if reason is None else f'{STEP_INJECTION_TABLE_FILE}: {path}: {reason}'

    def _apply_step_injection_table(self, step_table: Optional[StepInjectionTable], path: str) -> None:
        self.controller.set_step_injection_table(step_table)   # checked by _step_injection_table
        if step_table is None:
            return
        self._log.info(f'step-injection table {path}: ' + '; '.join(
            f'{DIRECTION_NAMES[d]} ' + ', '.join(f'{a:.4g} m/s^2 -> ({tau * 1e3:.4g} ms, '
                                                 f'{g:.4g} A)' for a, tau, g in step_table.points(d))
            for d in (-1, 1) if step_table.points(d)))

    def _learned_correction(self, path: str) -> Union[LearnedCorrection, None, str]:
        """The correction the file ``path`` holds (None for ''), or the one-line reason it is
        not usable: unreadable, learned at another period, above the current limit."""
        if not path:
            return None
        try:
            correction = load_learned_correction(path)
        except LearnedCorrectionError as exc:
            return f'{LEARNED_CORRECTION_FILE}: {exc}'
        reason = correction.check(self.controller.current_limit_a,
                                  self.controller.sample_period_s)
        return correction if reason is None else f'{LEARNED_CORRECTION_FILE}: {path}: {reason}'

    def _apply_learned_correction(self, correction: Optional[LearnedCorrection], path: str) -> None:
        self.controller.set_learned_correction(correction)   # checked by _learned_correction
        if correction is None:
            if path == '' and self.values.get(LEARNED_CORRECTION_FILE):
                self._log.info('learned correction off')
            return
        self._log.info(f'learned correction {path}: ' + ', '.join(
            f'{DIRECTION_NAMES[d]} {correction.waveform(d).size} samples' for d in (-1, 1))
            + f', peak {correction.peak_a():.4g} A')


def episode_settings(request: Any, own_scenario_file: str, scenario: Scenario,
                     settings: ControllerSettings, log: Logger
                     ) -> Union[str, Tuple[Scenario, ControllerSettings]]:
    """An episode's scenario and settings (the law built afresh from its scenario and the live
    parameters), or the one-line reason to refuse ``request`` (``qg_common.episodes``)."""
    if request.steps == 1:
        return 'steps must be 0 (until stopped) or at least 2'
    if (settings.locked and request.scenario_file and os.path.realpath(request.scenario_file)
            != os.path.realpath(own_scenario_file or '')):
        # Another scenario is another motion and another table: a change like a parameter's.
        return (f'scenario {request.scenario_file} refused: this controller was started with '
                f'{LOCK_LIVE_CHANGES}:=true; an episode runs on its own scenario only')
    try:
        episode = episode_scenario(request, scenario)
        if episode.controller.current_limit_a != scenario.controller.current_limit_a:
            return (f'the scenario\'s current limit {episode.controller.current_limit_a:g} A '
                    f'is not this controller\'s {scenario.controller.current_limit_a:g} '
                    'A (the range of its step parameters)')
        values = dict(settings.values)
        return episode, ControllerSettings(controller_from_parameters(episode, values),
                                           settings.table, values, log)
    except QgError as exc:
        return str(exc)
