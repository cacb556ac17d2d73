"""ROS's standard joint interfaces on the loop: units, the joint view, the joint lookup (no rclpy).

A ROS 2 axis brought up with ros2_control speaks ``sensor_msgs/JointState`` (the
``joint_state_broadcaster`` on ``joint_states``) and takes its commands as a
``std_msgs/Float64MultiArray`` (a ``forward_command_controller``'s ``commands``: one value per
joint, in its joint order) or, through the topic-based system interface, as a ``JointState``
with ``effort`` on a command topic. The controller and the plant speak these beside the
project's own messages (the default), chosen by the parameters of :data:`STATE_PARAMETERS` and
:data:`COMMAND_PARAMETERS`; the conversions are here, the bytes in ``qg_common.joint_cdr``.

* Position: a prismatic joint's in m (REP 103), or a revolute motor joint's angle in rad,
  x = R q with the scenario's lead R [m/rad] (``plant.lead_m_per_rad``); velocities alike.
* Command: the motor current i [A], the motor torque K_T i [Nm] or the axis force K_T i / R [N].
* Step: a JointState's ``header.stamp`` t gives k = round(t / Ts), so the controller's
  ``SampleSequencer`` judges order, loss and repeats as with the encoder's step number. A
  Float64MultiArray has no stamp: a lockstep plant waits for step k's command after publishing
  sample k, so the first command that arrives then is step k's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Mapping, Sequence, Tuple

from .errors import NodeConfigError, QgError
from .parameters import ParameterSpec
from .topics import (
    CURRENT_COMMAND_TOPIC,
    EFFORT_COMMANDS_TOPIC,
    JOINT_COMMANDS_TOPIC,
    JOINT_STATES_TOPIC,
)

__all__ = ['STATE_INTERFACES', 'COMMAND_INTERFACES', 'COMMAND_UNITS', 'JOINT_TYPES',
           'DEFAULT_JOINT_NAME', 'JointLookupError', 'JointView', 'CommandUnit', 'JointSlot',
           'joint_index', 'command_position', 'CommandLayout', 'command_layout', 'step_of_stamp',
           'default_command_topic', 'STATE_PARAMETERS', 'COMMAND_PARAMETERS', 'JOINT_PARAMETERS']

STATE_INTERFACES = ('encoder', 'joint_state')
COMMAND_INTERFACES = ('current_command', 'float64_multi_array', 'joint_state')
COMMAND_UNITS = ('current_a', 'torque_nm', 'force_n')
JOINT_TYPES = ('prismatic', 'revolute')
DEFAULT_JOINT_NAME = 'x_axis'      # the axis' frame names its joint too

# The command topic of each interface when ``command_topic`` is empty: as a ros2_control user
# names them (an effort forward_command_controller called effort_controller; the topic-based
# system interface's command topic).
_COMMAND_TOPICS = {'current_command': CURRENT_COMMAND_TOPIC,
                   'float64_multi_array': EFFORT_COMMANDS_TOPIC,
                   'joint_state': JOINT_COMMANDS_TOPIC}


class JointLookupError(QgError):
    """A joint a message does not hold, or holds twice; or a message without a joint's name."""


@dataclass(frozen=True)
class JointView:
    """The stage as a joint: ``prismatic`` (m, the axis' own) or ``revolute`` (the motor's
    angle [rad]: x = R q, ``lead_m_per_rad`` R)."""

    joint_type: str
    lead_m_per_rad: float

    def __post_init__(self) -> None:
        if self.joint_type not in JOINT_TYPES:
            raise ValueError(f'joint type must be one of {", ".join(JOINT_TYPES)}')

    def to_joint(self, axis_value: float) -> float:
        """An axis position [m] (or velocity [m/s]) as the joint's (m or rad, m/s or rad/s)."""
        return axis_value if self.joint_type == 'prismatic' else axis_value / self.lead_m_per_rad

    def to_axis(self, joint_value: float) -> float:
        """A joint's position (or velocity) as the axis' [m] ([m/s])."""
        return joint_value if self.joint_type == 'prismatic' else joint_value * self.lead_m_per_rad


@dataclass(frozen=True)
class CommandUnit:
    """The unit of a command on the wire: ``current_a`` i [A], ``torque_nm`` K_T i [Nm] or
    ``force_n`` K_T i / R [N] (``torque_constant_nm_per_a`` K_T, ``lead_m_per_rad`` R)."""

    unit: str
    torque_constant_nm_per_a: float
    lead_m_per_rad: float

    def __post_init__(self) -> None:
        if self.unit not in COMMAND_UNITS:
            raise ValueError(f'command unit must be one of {", ".join(COMMAND_UNITS)}')

    def from_current(self, current_a: float) -> float:
        """The motor current [A] in this unit."""
        if self.unit == 'current_a':
            return current_a
        torque_nm = self.torque_constant_nm_per_a * current_a
        return torque_nm if self.unit == 'torque_nm' else torque_nm / self.lead_m_per_rad

    def to_current(self, value: float) -> float:
        """A command in this unit as the motor current [A]."""
        if self.unit == 'current_a':
            return value
        torque_nm = value if self.unit == 'torque_nm' else value * self.lead_m_per_rad
        return torque_nm / self.torque_constant_nm_per_a


def joint_index(names: Sequence[str], joint_name: str) -> int:
    """The index of ``joint_name`` in a message's ``names`` (empty ``joint_name``: the
    message must hold exactly one joint); JointLookupError (one line) when it is not there
    or there twice."""
    if not joint_name:
        if len(names) != 1:
            raise JointLookupError(f'a message of {len(names)} joints ({", ".join(names)}) and '
                                   'no joint_name to choose one')
        return 0
    found = [i for i, name in enumerate(names) if name == joint_name]
    if len(found) != 1:
        what = 'without' if not found else f'{len(found)} times with'
        raise JointLookupError(f'a message {what} joint {joint_name!r} (joints: '
                               f'{", ".join(names) or "none"})')
    return found[0]


class JointSlot:
    """Where one joint is in the messages of a stream, looked up once per list of names (a
    stream names the same joints in every message)."""

    def __init__(self, joint_name: str) -> None:
        self.joint_name = joint_name
        self._by_names: Dict[Tuple[str, ...], int] = {}

    def index(self, names: Tuple[str, ...]) -> int:
        found = self._by_names.get(names)
        if found is None:
            found = joint_index(names, self.joint_name)
            if len(self._by_names) < 16:      # a stream's few lists of names, not any sender's
                self._by_names[names] = found
        return found


def step_of_stamp(sec: int, nanosec: int, period_ns: int) -> int:
    """The control step k of a stamp t = k Ts (k = round(t / Ts), in integer nanoseconds)."""
    return (sec * 1_000_000_000 + nanosec + period_ns // 2) // period_ns


def default_command_topic(interface: str) -> str:
    """The command topic of ``interface`` when none is given."""
    return _COMMAND_TOPICS[interface]


def command_position(command_joints: Sequence[str], joint_name: str) -> Tuple[int, int]:
    """(index of the stage's value, count of values) in a command for ``command_joints``
    (empty, or a single empty name: the stage's alone, one value)."""
    if tuple(command_joints) in ((), ('',)):
        return 0, 1
    return joint_index(tuple(command_joints), joint_name), len(command_joints)


@dataclass(frozen=True)
class CommandLayout:
    """Where the stage's value is in a command of ``names`` (``index`` of ``len(names)``),
    and its ``unit``."""

    names: Tuple[str, ...]
    index: int
    unit: CommandUnit


def command_layout(values: Mapping[str, Any], torque_constant_nm_per_a: float,
                   lead_m_per_rad: float) -> CommandLayout:
    """The command of a node's parameter ``values`` (command_joints, joint_name,
    command_unit); NodeConfigError (one line) for a joint_name not among command_joints."""
    joints = tuple(values['command_joints'])
    try:
        index, count = command_position(joints, values['joint_name'])
    except JointLookupError as exc:
        raise NodeConfigError(f'parameter command_joints: {exc}') from None
    names = joints if count > 1 or joints[0] else (values['joint_name'],)
    return CommandLayout(names, index, CommandUnit(values['command_unit'],
                                                   torque_constant_nm_per_a, lead_m_per_rad))


_JOINT_NAME = ParameterSpec(
    'joint_name', DEFAULT_JOINT_NAME, 'the stage\'s joint in sensor_msgs/JointState messages '
    '(empty: a message must hold exactly one joint)', read_only=True)
_JOINT_TYPE = ParameterSpec(
    'joint_type', 'prismatic', 'the joint the stage is seen as: prismatic, its position in m '
    '(REP 103); revolute, the motor\'s angle in rad (x = R q, the scenario\'s '
    'plant.lead_m_per_rad)', read_only=True, choices=JOINT_TYPES)

# The controller's input (the plant's joint_states: JOINT_PARAMETERS).
STATE_PARAMETERS = (
    ParameterSpec('state_interface', 'encoder', 'encoder: qg_msgs/EncoderSample on /encoder; '
                  'joint_state: sensor_msgs/JointState on joint_state_topic, the step from '
                  'header.stamp (k = round(t / Ts))', read_only=True, choices=STATE_INTERFACES),
    ParameterSpec('joint_state_topic', JOINT_STATES_TOPIC, 'the topic of the '
                  'sensor_msgs/JointState samples (relative: under the node\'s namespace)',
                  read_only=True),
    _JOINT_NAME, _JOINT_TYPE,
)

# The loop's command, the same parameters on the controller (what it publishes) and the plant
# (what it takes).
COMMAND_PARAMETERS = (
    ParameterSpec('command_interface', 'current_command', 'current_command: '
                  'qg_msgs/CurrentCommand; float64_multi_array: std_msgs/Float64MultiArray '
                  '(forward_command_controller, one value per command_joints, no stamp); '
                  'joint_state: sensor_msgs/JointState with effort, stamped as its sample',
                  read_only=True, choices=COMMAND_INTERFACES),
    ParameterSpec('command_topic', '', 'the command topic (empty: current_command, '
                  f'{EFFORT_COMMANDS_TOPIC} or {JOINT_COMMANDS_TOPIC} by command_interface; '
                  'relative: under the node\'s namespace)', read_only=True),
    ParameterSpec('command_joints', ('',), 'the joints of a float64_multi_array or joint_state '
                  'command in order; the stage\'s (joint_name) gets its value, the others 0 (a '
                  'single empty name: the stage\'s alone)', read_only=True),
    ParameterSpec('command_unit', 'current_a', 'the unit of a float64_multi_array or '
                  'joint_state command: current_a motor current [A]; torque_nm motor torque '
                  'K_T i [Nm]; force_n axis force K_T i / R [N]', read_only=True,
                  choices=COMMAND_UNITS),
)

# The plant's joint_states and its view of the stage as a joint.
JOINT_PARAMETERS = (
    ParameterSpec('publish_joint_states', True, 'publish sensor_msgs/JointState on '
                  'joint_state_topic each period: the encoder\'s position, the true velocity and '
                  'the applied command in command_unit as effort', read_only=True),
    *STATE_PARAMETERS[1:],
)
