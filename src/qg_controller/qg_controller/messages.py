"""Conversions between the controller's core values and qg_msgs messages (the only place).

The core (``law``, ``step_injection``) knows nothing of ROS; the node, the tuner and the
stack convert through these functions. On the 1 kHz path the node reads the samples from their
CDR bytes (``sample_from_cdr``) and publishes its messages as bytes (``ControllerCdr``, layouts
built once: ``qg_common.cdr``): the ``*_msg`` objects serialized.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Iterable, List, Mapping, Optional, Tuple

from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from qg_common.cdr import (
    ENCAPSULATION,
    Strings,
    encoder_sample_from_cdr,
    stamped_layout,
    string_items,
)
from qg_common.joint_cdr import Float64ArrayWriter, JointStateReader, JointStateWriter
from qg_common.joint_interface import JointView, command_layout, default_command_topic
from qg_common.scenario import Scenario
from qg_common.topics import AXIS_FRAME_ID, ENCODER_TOPIC
from qg_msgs.msg import CurrentCommand, EncoderSample, TrackingError
from qg_msgs.msg import StepInjection as StepInjectionMsg
from qg_msgs.msg import StepInjectionSet as StepInjectionSetMsg

from .law import ControlOutput
from .step_injection import StepInjection, StepInjectionError, TunedStepInjection

__all__ = ['current_command_msg', 'tracking_error_msg', 'step_injection_set_msg',
           'tuned_step_injections_from_msg', 'ControllerCdr', 'sample_from_cdr', 'Sample',
           'LoopEndpoints', 'loop_endpoints']


def current_command_msg(step: int, stamp: Time, current_a: float) -> CurrentCommand:
    """The command answering encoder sample ``step`` (stamped like that sample)."""
    msg = CurrentCommand()
    msg.header.stamp = stamp
    msg.header.frame_id = AXIS_FRAME_ID
    msg.step = step
    msg.current_a = current_a
    return msg


def tracking_error_msg(step: int, stamp: Time, out: ControlOutput, mode: str) -> TrackingError:
    """Every part of one sample of the control law, as /tracking_error shows it."""
    msg = TrackingError()
    msg.header.stamp = stamp
    msg.header.frame_id = AXIS_FRAME_ID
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
    msg.mode = mode
    return msg


def step_injection_set_msg(steps: Iterable[TunedStepInjection], source: str,
                           stamp: Optional[Time] = None) -> StepInjectionSetMsg:
    """/step_injection: one entry per direction, with the tuner's report (NaN: not predicted)."""
    msg = StepInjectionSetMsg()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = AXIS_FRAME_ID
    msg.source = source
    for step in sorted(steps, key=lambda s: s.direction):
        msg.injections.append(StepInjectionMsg(
            reversal_direction=step.direction, tau_s=float(step.injection.tau_s),
            g_s_a=float(step.injection.g_s_a), relaxed=bool(step.relaxed), method=step.method,
            predicted_error_min_m=float(step.predicted_error_min_m),
            predicted_error_max_m=float(step.predicted_error_max_m)))
    return msg


def tuned_step_injections_from_msg(msg: StepInjectionSetMsg) -> List[TunedStepInjection]:
    """The entries of a /step_injection message; StepInjectionError (one line) for a bad one."""
    steps = []
    for entry in msg.injections:
        if not (math.isfinite(entry.tau_s) and math.isfinite(entry.g_s_a)):
            raise StepInjectionError(f'step injection for direction {entry.reversal_direction}: '
                                     f'tau_s {entry.tau_s!r} and g_s_a {entry.g_s_a!r} must be finite')
        steps.append(TunedStepInjection(
            direction=int(entry.reversal_direction),
            injection=StepInjection(float(entry.tau_s), float(entry.g_s_a)),
            relaxed=bool(entry.relaxed), method=str(entry.method),
            predicted_error_min_m=float(entry.predicted_error_min_m),
            predicted_error_max_m=float(entry.predicted_error_max_m)))
    return steps


class ControllerCdr:
    """The controller's two messages of a step as CDR bytes: ``current_command_msg`` and
    ``tracking_error_msg`` serialized (tested); stamps as (sec, nanosec)."""

    def __init__(self) -> None:
        self._frame = string_items(AXIS_FRAME_ID)
        self._command = stamped_layout(AXIS_FRAME_ID).add('Qd').struct()
        # The mode's name is the last field: one layout per name.
        self._tracking = Strings(lambda mode: stamped_layout(AXIS_FRAME_ID).add(
            'Q' + 'd' * 8 + '?db').string(mode))

    def command(self, step: int, sec: int, nanosec: int, current_a: float) -> bytes:
        return ENCAPSULATION + self._command.pack(sec, nanosec, *self._frame, step, current_a)

    def tracking_error(self, step: int, sec: int, nanosec: int, out: ControlOutput,
                       mode: str) -> bytes:
        layout, *mode_items = self._tracking.get(mode)
        return ENCAPSULATION + layout.pack(
            sec, nanosec, *self._frame, step, out.reference_m, out.position_m, out.error_m,
            out.current_feedforward_a, out.current_feedback_a,
            out.current_friction_compensation_a, out.current_step_injection_a,
            out.current_total_a, out.limited, out.time_since_reversal_s, out.reversal_direction,
            *mode_items)


# The encoder's bytes, read as another axis' plant reads them.
sample_from_cdr = encoder_sample_from_cdr


# (sec, nanosec, step, position [m]) of one sample, as the controller takes it.
Sample = Tuple[int, int, int, float]


class JointStateSamples:
    """The samples of a sensor_msgs/JointState stream: ``joint_name``'s position, seen as
    ``view``, its step from the stamp (``qg_common.joint_interface``); JointLookupError or
    CdrError for a message without it."""

    def __init__(self, joint_name: str, view: JointView, sample_period_s: float) -> None:
        self._read = JointStateReader(joint_name, 'position', sample_period_s).read
        self._to_axis = view.to_axis

    def __call__(self, raw: bytes) -> Sample:
        sec, nanosec, step, position = self._read(raw)
        return sec, nanosec, step, self._to_axis(position)


@dataclass(frozen=True)
class LoopEndpoints:
    """The loop's two topics as the parameters choose them: the samples in (``read_sample``:
    raw bytes to a Sample) and the commands out (``command(step, sec, nanosec, current_a)``:
    raw bytes)."""

    state_type: type
    state_topic: str
    read_sample: Callable[[bytes], Sample]
    command_type: type
    command_topic: str
    command: Callable[[int, int, int, float], bytes]


def loop_endpoints(scenario: Scenario, values: Mapping[str, Any],
                   cdr: ControllerCdr) -> LoopEndpoints:
    """The endpoints of the node's parameter ``values`` (state_interface, command_interface
    and theirs: ``qg_common.joint_interface``); NodeConfigError (one line) for a joint_name
    not among command_joints."""
    plant = scenario.plant
    if values['state_interface'] == 'joint_state':
        view = JointView(values['joint_type'], plant.lead_m_per_rad)
        state: Tuple[type, str, Callable[[bytes], Sample]] = (
            JointState, values['joint_state_topic'],
            JointStateSamples(values['joint_name'], view, scenario.sample_period_s))
    else:
        state = (EncoderSample, ENCODER_TOPIC, sample_from_cdr)
    interface = values['command_interface']
    topic = values['command_topic'] or default_command_topic(interface)
    if interface == 'current_command':
        return LoopEndpoints(*state, CurrentCommand, topic, cdr.command)
    layout = command_layout(values, plant.torque_constant_nm_per_a, plant.lead_m_per_rad)
    zeros = [0.0] * len(layout.names)
    index, from_current = layout.index, layout.unit.from_current

    def values_of(current_a: float) -> List[float]:
        out = list(zeros)
        out[index] = from_current(current_a)
        return out
    if interface == 'float64_multi_array':
        array = Float64ArrayWriter(len(zeros))
        return LoopEndpoints(*state, Float64MultiArray, topic,
                             lambda step, sec, nanosec, current_a: array.pack(values_of(current_a)))
    joint_state = JointStateWriter(AXIS_FRAME_ID, layout.names, fields=('effort',))
    return LoopEndpoints(*state, JointState, topic, lambda step, sec, nanosec, current_a:
                         joint_state.pack(sec, nanosec, *values_of(current_a)))
