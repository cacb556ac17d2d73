"""Topic names of the graph, in one place.

The names are relative: they resolve under a node's namespace, so that run_stack
``--namespace NAME`` puts a whole graph under ``/NAME`` and two graphs share a domain without
cross-talk. With no namespace they resolve to the root (``encoder`` -> ``/encoder``).
``/clock`` is absolute (ROS time sources subscribe it so); a namespaced graph remaps it per
node (``namespace_remaps``).
"""

from typing import List, Optional

ENCODER_TOPIC = 'encoder'
CURRENT_COMMAND_TOPIC = 'current_command'
TRACKING_ERROR_TOPIC = 'tracking_error'
STEP_INJECTION_TOPIC = 'step_injection'
PLANT_DIAGNOSTICS_TOPIC = 'plant/diagnostics'
CLOCK_TOPIC = '/clock'
# ros2_control's names (qg_common.joint_interface): joint_state_broadcaster's states, an effort
# forward_command_controller's commands, the topic-based system interface's command topic.
JOINT_STATES_TOPIC = 'joint_states'
EFFORT_COMMANDS_TOPIC = 'effort_controller/commands'
JOINT_COMMANDS_TOPIC = 'joint_commands'

# The frame every stamped message of one axis names.
AXIS_FRAME_ID = 'x_axis'


def namespace_prefix(namespace: Optional[str] = None) -> str:
    """'' for no namespace, '/NAME' for ``NAME`` (or ``/NAME/``)."""
    text = (namespace or '').strip().strip('/')
    return '/' + text if text else ''


def absolute_topic(topic: str, namespace: Optional[str] = None) -> str:
    """The fully qualified name of one of the graph's topics in ``namespace`` (as a bag
    written by the recorder names it): ``tracking_error`` -> ``/tracking_error``, or
    ``/NAME/tracking_error``; ``/clock`` -> ``/NAME/clock`` (remapped by ``namespace_remaps``)."""
    return namespace_prefix(namespace) + '/' + topic.lstrip('/')


def namespace_remaps(namespace: Optional[str] = None, own_clock: bool = True) -> List[str]:
    """The ``--ros-args`` remap rules that put a node under ``namespace`` (none without).

    own_clock False: /clock stays the graph's one clock (the axes of an XY stage, each under
    its own namespace, on one simulated time)."""
    prefix = namespace_prefix(namespace)
    if not prefix:
        return []
    clock = ['-r', f'{CLOCK_TOPIC}:={prefix}{CLOCK_TOPIC}'] if own_clock else []
    return ['-r', f'__ns:={prefix}', *clock]
