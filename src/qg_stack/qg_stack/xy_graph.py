"""The XY stage of the circular test as a node graph: two axes, one /clock, one bag.

Each axis is the single-axis graph of ``qg_stack.graph`` (its controller and its plant, each
of its own scenario: circle_x.yaml, circle_y.yaml) under its own namespace: ``/x/controller``,
``/x/plant``, ``/x/encoder``, ``/x/current_command``, ``/x/tracking_error``,
``/x/plant/diagnostics``, ``/x/plant/status``, ``/x/step_injection``, and the same under
``/y``. Both run on one simulated time:

* one /clock: the X plant publishes it, the Y plant does not (``publish_clock``); every node
  keeps /clock un-namespaced (``namespace_remaps(own_clock=False)``);
* lockstep together: each plant runs the period of step k only once its command of step k is
  in *and* the other axis' plant has sampled step k (``other_axis_encoder_topic``, the
  plant's AxisBarrier), so neither axis is ever more than one step ahead, as a CNC's axes
  advance on one interpolation cycle. Each axis is still its own deterministic lockstep loop
  (the axes do not interact in the plants), so the graph gives the numbers of
  ``qg_stack.circle.simulate_circle`` bit for bit.

One recorder (``/recorder``) records every topic of both axes and /clock, one bag per circle.
``composed``: the whole graph, the recorder and both axes' controllers and plants, is one
process (``qg_stack.composed``: the two plants' loops run in turn on its one executor, the
axes meet within the process), instead of five; the same topics, bags and numbers.
The nodes start once, the recorder and both axes' controllers and plants at once; each circle
is then an episode on them (``qg_stack.episodes``): the recorder's bag split, each axis'
controller and plant reset to that axis' scenario of the circle; every publisher waits until
the recorder, the other plant and the caller's observers are matched, so each bag is
complete from step 0.

``CircleGraphRunner`` runs a circle through this graph with the arguments of
``simulate_circle`` and returns the same ``CircleRun`` (read back from the bag), so the study of
``qg_stack.circle_study`` runs on the graph unchanged (``scripts/circle_test.py --graph``).
"""

from __future__ import annotations

import itertools
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Mapping, Optional

import numpy as np

from qg_common.topics import (
    CLOCK_TOPIC,
    CURRENT_COMMAND_TOPIC,
    ENCODER_TOPIC,
    PLANT_DIAGNOSTICS_TOPIC,
    TRACKING_ERROR_TOPIC,
    absolute_topic,
)
from qg_controller.learned_correction import LearnedCorrection, save_learned_correction
from qg_controller.step_injection import (
    StepInjectionSet,
    StepInjectionTable,
    save_step_injection_table,
)

from .circle import (
    AXES,
    CircleRun,
    CircleScenarios,
    axis_recording,
    circle_run,
    circle_samples,
    write_circle_scenarios,
)
from .closed_loop import default_simulator
from .episodes import EpisodeGraph, last_steps, split_bag
from .graph import (
    PLANT_ON_SIGNAL,
    GraphConfig,
    GraphError,
    GraphProcess,
    RoleView,
    exit_error,
    recorder_args,
)
from .monitor import Monitor
from .processes import ProcessGroup, with_namespace

__all__ = ['CLOCK_AXIS', 'XYGraphConfig', 'XYGraphResult', 'XYGraph', 'recorded_topics',
           'read_circle_run', 'CircleGraphRunner']

CLOCK_AXIS = 'x'            # its plant publishes the graph's one /clock
# The recorder's subscriptions on each axis' topics (the other plant's on the encoder below).
_RECORDED = (TRACKING_ERROR_TOPIC, ENCODER_TOPIC, CURRENT_COMMAND_TOPIC, PLANT_DIAGNOSTICS_TOPIC)


def recorded_topics() -> List[str]:
    """What the one recorder records: the graph's topics of both axes, and /clock."""
    from qg_recording.bag_recorder import DEFAULT_TOPIC_NAMES
    return [absolute_topic(name, axis) for axis in AXES for name in DEFAULT_TOPIC_NAMES
            if name != CLOCK_TOPIC] + [CLOCK_TOPIC]


def _other(axis: str) -> str:
    return AXES[1 - AXES.index(axis)]


class _AxisLauncher:
    """Starts the nodes of one axis under its namespace, /clock left shared."""

    def __init__(self, group: ProcessGroup, axis: str) -> None:
        self.group, self.axis = group, axis

    def start(self, module: str, *args: str, name: Optional[str] = None) -> GraphProcess:
        return self.group.start(module, *with_namespace(args, self.axis, own_clock=False),
                                name=name)


class _AxisObserver:
    """The caller's node, counting one axis' topics (relative names under the axis)."""

    def __init__(self, observer, axis: str) -> None:
        self.observer, self.axis = observer, axis

    def count(self, topic: str, publishers: bool) -> int:
        name = topic if topic == CLOCK_TOPIC else absolute_topic(topic, self.axis)
        return self.observer.count(name, publishers)


@dataclass(frozen=True)
class XYGraphConfig:
    """One run of both axes. ``steps``: control samples each plant runs; scenario_files and
    controller_params by axis ('x', 'y'); bag: the one recording; real_time_factor: the
    plants' pacing (0: as fast as possible; 1.0: live, paced lockstep); observers: the
    caller's subscriptions per absolute topic (``/x/tracking_error``), which the publishers
    must also see matched."""

    steps: int
    scenario_files: Mapping[str, Path]
    bag: Path
    mode: str = 'conventional'
    controller_params: Mapping[str, Mapping[str, object]] = field(default_factory=dict)
    real_time_factor: float = 0.0
    observers: Mapping[str, int] = field(default_factory=dict)
    name_suffix: str = ''
    composed: bool = False     # every node of the graph in one process (qg_stack.composed)

    def axis_config(self, axis: str) -> GraphConfig:
        """The single-axis graph of ``axis``, its publishers waiting for the recorder, the
        other axis' plant (on the encoder) and the observers; no recorder of its own."""
        observers = {topic: 1 + int(self.observers.get(absolute_topic(topic, axis), 0))
                     for topic in _RECORDED}
        observers[ENCODER_TOPIC] += 1                        # the other axis' plant
        if axis == CLOCK_AXIS:
            observers[CLOCK_TOPIC] = 1 + int(self.observers.get(CLOCK_TOPIC, 0))
        return GraphConfig(
            steps=self.steps, mode=self.mode, scenario_file=Path(self.scenario_files[axis]),
            plant_mode='lockstep', bag=None, observers=observers,
            controller_params=dict(self.controller_params.get(axis, {})),
            plant_params={'publish_clock': axis == CLOCK_AXIS,
                          'other_axis_encoder_topic': absolute_topic(ENCODER_TOPIC, _other(axis)),
                          'real_time_factor': float(self.real_time_factor)},
            name_suffix=f'{self.name_suffix}_{axis}', composed=self.composed)


@dataclass
class XYGraphResult:
    """How one circle's episode ended: each axis' nodes' statuses and the recorder's report."""

    axes: Dict[str, Dict[str, object]]
    recorder_report: List[str]


class XYGraph:
    """Both axes and the one recorder, started once with ``group``'s processes; each circle an
    episode on them (``qg_stack.episodes``: the recorder's bag split, each axis' controller
    and plant reset to the circle's scenario of that axis). ``observer`` (a
    ``qg_stack.monitor.Monitor``) calls the services and is idled between checks."""

    def __init__(self, group: ProcessGroup, observer, idle=None) -> None:
        self.group = group
        self.observer = observer
        self._idle = idle or observer.idle
        self.recorder: Optional[GraphProcess] = None
        self.axes: Dict[str, EpisodeGraph] = {}

    def _processes(self) -> List[GraphProcess]:
        found = [self.recorder] + [p for g in self.axes.values()
                                   for p in g.processes().values()]
        return [p for p in found if p is not None]

    def _watched_idle(self) -> None:
        """Idle, and fail at once when any node of the graph failed: a lockstep axis whose
        partner stopped would otherwise wait for ever."""
        self._idle()
        self._check_alive()

    def _check_alive(self) -> None:
        for process in self._processes():
            error = exit_error(process)
            if error is not None:
                raise error

    def _start(self, config: XYGraphConfig) -> None:
        """The recorder (into ``config.bag``), both controllers and both plants at once, until
        each controller's tracking_error is matched with the recorder."""
        Path(config.bag).parent.mkdir(parents=True, exist_ok=True)
        recording = recorder_args(config.bag, idle_timeout_s=None, topics=recorded_topics())
        self.axes = {axis: EpisodeGraph(config.axis_config(axis), _AxisLauncher(self.group, axis),
                                        self.observer, idle=self._watched_idle, namespace=axis,
                                        observer=_AxisObserver(self.observer, axis))
                     for axis in AXES}
        if config.composed:
            args = [PLANT_ON_SIGNAL, '--ros-args', '--', '--node', 'recorder', *recording]
            for axis, graph in self.axes.items():
                args += ['--node', 'controller',
                         *with_namespace(graph.config.controller_args(), axis, own_clock=False),
                         '--node', 'plant',
                         *with_namespace(graph.config.plant_args(), axis, own_clock=False)]
            process = self.group.start('qg_stack.composed', *args, name='graph')
            self.recorder = RoleView(process, 'recorder')
            for graph in self.axes.values():
                graph.adopt(process)
        else:
            self.recorder = self.group.start('qg_recording.node', *recording, name='recorder')
            for graph in self.axes.values():
                graph.start(wait=False)
        for graph in self.axes.values():
            graph.wait_started()

    def run(self, config: XYGraphConfig, label: str,
            timeout_s: Optional[float] = None) -> XYGraphResult:
        """One circle of ``config`` as an episode recorded into ``config.bag``; GraphError
        when a node fails or refuses."""
        if self.recorder is None:
            self._start(config)
        else:
            split_bag(self.observer, config.bag, check_alive=self._check_alive)
        # The ballbar path needs the true position of each period, never the friction at
        # each substep: the diagnostics without it (a fraction of the bytes to send and record).
        requests = {axis: graph.start_controller(label, config.scenario_files[axis], config.steps,
                                                 config.mode, config.controller_params.get(axis),
                                                 friction_substeps=False)
                    for axis, graph in self.axes.items()}
        for axis, graph in self.axes.items():
            graph.start_plant(requests[axis])
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            statuses = {axis: graph.done() for axis, graph in self.axes.items()}
            if all(s is not None for s in statuses.values()):
                break
            for graph in self.axes.values():
                graph.check_alive()
            if deadline is not None and time.monotonic() > deadline:
                raise GraphError(f'the circle {label} did not end in {timeout_s:.0f} s')
            self._watched_idle()
        ends: Dict[str, int] = {}
        for axis, ended in statuses.items():
            for topic, step in last_steps(ended['plant'].steps, ended['controller'].steps).items():
                if topic != CLOCK_TOPIC:
                    ends[absolute_topic(topic, axis)] = step
                elif axis == CLOCK_AXIS:
                    ends[topic] = step
        return XYGraphResult(statuses, split_bag(self.observer, None, ends,
                                                 check_alive=self._check_alive))

    def stop(self) -> None:
        for graph in self.axes.values():
            graph.stop()
        if self.recorder is not None and self.recorder.alive():
            self.recorder.stop()


def read_circle_run(bag: Path, scenarios: CircleScenarios, mode: str, samples: int) -> CircleRun:
    """The CircleRun of ``samples`` samples of both axes from the XY graph's bag: each axis'
    tracking_error (reference, encoder, error, every current, tau, direction) and, for the
    true path a ballbar sees, its plant/diagnostics (the true position at the end of each
    period; at sample 0 the plant's initial position). GraphError when steps are missing."""
    from qg_recording.bag import read_graph_topics, with_plant_diagnostics
    traces, diagnostics = read_graph_topics(
        bag, [absolute_topic(TRACKING_ERROR_TOPIC, axis) for axis in AXES],
        [absolute_topic(PLANT_DIAGNOSTICS_TOPIC, axis) for axis in AXES])
    axes = {}
    for axis in AXES:
        trace = traces[absolute_topic(TRACKING_ERROR_TOPIC, axis)]
        diag = diagnostics[absolute_topic(PLANT_DIAGNOSTICS_TOPIC, axis)]
        steps = np.arange(samples)
        if diag is None or not (np.array_equal(trace.step[:samples], steps)
                                and np.array_equal(diag.step[:samples - 1], steps[:-1])):
            raise GraphError(f'{bag}: the {axis} axis\' tracking_error or plant/diagnostics '
                             f'do not hold every step 0..{samples - 1} in order')
        initial = default_simulator(scenarios.axis(axis)).position_m
        true_position = with_plant_diagnostics(trace, diag).position_true_m
        columns = {
            'r': trace.reference_m, 'x_encoder': trace.position_m, 'e': trace.error_m,
            'x_true': np.concatenate([[initial], true_position[1:samples]]),
            'current_feedforward_a': trace.current_feedforward_a,
            'current_feedback_a': trace.current_feedback_a,
            'current_friction_compensation_a': trace.current_friction_compensation_a,
            'current_step_injection_a': trace.current_step_injection_a,
            'current_total_a': trace.current_total_a, 'tau': trace.time_since_reversal_s}
        axes[axis] = axis_recording({k: np.array(v[:samples]) for k, v in columns.items()},
                                    np.array(trace.current_limited[:samples]),
                                    np.array(trace.reversal_direction[:samples]),
                                    scenarios.axis(axis).sample_period_s, source=str(bag))
    return circle_run(scenarios, mode, axes)


def _step_parameters(injections: Optional[StepInjectionSet]) -> Dict[str, float]:
    """The controller's step_injection.* parameters of a fixed step (g_s = 0: none)."""
    from qg_controller.node import DIRECTIONS, injection_parameter
    params: Dict[str, float] = {}
    for name, direction in DIRECTIONS.items():
        step = injections.for_direction(direction) if injections is not None else None
        params[injection_parameter(name, 'tau_s')] = step.tau_s if step else 0.0
        params[injection_parameter(name, 'g_s_a')] = step.g_s_a if step else 0.0
    return params


class CircleGraphRunner:
    """``simulate_circle`` through the XY node graph: each call one episode of the graph
    (started by the first) in a folder of its own under ``out_dir`` (the axes' scenario
    files, the step tables, the bag), returning the CircleRun read from the bag.

    group None: the nodes run on this process' ROS_DOMAIN_ID (a person may watch with ``ros2
    topic echo /x/tracking_error``), their logs in ``out_dir/logs``; tests pass a group on a
    domain of their own. ``close()`` ends every node of the runs.
    """

    def __init__(self, out_dir: Path, group: Optional[ProcessGroup] = None,
                 timeout_s: Optional[float] = None, composed: bool = False) -> None:
        self.out_dir = Path(out_dir)
        self.composed = composed   # each axis' two nodes in one process (qg_stack.composed)
        if group is None:
            from .preflight import check_domain_free
            domain = int(os.environ.get('ROS_DOMAIN_ID', '0') or '0')
            # PreflightError (one line) when a graph runs there: an XY graph, or one in / (its
            # plant on the /clock of this one).
            for namespace in (None, CLOCK_AXIS):
                check_domain_free(domain, namespace)
            (self.out_dir / 'logs').mkdir(parents=True, exist_ok=True)
            group = ProcessGroup(self.out_dir / 'logs', domain_id=domain, force_localhost=False)
        self.group = group
        # Only counting matches: no /clock subscription, no CPU taken from the graph.
        self.monitor = Monitor(domain_id=self.group.domain_id, watch_clock=False)
        self.graph = XYGraph(self.group, self.monitor)     # started by the first circle
        self.timeout_s = timeout_s
        self._runs = itertools.count(1)
        self.last_bag: Optional[Path] = None
        self.last_result: Optional[XYGraphResult] = None
        self.last_wall_s: Optional[float] = None      # wall time of the last run [s]

    def __call__(self, scenarios: CircleScenarios, mode: str, *,
                 step_injections: Optional[Mapping[str, StepInjectionSet]] = None,
                 step_injection_tables: Optional[Mapping[str, StepInjectionTable]] = None,
                 settle_s: float = 0.0, steps: Optional[int] = None,
                 friction_table_time_offsets_s: Optional[Mapping[str, float]] = None,
                 learned_corrections: Optional[Mapping[str, LearnedCorrection]] = None
                 ) -> CircleRun:
        """As ``simulate_circle`` (a table wins over a fixed step where both are given; a
        learned correction is the controller's learned_correction_file, written in the run's
        folder); ``steps``: fewer samples than the whole circle (a test's short run)."""
        scenarios.check()
        circle = scenarios.circle
        label = (f'{next(self._runs):03d}_F{circle.feed_m_per_min * 1000:.0f}_'
                 f'{circle.direction}_{mode}')
        folder = self.out_dir / label
        files = write_circle_scenarios(scenarios, folder)
        params: Dict[str, Dict[str, object]] = {}
        for axis in AXES:
            params[axis] = _step_parameters((step_injections or {}).get(axis))
            params[axis]['step_injection_table_file'] = ''     # none but this circle's
            table = (step_injection_tables or {}).get(axis)
            if table is not None:
                path = save_step_injection_table(folder / f'step_injection_table_{axis}.csv',
                                                 table)
                params[axis]['step_injection_table_file'] = str(path)
            params[axis]['learned_correction_file'] = ''       # none but this circle's
            correction = (learned_corrections or {}).get(axis)
            if correction is not None:
                params[axis]['learned_correction_file'] = str(save_learned_correction(
                    folder / f'learned_correction_{axis}.csv', correction))
            offset_s = (friction_table_time_offsets_s or {}).get(axis)
            if offset_s:
                params[axis]['friction_table_time_offset_s'] = float(offset_s)
        samples = circle_samples(scenarios.path(), scenarios.x.sample_period_s, settle_s)
        if steps is not None:
            samples = min(samples, int(steps))
        bag = folder / 'bag'
        config = XYGraphConfig(steps=samples, scenario_files=files, bag=bag, mode=mode,
                               controller_params=params, composed=self.composed)
        started = time.monotonic()
        self.last_result = self.graph.run(config, label, self.timeout_s)
        self.last_bag = bag
        self.last_wall_s = time.monotonic() - started
        return read_circle_run(bag, scenarios, mode, samples)

    def close(self) -> None:
        """Every node stopped, the monitor shut down."""
        try:
            self.graph.stop()
            self.group.stop_all()
        finally:
            self.monitor.close()
