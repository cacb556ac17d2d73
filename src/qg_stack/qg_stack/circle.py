"""A circular test (ISO 230-4) in one process: two axes, each its own plant and controller.

Each axis is a scenario file with ``reference: shape: circle`` (``scenarios/circle_x.yaml``,
``circle_y.yaml``): its own stage, friction and controller, both describing the same circle
(radius, feed, direction, turns, lead-in and lead-out; checked) and one sample period. Per
sample k both axes read their encoder, both controllers compute, then both plants step over
[k Ts, (k+1) Ts] (the order is fixed, so a run is deterministic; the axes do not interact in
the plants, so each axis' numbers equal ``qg_stack.closed_loop.simulate`` of its scenario alone,
which the tests check). The two-axis node graph (``qg_stack.xy_graph``) does the same over ROS,
one namespace per axis on one /clock, and gives the same CircleRun bit for bit.

The result holds each axis' per-sample arrays (as ``simulate``), the reference angle, the
radial deviation of the actual path (the plants' true positions, as a ballbar sees them, not
the 1 nm encoder) from the nominal circle, and which samples are at constant feed (the metrics
use only those; qg_tuner.circular_test).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Mapping, Optional, Tuple, Union

import numpy as np

from qg_common.errors import ScenarioError
from qg_common.scenario import CircleReferenceParams, Scenario, load_scenario, scenario_directory
from qg_controller.law import Controller
from qg_controller.reference import CirclePath, circle_from_params
from qg_controller.step_injection import StepInjectionSet, StepInjectionTable
from qg_recording.axis_recording import AxisRecording

from .closed_loop import default_simulator, scenario_friction_table

__all__ = ['AXES', 'CircleScenarios', 'CircleRun', 'load_circle_scenarios', 'simulate_circle',
           'default_circle_paths', 'circle_samples', 'circle_run', 'write_circle_scenarios',
           'AXIS_COLUMNS', 'axis_recording']

AXES = ('x', 'y')
_SAME_CIRCLE = ('radius_m', 'feed_m_per_min', 'direction', 'turns', 'lead_in_s', 'lead_out_s')
PathLike = Union[str, Path]


def default_circle_paths() -> Tuple[Path, Path]:
    """The bundled X and Y scenario files."""
    folder = scenario_directory()
    return folder / 'circle_x.yaml', folder / 'circle_y.yaml'


@dataclass(frozen=True)
class CircleScenarios:
    """The scenarios of the X and Y axes of one circle (checked by ``check``)."""

    x: Scenario
    y: Scenario

    def __post_init__(self) -> None:
        self.check()

    def check(self) -> None:
        """ScenarioError (one line) unless both are circles of one path, axes x and y, one Ts."""
        for axis in AXES:
            ref = self.axis(axis).reference
            if not isinstance(ref, CircleReferenceParams):
                raise ScenarioError(f'{self.axis(axis).source_path or axis}: the {axis} axis needs '
                                    f'"reference: shape: circle", got shape {ref.shape}')
            if ref.axis != axis:
                raise ScenarioError(f'{self.axis(axis).source_path or axis}: given as the {axis} '
                                    f'axis but its reference says axis {ref.axis}')
        for key in _SAME_CIRCLE:
            vx, vy = getattr(self.x.reference, key), getattr(self.y.reference, key)
            if vx != vy:
                raise ScenarioError(f'the x and y scenarios describe different circles: '
                                    f'reference "{key}" is {vx!r} on x, {vy!r} on y')
        if self.x.sample_period_s != self.y.sample_period_s:
            raise ScenarioError(f'the x and y scenarios have different sample_period_s '
                                f'({self.x.sample_period_s!r}, {self.y.sample_period_s!r} s)')

    def axis(self, name: str) -> Scenario:
        return self.x if name == 'x' else self.y

    @property
    def circle(self) -> CircleReferenceParams:
        """The circle's parameters (those of the x scenario; the y scenario's are equal)."""
        return self.x.reference

    def path(self) -> CirclePath:
        return circle_from_params(self.x.reference).path

    def with_circle(self, **changes) -> 'CircleScenarios':
        """Both scenarios with the same circle fields changed (feed_m_per_min=..., direction=...),
        checked as the files are (ScenarioError: e.g. a lead-in arc too long at a higher feed)."""
        unknown = set(changes) - set(_SAME_CIRCLE)
        if unknown:
            raise ScenarioError(f'not a circle parameter: {", ".join(sorted(unknown))}')
        return CircleScenarios(*(s.with_reference(**changes) for s in (self.x, self.y)))


def write_circle_scenarios(scenarios: CircleScenarios, folder: PathLike) -> Dict[str, Path]:
    """Both axes' scenarios as files for the nodes (``<folder>/circle_<axis>.yaml``): each
    axis' source file with its circle as ``scenarios`` holds it (e.g. another feed); by axis."""
    from .run_scenario import write_run_scenario
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = {}
    for axis in AXES:
        scenario = scenarios.axis(axis)
        if not scenario.source_path:
            raise ScenarioError(f'the {axis} scenario was not read from a file: the nodes need one')
        circle = {key: getattr(scenario.reference, key) for key in _SAME_CIRCLE}
        paths[axis] = write_run_scenario(folder / f'circle_{axis}.yaml', scenario.source_path,
                                         sections={'reference': circle},
                                         comment=f'{axis} axis of the circle')
    return paths


def load_circle_scenarios(x_path: Optional[PathLike] = None,
                          y_path: Optional[PathLike] = None) -> CircleScenarios:
    """Read both axes' scenario files (default: the bundled circle_x.yaml, circle_y.yaml)."""
    default_x, default_y = default_circle_paths()
    return CircleScenarios(load_scenario(x_path or default_x), load_scenario(y_path or default_y))


@dataclass(frozen=True, eq=False)
class CircleRun:
    """One run of both axes.

    axes: {'x' | 'y': the AxisRecording of the axis}; t [s]; theta_rad: the
    reference angle about the circle's centre (unwrapped); actual_m: (n, 2) the plants' true
    positions in circle coordinates (about the nominal centre); radial_deviation_m: |actual| -
    R at each sample [m]; constant_feed: bool per sample, t inside the constant-feed part;
    path: the CirclePath; mode and the scenarios.
    """

    scenarios: CircleScenarios
    mode: str
    path: CirclePath
    t: np.ndarray
    theta_rad: np.ndarray
    actual_m: np.ndarray
    radial_deviation_m: np.ndarray
    constant_feed: np.ndarray
    axes: Dict[str, AxisRecording]

    @property
    def sample_period_s(self) -> float:
        return self.scenarios.x.sample_period_s


# The float columns of one axis, per sample, as the loop fills them.
AXIS_COLUMNS = ('r', 'x_true', 'x_encoder', 'e', 'current_feedforward_a', 'current_feedback_a',
                'current_friction_compensation_a', 'current_step_injection_a', 'current_total_a',
                'tau')


class _AxisRecorder:
    """The columns of one axis, filled sample by sample."""

    def __init__(self, n: int) -> None:
        self.columns = {name: np.empty(n) for name in AXIS_COLUMNS}
        self.limited = np.zeros(n, dtype=bool)
        self.direction = np.zeros(n, dtype=np.int8)

    def result(self, scenario: Scenario, mode: str) -> AxisRecording:
        return axis_recording(self.columns, self.limited, self.direction,
                              scenario.sample_period_s, source=f'the simulation of '
                              f'"{scenario.name}", {mode}')


def axis_recording(columns: Mapping[str, np.ndarray], limited: np.ndarray,
                   direction: np.ndarray, sample_period_s: float, source: str = ''
                   ) -> AxisRecording:
    """One axis' AxisRecording from the AXIS_COLUMNS, the limit flags and the reversal
    directions, sample k at t = k Ts."""
    c = columns
    return AxisRecording(
        t_s=np.arange(len(limited)) * sample_period_s, reference_m=c['r'], error_m=c['e'],
        position_m=c['x_encoder'], position_true_m=c['x_true'],
        current_feedforward_a=c['current_feedforward_a'],
        current_feedback_a=c['current_feedback_a'],
        current_friction_compensation_a=c['current_friction_compensation_a'],
        current_step_injection_a=c['current_step_injection_a'],
        current_total_a=c['current_total_a'], current_limited=limited,
        time_since_reversal_s=c['tau'], reversal_direction=direction,
        time_source='simulated time', source=source)


def circle_samples(path: CirclePath, sample_period_s: float, settle_s: float = 0.0) -> int:
    """Samples of a run: the motion and ``settle_s`` [s] after it, both ends included."""
    return int(math.ceil((path.duration_s + settle_s) / sample_period_s - 1e-9)) + 1


def circle_run(scenarios: CircleScenarios, mode: str,
               axes: Dict[str, AxisRecording]) -> CircleRun:
    """The CircleRun of both axes' recordings (equal lengths):
    the reference angle, the actual path about the nominal centre, its radial deviation."""
    path = scenarios.path()
    n = len(axes['x'])
    t = np.arange(n) * scenarios.x.sample_period_s
    centre = path.centre_m
    actual = np.column_stack([axes['x'].position_true_m - centre[0],
                              axes['y'].position_true_m - centre[1]])
    radial = np.hypot(actual[:, 0], actual[:, 1]) - path.radius_m
    theta = np.array([path.theta(v) for v in t])
    constant = (t >= path.constant_feed_start_s) & (t <= path.constant_feed_end_s)
    return CircleRun(scenarios=scenarios, mode=mode, path=path, t=t, theta_rad=theta,
                     actual_m=actual, radial_deviation_m=radial, constant_feed=constant,
                     axes=axes)


def simulate_circle(scenarios: CircleScenarios, mode: str, *,
                    step_injections: Optional[Mapping[str, StepInjectionSet]] = None,
                    step_injection_tables: Optional[Mapping[str, StepInjectionTable]] = None,
                    settle_s: float = 0.0, step_waveform: str = 'square',
                    friction_table_time_offsets_s: Optional[Mapping[str, float]] = None,
                    learned_corrections: Optional[Mapping[str, object]] = None
                    ) -> CircleRun:
    """Run the circle with both axes in mode 'none' / 'conventional' / 'proposed'.

    step_injections / step_injection_tables: per axis ('x', 'y'), the fixed step or the table
    over acceleration (a table wins where both are given). friction_table_time_offsets_s: per
    axis, the friction table read at the reference of t_k + offset [s] (default 0).
    learned_corrections: per axis, a LearnedCorrection added in mode 'proposed'. settle_s:
    samples run after the end of the motion [s]. Raises ControllerError / StepInjectionError
    for bad settings.
    """
    scenarios.check()
    step_injections = dict(step_injections or {})
    step_injection_tables = dict(step_injection_tables or {})
    offsets_s = dict(friction_table_time_offsets_s or {})
    learned = dict(learned_corrections or {})
    for given in (step_injections, step_injection_tables, offsets_s, learned):
        unknown = set(given) - set(AXES)
        if unknown:
            raise ValueError(f'axes are x and y, got {", ".join(sorted(unknown))}')
    if not (math.isfinite(settle_s) and settle_s >= 0.0):
        raise ValueError(f'settle_s must be finite and >= 0, got {settle_s!r}')
    controllers, plants = [], []
    for axis in AXES:
        scenario = scenarios.axis(axis)
        controllers.append(Controller(
            scenario, mode, step_injections=step_injections.get(axis),
            friction_table=scenario_friction_table(scenario), step_waveform=step_waveform,
            step_injection_table=step_injection_tables.get(axis),
            friction_table_time_offset_s=offsets_s.get(axis, 0.0),
            learned_correction=learned.get(axis)))
        plants.append(default_simulator(scenario))
    n = circle_samples(controllers[0].reference.path, scenarios.x.sample_period_s, settle_s)
    recorders = [_AxisRecorder(n) for _ in AXES]

    (cx, cy), (px, py), (rx, ry) = controllers, plants, recorders
    ux_, uy_ = cx.update, cy.update
    sx_, sy_ = px.step, py.step
    for k in range(n):
        xt, yt = px.position_m, py.position_m
        ox = ux_(k, px.encoder_position_m)
        oy = uy_(k, py.encoder_position_m)
        sx_(ox.current_total_a)
        sy_(oy.current_total_a)
        for rec, out, true in ((rx, ox, xt), (ry, oy, yt)):
            c = rec.columns
            c['r'][k] = out.reference_m
            c['x_true'][k] = true
            c['x_encoder'][k] = out.position_m
            c['e'][k] = out.error_m
            c['current_feedforward_a'][k] = out.current_feedforward_a
            c['current_feedback_a'][k] = out.current_feedback_a
            c['current_friction_compensation_a'][k] = out.current_friction_compensation_a
            c['current_step_injection_a'][k] = out.current_step_injection_a
            c['current_total_a'][k] = out.current_total_a
            c['tau'][k] = out.time_since_reversal_s
            rec.limited[k] = out.limited
            rec.direction[k] = out.reversal_direction

    return circle_run(scenarios, mode, {axis: rec.result(scenarios.axis(axis), mode)
                                        for axis, rec in zip(AXES, recorders)})
