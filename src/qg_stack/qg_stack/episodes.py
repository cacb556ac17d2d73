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

import os
import signal
import subprocess
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Dict, List, Mapping, Optional

from qg_common.episodes import EPISODE_STATUS_TOPIC, friction_substeps_field
from qg_common.repeats import new_request_id
from qg_common.topics import (
    CLOCK_TOPIC,
    CURRENT_COMMAND_TOPIC,
    ENCODER_TOPIC,
    PLANT_DIAGNOSTICS_TOPIC,
    TRACKING_ERROR_TOPIC,
    absolute_topic,
)

from .graph import Graph, GraphConfig, GraphError, GraphProcess, Launcher, exit_error
from .processes import call_service, set_node_parameters

__all__ = ['EpisodeGraph', 'EpisodeResult', 'EPISODE_TIMEOUT_S', 'last_steps', 'split_bag']

EPISODE_TIMEOUT_S = 600.0      # wall time an episode may take at most [s]
SERVICE_TIMEOUT_S = 30.0       # a node's answer to a service call [s]


def last_steps(plant_steps: int, controller_steps: int) -> Dict[str, int]:
    """The last step of each of the graph's topics in an episode of ``plant_steps`` periods
    whose controller answered ``controller_steps`` samples: the plant's sample (and clock)
    after its last period; the period's diagnostics, command and tracking error."""
    return {ENCODER_TOPIC: plant_steps, CLOCK_TOPIC: plant_steps,
            PLANT_DIAGNOSTICS_TOPIC: plant_steps - 1,
            CURRENT_COMMAND_TOPIC: controller_steps - 1, TRACKING_ERROR_TOPIC: controller_steps - 1}


@dataclass(frozen=True)
class EpisodeResult:
    """How one episode ended: each node's EpisodeStatus by role, and the recorder's report."""

    statuses: Dict[str, object]
    recorder_report: List[str]


def split_bag(monitor, bag: Optional[Path], last_steps: Optional[Mapping[str, int]] = None,
              service: str = 'recorder/split_bag',
              check_alive: Callable[[], None] = lambda: None) -> List[str]:
    """The recorder's bag closed once it holds each topic of ``last_steps`` up to that step
    (its report lines), and ``bag`` opened (None: none); GraphError when it refuses, or, by
    ``check_alive``, when a node of the graph (the recorder, at a full disk) has exited."""
    from qg_msgs.srv import SplitBag
    if bag is not None:
        Path(bag).parent.mkdir(parents=True, exist_ok=True)
    last_steps = dict(last_steps or {})
    response = _call(monitor, SplitBag, service, SplitBag.Request(
        output='' if bag is None else str(bag), topics=list(last_steps),
        last_steps=[int(step) for step in last_steps.values()], request_id=new_request_id()),
        check_alive)
    return list(response.report)


def _call(monitor, srv_type, name: str, request, check_alive: Callable[[], None] = lambda: None):
    check_alive()              # a node that has exited is said at once, with its log's reason
    response = call_service(monitor.node, monitor.executor, srv_type, name, request,
                            SERVICE_TIMEOUT_S, check=check_alive)
    if response is None:
        check_alive()
        raise GraphError(f'{name} did not answer in {SERVICE_TIMEOUT_S:.0f} s')
    if not response.success:
        raise GraphError(f'{name}: {response.message}')
    return response


class EpisodeGraph:
    """The nodes of ``config`` started once (``config.bag``: the first episode's bag; None:
    no recorder) on ``launcher``'s processes, their episodes run from ``monitor``
    (``qg_stack.monitor``). ``namespace``: the nodes' own (an axis of the XY graph, 'x'),
    when the monitor is not in it; ``observer``: what counts the matches (default the
    monitor; an axis' counts its own topics)."""

    def __init__(self, config: GraphConfig, launcher: Launcher, monitor,
                 idle: Optional[Callable[[], object]] = None,
                 namespace: Optional[str] = None, observer=None) -> None:
        self.config = replace(
            config, recorder_idle_timeout_s=None,
            controller_params={**config.controller_params, 'episodes': True},
            plant_params={**config.plant_params, 'episodes': True})
        self.monitor = monitor
        self.graph = Graph(self.config, launcher, observer or monitor, idle=idle or monitor.idle)
        self.namespace = namespace
        self.bag: Optional[Path] = None        # the bag the recorder writes now
        self.episode = 0
        self.started = False
        # The plant on another host (qg_stack.roles) reads the episode's scenario from the
        # request's text: its files are on this host.
        self.send_scenario_text = False
        self.waited = False          # the nodes were waited for (``wait_started``)

    def _name(self, name: str) -> str:
        """A name of the graph's (``plant/start_episode``) as the monitor calls it."""
        return absolute_topic(name, self.namespace) if self.namespace else name

    def node_name(self, role: str) -> str:
        """The full name of the node of ``role`` (``/plant``, ``/x/plant``)."""
        if self.namespace:
            return absolute_topic(role, self.namespace)
        return (self.monitor.node.get_namespace().rstrip('/')) + '/' + role

    # -- the graph -------------------------------------------------------------------------
    def start(self, timeout_s: float = 60.0, wait: bool = True) -> None:
        """Recorder, controller and plant at once (a plant serving episodes runs nothing
        before the first, and each only once its subscribers are matched), until the
        controller's /tracking_error is matched with its subscribers (``wait`` False: the
        caller waits, ``wait_started``)."""
        self.graph.start_controller()
        if not self.config.composed:       # composed: the plant's signal once the process is up
            self.graph.start_plant()
        self.monitor.watch_episode_status(self._name(EPISODE_STATUS_TOPIC))
        self.bag = self.config.bag
        self.started = True
        if wait:
            self.wait_started(timeout_s)

    def adopt(self, process: GraphProcess) -> None:
        """As ``start(wait=False)``, its controller and plant being nodes of ``process``, a
        composed process the caller started with other nodes (the XY graph's one process:
        both axes' nodes and the recorder)."""
        self.graph.adopt(process, f'{self.namespace}.' if self.namespace else '')
        self.monitor.watch_episode_status(self._name(EPISODE_STATUS_TOPIC))
        self.bag = self.config.bag
        self.started = True

    def wait_started(self, timeout_s: float = 60.0) -> None:
        self.graph.wait_controller(timeout_s)
        if self.config.composed:
            self.graph.start_plant()
        self.waited = True

    def processes(self) -> Dict[str, GraphProcess]:
        return self.graph.processes()

    def check_alive(self) -> None:
        """GraphError when a node of the graph exited."""
        for process in self.processes().values():
            error = exit_error(process)
            if error is not None:
                raise error
            if not process.alive() and not getattr(process, 'remote', False):
                raise GraphError(f'{process.name} exited (code {process.returncode}) during the '
                                 f'episodes; log: {process.log_path}')

    def _call(self, srv_type, name: str, request):
        return _call(self.monitor, srv_type, self._name(name), request, self.check_alive)

    def split(self, bag: Optional[Path], last_steps: Optional[Mapping[str, int]] = None
              ) -> List[str]:
        """The recorder's bag closed (its report lines) once it holds each topic of
        ``last_steps`` up to that step, and ``bag`` opened (None: none)."""
        report = split_bag(self.monitor, bag, last_steps, self._name('recorder/split_bag'),
                           self.check_alive)
        self.bag = bag
        return report

    # -- one episode -----------------------------------------------------------------------
    def run_episode(self, name: str, scenario_path: Path, steps: int, *, mode: str,
                    bag: Optional[Path], controller_params: Optional[Mapping[str, object]] = None,
                    before_plant: Optional[Callable[[], object]] = None,
                    idle: Optional[Callable[[], object]] = None,
                    friction_substeps: Optional[bool] = None) -> EpisodeResult:
        """One episode of ``steps`` control samples on ``scenario_path``, the controller in
        ``mode`` with ``controller_params``, recorded into ``bag``; ``friction_substeps``: the
        plant's diagnostics with the friction at each substep or without (None: as its
        parameter says); GraphError if a node fails or refuses."""
        if not self.started:
            self.start()
        elif not self.waited:        # started early (``start(wait=False)``): up by now
            self.wait_started()
        if self.graph.recorder is not None and bag != self.bag:
            self.split(bag)
        request = self.start_controller(name, scenario_path, steps, mode, controller_params,
                                        friction_substeps)
        if before_plant is not None:
            before_plant()
        self.start_plant(request)
        statuses = self.wait_done(idle or self.graph.idle)
        report = (self.split(None, last_steps(statuses['plant'].steps, statuses['controller'].steps))
                  if self.graph.recorder is not None else [])
        return EpisodeResult(statuses, report)

    def start_controller(self, name: str, scenario_path: Path, steps: int, mode: str,
                         controller_params: Optional[Mapping[str, object]] = None,
                         friction_substeps: Optional[bool] = None):
        """The next episode's parameters set on the controller (mode, friction-table time
        offset 0 and no learned correction unless given, ``controller_params``), its law
        built afresh; the request (the plant's too: ``friction_substeps`` as in
        ``run_episode``)."""
        from qg_msgs.srv import StartEpisode
        self.episode += 1
        params = {'mode': mode, 'friction_table_time_offset_s': 0.0,
                  'learned_correction_file': '', **dict(controller_params or {})}
        reason = set_node_parameters(self.monitor.node, self.monitor.executor, params,
                                     self._name('controller'), SERVICE_TIMEOUT_S,
                                     check=self.check_alive)
        if reason is not None:
            self.check_alive()
            raise GraphError(f'the controller refused the parameters of {name}: {reason}')
        request = StartEpisode.Request(episode=self.episode, name=name,
                                       scenario_file=str(scenario_path), steps=int(steps),
                                       friction_substeps=friction_substeps_field(friction_substeps),
                                       request_id=new_request_id())
        self._call(StartEpisode, 'controller/start_episode', request)
        return request

    def start_plant(self, request) -> None:
        """The plant reset to the episode's scenario and running it."""
        from qg_msgs.srv import StartEpisode
        if self.send_scenario_text and request.scenario_file:
            request.scenario_yaml = Path(request.scenario_file).read_text()
        request.request_id = new_request_id()     # the plant's own: not the controller's
        self._call(StartEpisode, 'plant/start_episode', request)

    def done(self) -> Optional[Dict[str, object]]:
        """Both nodes' statuses of the current episode once both ended, else None;
        GraphError when one ended it with an error."""
        ended = {role: self.monitor.episode_status.get(self.node_name(role))
                 for role in ('plant', 'controller')}
        if not all(s is not None and s.episode == self.episode for s in ended.values()):
            return None
        for role, status in ended.items():
            if status.exit_code != 0:
                raise GraphError(f'the {role} ended episode {status.name} with code '
                                 f'{status.exit_code}: {status.message}')
        return ended

    def wait_done(self, idle: Callable[[], object]) -> Dict[str, object]:
        """Until ``done()``; GraphError when a node exits or after EPISODE_TIMEOUT_S."""
        deadline = time.monotonic() + EPISODE_TIMEOUT_S
        while True:
            ended = self.done()
            if ended is not None:
                return ended
            self.check_alive()
            if time.monotonic() > deadline:
                raise GraphError(f'episode {self.episode} did not end in '
                                 f'{EPISODE_TIMEOUT_S:.0f} s')
            idle()

    def stop(self) -> Dict[str, Optional[int]]:
        """Every node asked to stop at once (one SIGINT each; the recorder closes an open bag),
        then waited for (SIGTERM and SIGKILL after 30 s); exit codes."""
        processes = self.processes()
        signalled = set()
        processes = {role: p for role, p in processes.items()
                     if not getattr(p, 'remote', False)}    # another host's: its side ends it
        for process in processes.values():
            if process.alive() and process.pid not in signalled:   # composed: one process
                signalled.add(process.pid)
                try:
                    os.killpg(process.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        for process in processes.values():
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                pass
            process.stop(signal.SIGTERM, timeout=10)    # ended: only its log closed
        return {role: process.returncode for role, process in processes.items()}
