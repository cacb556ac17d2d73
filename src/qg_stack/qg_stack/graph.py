"""One run of the node graph: plant, controller and (optionally) recorder as processes.

The order is what keeps a lockstep run complete from its first sample: the recorder and the
controller start first; the plant only once the controller's /tracking_error is seen with
its subscribers, and every publisher waits (``min_*_subscribers``) until the graph's own
subscribers, the recorder and the caller's observers are matched. The run ends when the
plant has done ``steps`` samples; the controller ends one sample earlier (it answers samples
0 .. steps - 1) and the recorder ends by itself once the graph has gone quiet.

Used by the bench (``qg_bench.graph_run``) and the integration tests as it is, and for its
start by ``qg_stack.episodes`` (run_stack's and the circle test's one graph, whose nodes serve
episodes instead of ending); the processes come from the caller's launcher (a
``qg_stack.processes.ProcessGroup``, or the bench's watched one).
"""

from __future__ import annotations

import os
import re
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Mapping, Optional, Protocol, Sequence

from qg_common.errors import QgError
from qg_common.topics import (
    CLOCK_TOPIC,
    CURRENT_COMMAND_TOPIC,
    ENCODER_TOPIC,
    PLANT_DIAGNOSTICS_TOPIC,
    TRACKING_ERROR_TOPIC,
)

from .processes import ros_params

__all__ = ['GraphError', 'GraphConfig', 'GraphResult', 'Graph', 'GraphProcess', 'Launcher',
           'Observer', 'RECORDER_IDLE_S', 'recorder_args', 'finish_recorder', 'exit_error']

# The composed graph's process (qg_stack.composed): the option that holds its plant until
# START_SIGNAL, and its last line, each node's exit code.
PLANT_ON_SIGNAL = '--plant-on-signal'
PLANT_MODULE_OPTION = '--plant-module'      # its first option: the plants' node module
DEFAULT_PLANT_MODULE = 'qg_plant_sim.node'
START_SIGNAL = signal.SIGUSR1
EXIT_CODES_LINE = 'composed graph: exit codes'
# The recorder ends this long [s] after its last message once every publisher of the graph has
# left; a publisher leaves only once the recorder acknowledged all it sent, so nothing is in
# flight then and only the recorder's own queue, taken every 10 ms, is left to empty.
RECORDER_IDLE_S = 0.25
EARLY_EXIT_GRACE_S = 10.0      # a lockstep plant without a controller waits for ever
CONTROLLER_TIMEOUT_S = 30.0
RECORDER_TIMEOUT_S = 60.0


class GraphError(QgError, RuntimeError):
    """A node of the graph failed or did not come up; the message names its log."""


class GraphProcess(Protocol):
    """A started node (``qg_stack.processes.NodeProcess`` or a bench-watched one)."""

    name: str
    log_path: Path
    pid: int

    @property
    def returncode(self) -> Optional[int]: ...

    def alive(self) -> bool: ...

    def wait(self, timeout: float) -> int: ...          # subprocess.TimeoutExpired

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int: ...

    def log(self) -> str: ...


_LOGGER = re.compile(r'\[[A-Z]+\] \[[\d.]+\] \[([\w.]+)\]: ')   # an rclpy log line's logger


class RoleView:
    """One node of a composed graph's process as a ``GraphProcess`` of its own: the process's
    life, signals and log file, and the node's exit code from the process's last line
    (``EXIT_CODES_LINE``; the process's own code when that line is missing: an error at start,
    a kill). ``role``: 'plant', or where the process holds several plants, the node's name in
    the graph ('x.plant')."""

    def __init__(self, process: GraphProcess, role: str) -> None:
        self.process = process
        self.role = role
        self.name = f'{role} (in {process.name})'
        self.log_path = process.log_path

    def __getattr__(self, attribute: str):
        return getattr(self.process, attribute)     # e.g. the bench's pid, samples, cpu

    @property
    def returncode(self) -> Optional[int]:
        code = self.process.returncode
        if code is None:
            return None
        for line in reversed(self.process.log().splitlines()):
            if line.startswith(EXIT_CODES_LINE):
                codes = dict(item.split('=') for item in line[len(EXIT_CODES_LINE):].split())
                return int(codes[self.role]) if self.role in codes else code
        return code

    def alive(self) -> bool:
        return self.process.alive()

    def wait(self, timeout: float) -> int:
        self.process.wait(timeout)
        return self.returncode

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        self.process.stop(sig, timeout)
        return self.returncode

    def log(self) -> str:
        """The lines of this node's logger (``[plant]``, ``[ns.plant]``) and those of none
        (``error: ...``, the exit codes line), as its own process's log would hold them."""
        kept = []
        for line in self.process.log().splitlines(keepends=True):
            logger = _LOGGER.match(line)
            if logger is None or self.role in (logger.group(1), logger.group(1).rsplit('.', 1)[-1]):
                kept.append(line)
        return ''.join(kept)


class Launcher(Protocol):
    def start(self, module: str, *args: str, name: Optional[str] = None) -> GraphProcess: ...


class Observer(Protocol):
    """The caller's own node on the graph's domain, through which matching is seen."""

    def count(self, topic: str, publishers: bool) -> int: ...


@dataclass(frozen=True)
class GraphConfig:
    """What one run starts. ``steps``: control samples the plant runs.

    observers: subscriptions of the caller's own nodes per topic (a probe, a monitor), which
    the publishers must also see matched. bag: the recorder's output (None: no recorder).
    recorder_idle_timeout_s None: the recorder stops only on a signal.
    """

    steps: int
    mode: str = 'conventional'
    scenario_file: Optional[Path] = None
    plant_mode: str = 'lockstep'
    bag: Optional[Path] = None
    recorder_idle_timeout_s: Optional[float] = RECORDER_IDLE_S
    observers: Mapping[str, int] = field(default_factory=dict)
    controller_params: Mapping[str, object] = field(default_factory=dict)
    plant_params: Mapping[str, object] = field(default_factory=dict)
    # The plant node's module (qg_stack.plants: qg_plant_sim's, or qg_mujoco's with its
    # model_file in plant_params).
    plant_module: str = DEFAULT_PLANT_MODULE
    name_suffix: str = ''
    composed: bool = False         # the nodes in one process on one executor (qg_stack.composed)

    def __post_init__(self) -> None:
        if self.steps < 1:
            raise ValueError(f'steps must be >= 1, got {self.steps!r}')

    def min_subscribers(self, topic: str) -> int:
        """Subscribers a publisher of ``topic`` must see matched before the first message."""
        graph = {ENCODER_TOPIC: 1, CURRENT_COMMAND_TOPIC: 1}.get(topic, 0)   # controller, plant
        return graph + (1 if self.bag is not None else 0) + int(self.observers.get(topic, 0))

    def _scenario(self) -> Dict[str, object]:
        return {} if self.scenario_file is None else {'scenario_file': str(self.scenario_file)}

    def controller_args(self) -> List[str]:
        return ros_params(**self._scenario(), mode=self.mode, stop_after_steps=self.steps - 1,
                          min_command_subscribers=self.min_subscribers(CURRENT_COMMAND_TOPIC),
                          min_error_subscribers=self.min_subscribers(TRACKING_ERROR_TOPIC),
                          **self.controller_params)

    def plant_args(self) -> List[str]:
        return ros_params(**self._scenario(), stop_after_steps=self.steps, mode=self.plant_mode,
                          min_encoder_subscribers=self.min_subscribers(ENCODER_TOPIC),
                          min_clock_subscribers=self.min_subscribers(CLOCK_TOPIC),
                          min_diagnostics_subscribers=self.min_subscribers(
                              PLANT_DIAGNOSTICS_TOPIC),
                          **self.plant_params)

    def recorder_args(self) -> List[str]:
        return recorder_args(self.bag, self.recorder_idle_timeout_s)

    def composed_args(self, plant_on_signal: bool = False) -> List[str]:
        """``python -m qg_stack.composed`` arguments: each node's own section; the empty
        ``--ros-args --`` first is every node's (where a namespace's remaps go)."""
        args = ([PLANT_MODULE_OPTION, self.plant_module]
                if self.plant_module != DEFAULT_PLANT_MODULE else [])
        args += [PLANT_ON_SIGNAL] if plant_on_signal else []
        args += ['--ros-args', '--']
        if self.bag is not None:
            args += ['--node', 'recorder', *self.recorder_args()]
        return args + ['--node', 'controller', *self.controller_args(),
                       '--node', 'plant', *self.plant_args()]


def recorder_args(bag: Path, idle_timeout_s: Optional[float] = RECORDER_IDLE_S,
                  topics: Sequence[str] = ()) -> List[str]:
    """The recorder's parameters: the bag, its idle stop (None: only on a signal), and the
    topics (empty: the recorder's default, the graph's topics in its namespace)."""
    idle = {} if idle_timeout_s is None else {'idle_timeout_s': float(idle_timeout_s)}
    listed = {} if not topics else {'topics': '[' + ','.join(topics) + ']'}
    return ros_params(output=str(bag), **idle, **listed)


def finish_recorder(recorder: 'GraphProcess') -> List[str]:
    """Wait for a recorder to end by itself (idle), SIGINT if it does not; its per-topic
    report lines (``/tracking_error: recorded 700 of 700 published ...``)."""
    if not Graph._wait_exit(recorder, RECORDER_TIMEOUT_S, _sleep):
        recorder.stop(signal.SIGINT, timeout=30)
    return [line.split(']: ', 1)[-1] for line in recorder.log().splitlines()
            if 'recorded' in line or 'missing' in line]


@dataclass
class GraphResult:
    """How each node ended (exit code by role) and the recorder's per-topic report lines."""

    exit_codes: Dict[str, Optional[int]]
    logs: Dict[str, Path]
    recorder_report: List[str]
    plant_stopped_early: bool = False

    def check(self, *roles: str) -> None:
        """GraphError for the first of ``roles`` that ran and did not exit with code 0."""
        for role in roles:
            if role in self.exit_codes and self.exit_codes[role] != 0:
                raise _exited(f'the {role}', self.exit_codes[role], self.logs[role])


def _sleep() -> None:
    time.sleep(0.05)


def log_error_line(log_path: Path) -> Optional[str]:
    """The last error a node logged (``[ERROR] ... : text`` or ``error: text``), or None."""
    try:
        lines = Path(log_path).read_text(errors='replace').splitlines()
    except OSError:
        return None
    for line in reversed(lines):
        if '[ERROR]' in line:
            return line.split(']: ', 1)[-1].strip()
        if line.startswith('error: '):
            return line[len('error: '):].strip()
    return None


def _exited(name: str, code: Optional[int], log_path: Path) -> GraphError:
    why = log_error_line(log_path)
    return GraphError(f'{name} exited with code {code}' + (f': {why}' if why else '')
                      + f'; log: {log_path}')


def exit_error(process: GraphProcess) -> Optional[GraphError]:
    """The error of a process that has exited with a code other than 0 (with the last error
    line of its log), else None."""
    if getattr(process, 'remote', False):   # on another host (qg_stack.roles): gone or not
        return None if process.alive() else GraphError(process.gone_text())
    if process.alive() or process.returncode == 0:
        return None
    return _exited(process.name, process.returncode, process.log_path)


class Graph:
    """Start, run and end one graph of ``config`` with ``launcher``'s processes.

    idle() runs between checks (spin or drain the observer's node; about 50 ms at most).
    """

    def __init__(self, config: GraphConfig, launcher: Launcher, observer: Observer,
                 idle: Callable[[], object] = _sleep) -> None:
        self.config = config
        self.launcher = launcher
        self.observer = observer
        self.idle = idle
        self.recorder: Optional[GraphProcess] = None
        self.controller: Optional[GraphProcess] = None
        self.plant: Optional[GraphProcess] = None
        self.plant_stopped_early = False
        self.role_prefix = ''          # of its nodes' roles in a process it shares ('x.')

    # -- phases ---------------------------------------------------------------------------
    def start(self, before_plant: Optional[Callable[[], object]] = None,
              timeout_s: float = 60.0) -> None:
        """Recorder and controller, matching, ``before_plant()``, then the plant."""
        self.start_controller()
        self.wait_controller(timeout_s)
        if before_plant is not None:
            before_plant()
        self.start_plant()

    def start_controller(self) -> None:
        """The recorder (with a bag) and the controller processes, not waiting for them
        (composed: the graph's one process, its plant held until ``start_plant``)."""
        c = self.config
        if c.bag is not None:
            Path(c.bag).parent.mkdir(parents=True, exist_ok=True)
        if c.composed:
            process = self.launcher.start('qg_stack.composed',
                                          *c.composed_args(plant_on_signal=True),
                                          name=f'graph{c.name_suffix}')
            self.controller = RoleView(process, 'controller')
            self.recorder = RoleView(process, 'recorder') if c.bag is not None else None
            return
        if c.bag is not None:
            self.recorder = self.launcher.start('qg_recording.node', *c.recorder_args(),
                                                name=f'recorder{c.name_suffix}')
        self.controller = self.launcher.start('qg_controller.node', *c.controller_args(),
                                              name=f'controller{c.name_suffix}')

    def adopt(self, process: GraphProcess, role_prefix: str) -> None:
        """Its controller and plant (held until ``start_plant``) are nodes of a composed
        process the caller started with other nodes (the XY graph's one process); their
        roles there ``role_prefix`` + 'controller' / 'plant'."""
        self.role_prefix = role_prefix
        self.controller = RoleView(process, role_prefix + 'controller')

    def wait_controller(self, timeout_s: float = 60.0) -> None:
        """Until the controller's /tracking_error is matched with its subscribers."""
        wanted = self.config.min_subscribers(TRACKING_ERROR_TOPIC)
        self.wait_for('the controller' + (' and the recorder' if self.recorder else ''),
                      lambda: self.observer.count(TRACKING_ERROR_TOPIC, publishers=True) >= 1
                      and self.observer.count(TRACKING_ERROR_TOPIC, publishers=False) >= wanted,
                      timeout_s, self.recorder, self.controller)

    def start_plant(self) -> None:
        """The plant process (composed: the signal that starts the held plant)."""
        if self.config.composed:
            os.kill(self.controller.pid, START_SIGNAL)
            self.plant = RoleView(self.controller.process, self.role_prefix + 'plant')
            return
        self.plant = self.launcher.start(self.config.plant_module, *self.config.plant_args(),
                                         name=f'plant{self.config.name_suffix}')

    def wait_plant(self, timeout_s: Optional[float] = None,
                   idle: Optional[Callable[[], object]] = None,
                   others_may_fail: bool = False) -> Optional[int]:
        """Until the plant has exited (GraphError after ``timeout_s``; None: no limit).

        A controller or recorder that exits with an error raises GraphError, or with
        ``others_may_fail`` is a result: the plant (which would wait for ever) is stopped
        EARLY_EXIT_GRACE_S later.
        """
        assert self.plant is not None, 'start() first'
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        failed_at = None
        while self.plant.alive():
            if deadline is not None and time.monotonic() > deadline:
                raise GraphError(f'the plant did not finish in {timeout_s:.0f} s; log: '
                                 f'{self.plant.log_path}')
            errors = [e for e in map(exit_error, self._others()) if e is not None]
            if errors and not others_may_fail:
                raise errors[0]
            if errors and failed_at is None:
                failed_at = time.monotonic()
            if failed_at is not None and time.monotonic() - failed_at > EARLY_EXIT_GRACE_S:
                self.plant_stopped_early = True
                self.plant.stop(signal.SIGINT, timeout=10)
                break
            (idle or self.idle)()
        return self.plant.returncode

    def finish(self, idle: Optional[Callable[[], object]] = None) -> GraphResult:
        """Wait for the controller (GraphError if it hangs) and the recorder (SIGINT if it
        does not end by itself); how every node ended."""
        assert self.controller is not None, 'start() first'
        if not self._wait_exit(self.controller, CONTROLLER_TIMEOUT_S, idle or self.idle):
            raise GraphError(f'the controller did not finish; log: {self.controller.log_path}')
        report = finish_recorder(self.recorder) if self.recorder is not None else []
        processes = self.processes()
        return GraphResult({role: p.returncode for role, p in processes.items()},
                           {role: p.log_path for role, p in processes.items()}, report,
                           self.plant_stopped_early)

    def run(self, timeout_s: Optional[float] = None,
            before_plant: Optional[Callable[[], object]] = None,
            idle: Optional[Callable[[], object]] = None,
            check: Sequence[str] = ('plant', 'recorder')) -> GraphResult:
        """start, wait_plant (``idle`` while the plant runs), finish; GraphError unless every
        role of ``check`` exited with 0 (a failed plant at once, before waiting for the others)."""
        self.start(before_plant)
        code = self.wait_plant(timeout_s, idle)
        if 'plant' in check and code != 0:
            raise _exited('the plant', code, self.plant.log_path)
        result = self.finish()
        result.check(*check)
        return result

    # -- helpers ----------------------------------------------------------------------------
    def processes(self) -> Dict[str, GraphProcess]:
        """The started nodes by role."""
        found = {'plant': self.plant, 'controller': self.controller, 'recorder': self.recorder}
        return {role: p for role, p in found.items() if p is not None}

    def _others(self) -> List[GraphProcess]:
        return [p for p in (self.controller, self.recorder) if p is not None]

    def wait_for(self, what: str, predicate: Callable[[], bool], timeout_s: float,
                 *watched: Optional[GraphProcess]) -> None:
        """Until ``predicate()``; GraphError after ``timeout_s`` or when one of ``watched``
        exited with an error."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            for error in (exit_error(p) for p in watched if p is not None):
                if error is not None:
                    raise error
            if time.monotonic() > deadline:
                logs = next((p.log_path.parent for p in watched if p is not None), None)
                raise GraphError(f'timed out waiting for {what}; logs in {logs}')
            self.idle()

    @staticmethod
    def _wait_exit(process: GraphProcess, timeout_s: float, idle: Callable[[], object]) -> bool:
        deadline = time.monotonic() + timeout_s
        while process.alive():
            if time.monotonic() > deadline:
                return False
            idle()
        return True

