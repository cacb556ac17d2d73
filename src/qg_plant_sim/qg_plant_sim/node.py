"""The simulated stage as a ROS 2 node: publishes the encoder at 1 kHz of simulated time.

An adapter: the loop (handshake, lockstep, paced lockstep, real time, watchdog, status) is
``qg_plant_sim.plant_loop.PlantLoop``, the rules of a command ``qg_plant_sim.lockstep``, the
messages ``qg_plant_sim.messages``; the parameters are ``PARAMETERS`` (all read-only). Topics:
/encoder, /clock (unless ``publish_clock`` is false), /plant/diagnostics, plant/status (1 Hz of
wall time); subscribes /current_command and ``other_axis_encoder_topic``. Exit codes: 0 after
``stop_after_steps`` or a signal; 2 a bad scenario or parameter; 3 controller lost (``exit``).
With ``episodes`` true it serves episodes instead (``qg_common.episodes``): ``~/start_episode``
resets the stage to the episode's scenario (a new simulator: friction memory, integrator state,
encoder, step 0) and runs its steps, its diagnostics with or without the friction at each
substep as the request asks (else as ``diagnostics_friction_substeps``); ``episode_status``
says each end; it runs until stopped.
"""

from __future__ import annotations

if __name__ == '__main__':
    from qg_common.early_stop import exit_on_stop_during_imports
    exit_on_stop_during_imports()       # before the seconds of rclpy's imports

import sys
from dataclasses import replace
from typing import List, Optional

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from qg_common.cdr import encoder_sample_from_cdr
from qg_common.episodes import EpisodeEndpoint, EpisodeRequest
from qg_common.errors import NodeConfigError, QgError
from qg_common.graph_guard import discovery_hint, refuse_if_taken
from qg_common.node_runner import (
    declare_scenario,
    report_realtime_scheduling,
    run_node,
    stop_requested,
)
from qg_common.parameters import ParameterSpec, ParameterTable
from qg_common.qos import loop_qos
from qg_common.realtime import MAX_PRIORITY, PLANT_CPU, REALTIME_PRIORITY
from qg_common.scenario import Scenario, load_scenario, scenario_from_text
from qg_common.stamps import step_stamp
from qg_common.topics import (
    AXIS_FRAME_ID,
    CLOCK_TOPIC,
    CURRENT_COMMAND_TOPIC,
    ENCODER_TOPIC,
    PLANT_DIAGNOSTICS_TOPIC,
)
from qg_msgs.msg import CurrentCommand, EncoderSample, PlantDiagnostics, PlantStatus

from .factory import simulator_from_scenario
from .lockstep import MODES, ON_CONTROLLER_LOSS, WARMUP_MAX_S, SubscriberCount, Watchdog
from .messages import PlantCdr, command_from_cdr
from .plant_loop import (
    MAX_LAG_S,
    STATUS_PERIOD_S,
    LoopSettings,
    LoopSteps,
    PlantIo,
    PlantLoop,
    PlantStatusValues,
    drive,
)

__all__ = ['PARAMETERS', 'PLANT_STATUS_TOPIC', 'STATUS_PERIOD_S', 'MAX_LAG_S', 'PlantNode', 'main']

# Relative, as the graph's topics: a namespaced plant (an axis of an XY stage) has its own.
PLANT_STATUS_TOPIC = 'plant/status'

# (parameter name part, topic, default): a recorder must be matched before step 0, or it
# would miss the first samples.
_MIN_SUBSCRIBERS = (('encoder', ENCODER_TOPIC, 1), ('clock', CLOCK_TOPIC, 0),
                    ('diagnostics', PLANT_DIAGNOSTICS_TOPIC, 0))

# Every parameter of the plant; all read-only (set on the command line).
PARAMETERS = (
    ParameterSpec('mode', 'lockstep', 'lockstep: advance on each command; realtime: paced by '
                  'the wall clock, hold the last command', read_only=True, choices=MODES),
    ParameterSpec('stop_after_steps', 0, 'exit after this many control steps (0: run until '
                  'stopped)', read_only=True, integer_range=(0, 2**62)),
    ParameterSpec('episodes', False, 'serve episodes: start none, run each ~/start_episode '
                  'request from the initial state of its scenario, publish its end on '
                  'episode_status, until stopped (stop_after_steps unused)', read_only=True),
    ParameterSpec('real_time_factor', 0.0, 'lockstep: simulated time per wall time at most '
                  '(0: as fast as possible; 1.0: paced to the wall clock)', read_only=True,
                  float_range=(0.0, 100.0)),
    ParameterSpec('realtime_warmup_steps', 50, 'real time: paced lockstep until this many '
                  'commands in a row came within one period of their sample (at most '
                  f'{WARMUP_MAX_S:g} s), then deadlines (0: deadlines from the first command)',
                  read_only=True, integer_range=(0, 100000)),
    ParameterSpec('command_timeout_s', 5.0, 'wall time without a command before the plant '
                  'reports a lost controller (real time: and takes the current to 0 A) [s]',
                  read_only=True, float_range=(0.1, 3600.0)),
    ParameterSpec('on_controller_loss', 'wait', 'after command_timeout_s: wait for a new '
                  'controller, or exit non-zero', read_only=True, choices=ON_CONTROLLER_LOSS),
    ParameterSpec('publish_diagnostics', True, 'publish /plant/diagnostics, the true state of '
                  'each period (its friction: diagnostics_friction_substeps)', read_only=True),
    ParameterSpec('diagnostics_friction_substeps', True, 'fill /plant/diagnostics\' '
                  'friction_torque_nm, the true friction at each substep (false: empty, the '
                  'true state only; an episode\'s request may choose otherwise)', read_only=True),
    ParameterSpec('realtime_priority', 0, 'real time: SCHED_FIFO priority of every thread '
                  f'of the process, on CPU {PLANT_CPU} (0: none, the default; refused by the '
                  f'system: none, said once; {REALTIME_PRIORITY} measured, qg_common.realtime)',
                  read_only=True, integer_range=(0, MAX_PRIORITY)),
    ParameterSpec('publish_clock', True, 'publish /clock (false: another axis\' plant of the '
                  'same machine publishes the one clock)', read_only=True),
    ParameterSpec('other_axis_encoder_topic', '', 'lockstep: the encoder topic of the other '
                  'axis\' plant of one machine; the period of step k runs only once it sampled '
                  'step k (empty: no other axis)', read_only=True),
    *(ParameterSpec(f'min_{name}_subscribers', default, f'do not start before {topic} has this '
                    'many matched subscribers', read_only=True, integer_range=(0, 100))
      for name, topic, default in _MIN_SUBSCRIBERS),
)


class PlantNode(Node):
    """The plant: parameters and topics around a PlantLoop of the scenario's simulator.

    Another stage (another simulator, e.g. ``qg_mujoco``) is a subclass that adds its
    parameters to ``parameters`` and builds its simulator in ``make_simulator``: the loop,
    the topics, the episodes and the exit codes are this class's.
    """

    parameters = PARAMETERS

    def __init__(self, **node_options) -> None:
        # node_options (rclpy Node keywords, e.g. cli_args): a composed graph gives each
        # node of its one process its own parameters (qg_stack.composed).
        super().__init__('plant', **node_options)
        refuse_if_taken(self)        # started alone: not a second one of its name on the domain
        self.scenario = declare_scenario(self)
        self.params = params = ParameterTable(self.parameters).declare(self)
        other_axis = params['other_axis_encoder_topic']
        if other_axis and params['mode'] != 'lockstep':
            raise NodeConfigError('parameter other_axis_encoder_topic needs mode lockstep (in '
                                  'real time the wall clock is the axes\' common time)')
        self.publish_clock = params['publish_clock']
        self.friction_substeps = params['diagnostics_friction_substeps']
        self.realtime_priority = params['realtime_priority']
        self.min_subscribers = {topic: params[f'min_{name}_subscribers']
                                for name, topic, _ in _MIN_SUBSCRIBERS}
        self._create_topics(other_axis)
        self._executor = None
        self.settings = LoopSettings(
            mode=params['mode'], stop_after_steps=params['stop_after_steps'],
            real_time_factor=params['real_time_factor'],
            realtime_warmup_steps=params['realtime_warmup_steps'],
            command_timeout_s=params['command_timeout_s'],
            on_controller_loss=params['on_controller_loss'],
            publish_diagnostics=params['publish_diagnostics'], other_axis=bool(other_axis))
        self.io = PlantIo(publish_sample=self._publish_sample,
                          publish_diagnostics=self._publish_diagnostics,
                          publish_status=self._publish_status,
                          subscriber_counts=self._subscriber_counts, spin_once=self._spin_once,
                          stop_requested=stop_requested,
                          before_realtime=self._before_realtime,
                          command_publishers=lambda: self.count_publishers(CURRENT_COMMAND_TOPIC),
                          discovery_hint=discovery_hint())
        self.episodes = (EpisodeEndpoint(self, self._start_episode) if params['episodes']
                         else None)
        self._reset(self.scenario, self.settings, self.friction_substeps)
        self.get_logger().info(
            f'{self.settings.mode} plant ready: Ts = {self.sample_period_s * 1e3:g} ms, '
            f'{self.sim.substeps_per_sample} substeps, '
            f'encoder {self.sim.encoder_resolution_m * 1e9:g} nm'
            + (f', real-time factor {self.loop.target_rtf:g}' if self.settings.mode == 'lockstep'
               else '') + ('; serving episodes (~/start_episode)' if self.episodes else ''))
        if self.episodes is None:
            self.loop.try_start(self.loop.io.clock())

    def _reset(self, scenario: Scenario, settings: LoopSettings, friction_substeps: bool) -> None:
        """A new simulator of ``scenario`` at its initial state, and a new loop around it;
        ``friction_substeps``: the diagnostics carry the friction at each substep."""
        self.sim = self.make_simulator(scenario)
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
            if request.scenario_yaml:       # from another host: its file is not here
                scenario = scenario_from_text(request.scenario_yaml,
                                              request.scenario_file or '<start_episode>')
            else:
                scenario = (load_scenario(request.scenario_file) if request.scenario_file
                            else self.scenario)
            friction_substeps = (self.friction_substeps if request.friction_substeps is None
                                 else request.friction_substeps)
            self._reset(scenario, replace(self.settings, stop_after_steps=request.steps),
                        friction_substeps)
        except QgError as exc:
            return str(exc)
        return None

    def _create_topics(self, other_axis_topic: str) -> None:
        qos = loop_qos()
        self.encoder_pub = self.create_publisher(EncoderSample, ENCODER_TOPIC, qos)
        # No publisher at all without the clock: one /clock per graph, one publisher on it.
        self.clock_pub = (self.create_publisher(Clock, CLOCK_TOPIC, qos) if self.publish_clock
                          else None)
        self.diag_pub = self.create_publisher(PlantDiagnostics, PLANT_DIAGNOSTICS_TOPIC, qos)
        self.status_pub = self.create_publisher(PlantStatus, PLANT_STATUS_TOPIC, 10)
        self.create_subscription(CurrentCommand, CURRENT_COMMAND_TOPIC, self._on_command,
                                 loop_qos(10), raw=True)
        if other_axis_topic:
            self.create_subscription(EncoderSample, other_axis_topic, self._on_other_axis_sample,
                                     loop_qos(10), raw=True)
        self._publishers_by_topic = {ENCODER_TOPIC: self.encoder_pub, CLOCK_TOPIC: self.clock_pub,
                                     PLANT_DIAGNOSTICS_TOPIC: self.diag_pub}

    # -- the loop's state, as the node's -----------------------------------------
    @property
    def done(self) -> bool:
        return self.loop.done

    @property
    def exit_code(self) -> int:
        return self.loop.exit_code

    @property
    def watchdog(self) -> Watchdog:
        return self.loop.watchdog

    @property
    def dropped_commands(self) -> int:
        return self.loop.dropped_commands

    # -- messages in: converted, given to the loop ------------------------------
    def _on_command(self, raw: bytes) -> None:
        self.loop.on_command(*command_from_cdr(raw))

    def _on_other_axis_sample(self, raw: bytes) -> None:
        self.loop.on_other_axis_sample(encoder_sample_from_cdr(raw)[2])

    # -- the loop's outside ------------------------------------------------------
    def _subscriber_counts(self) -> List[SubscriberCount]:
        return [SubscriberCount(topic, self._publishers_by_topic[topic].get_subscription_count(),
                                required) for topic, required in self.min_subscribers.items()
                if self._publishers_by_topic[topic] is not None]

    def _publish_sample(self) -> None:
        self.encoder_pub.publish(self.cdr.encoder_sample(self.sim))
        if self.clock_pub is not None:
            self.clock_pub.publish(self.cdr.clock(self.sim.step_index))

    def _publish_diagnostics(self, period_step: int, current_a: float,
                             missed_deadlines: int) -> None:
        self.diag_pub.publish(self.cdr.diagnostics(self.sim, period_step, current_a,
                                                   missed_deadlines))

    def _publish_status(self, values: PlantStatusValues) -> None:
        msg = PlantStatus()
        msg.header.stamp = step_stamp(values.step, self.sample_period_s)
        msg.header.frame_id = AXIS_FRAME_ID
        for name in ('mode', 'step', 'sim_time_s', 'target_real_time_factor', 'real_time_factor',
                     'real_time_factor_run', 'missed_deadlines', 'command_timeouts',
                     'dropped_commands', 'commanding'):
            setattr(msg, name, getattr(values, name))
        self.status_pub.publish(msg)

    def _spin_once(self, timeout_s: float) -> None:
        self._executor.spin_once(timeout_sec=timeout_s)

    def _before_realtime(self) -> None:
        report_realtime_scheduling(self, self.realtime_priority, PLANT_CPU)

    def run(self, executor) -> int:
        """The loop on ``executor`` until it ends (with episodes: each episode's, until
        stopped); its exit code."""
        self._executor = executor
        return drive(self.steps(), self._spin_once)

    def steps(self) -> LoopSteps:
        """``run`` as a generator (``plant_loop.LoopSteps``) for an executor that drives
        several plants (qg_stack.composed); it spins nothing itself."""
        if self.episodes is None:
            return (yield from self.loop.steps())
        while not stop_requested():
            if not self.episodes.running:
                yield 0.05
                continue
            self.loop.try_start(self.io.clock())
            code = yield from self.loop.steps()
            if stop_requested():
                break
            self.episodes.finished(self.sim.step_index, code, self.loop.summary(),
                                   self.loop.real_time_factor_of_run())
            if code != 0:
                return code      # on_controller_loss exit: as a plant without episodes
        return self.loop.exit_code

    def summary(self) -> str:
        return self.loop.summary()


def main(args=None) -> None:
    sys.exit(run_node(PlantNode, args))


if __name__ == '__main__':
    main()
