"""qg_plant_sim.messages: the plant's messages carry the simulator's state unchanged."""

import pytest

from qg_common.stamps import step_stamp
from qg_plant_sim.factory import simulator_from_scenario
from qg_plant_sim.messages import clock_msg, encoder_sample_msg, plant_diagnostics_msg


@pytest.fixture
def sim(scenario):
    """The default plant after 30 periods of 2 A (moved, with friction)."""
    sim = simulator_from_scenario(scenario)
    for _ in range(30):
        sim.step(2.0)
    return sim


def test_encoder_sample_is_the_current_step_quantized(sim):
    stamp = step_stamp(sim.step_index, 1e-3)
    msg = encoder_sample_msg(sim, stamp)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 30_000_000)
    assert msg.header.frame_id == 'x_axis' and msg.step == 30
    assert msg.position_counts == sim.encoder_counts != 0
    assert msg.position_m == sim.encoder_position_m
    assert msg.resolution_m == sim.encoder_resolution_m == 1e-9


def test_clock_is_the_stamp():
    stamp = step_stamp(1234, 1e-3)
    assert clock_msg(stamp).clock == stamp


def test_diagnostics_of_the_period_just_run(sim):
    stamp = step_stamp(29, 1e-3)
    msg = plant_diagnostics_msg(sim, 29, stamp, 1e-5, 2.0, 0.715, missed_deadlines=3)
    assert msg.header.stamp == stamp and msg.header.frame_id == 'x_axis' and msg.step == 29
    assert (msg.substep_period_s, msg.current_a, msg.torque_constant_nm_per_a) == (1e-5, 2.0, 0.715)
    assert list(msg.friction_torque_nm) == list(sim.last_period_friction_nm)
    assert len(msg.friction_torque_nm) == 100
    assert (msg.position_m, msg.velocity_mps) == (sim.position_m, sim.velocity_mps)
    assert msg.missed_deadlines == 3
