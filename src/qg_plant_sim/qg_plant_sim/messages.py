"""The plant's messages built from the simulator's state (the only place).

The simulator (``simulator``, ``plant_variants``) knows nothing of ROS; the plant node converts
its state through these functions. Every stamp is that of a control step, t = k Ts, exact in
integer nanoseconds (``qg_common.stamps``). On the 1 kHz path the node publishes the same
messages as CDR bytes (``PlantCdr``, layouts built once: ``qg_common.cdr``) and reads the
commands from their bytes (``command_from_cdr``); the ``*_msg`` functions are the same messages
as objects (the reference of the tests, and for whoever wants objects).
"""

from __future__ import annotations

from typing import Any, Callable, Dict, Mapping, Protocol, Sequence, Tuple

from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from qg_common.cdr import ENCAPSULATION, CdrError, Layout, StampedReader, stamped_layout, string_items
from qg_common.joint_cdr import JointStateReader, JointStateWriter, float64_array_from_cdr
from qg_common.joint_interface import (
    CommandUnit,
    JointLookupError,
    JointView,
    command_layout,
    default_command_topic,
)
from qg_common.scenario import Scenario
from qg_common.stamps import period_ns, step_sec_nanosec, step_stamp
from qg_common.topics import AXIS_FRAME_ID
from qg_msgs.msg import CurrentCommand, EncoderSample, PlantDiagnostics, PlantStatus

__all__ = ['SimulatorState', 'encoder_sample_msg', 'clock_msg', 'plant_diagnostics_msg',
           'PlantCdr', 'command_from_cdr', 'CommandIn', 'command_in', 'JointStatesOut',
           'plant_status_msg']


class SimulatorState(Protocol):
    """What these messages read of a simulator (BallScrewSimulator, VariantStageSimulator)."""

    @property
    def step_index(self) -> int: ...

    @property
    def encoder_counts(self) -> int: ...

    @property
    def encoder_position_m(self) -> float: ...

    @property
    def encoder_resolution_m(self) -> float: ...

    @property
    def position_m(self) -> float: ...

    @property
    def velocity_mps(self) -> float: ...

    @property
    def last_period_friction_nm(self) -> Sequence[float]: ...


def encoder_sample_msg(sim: SimulatorState, stamp: Time) -> EncoderSample:
    """/encoder: the sample of the simulator's current step, stamped ``stamp`` (its t = k Ts)."""
    msg = EncoderSample()
    msg.header.stamp = stamp
    msg.header.frame_id = AXIS_FRAME_ID
    msg.step = sim.step_index
    msg.position_counts = sim.encoder_counts
    msg.position_m = sim.encoder_position_m
    msg.resolution_m = sim.encoder_resolution_m
    return msg


def clock_msg(stamp: Time) -> Clock:
    """/clock at simulated time ``stamp``."""
    return Clock(clock=stamp)


def plant_diagnostics_msg(sim: SimulatorState, period_step: int, stamp: Time,
                          substep_period_s: float, current_a: float,
                          torque_constant_nm_per_a: float, missed_deadlines: int,
                          friction_substeps: bool = True) -> PlantDiagnostics:
    """/plant/diagnostics of the period ``period_step`` just run with ``current_a`` [A] held:
    the true friction at each substep of ``substep_period_s`` [s] (``friction_substeps``
    false: none, an empty array) and the true state at its end."""
    msg = PlantDiagnostics()
    msg.header.stamp = stamp
    msg.header.frame_id = AXIS_FRAME_ID
    msg.step = period_step
    msg.substep_period_s = substep_period_s
    msg.current_a = current_a
    msg.friction_torque_nm = sim.last_period_friction_nm if friction_substeps else []
    msg.position_m = sim.position_m
    msg.velocity_mps = sim.velocity_mps
    msg.torque_constant_nm_per_a = torque_constant_nm_per_a
    msg.missed_deadlines = missed_deadlines
    return msg


class PlantCdr:
    """The plant's three messages of a step as CDR bytes: the messages ``encoder_sample_msg``,
    ``clock_msg`` and ``plant_diagnostics_msg`` serialized (tested). ``friction_substeps``
    false: the diagnostics without the friction at each substep (an empty array), for
    whoever needs only the true state: 800 bytes less per period to send, record and read."""

    def __init__(self, sample_period_s: float, substep_period_s: float,
                 torque_constant_nm_per_a: float, friction_substeps: bool = True) -> None:
        self._period_ns = period_ns(sample_period_s)
        self._frame = string_items(AXIS_FRAME_ID)
        self._encoder = stamped_layout(AXIS_FRAME_ID).add('Qqdd').struct()
        self._clock = Layout().add('iI').struct()
        self._diagnostics: Dict[int, object] = {}   # by the number of substeps
        self._friction_substeps = friction_substeps
        self._substep_period_s = substep_period_s
        self._torque_constant = torque_constant_nm_per_a

    def stamp(self, step: int) -> Tuple[int, int]:
        """(sec, nanosec) of control step ``step``: t = k Ts in integer nanoseconds."""
        return step_sec_nanosec(step, self._period_ns)

    def encoder_sample(self, sim: SimulatorState) -> bytes:
        step = sim.step_index
        return ENCAPSULATION + self._encoder.pack(
            *self.stamp(step), *self._frame, step, sim.encoder_counts, sim.encoder_position_m,
            sim.encoder_resolution_m)

    def clock(self, step: int) -> bytes:
        return ENCAPSULATION + self._clock.pack(*self.stamp(step))

    def diagnostics(self, sim: SimulatorState, period_step: int, current_a: float,
                    missed_deadlines: int) -> bytes:
        friction = sim.last_period_friction_nm if self._friction_substeps else ()
        layout = self._diagnostics.get(len(friction))
        if layout is None:
            layout = self._diagnostics[len(friction)] = stamped_layout(AXIS_FRAME_ID).add(
                'Qdd').array('d', len(friction)).add('dddQ').struct()
        return ENCAPSULATION + layout.pack(
            *self.stamp(period_step), *self._frame, period_step, self._substep_period_s,
            current_a, len(friction), *friction, sim.position_m, sim.velocity_mps,
            self._torque_constant, missed_deadlines)


_COMMAND = StampedReader('Qd')


def command_from_cdr(raw: bytes) -> Tuple[int, float]:
    """(step, current [A]) of a /current_command message's bytes (any frame id; another
    encoding decoded the ordinary way)."""
    try:
        return _COMMAND.read(raw)[2:]
    except CdrError:
        from rclpy.serialization import deserialize_message
        msg = deserialize_message(raw, CurrentCommand)
        return msg.step, msg.current_a


class CommandIn:
    """The command topic as the parameters choose it (``qg_common.joint_interface``):
    ``read(raw, at_step)`` gives (step, current [A]) of a message's bytes, the plant at
    ``at_step``; CdrError or JointLookupError for one it cannot use.

    A Float64MultiArray has no stamp: it is taken as the command of ``at_step``, the step
    whose sample the plant published last (in lockstep the first command after sample k is
    step k's; a controller's answer to a re-sent sample would count for the next step). A
    JointState command's step is its stamp's, judged as a CurrentCommand's step."""

    def __init__(self, msg_type: type, topic: str,
                 read: Callable[[bytes, int], Tuple[int, float]]) -> None:
        self.msg_type = msg_type
        self.topic = topic
        self.read = read


def command_in(scenario: Scenario, values: Mapping[str, Any]) -> CommandIn:
    """The plant's command input of its parameter ``values``; NodeConfigError (one line)
    for a joint_name not among command_joints."""
    interface = values['command_interface']
    topic = values['command_topic'] or default_command_topic(interface)
    if interface == 'current_command':
        return CommandIn(CurrentCommand, topic, lambda raw, at_step: command_from_cdr(raw))
    plant = scenario.plant
    layout = command_layout(values, plant.torque_constant_nm_per_a, plant.lead_m_per_rad)
    index, count, to_current = layout.index, len(layout.names), layout.unit.to_current
    if interface == 'float64_multi_array':
        def read_array(raw: bytes, at_step: int) -> Tuple[int, float]:
            data = float64_array_from_cdr(raw)
            if len(data) != count:
                raise JointLookupError(f'a command of {len(data)} values for {count} joints')
            return at_step, to_current(data[index])
        return CommandIn(Float64MultiArray, topic, read_array)
    read_effort = JointStateReader(layout.names[index], 'effort', scenario.sample_period_s).read

    def read_joint_state(raw: bytes, at_step: int) -> Tuple[int, float]:
        _sec, _nanosec, step, effort = read_effort(raw)
        return step, to_current(effort)
    return CommandIn(JointState, topic, read_joint_state)


class JointStatesOut:
    """joint_states of the simulator's current step as CDR bytes: ``joint_name``'s position
    (the encoder's), the true velocity (both seen as ``joint_type``) and the applied command
    as effort in ``command_unit``, stamped t = k Ts in the axis' frame."""

    def __init__(self, scenario: Scenario, values: Mapping[str, Any]) -> None:
        plant = scenario.plant
        self.topic = values['joint_state_topic']
        self._view = JointView(values['joint_type'], plant.lead_m_per_rad)
        self._unit = CommandUnit(values['command_unit'], plant.torque_constant_nm_per_a,
                                 plant.lead_m_per_rad)
        self._writer = JointStateWriter(AXIS_FRAME_ID, (values['joint_name'],))
        self._period_ns = period_ns(scenario.sample_period_s)

    def pack(self, sim: SimulatorState, current_a: float) -> bytes:
        to_joint = self._view.to_joint
        return self._writer.pack(*step_sec_nanosec(sim.step_index, self._period_ns),
                                 to_joint(sim.encoder_position_m), to_joint(sim.velocity_mps),
                                 self._unit.from_current(current_a))


_STATUS_FIELDS = ('mode', 'step', 'sim_time_s', 'target_real_time_factor', 'real_time_factor',
                  'real_time_factor_run', 'missed_deadlines', 'command_timeouts',
                  'dropped_commands', 'commanding')


def plant_status_msg(values: Any, sample_period_s: float) -> PlantStatus:
    """plant/status of one report (``plant_loop.PlantStatusValues``)."""
    msg = PlantStatus()
    msg.header.stamp = step_stamp(values.step, sample_period_s)
    msg.header.frame_id = AXIS_FRAME_ID
    for name in _STATUS_FIELDS:
        setattr(msg, name, getattr(values, name))
    return msg
