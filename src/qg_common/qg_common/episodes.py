"""Episodes on a graph that stays up: a node's ``~/start_episode`` service and ``episode_status``.

Users of simulators keep one graph up and run episodes on it (Gazebo's ``/reset_simulation``,
rosbag2's ``~/split_bagfile``): so do the plant and the controller started with parameter
``episodes:=true``. A ``qg_msgs/srv/StartEpisode`` request resets the node to its scenario's
initial state (the plant: friction memory, integrator, encoder, step 0; the controller: PID,
reference, reversal bookkeeping) and runs the episode; its end goes out on the latched
``episode_status`` (one message per node, depth 1) with the steps done, from which the caller
knows the last step of every topic of the episode (a recorder waits for them before it closes
the episode's bag: waiting for the reliable acknowledgements instead took up to Fast DDS's
3 s heartbeat period per publisher).

:class:`EpisodeEndpoint` is that service and that status for one node; what an episode is to
the node, it says itself through ``start(request) -> reason or None``. A request's
``friction_substeps`` (the plant's diagnostics with the friction at each substep or without)
is ``friction_substeps_field(True / False / None)`` on the caller's side, a bool or None (the
plant's parameter) in ``EpisodeRequest``. A request repeated with its ``request_id`` (its
answer was lost) gets the first answer again and starts nothing (``qg_common.repeats``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Dict, Optional

from .scenario import Scenario, load_scenario, scenario_from_text

__all__ = ['EPISODE_STATUS_TOPIC', 'START_EPISODE_SERVICE', 'EpisodeRequest', 'EpisodeEndpoint',
           'episode_scenario', 'friction_substeps_field']

EPISODE_STATUS_TOPIC = 'episode_status'     # relative: a namespaced graph has its own
START_EPISODE_SERVICE = '~/start_episode'   # /plant/start_episode, /controller/start_episode


@dataclass(frozen=True)
class EpisodeRequest:
    """One StartEpisode request as plain data. steps 0: until stopped."""

    episode: int
    name: str
    scenario_file: str
    steps: int
    scenario_yaml: str = ''     # the scenario's text (a node on another host), else ''
    friction_substeps: Optional[bool] = None   # the diagnostics' friction array; None: as set


def episode_scenario(request: EpisodeRequest, own: Scenario) -> Scenario:
    """The scenario an episode runs, one rule for the plant and the controller: the text sent
    with the request (to a node on another host, where the file is not), else the file it
    names, else the node's own. ScenarioError (one line) for a bad one."""
    if request.scenario_yaml:
        return scenario_from_text(request.scenario_yaml, request.scenario_file or '<start_episode>')
    return load_scenario(request.scenario_file) if request.scenario_file else own


_ASKS = {None: "the plant's parameter", True: 'on', False: 'off'}


def _friction_substeps_choices() -> Dict[int, Optional[bool]]:
    """StartEpisode's friction_substeps constants and what each asks."""
    from qg_msgs.srv import StartEpisode  # here: as in EpisodeEndpoint
    request = StartEpisode.Request
    return {request.FRICTION_SUBSTEPS_DEFAULT: None, request.FRICTION_SUBSTEPS_ON: True,
            request.FRICTION_SUBSTEPS_OFF: False}


def friction_substeps_field(on: Optional[bool]) -> int:
    """The request's friction_substeps asking for the friction array (True), for none (False)
    or for the plant's parameter's choice (None)."""
    return next(value for value, asks in _friction_substeps_choices().items() if asks is on)


class EpisodeEndpoint:
    """``node``'s ``~/start_episode`` and its ``episode_status``.

    ``start(request)`` resets the node and starts the episode, or returns the one-line reason
    it cannot (the service answers success false with it). ``finished(steps, exit_code,
    message)`` ends it and publishes its status.
    """

    def __init__(self, node, start: Callable[[EpisodeRequest], Optional[str]]) -> None:
        # Here, not at the top: run_stack imports this module's names before its preflight
        # checks RMW_IMPLEMENTATION, and rclpy exits (102) on an RMW that is not installed.
        from qg_msgs.msg import EpisodeStatus
        from qg_msgs.srv import StartEpisode

        from .qos import latched_qos
        from .repeats import RepeatedRequests
        self._node = node
        self._start = start
        self._status_type = EpisodeStatus
        self.status_pub = node.create_publisher(EpisodeStatus, EPISODE_STATUS_TOPIC, latched_qos())
        repeats = RepeatedRequests()
        node.create_service(StartEpisode, START_EPISODE_SERVICE,
                            lambda request, response: repeats.answer(request, response,
                                                                     self._on_request))
        self.current: Optional[EpisodeRequest] = None
        self.running = False

    def _on_request(self, request, response):
        choices = _friction_substeps_choices()
        episode = EpisodeRequest(int(request.episode), request.name, request.scenario_file,
                                 int(request.steps), request.scenario_yaml,
                                 choices.get(int(request.friction_substeps)))
        if int(request.friction_substeps) not in choices:
            reason = (f'friction_substeps {request.friction_substeps} is none of '
                      + ', '.join(f'{value} ({_ASKS[asks]})' for value, asks in choices.items()))
        elif self.running:
            reason = (f'episode {self.current.episode} ({self.current.name}) is still running'
                      if self.current is not None else 'an episode is still running')
        else:
            reason = self._start(episode)
        if reason is None:
            self.current, self.running = episode, True
            response.success, response.message = True, f'episode {episode.episode} started'
            self._node.get_logger().info(
                f'episode {episode.episode} ({episode.name or "unnamed"}): '
                + (f'{episode.steps} steps' if episode.steps else 'until stopped')
                + (f', scenario {episode.scenario_file}' if episode.scenario_file else '')
                + (' (sent as text)' if episode.scenario_yaml else ''))
        else:
            response.success, response.message = False, reason
            self._node.get_logger().error(f'episode {episode.episode} refused: {reason}')
        return response

    def finished(self, steps: int, exit_code: int, message: str,
                 real_time_factor: float = 0.0) -> None:
        """The current episode ended after ``steps``: its status goes out."""
        if not self.running:
            return
        self.running = False
        msg = self._status_type()
        msg.node = self._node.get_fully_qualified_name()
        msg.episode = self.current.episode
        msg.name = self.current.name
        msg.steps = int(steps)
        msg.done = True
        msg.exit_code = int(exit_code)
        msg.real_time_factor = float(real_time_factor)
        msg.message = message
        self.status_pub.publish(msg)
