"""The loop through ROS's standard joint interfaces (qg_common.joint_interface), real processes.

(a) The default scenario's run with the controller's samples a sensor_msgs/JointState and its
commands a JointState (effort) or a Float64MultiArray, in motor current, gives the numbers of
the in-process core run bit for bit, as the qg_msgs run does (test_controller_graph): the
prismatic position is the encoder's double, the step the stamp's, the current the same double.
The plant's joint_states are there at every step of simulated time.
(b) The same motion through JointState in and Float64MultiArray out only (no /encoder, no
/current_command in the graph), in axis force and the motor angle, so that both conversions
run end to end.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip('rclpy')

from graph_probe import GraphProbe  # noqa: E402
from readme import run_in_repository, shell_blocks  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from qg_common.joint_interface import CommandUnit, JointView  # noqa: E402
from qg_common.qos import loop_qos  # noqa: E402
from qg_common.scenario import load_scenario  # noqa: E402
from qg_plant_sim.factory import simulator_from_scenario  # noqa: E402
from qg_stack.closed_loop import simulate  # noqa: E402

pytestmark = pytest.mark.integration

STEPS = 700            # through the reversal at 0.5 s and 200 ms past it
REVERSAL_S = 0.5
LOOP_TOPICS = ('/encoder', '/current_command')


def run_graph(ros_processes, name: str, controller: dict, plant: dict) -> dict:
    """A conventional run of STEPS with these joint parameters; the tracking error, the plant's
    joint_states by stamp, and the most publishers and subscribers seen on each topic."""
    probe = GraphProbe(ros_processes.domain_id)
    states: dict = {}
    probe.node.create_subscription(
        JointState, 'joint_states', lambda m: states.setdefault(
            m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, []).append(m),
        loop_qos(10000))
    topics = (*LOOP_TOPICS, '/joint_states', '/effort_controller/commands', '/joint_commands')
    seen = {topic: 0 for topic in topics}
    idle = probe.idle

    def idle_and_count() -> None:
        idle()
        for topic in topics:
            seen[topic] = max(seen[topic], probe.count(topic, True) + probe.count(topic, False))
    probe.idle = idle_and_count
    try:
        probe.graph(ros_processes, steps=STEPS, mode='conventional', name_suffix=name,
                    controller_params=controller,
                    # The start waits for the controller's and this probe's subscriptions.
                    plant_params=dict(plant, min_joint_state_subscribers=2)).run(
            timeout_s=120.0, check=('plant', 'controller'))
        assert probe.spin_until(lambda: len(probe.errors) >= STEPS and len(states) > STEPS,
                                timeout=30.0), (len(probe.errors), len(states))
        msgs = [probe.errors[k] for k in range(STEPS)]
    finally:
        probe.close()
    return {'e': np.array([m.error_m for m in msgs]),
            'current_total_a': np.array([m.current_total_a for m in msgs]),
            'states': states, 'seen': seen}


STANDARD = {'state_interface': 'joint_state'}


@pytest.mark.parametrize('interface', ['joint_state', 'float64_multi_array'])
def test_standard_interfaces_give_the_qg_msgs_numbers_bit_for_bit(ros_processes, interface):
    scenario = load_scenario()
    command = {'command_interface': interface}
    graph = run_graph(ros_processes, f'_{interface}', dict(STANDARD, **command),
                      dict(command, publish_encoder=False))
    offline = simulate(scenario, 'conventional', steps=STEPS)
    # Same doubles, same cores: the qg_msgs run's numbers (test_controller_graph), not close.
    np.testing.assert_array_equal(graph['e'], offline.error_m)
    np.testing.assert_array_equal(graph['current_total_a'], offline.current_total_a)
    for topic in LOOP_TOPICS:
        assert graph['seen'][topic] == 0, (topic, graph['seen'])

    # joint_states at 1 kHz of simulated time: one per step 0 .. STEPS, stamped k Ts, the
    # position the encoder's, the effort the current applied over the period before it.
    period_ns = int(round(scenario.sample_period_s * 1e9))
    states = graph['states']
    assert sorted(states) == [k * period_ns for k in range(STEPS + 1)]
    for k in range(STEPS):
        state = states[k * period_ns][0]
        assert list(state.name) == ['x_axis'] and state.header.frame_id == 'x_axis'
        assert state.position[0] == offline.position_m[k]
        assert state.effort[0] == (offline.current_total_a[k - 1] if k else 0.0)


class ConvertedStage:
    """The scenario's simulated stage seen through a joint view and a command unit, as the
    two nodes convert: the encoder's position there and back, the current there and back."""

    def __init__(self, scenario, joint_type: str, unit: str) -> None:
        plant = scenario.plant
        self.sim = simulator_from_scenario(scenario)
        self.view = JointView(joint_type, plant.lead_m_per_rad)
        self.unit = CommandUnit(unit, plant.torque_constant_nm_per_a, plant.lead_m_per_rad)

    @property
    def position_m(self) -> float:
        return self.sim.position_m

    @property
    def encoder_position_m(self) -> float:
        return self.view.to_axis(self.view.to_joint(self.sim.encoder_position_m))

    @property
    def last_period_friction_nm(self):
        return self.sim.last_period_friction_nm

    def step(self, current_a: float) -> None:
        self.sim.step(self.unit.to_current(self.unit.from_current(current_a)))


def test_joint_state_in_and_float64_array_out_only_in_force_and_angle(ros_processes):
    """The graph equals the core run with the same conversions in process bit for bit. The
    conversions change the last bits of the position (x -> q = x / R -> q R) and of the
    current (i -> F = K_T i / R -> F R / K_T), a few 1e-16 relative; the encoder quantizes
    the stage to 1 nm, so that such a difference may move one sample across a count: the error
    stays within 2 nm of the plain core run (one count and its answer), and the glitch and the
    inverse response are those of the default scenario (test_controller_graph's Fig. 6)."""
    scenario = load_scenario()
    joint = {'joint_type': 'revolute', 'command_interface': 'float64_multi_array',
             'command_unit': 'force_n'}
    graph = run_graph(ros_processes, '_force_angle', dict(STANDARD, **joint),
                      dict(joint, publish_encoder=False))
    seen = graph['seen']
    assert seen['/joint_states'] >= 3 and seen['/effort_controller/commands'] >= 2, seen
    for topic in (*LOOP_TOPICS, '/joint_commands'):
        assert seen[topic] == 0, (topic, seen)
    # The core run with the same two conversions in process: the same numbers bit for bit.
    converted = simulate(scenario, 'conventional', steps=STEPS,
                         simulator_factory=lambda s: ConvertedStage(s, joint['joint_type'],
                                                                    joint['command_unit']))
    np.testing.assert_array_equal(graph['e'], converted.error_m)
    np.testing.assert_array_equal(graph['current_total_a'], converted.current_total_a)
    offline = simulate(scenario, 'conventional', steps=STEPS)
    np.testing.assert_allclose(graph['e'], offline.error_m, rtol=0.0, atol=2e-9)

    # The revolute view: the motor angle, x / R, and the effort an axis force K_T i / R.
    plant = scenario.plant
    period_ns = int(round(scenario.sample_period_s * 1e9))
    for k in range(1, STEPS):
        state = graph['states'][k * period_ns][0]
        assert state.position[0] * plant.lead_m_per_rad == pytest.approx(
            offline.position_m[k], rel=0.0, abs=2e-9)
        assert state.effort[0] == pytest.approx(plant.torque_constant_nm_per_a * graph[
            'current_total_a'][k - 1] / plant.lead_m_per_rad, rel=1e-15, abs=0.0)

    k0 = int(round(REVERSAL_S / scenario.sample_period_s))
    e = graph['e'][k0:k0 + 200]
    q = int(np.argmin(e))
    assert 0.05 < -e[q] * 1e6 < 1.0          # the glitch under 1 um
    assert e[q:].max() * 1e6 > 0.05          # then the inverse response


def test_the_guides_block_as_printed(tmp_path):
    """docs/guides/joint-interfaces.md's block: both nodes on the standard interfaces only end
    by themselves (the plant with code 0, the block's ``wait`` returns once the controller
    ended), no error line (the controller's following-error alarm, a lost controller)."""
    code, out = run_in_repository(shell_blocks('docs/guides/joint-interfaces.md',
                                                '# An axis brought up with')[0], tmp_path, 200)
    assert code == 0, out
    assert 'Traceback' not in out and '[ERROR]' not in out and '[WARN]' not in out, out
    assert 'stopping after 2000 steps (missed deadlines: 0, dropped commands: 0)' in out, out


def test_joint_states_without_the_joint_or_with_nan_are_dropped_not_a_crash(ros_processes):
    """A controller on JointState in: a message without its joint, one with the joint twice
    and one with a NaN position are dropped with its warnings; the next good sample is
    answered."""
    import rclpy
    from std_msgs.msg import Float64MultiArray

    from qg_common.stamps import step_stamp
    from qg_stack.processes import ros_params, wait_until
    controller = ros_processes.start('qg_controller.node', *ros_params(
        state_interface='joint_state', command_interface='float64_multi_array'))
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=ros_processes.domain_id)
    node = rclpy.create_node('joint_state_source', context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    commands = []
    node.create_subscription(Float64MultiArray, 'effort_controller/commands',
                             lambda m: commands.append(list(m.data)), loop_qos(100))
    pub = node.create_publisher(JointState, 'joint_states', loop_qos(100))

    def send(step, names, position):
        msg = JointState(name=list(names), position=list(position))
        msg.header.stamp = step_stamp(step, 1e-3)
        pub.publish(msg)

    def spin_until(predicate, timeout):
        return wait_until(lambda: (executor.spin_once(timeout_sec=0.02), predicate())[1],
                          timeout, interval=0.0)
    try:
        # Sample 0 until the controller discovered this node and answered it.
        assert spin_until(lambda: (send(0, ['x_axis'], [0.0]), commands)[1], 60.0), \
            controller.log()
        send(1, ['y'], [0.0])
        send(1, ['x_axis', 'x_axis'], [0.0, 0.0])
        send(1, ['x_axis'], [float('nan')])
        answered = len(commands)
        send(1, ['x_axis'], [1e-9])
        assert spin_until(lambda: len(commands) > answered, 30.0), controller.log()
        assert spin_until(lambda: 'non-finite' in controller.log(), 10.0), controller.log()
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert controller.alive(), controller.log()
    log = controller.log()
    assert "dropped a sample: a message without joint 'x_axis' (joints: y)" in log, log
    assert "dropped a sample: a message 2 times with joint 'x_axis'" in log, log
    assert 'dropped a non-finite encoder sample at step 1' in log, log
    assert all(len(c) == 1 and math.isfinite(c[0]) for c in commands), commands
