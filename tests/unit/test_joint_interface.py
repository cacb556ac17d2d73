"""ROS's standard joint interfaces (qg_common.joint_interface, qg_common.joint_cdr, and the two
nodes' endpoints): units against their closed forms, the joint lookup, stamp -> step, and the
CDR bytes against rclpy's serialize_message of the same messages (as long, read back equal)."""

import math
import struct
from types import SimpleNamespace

import pytest
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402

from qg_common.cdr import CdrError  # noqa: E402
from qg_common.errors import NodeConfigError  # noqa: E402
from qg_common.joint_cdr import (  # noqa: E402
    Float64ArrayWriter,
    JointStateWriter,
    float64_array_from_cdr,
    joint_state_from_cdr,
)
from qg_common.joint_interface import (  # noqa: E402
    COMMAND_PARAMETERS,
    STATE_PARAMETERS,
    CommandUnit,
    JointLookupError,
    JointView,
    command_layout,
    joint_index,
    step_of_stamp,
)
from qg_common.stamps import step_stamp  # noqa: E402
from qg_controller.messages import ControllerCdr, current_command_msg, loop_endpoints  # noqa: E402
from qg_plant_sim.messages import JointStatesOut, command_in  # noqa: E402

TS = 1e-3
STEPS = (0, 1, 999, 1000, 123_456_789, 2**40)
CURRENTS = (0.0, 1.0, -4.76, 20.0, 1e-9, -3.3333333333)


def values(**changes):
    """The nodes' joint parameters at their defaults, with ``changes``."""
    table = {spec.name: spec.default for spec in STATE_PARAMETERS + COMMAND_PARAMETERS}
    table.update(changes)
    return table


TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def assert_same_message(raw: bytes, msg) -> None:
    """rclpy reads ``raw`` as ``msg``; rosbags, which refuses a message of another size than
    its fields ("CDR message size mismatch"), reads it as the same fields. rclpy's own
    serialize_message is no reference of the length here: it has 4 bytes over per empty
    float64[] (a JointState's unused position and velocity), which rosbags refuses."""
    assert deserialize_message(raw, type(msg)) == msg
    name = type(msg).__module__.split('.')[0] + '/msg/' + type(msg).__name__
    read = TYPESTORE.deserialize_cdr(raw, name)
    for field in ('name', 'position', 'velocity', 'effort', 'data'):
        if hasattr(msg, field):
            assert list(getattr(read, field)) == list(getattr(msg, field)), field
    reference = serialize_message(msg)
    assert len(raw) == len(reference) - 4 * sum(
        1 for field in ('position', 'velocity', 'effort', 'data')
        if hasattr(msg, field) and not len(getattr(msg, field)))


def joint_state(step, names, position=(), velocity=(), effort=(), frame='x_axis') -> JointState:
    msg = JointState(name=list(names), position=list(position), velocity=list(velocity),
                     effort=list(effort))
    msg.header.stamp = step_stamp(step, TS)
    msg.header.frame_id = frame
    return msg


# -- units, the joint view ----------------------------------------------------------------------

@pytest.mark.parametrize('current_a', CURRENTS)
def test_command_units_are_the_closed_forms_and_round_trip(scenario, current_a):
    kt, lead = scenario.plant.torque_constant_nm_per_a, scenario.plant.lead_m_per_rad
    units = {u: CommandUnit(u, kt, lead) for u in ('current_a', 'torque_nm', 'force_n')}
    assert units['current_a'].from_current(current_a) == current_a       # exact: no conversion
    assert units['torque_nm'].from_current(current_a) == pytest.approx(kt * current_a, rel=1e-15)
    force = units['force_n'].from_current(current_a)
    assert force == pytest.approx(kt * current_a / lead, rel=1e-15)
    # Power balance of an ideal screw: F v = T omega with v = R omega.
    assert force * lead == pytest.approx(units['torque_nm'].from_current(current_a), rel=1e-15)
    for unit in units.values():
        assert unit.to_current(unit.from_current(current_a)) == pytest.approx(
            current_a, rel=4e-16, abs=0.0)


def test_a_revolute_view_is_the_motor_angle_by_the_lead(scenario):
    lead = scenario.plant.lead_m_per_rad
    revolute, prismatic = JointView('revolute', lead), JointView('prismatic', lead)
    for x in (0.0, 1e-9, -0.0123456, 0.3):
        assert prismatic.to_joint(x) == x and prismatic.to_axis(x) == x
        # One turn of the screw moves the stage by 2 pi R.
        assert revolute.to_joint(x) == pytest.approx(x / lead, rel=1e-15)
        assert revolute.to_axis(revolute.to_joint(x)) == pytest.approx(x, rel=4e-16, abs=0.0)
    assert revolute.to_axis(2 * math.pi) == pytest.approx(2 * math.pi * lead)
    with pytest.raises(ValueError):
        JointView('spherical', lead)
    with pytest.raises(ValueError):
        CommandUnit('volts', 1.0, 1.0)


# -- the joint lookup, stamp -> step ------------------------------------------------------------

def test_the_joint_is_found_by_name_or_as_the_only_one():
    assert joint_index(('a', 'x_axis', 'b'), 'x_axis') == 1
    assert joint_index(('anything',), '') == 0
    with pytest.raises(JointLookupError, match="without joint 'x_axis'"):
        joint_index(('a', 'b'), 'x_axis')
    with pytest.raises(JointLookupError, match="2 times with joint 'x_axis'"):
        joint_index(('x_axis', 'x_axis'), 'x_axis')
    with pytest.raises(JointLookupError, match='2 joints'):
        joint_index(('a', 'b'), '')
    with pytest.raises(JointLookupError, match='0 joints'):
        joint_index((), '')


def test_the_command_layout_places_the_stage_among_its_joints(scenario):
    kt, lead = scenario.plant.torque_constant_nm_per_a, scenario.plant.lead_m_per_rad
    layout = command_layout(values(command_joints=('y', 'x_axis', 'z')), kt, lead)
    assert (layout.names, layout.index) == (('y', 'x_axis', 'z'), 1)
    alone = command_layout(values(), kt, lead)
    assert (alone.names, alone.index) == (('x_axis',), 0)
    with pytest.raises(NodeConfigError, match='^parameter command_joints: '):
        command_layout(values(command_joints=('y', 'z')), kt, lead)


@pytest.mark.parametrize('ts', [1e-3, 2.5e-4, 1.0 / 3000.0])
def test_the_step_of_a_stamp_is_round_t_over_ts(ts):
    period_ns = int(round(ts * 1e9))
    for k in STEPS:
        stamp = step_stamp(k, ts)
        assert step_of_stamp(stamp.sec, stamp.nanosec, period_ns) == k
        # A stamp off the grid by less than half a period is still step k.
        for off_ns in (-(period_ns // 2) + 1, period_ns // 2 - 1):
            t_ns = k * period_ns + off_ns
            if t_ns >= 0:
                assert step_of_stamp(t_ns // 10**9, t_ns % 10**9, period_ns) == k


# -- the CDR bytes ------------------------------------------------------------------------------

@pytest.mark.parametrize('names', [('x_axis',), ('',), ('a', 'bb', 'ccc', 'dddd'),
                                   ('a joint of a longer name',)])
@pytest.mark.parametrize('frame', ['x_axis', '', 'map'])
def test_joint_states_written_are_the_serialized_objects(names, frame):
    n = len(names)
    full = JointStateWriter(frame, names)
    effort = JointStateWriter(frame, names, fields=('effort',))
    for step in STEPS:
        stamp = step_stamp(step, TS)
        pos, vel, eff = ([(i + 1) * c * 1e-3 for i in range(n)] for c in (1.5, -2.5, 7.0))
        raw = full.pack(stamp.sec, stamp.nanosec, *pos, *vel, *eff)
        msg = joint_state(step, names, pos, vel, eff, frame)
        assert_same_message(raw, msg)
        assert joint_state_from_cdr(raw) == (stamp.sec, stamp.nanosec, names, tuple(pos),
                                             tuple(vel), tuple(eff))
        raw = effort.pack(stamp.sec, stamp.nanosec, *eff)
        assert_same_message(raw, joint_state(step, names, effort=eff, frame=frame))
        assert joint_state_from_cdr(raw)[3:] == ((), (), tuple(eff))


@pytest.mark.parametrize('count', [1, 2, 5])
def test_float64_arrays_written_are_the_serialized_objects(count):
    data = [(-1.0) ** i * (i + 0.25) for i in range(count)]
    raw = Float64ArrayWriter(count).pack(data)
    assert_same_message(raw, Float64MultiArray(data=data))
    assert float64_array_from_cdr(raw) == tuple(data)


def test_any_rclpy_message_is_read_field_for_field():
    """What another node sends: a layout with dimensions, joints with position only."""
    msg = Float64MultiArray(data=[1.5, -2.0, 3.25])
    msg.layout.dim = [MultiArrayDimension(label='joints', size=3, stride=3),
                      MultiArrayDimension(label='x', size=1, stride=1)]
    msg.layout.data_offset = 0
    assert float64_array_from_cdr(serialize_message(msg)) == (1.5, -2.0, 3.25)
    state = joint_state(7, ('j1', 'x_axis'), position=(0.1, 0.2), frame='base_link')
    assert joint_state_from_cdr(serialize_message(state)) == (0, 7_000_000, ('j1', 'x_axis'),
                                                              (0.1, 0.2), (), ())
    empty = Float64MultiArray()
    assert float64_array_from_cdr(serialize_message(empty)) == ()


def test_big_endian_messages_are_read_the_ordinary_way():
    # std_msgs/Float64MultiArray in CDR big endian: no dimension, offset 0, 2 values.
    raw = b'\x00\x00\x00\x00' + struct.pack('>III', 0, 0, 2) + bytes(4) + struct.pack('>2d', 1.5, -3.0)
    assert float64_array_from_cdr(raw) == (1.5, -3.0)


@pytest.mark.parametrize('raw', [b'', b'\x00\x01\x00\x00', b'\x00\x01\x00\x00' + bytes(11),
                                 b'\x00\x01\x00\x00' + struct.pack('<iII', 0, 0, 1) + b'\0'
                                 + struct.pack('<I', 2**31)])
def test_bytes_that_are_no_message_are_refused(raw):
    with pytest.raises(CdrError):
        joint_state_from_cdr(raw)
    with pytest.raises(CdrError):
        float64_array_from_cdr(raw if raw[4:] else raw + struct.pack('<I', 5))


# -- the nodes' endpoints -----------------------------------------------------------------------

def test_the_default_endpoints_are_the_project_messages(scenario):
    cdr = ControllerCdr()
    io = loop_endpoints(scenario, values(), cdr)
    assert (io.state_topic, io.command_topic) == ('encoder', 'current_command')
    stamp = step_stamp(5, TS)
    assert io.command(5, stamp.sec, stamp.nanosec, -1.25) == cdr.command(5, stamp.sec,
                                                                         stamp.nanosec, -1.25)
    assert command_in(scenario, values()).read(serialize_message(
        current_command_msg(5, stamp, -1.25)), 3) == (5, -1.25)


@pytest.mark.parametrize('unit', ['current_a', 'torque_nm', 'force_n'])
@pytest.mark.parametrize('joints', [('',), ('y', 'x_axis')])
def test_controller_commands_are_the_messages_the_plant_reads_back(scenario, unit, joints):
    """The controller's Float64MultiArray / JointState out, the stage's value at its index in
    the unit, read by a plant of the same parameters as the current (float rounding of the
    two conversions at most)."""
    kt, lead = scenario.plant.torque_constant_nm_per_a, scenario.plant.lead_m_per_rad
    given = values(command_unit=unit, command_joints=joints)
    value_of = CommandUnit(unit, kt, lead).from_current
    for interface, topic in (('float64_multi_array', 'effort_controller/commands'),
                             ('joint_state', 'joint_commands')):
        io = loop_endpoints(scenario, dict(given, command_interface=interface), ControllerCdr())
        plant_in = command_in(scenario, dict(given, command_interface=interface))
        assert io.command_topic == plant_in.topic == topic
        for step, current_a in zip(STEPS, CURRENTS):
            stamp = step_stamp(step, TS)
            raw = io.command(step, stamp.sec, stamp.nanosec, current_a)
            expected = [0.0] * len(joints)
            expected[-1] = value_of(current_a)
            if interface == 'float64_multi_array':
                assert_same_message(raw, Float64MultiArray(data=expected))
            else:
                names = joints if len(joints) > 1 else ('x_axis',)
                assert_same_message(raw, joint_state(step, names, effort=expected))
            read_step, read_a = plant_in.read(raw, 17)
            # No stamp in an array: the step the plant is at.
            assert read_step == (17 if interface == 'float64_multi_array' else step)
            assert read_a == pytest.approx(current_a, rel=4e-16, abs=0.0)
            if unit == 'current_a':
                assert read_a == current_a


@pytest.mark.parametrize('joint_type', ['prismatic', 'revolute'])
def test_the_plant_joint_states_are_read_by_the_controller_as_the_encoder(scenario, joint_type):
    lead = scenario.plant.lead_m_per_rad
    given = values(state_interface='joint_state', joint_type=joint_type, command_unit='torque_nm')
    out = JointStatesOut(scenario, dict(given, joint_state_topic='joint_states'))
    io = loop_endpoints(scenario, given, ControllerCdr())
    assert (io.state_topic, out.topic) == ('joint_states', 'joint_states')
    view = JointView(joint_type, lead)
    for step in STEPS:
        sim = SimpleNamespace(step_index=step, encoder_position_m=-1.234567e-3 * (step % 7 - 3),
                              velocity_mps=0.0125)
        raw = out.pack(sim, -2.5)
        stamp = step_stamp(step, TS)
        assert_same_message(raw, joint_state(step, ('x_axis',), [view.to_joint(sim.encoder_position_m)],
                                             [view.to_joint(0.0125)],
                                             [scenario.plant.torque_constant_nm_per_a * -2.5]))
        sec, nanosec, k, position_m = io.read_sample(raw)
        assert (sec, nanosec, k) == (stamp.sec, stamp.nanosec, step)
        if joint_type == 'prismatic':
            assert position_m == sim.encoder_position_m      # the same double: bit for bit
        else:
            assert position_m == pytest.approx(sim.encoder_position_m, rel=4e-16, abs=0.0)


def test_a_joint_state_without_the_joint_is_refused(scenario):
    io = loop_endpoints(scenario, values(state_interface='joint_state'), ControllerCdr())
    with pytest.raises(JointLookupError):
        io.read_sample(serialize_message(joint_state(3, ('y',), position=[0.1])))
    with pytest.raises(JointLookupError):          # named, but no position
        io.read_sample(serialize_message(joint_state(3, ('x_axis',))))
    nan = io.read_sample(serialize_message(joint_state(3, ('x_axis',), position=[math.nan])))
    assert math.isnan(nan[3])      # the SampleSequencer drops it as non-finite


def test_the_waits_name_the_topics_of_the_interfaces():
    """A plant or a controller that discovers no peer names the topic it listens to."""
    from qg_controller.supervision import PeerWait
    from qg_plant_sim.lockstep import Watchdog

    class Log:
        lines = []

        def __getattr__(self, level):
            return self.lines.append
    watchdog = Watchdog(1.0, 'wait', 0.0)
    watchdog.command_topic = '/effort_controller/commands'
    error = watchdog.check(2.0, 0, started=True, peers=0).error
    assert 'no node publishes /effort_controller/commands' in error, error
    wait = PeerWait(0.0, '', Log(), say_after_s=1.0, topic='/joint_states')
    wait.check(2.0, 0)
    assert 'no node publishes /joint_states' in Log.lines[-1], Log.lines
