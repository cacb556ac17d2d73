"""The loop's messages as CDR bytes (qg_common.cdr, PlantCdr, ControllerCdr) are the messages of
rclpy's serialize_message of the same objects: as long, and read back by rclpy as equal objects
(every field exactly; rclpy leaves the alignment padding uninitialised, this module zeroes it)."""

import math
from types import SimpleNamespace

import pytest
from rclpy.serialization import deserialize_message, serialize_message

from qg_common.cdr import CdrError, encoder_sample_from_cdr, read_header
from qg_common.stamps import step_stamp
from qg_controller.law import ControlOutput
from qg_controller.messages import (
    ControllerCdr,
    current_command_msg,
    sample_from_cdr,
    tracking_error_msg,
)
from qg_msgs.msg import EncoderSample
from qg_plant_sim.factory import simulator_from_scenario
from qg_plant_sim.messages import (
    PlantCdr,
    clock_msg,
    command_from_cdr,
    encoder_sample_msg,
    plant_diagnostics_msg,
)

TS = 1e-3


def assert_same_message(raw: bytes, msg) -> None:
    assert len(raw) == len(serialize_message(msg))
    assert deserialize_message(raw, type(msg)) == msg
STEPS = (0, 1, 999, 1000, 123_456_789, 2**40)


@pytest.fixture
def sim(scenario):
    """The default plant after 30 periods of -2 A (moved, with friction, negative position)."""
    sim = simulator_from_scenario(scenario)
    for _ in range(30):
        sim.step(-2.0)
    return sim


def test_plant_messages_are_the_serialized_objects(sim):
    cdr = PlantCdr(TS, 1e-5, 0.715)
    for step in STEPS:
        state = SimpleNamespace(**{name: getattr(sim, name) for name in (
            'encoder_counts', 'encoder_position_m', 'encoder_resolution_m', 'position_m',
            'velocity_mps', 'last_period_friction_nm')}, step_index=step)
        stamp = step_stamp(step, TS)
        assert_same_message(cdr.encoder_sample(state), encoder_sample_msg(state, stamp))
        assert_same_message(cdr.clock(step), clock_msg(stamp))
        assert_same_message(cdr.diagnostics(state, step, -2.5, 7),
                            plant_diagnostics_msg(state, step, stamp, 1e-5, -2.5, 0.715, 7))


def test_diagnostics_without_the_friction_array_are_the_serialized_objects(sim):
    """friction_substeps false: the same message with an empty friction_torque_nm, 800 bytes
    shorter, which rclpy and rosbags (the bag readers) decode to the same fields."""
    from qg_recording.bag import PLANT_DIAGNOSTICS_TYPE
    from qg_recording.bag_types import qg_typestore
    full, bare = PlantCdr(TS, 1e-5, 0.715), PlantCdr(TS, 1e-5, 0.715, friction_substeps=False)
    for step in STEPS:
        stamp = step_stamp(step, TS)
        raw = bare.diagnostics(sim, step, -2.5, 7)
        msg = plant_diagnostics_msg(sim, step, stamp, 1e-5, -2.5, 0.715, 7, friction_substeps=False)
        assert len(msg.friction_torque_nm) == 0
        assert_same_message(raw, msg)
        assert len(full.diagnostics(sim, step, -2.5, 7)) - len(raw) == 8 * 100
        read = qg_typestore().deserialize_cdr(raw, PLANT_DIAGNOSTICS_TYPE)
        assert len(read.friction_torque_nm) == 0
        assert (read.header.stamp.sec, read.header.stamp.nanosec, read.header.frame_id) == (
            stamp.sec, stamp.nanosec, 'x_axis')
        for name in ('step', 'substep_period_s', 'current_a', 'position_m', 'velocity_mps',
                     'torque_constant_nm_per_a', 'missed_deadlines'):
            assert getattr(read, name) == getattr(msg, name), name


@pytest.mark.parametrize('mode', ['none', 'conventional', 'proposed', 'stopped', ''])
def test_controller_messages_are_the_serialized_objects(mode):
    cdr = ControllerCdr()
    for step, limited, direction in ((0, False, 0), (1001, True, -1), (2**33, False, 1)):
        stamp = step_stamp(step, TS)
        out = ControlOutput(1e-3 * step, -2.5e-7, math.pi, -1.0, 2.0, -4.75, 0.1379,
                            -20.0 if limited else 3.3, limited, 0.0125, direction)
        assert_same_message(cdr.command(step, stamp.sec, stamp.nanosec, out.current_total_a),
                            current_command_msg(step, stamp, out.current_total_a))
        assert_same_message(cdr.tracking_error(step, stamp.sec, stamp.nanosec, out, mode),
                            tracking_error_msg(step, stamp, out, mode))


@pytest.mark.parametrize('frame_id', ['x_axis', '', 'a much longer frame id of a real drive'])
def test_samples_and_commands_are_read_whatever_the_frame_id(frame_id):
    sample = EncoderSample(step=42, position_counts=-7, position_m=-7e-9, resolution_m=1e-9)
    sample.header.stamp = step_stamp(42, TS)
    sample.header.frame_id = frame_id
    assert sample_from_cdr(serialize_message(sample)) == (0, 42_000_000, 42, -7e-9)
    assert encoder_sample_from_cdr(serialize_message(sample))[2] == 42   # another axis' plant
    command = current_command_msg(42, step_stamp(42, TS), -1.25)
    command.header.frame_id = frame_id
    assert command_from_cdr(serialize_message(command)) == (42, -1.25)


def test_other_encodings_are_refused():
    with pytest.raises(CdrError):
        read_header(b'\x00\x00\x00\x00' + bytes(20))       # big endian
    with pytest.raises(CdrError):
        read_header(b'\x00\x01\x00\x00')                   # too short
