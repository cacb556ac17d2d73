"""The plant node's parameters (all read-only: set on the command line), in one table.

``qg_plant_sim.node`` declares them; a stage of another simulator (a subclass of its
PlantNode) adds its own to them. The joint interfaces' rows are ``qg_common.joint_interface``'s,
shared with the controller.
"""

from __future__ import annotations

from typing import Any, Mapping

from qg_common.diagnostics import DIAGNOSTICS_PARAMETERS
from qg_common.errors import NodeConfigError
from qg_common.joint_interface import COMMAND_PARAMETERS, JOINT_PARAMETERS
from qg_common.parameters import AUTOSTART, ParameterSpec
from qg_common.realtime import MAX_PRIORITY, PLANT_CPU, REALTIME_PRIORITY
from qg_common.topics import CLOCK_TOPIC, ENCODER_TOPIC, JOINT_STATES_TOPIC, PLANT_DIAGNOSTICS_TOPIC

from .lockstep import MODES, ON_CONTROLLER_LOSS, WARMUP_MAX_S
from .plant_loop import LoopSettings

__all__ = ['MIN_SUBSCRIBERS', 'PARAMETERS', 'loop_settings']

# (parameter name part, topic, default): a recorder must be matched before step 0, or it
# would miss the first samples.
MIN_SUBSCRIBERS = (('encoder', ENCODER_TOPIC, 1), ('clock', CLOCK_TOPIC, 0),
                   ('diagnostics', PLANT_DIAGNOSTICS_TOPIC, 0),
                   ('joint_state', JOINT_STATES_TOPIC + ' (joint_state_topic)', 0))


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
      for name, topic, default in MIN_SUBSCRIBERS),
    ParameterSpec('publish_encoder', True, 'publish /encoder (false: the loop\'s samples are '
                  'the joint_states alone)', read_only=True),
    # ROS's standard joint interfaces: joint_states out, the command in by command_interface.
    *JOINT_PARAMETERS, *COMMAND_PARAMETERS,
    AUTOSTART, *DIAGNOSTICS_PARAMETERS,    # a managed node (qg_common.managed), /diagnostics
)


def loop_settings(values: Mapping[str, Any]) -> LoopSettings:
    """The loop's settings of the node's parameter ``values``; NodeConfigError (one line) for
    another axis in real time."""
    if values['other_axis_encoder_topic'] and values['mode'] != 'lockstep':
        raise NodeConfigError('parameter other_axis_encoder_topic needs mode lockstep (in '
                              'real time the wall clock is the axes\' common time)')
    return LoopSettings(
        mode=values['mode'], stop_after_steps=values['stop_after_steps'],
        real_time_factor=values['real_time_factor'],
        realtime_warmup_steps=values['realtime_warmup_steps'],
        command_timeout_s=values['command_timeout_s'],
        on_controller_loss=values['on_controller_loss'],
        publish_diagnostics=values['publish_diagnostics'],
        other_axis=bool(values['other_axis_encoder_topic']))
