"""The plant node as its own process, driven over DDS by a test node: positions equal the core run."""

from __future__ import annotations

import math

import pytest

rclpy = pytest.importorskip('rclpy')
pytestmark = pytest.mark.integration   # starts node processes over DDS

from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from qg_common.qos import loop_qos  # noqa: E402
from qg_common.scenario import load_scenario  # noqa: E402
from qg_msgs.msg import CurrentCommand, EncoderSample, PlantDiagnostics  # noqa: E402
from qg_plant_sim.factory import simulator_from_scenario  # noqa: E402
from qg_stack.processes import ros_params, wait_until  # noqa: E402

STEPS = 600


def current_sequence(steps: int) -> list:
    """Reverses the stage several times, through the pre-rolling region and the rolling one."""
    return [6.0 * math.sin(2 * math.pi * 3.0 * k * 1e-3) + 0.5 * math.sin(0.37 * k) for k in range(steps)]


class Driver:
    """Answers each encoder sample k with the k-th current of a fixed sequence."""

    def __init__(self, domain_id: int, currents: list) -> None:
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('plant_test_driver', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.currents = currents
        self.samples: dict = {}
        self.friction: dict = {}
        self.pub = self.node.create_publisher(CurrentCommand, '/current_command', loop_qos(10))
        self.node.create_subscription(EncoderSample, '/encoder', self.on_sample, loop_qos())
        self.node.create_subscription(PlantDiagnostics, '/plant/diagnostics', self.on_diag, loop_qos())

    def on_sample(self, msg: EncoderSample) -> None:
        self.samples[msg.step] = (msg.position_counts, msg.position_m)
        if msg.step < len(self.currents):
            cmd = CurrentCommand()
            cmd.header.stamp = msg.header.stamp
            cmd.step = msg.step
            cmd.current_a = self.currents[msg.step]
            self.pub.publish(cmd)

    def on_diag(self, msg: PlantDiagnostics) -> None:
        self.friction[msg.step] = list(msg.friction_torque_nm)

    def spin_until(self, predicate, timeout: float) -> bool:
        return wait_until(lambda: (self.executor.spin_once(timeout_sec=0.01), predicate())[1], timeout,
                          interval=0.0)

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def test_plant_node_equals_core_run(ros_processes):
    currents = current_sequence(STEPS)
    plant = ros_processes.start('qg_plant_sim.node', *ros_params(stop_after_steps=STEPS + 1000))
    driver = Driver(ros_processes.domain_id, currents)
    try:
        assert driver.spin_until(lambda: len(driver.samples) > STEPS and len(driver.friction) >= STEPS,
                                 timeout=60.0), plant.log()
    finally:
        driver.close()
    assert plant.alive(), plant.log()

    sim = simulator_from_scenario(load_scenario())
    for k in range(STEPS + 1):
        counts, position_m = driver.samples[k]
        assert counts == sim.encoder_counts, f'step {k}'
        assert position_m == sim.encoder_position_m
        if k < STEPS:
            sim.step(currents[k])
            assert driver.friction[k] == list(sim.last_period_friction_nm), f'period {k}'
    # the sequence went through reversals: the friction changed sign between samples
    assert any(min(f) < 0 < max(f) for f in driver.friction.values())


def test_plant_reports_lost_controller_and_exits(ros_processes):
    plant = ros_processes.start('qg_plant_sim.node', *ros_params(
        command_timeout_s=1.0, on_controller_loss='exit'))
    assert plant.wait(timeout=30) == 3
    # None ever discovered: said so, with the settings and the likely causes, not 'lost'.
    assert 'no controller discovered (no node publishes /current_command on ROS_DOMAIN_ID=' \
        f'{ros_processes.domain_id} with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: LOCALHOST ' \
        'finds nodes of this host only' in plant.log(), plant.log()


def test_plant_rejects_bad_scenario_in_one_line(ros_processes, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('sample_period_s: -1\n')
    plant = ros_processes.start('qg_plant_sim.node', *ros_params(scenario_file=str(bad)))
    assert plant.wait(timeout=30) == 2
    lines = [line for line in plant.log().splitlines() if line.startswith('error:')]
    assert len(lines) == 1 and 'Traceback' not in plant.log()
