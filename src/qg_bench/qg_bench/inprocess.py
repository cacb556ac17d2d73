"""Section 2 of the bench: the closed loop in one process, and one step's messages.

``core``: ``qg_stack.closed_loop.simulate`` (the cores of the graph, no ROS), best of three,
and the controller's update and the plant's step alone on the inputs of that run.
``message_costs``: what building, serializing and publishing (with no subscriber) each
message of a step costs in this process (rclpy), mean of 5000.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Dict

from rosgraph_msgs.msg import Clock

from qg_common.stamps import step_stamp
from qg_msgs.msg import CurrentCommand, EncoderSample, PlantDiagnostics, TrackingError

__all__ = ['core', 'message_costs', 'MESSAGES']

COST_SAMPLES = 5000
FRICTION_SUBSTEPS = [0.1 * i for i in range(100)]


def core(scenario_path: Path, seconds: float) -> dict:
    """``seconds`` [s] of the conventional compensation through the cores: rate, us per step."""
    from qg_common.scenario import load_scenario
    from qg_controller.law import Controller
    from qg_plant_sim.factory import simulator_from_scenario
    from qg_stack.closed_loop import simulate
    scenario = load_scenario(scenario_path)
    ts = scenario.sample_period_s
    steps = int(round(seconds / ts))
    walls, run = [], None
    for _ in range(3):
        t0 = time.perf_counter()
        run = simulate(scenario, 'conventional', steps=steps)
        walls.append(time.perf_counter() - t0)
    # The two cores alone, on the inputs of that run.
    update = Controller(scenario, 'conventional').update
    x = run.position_m.tolist()
    t0 = time.perf_counter()
    for k in range(steps):
        update(k, x[k])
    t_ctrl = time.perf_counter() - t0
    step = simulator_from_scenario(scenario).step
    currents = run.current_total_a.tolist()
    t0 = time.perf_counter()
    for u in currents:
        step(u)
    t_plant = time.perf_counter() - t0
    best = min(walls)
    return {'steps': steps, 'walls_s': walls, 'best_wall_s': best,
            'sim_per_wall': steps * ts / best,
            'per_step_us': best / steps * 1e6,
            'controller_update_us': t_ctrl / steps * 1e6,
            'plant_step_us': t_plant / steps * 1e6}


# -- one step's messages, filled as the nodes fill them -------------------------------------
def _encoder(k: int):
    msg = EncoderSample()
    msg.header.stamp = step_stamp(k, 1e-3)
    msg.header.frame_id = 'x_axis'
    msg.step = k
    msg.position_counts = k
    msg.position_m = k * 1e-9
    msg.resolution_m = 1e-9
    return msg


def _clock(k: int):
    msg = Clock()
    msg.clock = step_stamp(k, 1e-3)
    return msg


def _diagnostics(k: int):
    msg = PlantDiagnostics()
    msg.header.stamp = step_stamp(k, 1e-3)
    msg.header.frame_id = 'x_axis'
    msg.step = k
    msg.substep_period_s = 1e-5
    msg.current_a = 1.0
    msg.friction_torque_nm = FRICTION_SUBSTEPS
    msg.position_m = 1e-3
    msg.velocity_mps = 1e-3
    msg.torque_constant_nm_per_a = 0.715
    msg.missed_deadlines = 0
    return msg


def _command(k: int):
    msg = CurrentCommand()
    msg.header.stamp = step_stamp(k, 1e-3)
    msg.step = k
    msg.current_a = 1.0
    return msg


def _tracking(k: int):
    msg = TrackingError()
    msg.header.stamp = step_stamp(k, 1e-3)
    msg.header.frame_id = 'x_axis'
    msg.step = k
    msg.reference_m = msg.position_m = msg.error_m = 1e-3
    msg.current_feedforward_a = msg.current_feedback_a = 1.0
    msg.current_friction_compensation_a = msg.current_step_injection_a = 1.0
    msg.current_total_a = 1.0
    msg.current_limited = False
    msg.time_since_reversal_s = 0.1
    msg.reversal_direction = 1
    msg.mode = 'conventional'
    return msg


MESSAGES: Dict[str, Callable[[int], object]] = {
    'EncoderSample': _encoder, 'Clock': _clock, 'PlantDiagnostics': _diagnostics,
    'CurrentCommand': _command, 'TrackingError': _tracking}


def _costs(node, name: str, build: Callable[[int], object]) -> Dict[str, float]:
    from rclpy.serialization import serialize_message

    from qg_common.qos import loop_qos
    n = COST_SAMPLES
    t0 = time.perf_counter()
    msgs = [build(k) for k in range(n)]
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    for msg in msgs:
        serialize_message(msg)
    t_ser = time.perf_counter() - t0
    pub = node.create_publisher(type(msgs[0]), f'/bench_{name.lower()}', loop_qos())
    t0 = time.perf_counter()
    for msg in msgs:
        pub.publish(msg)
    t_pub = time.perf_counter() - t0
    return {'build_us': t_build / n * 1e6, 'serialize_us': t_ser / n * 1e6,
            'publish_no_subscriber_us': t_pub / n * 1e6}


def message_costs(domain_id: int) -> Dict[str, Dict[str, float]]:
    """Build / serialize / publish [us] per message type, on a node of ``domain_id``."""
    import rclpy
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node('bench_costs', context=context)
    try:
        return {name: _costs(node, name, build) for name, build in MESSAGES.items()}
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
