"""The simulated stage as a ROS 2 node: publishes the encoder at 1 kHz of simulated time.

An adapter: the loop (handshake, lockstep, paced lockstep, real time, watchdog, status) is
``qg_plant_sim.plant_loop.PlantLoop``, the rules of a command ``qg_plant_sim.lockstep``, the
messages ``qg_plant_sim.messages``; the parameters are ``PARAMETERS`` (all read-only,
``node_parameters``). Topics: /encoder (unless ``publish_encoder`` is false), joint_states
(sensor_msgs/JointState, unless ``publish_joint_states`` is false), /clock (unless
``publish_clock`` is false), /plant/diagnostics, plant/status and /diagnostics (1 Hz of wall
time); subscribes
/current_command (or the command of ``command_interface``: ``qg_common.joint_interface``) and
``other_axis_encoder_topic``. Exit codes: 0 after ``stop_after_steps`` or a signal; 2 a bad
scenario or parameter; 3 controller lost (``exit``). A managed node (``qg_common.managed``;
its transitions: ``managed_plant``). With ``episodes`` true it serves episodes instead
(``qg_common.episodes``): ``~/start_episode`` resets the stage to the episode's scenario (a new
simulator: friction memory, integrator state, encoder, step 0) and runs its steps, its
diagnostics with or without the friction at each substep as the request asks (else as
``diagnostics_friction_substeps``); ``episode_status`` says each end; it runs until stopped.
"""

from __future__ import annotations

if __name__ == '__main__':
    from qg_common.early_stop import exit_on_stop_during_imports
    exit_on_stop_during_imports()       # before the seconds of rclpy's imports

import sys
import time
from dataclasses import replace
from typing import List, Optional

from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from qg_common.cdr import CdrError, encoder_sample_from_cdr
from qg_common.deaf_start import DeafStart
from qg_common.diagnostics import HealthThresholds, LoopCounts
from qg_common.diagnostics_ros import DiagnosticsPublisher
from qg_common.episodes import EpisodeEndpoint, EpisodeRequest, episode_scenario
from qg_common.errors import QgError
from qg_common.graph_guard import discovery_hint, refuse_if_taken
from qg_common.managed import ManagedNode
from qg_common.node_runner import declare_scenario, report_realtime_scheduling, run_node, stop_requested
from qg_common.parameters import ParameterTable
from qg_common.qos import loop_qos
from qg_common.realtime import PLANT_CPU
from qg_common.scenario import Scenario
from qg_common.topics import CLOCK_TOPIC, ENCODER_TOPIC, PLANT_DIAGNOSTICS_TOPIC, absolute_topic
from qg_msgs.msg import EncoderSample, PlantDiagnostics, PlantStatus

from .factory import simulator_from_scenario
from .lockstep import SubscriberCount
from .managed_plant import ManagedPlant
from .messages import JointStatesOut, PlantCdr, command_in, plant_status_msg
from .node_parameters import MIN_SUBSCRIBERS, PARAMETERS, loop_settings
from .plant_loop import (
    MAX_LAG_S,
    STATUS_PERIOD_S,
    LoopSettings,
    PlantIo,
    PlantLoop,
    PlantStatusValues,
)

__all__ = ['PARAMETERS', 'PLANT_STATUS_TOPIC', 'STATUS_PERIOD_S', 'MAX_LAG_S', 'PlantNode', 'main']

# Relative, as the graph's topics: a namespaced plant (an axis of an XY stage) has its own.
PLANT_STATUS_TOPIC = 'plant/status'


class PlantNode(ManagedPlant, ManagedNode):
    """The plant: parameters and topics around a PlantLoop of the scenario's simulator.

    Another stage (another simulator, e.g. ``qg_mujoco``) is a subclass that adds its
    parameters to ``parameters`` and builds its simulator in ``make_simulator``: the loop,
    the topics, the episodes, the transitions and the exit codes are this class's.
    """

    parameters = PARAMETERS

    def __init__(self, **node_options) -> None:
        # node_options (rclpy Node keywords, e.g. cli_args): a composed graph gives each
        # node of its one process its own parameters (qg_stack.composed).
        super().__init__('plant', **node_options)
        refuse_if_taken(self)        # started alone: not a second one of its name on the domain
        self.scenario = declare_scenario(self)
        self.params = params = ParameterTable(self.parameters).declare(self)
        self.settings = loop_settings(params)
        self.friction_substeps = params['diagnostics_friction_substeps']
        self.command_in = command_in(self.scenario, params)
        self._executor = self.loop = self.episodes = None
        self.inputs: List[DeafStart] = []       # the loop subscriptions (configure)
        self.counts = LoopCounts()
        self.io = PlantIo(publish_sample=self._publish_sample,
                          publish_diagnostics=self._publish_diagnostics,
                          publish_status=self._publish_status,
                          subscriber_counts=self._subscriber_counts, spin_once=self._spin_once,
                          stop_requested=stop_requested, before_realtime=self._before_realtime,
                          command_publishers=lambda: self.count_publishers(self.command_in.topic),
                          discovery_hint=discovery_hint(),
                          command_topic='/' + self.command_in.topic.lstrip('/'),
                          check_deaf_start=lambda: [i.check() for i in self.inputs])
        self.start_managed(params['autostart'])

    def configure(self) -> None:
        params = self.params
        self._create_topics(params['other_axis_encoder_topic'])
        self.episodes = (EpisodeEndpoint(self, self._start_episode) if params['episodes']
                         else None)
        self._reset(self.scenario, self.settings, self.friction_substeps)
        self.get_logger().info(
            f'{self.settings.mode} plant ready: Ts = {self.sample_period_s * 1e3:g} ms, '
            f'{self.sim.substeps_per_sample} substeps, '
            f'encoder {self.sim.encoder_resolution_m * 1e9:g} nm'
            + (f', real-time factor {self.loop.target_rtf:g}' if self.settings.mode == 'lockstep'
               else '') + ('; serving episodes (~/start_episode)' if self.episodes else ''))
        self.health = DiagnosticsPublisher(self, HealthThresholds.from_parameters(params),
                                           self.counts, self._health_view)

    def _reset(self, scenario: Scenario, settings: LoopSettings, friction_substeps: bool) -> None:
        """A new simulator of ``scenario`` at its initial state, and a new loop around it;
        ``friction_substeps``: the diagnostics carry the friction at each substep."""
        self.sim = self.make_simulator(scenario)
        self.command_in = command_in(scenario, self.params)      # its K_T and lead
        self.joint_states = JointStatesOut(scenario, self.params)
        self.sample_period_s = scenario.sample_period_s
        # The 1 kHz messages as CDR bytes, their layouts built once (qg_common.cdr: why); the
        # substeps the simulator's own (another stage's, e.g. MuJoCo's timestep).
        self.cdr = PlantCdr(self.sample_period_s,
                            self.sample_period_s / self.sim.substeps_per_sample,
                            scenario.plant.torque_constant_nm_per_a, friction_substeps)
        self.loop = PlantLoop(self.sim, settings, self.sample_period_s, self.io, self.get_logger())

    def make_simulator(self, scenario: Scenario):
        """A fresh stage of ``scenario`` at rest (``qg_plant_sim.stepping.StageStepper``'s
        interface); a NodeConfigError (one line) for one that cannot be built."""
        return simulator_from_scenario(scenario)

    def _start_episode(self, request: EpisodeRequest) -> Optional[str]:
        """The stage reset to ``request``'s scenario; its loop starts in ``run``."""
        try:
            scenario = episode_scenario(request, self.scenario)
            friction_substeps = (self.friction_substeps if request.friction_substeps is None
                                 else request.friction_substeps)
            self._reset(scenario, replace(self.settings, stop_after_steps=request.steps),
                        friction_substeps)
        except QgError as exc:
            return str(exc)
        return None

    def _create_topics(self, other_axis_topic: str) -> None:
        qos, params = loop_qos(), self.params
        self.encoder_pub = (self.create_publisher(EncoderSample, ENCODER_TOPIC, qos)
                            if params['publish_encoder'] else None)
        self.joint_pub = (self.create_publisher(JointState, params['joint_state_topic'], qos)
                          if params['publish_joint_states'] else None)
        # No publisher at all without the clock: one /clock per graph, one publisher on it.
        self.clock_pub = (self.create_publisher(Clock, CLOCK_TOPIC, qos)
                          if params['publish_clock'] else None)
        self.diag_pub = self.create_publisher(PlantDiagnostics, PLANT_DIAGNOSTICS_TOPIC, qos)
        self.status_pub = self.create_publisher(PlantStatus, PLANT_STATUS_TOPIC, 10)
        inputs = [(self.command_in.msg_type, self.command_in.topic, self._on_command)]
        if other_axis_topic:
            inputs.append((EncoderSample, other_axis_topic, self._on_other_axis_sample))
        self.inputs = [DeafStart(
            lambda on_message, msg_type=msg_type, topic=topic: self.create_subscription(
                msg_type, topic, on_message, loop_qos(10), raw=True),
            self.destroy_subscription, lambda topic=topic: self.count_publishers(topic),
            callback, self.get_logger(), absolute_topic(topic))
            for msg_type, topic, callback in inputs]
        # What the start waits for: (topic, publisher, subscribers required) by name.
        publishers = {'encoder': self.encoder_pub, 'clock': self.clock_pub,
                      'diagnostics': self.diag_pub, 'joint_state': self.joint_pub}
        self.min_subscribers = [
            (params['joint_state_topic'] if name == 'joint_state' else topic, publishers[name],
             params[f'min_{name}_subscribers'])
            for name, topic, _ in MIN_SUBSCRIBERS if publishers[name] is not None]

    # -- the loop's state, as the node's (what run_node and the tests read) -------
    done = property(lambda self: self.loop is not None and self.loop.done)
    exit_code = property(lambda self: self.loop.exit_code if self.loop is not None else 0)
    watchdog = property(lambda self: self.loop.watchdog)
    dropped_commands = property(lambda self: self.loop.dropped_commands)

    # -- messages in: converted, given to the loop ------------------------------
    def _on_command(self, raw: bytes) -> None:
        if not self.active:
            return
        self.counts.heard(time.monotonic())
        try:
            command = self.command_in.read(raw, self.sim.step_index)   # (step, current [A])
        except (CdrError, QgError) as exc:          # a JointState without the joint
            self.loop.drops.drop('malformed', f'dropped a command: {exc}')
            return
        self.loop.on_command(*command)

    def _on_other_axis_sample(self, raw: bytes) -> None:
        if self.active:
            self.loop.on_other_axis_sample(encoder_sample_from_cdr(raw)[2])

    # -- the loop's outside ------------------------------------------------------
    def _subscriber_counts(self) -> List[SubscriberCount]:
        return [SubscriberCount(topic, publisher.get_subscription_count(), required)
                for topic, publisher, required in self.min_subscribers]

    def _publish_sample(self) -> None:
        if self.encoder_pub is not None:
            self.encoder_pub.publish(self.cdr.encoder_sample(self.sim))
        if self.joint_pub is not None:      # effort: the command applied over the last period
            loop = self.loop
            self.joint_pub.publish(self.joint_states.pack(
                self.sim, loop.commands.held_current_a if loop.commanding else 0.0))
        if self.clock_pub is not None:
            self.clock_pub.publish(self.cdr.clock(self.sim.step_index))

    def _publish_diagnostics(self, period_step: int, current_a: float,
                             missed_deadlines: int) -> None:
        self.diag_pub.publish(self.cdr.diagnostics(self.sim, period_step, current_a,
                                                   missed_deadlines))

    def _publish_status(self, values: PlantStatusValues) -> None:
        self.status_pub.publish(plant_status_msg(values, self.sample_period_s))

    def _spin_once(self, timeout_s: float) -> None:
        self._executor.spin_once(timeout_sec=timeout_s)

    def _before_realtime(self) -> None:
        report_realtime_scheduling(self, self.params['realtime_priority'], PLANT_CPU)

    def summary(self) -> str:
        return self.loop.summary()


def main(args=None) -> None:
    sys.exit(run_node(PlantNode, args))


if __name__ == '__main__':
    main()
