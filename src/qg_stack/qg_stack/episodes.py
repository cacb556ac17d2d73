"""One graph for many runs: plant, controller and recorder started once, each run an episode.

:class:`EpisodeGraph` starts the three nodes once (``qg_stack.graph.Graph``'s order and
matching, the nodes' parameter ``episodes:=true``; ``composed``: one process) and runs each
case as an episode on them through their services (``qg_common.episodes``):

1. ``/recorder/split_bag`` opens the episode's bag (one bag per case, as separate runs);
2. the controller's parameters of the case (mode, friction-table time offset) are set, then
   ``/controller/start_episode`` builds its law afresh from the episode's scenario;
3. ``before_plant()`` (run_stack: the tuned step handed over live on /step_injection);
4. ``/plant/start_episode`` resets the stage to the scenario's initial state and runs it;
5. the end: both nodes' ``episode_status`` with the steps they did, then
   ``/recorder/split_bag`` with no output closes the bag once it holds every topic up to its
   last step (``last_steps``); the recorder records nothing until the next episode's bag.

Every node begins an episode from the state a new process would have, so each bag and each
number are those of a separate run (tested against the in-process core, as separate runs).
"""

from __future__ import annotations

import signal
import time
from dataclasses import replace
from pathlib import Path
from typing import Callable, Dict, List, Mapping, Optional

from qg_common.topics import (
    CLOCK_TOPIC,
    CURRENT_COMMAND_TOPIC,
    ENCODER_TOPIC,
    PLANT_DIAGNOSTICS_TOPIC,
    TRACKING_ERROR_TOPIC,
)

from .graph import Graph, GraphConfig, GraphError, GraphProcess, Launcher, exit_error
from .processes import call_service, set_node_parameters

__all__ = ['EpisodeGraph', 'EpisodeResult', 'EPISODE_TIMEOUT_S', 'last_steps']

EPISODE_TIMEOUT_S = 600.0      # wall time an episode may take at most [s]
SERVICE_TIMEOUT_S = 30.0       # a node's answer to a service call [s]


def last_steps(plant_steps: int, controller_steps: int) -> Dict[str, int]:
    """The last step of each of the graph's topics in an episode of ``plant_steps`` periods
    whose controller answered ``controller_steps`` samples: the plant's sample (and clock)
    after its last period; the period's diagnostics, command and tracking error."""
    return {ENCODER_TOPIC: plant_steps, CLOCK_TOPIC: plant_steps,
            PLANT_DIAGNOSTICS_TOPIC: plant_steps - 1,
            CURRENT_COMMAND_TOPIC: controller_steps - 1, TRACKING_ERROR_TOPIC: controller_steps - 1}


class EpisodeResult:
    """How one episode ended: the steps each node did, and the recorder's report lines."""

    def __init__(self, statuses: Dict[str, object], recorder_report: List[str]) -> None:
        self.statuses = statuses
        self.recorder_report = recorder_report


class EpisodeGraph:
    """The nodes of ``config`` started once (``config.bag``: the first episode's bag) on
    ``launcher``'s processes, their episodes run from ``monitor`` (``qg_stack.monitor``)."""

    def __init__(self, config: GraphConfig, launcher: Launcher, monitor,
                 idle: Optional[Callable[[], object]] = None) -> None:
        self.config = replace(
            config, recorder_idle_timeout_s=None,
            controller_params={**config.controller_params, 'episodes': True},
            plant_params={**config.plant_params, 'episodes': True})
        self.monitor = monitor
        self.graph = Graph(self.config, launcher, monitor, idle=idle or monitor.idle)
        self.bag: Optional[Path] = None        # the bag the recorder writes now
        self.episode = 0
        self.started = False

    # -- the graph -------------------------------------------------------------------------
    def start(self, timeout_s: float = 60.0) -> None:
        """Recorder, controller and plant at once (a plant serving episodes runs nothing
        before the first, and each only once its subscribers are matched), until the
        controller's /tracking_error is matched with its subscribers."""
        self.graph.start_controller()
        if not self.config.composed:       # composed: the plant's signal once the process is up
            self.graph.start_plant()
        self.graph.wait_controller(timeout_s)
        if self.config.composed:
            self.graph.start_plant()
        self.bag = self.config.bag
        self.monitor.watch_episode_status()
        self.started = True

    def processes(self) -> Dict[str, GraphProcess]:
        return self.graph.processes()

    def _check_alive(self) -> None:
        for process in self.processes().values():
            error = exit_error(process)
            if error is not None:
                raise error
            if not process.alive():
                raise GraphError(f'{process.name} exited (code {process.returncode}) during the '
                                 f'episodes; log: {process.log_path}')

    def _call(self, srv_type, name: str, request):
        response = call_service(self.monitor.node, self.monitor.executor, srv_type,
                                name, request, SERVICE_TIMEOUT_S)
        if response is None:
            self._check_alive()
            raise GraphError(f'{name} did not answer in {SERVICE_TIMEOUT_S:.0f} s')
        if hasattr(response, 'success') and not response.success:
            raise GraphError(f'{name}: {response.message}')
        return response

    def split(self, bag: Optional[Path], last_steps: Optional[Mapping[str, int]] = None
              ) -> List[str]:
        """The recorder's bag closed (its report lines) once it holds each topic of
        ``last_steps`` up to that step, and ``bag`` opened (None: none)."""
        from qg_msgs.srv import SplitBag
        if bag is not None:
            Path(bag).parent.mkdir(parents=True, exist_ok=True)
        last_steps = dict(last_steps or {})
        response = self._call(SplitBag, 'recorder/split_bag', SplitBag.Request(
            output='' if bag is None else str(bag), topics=list(last_steps),
            last_steps=[int(step) for step in last_steps.values()]))
        self.bag = bag
        return list(response.report)

    # -- one episode -----------------------------------------------------------------------
    def run_episode(self, name: str, scenario_path: Path, steps: int, *, mode: str,
                    bag: Optional[Path], controller_params: Optional[Mapping[str, object]] = None,
                    before_plant: Optional[Callable[[], object]] = None,
                    idle: Optional[Callable[[], object]] = None) -> EpisodeResult:
        """One episode of ``steps`` control samples on ``scenario_path``, the controller in
        ``mode`` with ``controller_params``, recorded into ``bag``; GraphError if a node fails
        or refuses."""
        from qg_msgs.srv import StartEpisode
        if not self.started:
            self.start()
        if self.graph.recorder is not None and bag != self.bag:
            self.split(bag)
        self.episode += 1
        params = {'mode': mode, 'friction_table_time_offset_s': 0.0,
                  **dict(controller_params or {})}
        reason = set_node_parameters(self.monitor.node, self.monitor.executor, params,
                                     'controller', SERVICE_TIMEOUT_S)
        if reason is not None:
            self._check_alive()
            raise GraphError(f'the controller refused the parameters of {name}: {reason}')
        request = StartEpisode.Request(episode=self.episode, name=name,
                                       scenario_file=str(scenario_path), steps=int(steps))
        self._call(StartEpisode, 'controller/start_episode', request)
        if before_plant is not None:
            before_plant()
        self._call(StartEpisode, 'plant/start_episode', request)
        statuses = self._wait_done(self.episode, idle or self.graph.idle)
        for role, status in statuses.items():
            if status.exit_code != 0:
                raise GraphError(f'the {role} ended episode {name} with code {status.exit_code}: '
                                 f'{status.message}')
        report = (self.split(None, last_steps(statuses['plant'].steps, statuses['controller'].steps))
                  if self.graph.recorder is not None else [])
        return EpisodeResult(statuses, report)

    def _wait_done(self, episode: int, idle: Callable[[], object]) -> Dict[str, object]:
        deadline = time.monotonic() + EPISODE_TIMEOUT_S
        while True:
            ended = {role: self.monitor.episode_status.get(role) for role in ('plant', 'controller')}
            if all(s is not None and s.episode == episode for s in ended.values()):
                return ended
            self._check_alive()
            if time.monotonic() > deadline:
                raise GraphError(f'episode {episode} did not end in {EPISODE_TIMEOUT_S:.0f} s')
            idle()

    def stop(self) -> Dict[str, Optional[int]]:
        """Every node asked to stop (SIGINT; the recorder closes an open bag); exit codes."""
        codes = {}
        for role in ('plant', 'controller', 'recorder'):
            process = self.processes().get(role)
            if process is not None and process.alive():
                process.stop(signal.SIGINT, timeout=30)
            if process is not None:
                codes[role] = process.returncode
        return codes
