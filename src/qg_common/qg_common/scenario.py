"""One scenario file, read by every node and by the tuner.

A scenario is a plain YAML file (see ``scenarios/default.yaml``). It holds every
physical constant of a run once: the nominal model P_n used for design, the
nominal rolling-friction model, the simulated plant (which may differ from the
nominal model), the controller settings and the reference. Units are in the key
names (``_m``, ``_s``, ``_a``, ``_nm``).

The ``plant`` section describes the simulated stage only; ``nominal_model`` and
``friction_model`` stay the controller's (and tuner's) design model. Besides
overriding R, K_T, J, D and the friction of the rigid plant, it can select plant
variants (see qg_plant_sim.plant_variants and the scenario files' comments):

* ``two_inertia``: motor and table coupled by the ball-screw stiffness (a mapping,
  see TwoInertiaParams); the linear encoder reads the table;
* ``friction: coulomb_torque_positive_nm / coulomb_torque_negative_nm``:
  direction-dependent Tc (instead of ``coulomb_torque_nm``);
* ``current_loop_time_constant_s``: first-order lag of the current loop;
* ``encoder_noise_std_m``, ``encoder_noise_seed``: Gaussian encoder noise.

Every one defaults to the rigid plant of eq. (1): a scenario without them is that plant.

The ``reference`` section has a ``shape``: ``cosine`` (the default, the paper's Fig. 6(a):
``amplitude_m``, ``frequency_hz``, ``cycles``) or ``circle`` (one axis of an ISO 230-4
circular test: ``radius_m``, ``feed_m_per_min``, ``direction`` ccw | cw, ``turns``, ``axis``
x | y, ``lead_in_s``, ``lead_out_s``; see CircleReferenceParams). Each shape accepts its own
keys only; the other axis of a circle is another scenario file (``circle_x.yaml``,
``circle_y.yaml``).
"""

from __future__ import annotations

import difflib
import math
import os
import re
from dataclasses import dataclass, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, Optional, Tuple, Union

import yaml

from .errors import ScenarioError
from .text_file import read_text

__all__ = [
    'ScenarioError', 'NominalModel', 'DEFAULT_FRICTION_MODEL', 'FrictionParams', 'TwoInertiaParams',
    'PlantParams', 'ControllerParams', 'ReferenceParams', 'CircleReferenceParams', 'REFERENCE_SHAPES',
    'CIRCLE_DIRECTIONS', 'CIRCLE_AXES', 'Scenario', 'load_scenario', 'scenario_from_text',
    'default_scenario_path', 'scenario_directory',
]


@dataclass(frozen=True)
class NominalModel:
    """P_n(s) = R K_T / (J_n s^2 + D_n s) of eq. (1), current [A] to position [m]."""

    lead_m_per_rad: float
    torque_constant_nm_per_a: float
    inertia_kgm2: float
    viscosity_nms_per_rad: float


#: The friction model of a ``friction`` section without ``model`` (qg_plant_sim.friction_model
#: holds the models by name and refuses an unknown one).
DEFAULT_FRICTION_MODEL = 'maxwell_slip'


@dataclass(frozen=True)
class FrictionParams:
    """Rolling friction: Tc in the rolling region, pre-rolling width and shape.

    model: the friction model's name (``friction: model``, default ``maxwell_slip``).

    coulomb_torque_positive_nm / coulomb_torque_negative_nm (plant only; None: both equal
    coulomb_torque_nm): a direction-dependent Tc, +Tc_pos rolling in +x and -Tc_neg rolling in
    -x. coulomb_torque_nm is then their mean (the symmetric, hysteretic part; see
    qg_plant_sim.friction.DirectionalRollingFriction).
    """

    coulomb_torque_nm: float
    pre_rolling_displacement_m: float
    shape_exponent: float
    coulomb_torque_positive_nm: Optional[float] = None
    coulomb_torque_negative_nm: Optional[float] = None
    model: str = DEFAULT_FRICTION_MODEL

    @property
    def is_direction_dependent(self) -> bool:
        return (self.coulomb_torque_positive_nm is not None
                and self.coulomb_torque_negative_nm is not None
                and self.coulomb_torque_positive_nm != self.coulomb_torque_negative_nm)

    @property
    def tc_positive_nm(self) -> float:
        """Tc_pos [N m]: the friction while rolling in +x."""
        return (self.coulomb_torque_nm if self.coulomb_torque_positive_nm is None
                else self.coulomb_torque_positive_nm)

    @property
    def tc_negative_nm(self) -> float:
        """Tc_neg [N m] >= 0: the friction is -Tc_neg while rolling in -x."""
        return (self.coulomb_torque_nm if self.coulomb_torque_negative_nm is None
                else self.coulomb_torque_negative_nm)


@dataclass(frozen=True)
class TwoInertiaParams:
    """Two-inertia stage (ref. [11]): motor side and table side coupled by the ball screw.

    All at the motor shaft (rad, N m): motor_inertia_kgm2 J_m (rotor, coupling, screw),
    table_inertia_kgm2 J_t (table mass M as M R^2), stiffness_nm_per_rad k and
    damping_nms_per_rad c of the screw / nut / support-bearing chain, motor_viscosity and
    table_viscosity (D_m, D_t, adding to the plant's total D), and
    motor_side_friction_fraction in [0, 1]: the part of the rolling friction acting on the
    motor side (support bearings); the rest (ball-screw nut and linear guides) acts on the table.
    """

    motor_inertia_kgm2: float
    table_inertia_kgm2: float
    stiffness_nm_per_rad: float
    damping_nms_per_rad: float
    motor_viscosity_nms_per_rad: float
    table_viscosity_nms_per_rad: float
    motor_side_friction_fraction: float = 0.0



@dataclass(frozen=True)
class PlantParams:
    """The simulated stage. Defaults to the nominal model where the file is silent."""

    lead_m_per_rad: float
    torque_constant_nm_per_a: float
    inertia_kgm2: float
    viscosity_nms_per_rad: float
    friction: FrictionParams
    substeps_per_sample: int
    encoder_resolution_m: float
    initial_position_m: float
    initial_friction_direction: int
    two_inertia: Optional[TwoInertiaParams] = None   # None: the rigid stage of eq. (1)
    current_loop_time_constant_s: float = 0.0        # 0: torque = K_T i at once (the paper)
    encoder_noise_std_m: float = 0.0                 # 0: no noise
    encoder_noise_seed: int = 0

    @property
    def variants(self) -> Tuple[str, ...]:
        """The structural plant variants in use (empty: the rigid plant of eq. (1), the
        rigid simulator). Parameter changes (J, D, Tc, shape) are not listed."""
        names = []
        if self.two_inertia is not None:
            names.append('two_inertia')
        if self.friction.is_direction_dependent:
            names.append('direction_dependent_tc')
        if self.current_loop_time_constant_s > 0.0:
            names.append('current_loop_lag')
        if self.encoder_noise_std_m > 0.0:
            names.append('encoder_noise')
        return tuple(names)


@dataclass(frozen=True)
class ControllerParams:
    """Feedback design, current limit and friction-compensation table."""

    closed_loop_bandwidth_hz: float
    current_limit_a: float
    friction_table_resolution_m: float
    friction_table_file: str

    @property
    def closed_loop_pole_rad_s(self) -> float:
        """wc [rad/s]: the closed loop has a quadruple pole at -wc."""
        return 2.0 * math.pi * self.closed_loop_bandwidth_hz


@dataclass(frozen=True)
class ReferenceParams:
    """r(t) = A (1 - cos 2 pi f t) [m], run for ``cycles`` periods (``shape: cosine``, the
    paper's Fig. 6(a) and the default)."""

    amplitude_m: float
    frequency_hz: float
    cycles: int

    @property
    def shape(self) -> str:
        return 'cosine'

    @property
    def duration_s(self) -> float:
        return self.cycles / self.frequency_hz


REFERENCE_SHAPES = ('cosine', 'circle')
CIRCLE_DIRECTIONS = ('ccw', 'cw')
CIRCLE_AXES = ('x', 'y')


@dataclass(frozen=True)
class CircleReferenceParams:
    """One axis of a circle of radius R at feed F (``shape: circle``; ISO 230-4 circular test).

    The path starts at rest on the diagonal where both axes move in +x / +y from rest (315 deg
    for ccw, 135 deg for cw), the angular speed rises to v / R over ``lead_in_s`` (a smooth
    ramp: the angular acceleration is a raised cosine, so the tangential acceleration is
    continuous), runs ``turns`` turns in all and falls to rest over ``lead_out_s`` back at the
    start point. The lead-in and lead-out arcs are below 45 deg, so that every reversal of
    each axis (x at 0 and 180 deg, y at 90 and 270 deg, at a = v^2 / R) is at constant feed.
    See qg_controller.reference.CircleReference.
    """

    radius_m: float
    feed_m_per_min: float
    direction: str
    turns: int
    axis: str
    lead_in_s: float
    lead_out_s: float

    @property
    def shape(self) -> str:
        return 'circle'

    @property
    def speed_m_per_s(self) -> float:
        """v = F / 60 [m/s]."""
        return self.feed_m_per_min / 60.0

    @property
    def angular_speed_rad_s(self) -> float:
        """omega = v / R [rad/s] at constant feed."""
        return self.speed_m_per_s / self.radius_m

    @property
    def reversal_acceleration_m_s2(self) -> float:
        """a = v^2 / R [m/s^2], the acceleration of an axis at its reversal."""
        return self.speed_m_per_s ** 2 / self.radius_m

    @property
    def lead_in_arc_rad(self) -> float:
        return 0.5 * self.angular_speed_rad_s * self.lead_in_s

    @property
    def lead_out_arc_rad(self) -> float:
        return 0.5 * self.angular_speed_rad_s * self.lead_out_s

    @property
    def duration_s(self) -> float:
        """Lead-in, constant feed and lead-out: 2 pi turns / omega + (lead_in + lead_out) / 2."""
        return (2.0 * math.pi * self.turns / self.angular_speed_rad_s
                + 0.5 * (self.lead_in_s + self.lead_out_s))


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    sample_period_s: float
    nominal_model: NominalModel
    friction_model: FrictionParams
    plant: PlantParams
    controller: ControllerParams
    reference: Union[ReferenceParams, CircleReferenceParams]
    source_path: str = ''

    def with_reference(self, **changes: Any) -> 'Scenario':
        """A copy with some reference fields changed (e.g. ``cycles=1``; ``feed_m_per_min=2.0``,
        checked as the file would be: ScenarioError)."""
        reference = replace(self.reference, **changes)
        if isinstance(reference, CircleReferenceParams):
            _check_circle(reference, f'{self.source_path or self.name}: reference')
        return replace(self, reference=reference)


def _package_data_directory() -> Optional[Path]:
    """qg_common's package data ``scenarios/`` (a pip or colcon install), or None."""
    try:
        folder = resources.files('qg_common') / 'scenarios'
    except (ModuleNotFoundError, TypeError):
        return None
    return folder if isinstance(folder, Path) and (folder / 'default.yaml').is_file() else None


def scenario_directory() -> Path:
    """Folder of the scenario files and of the friction tables they name: qg_common's package
    data (importlib.resources; pip or colcon install), else its installed share/ (ament index),
    else the source tree."""
    bundled = _package_data_directory()
    if bundled is not None:
        return bundled
    try:
        from ament_index_python.packages import get_package_share_directory
        installed = Path(get_package_share_directory('qg_common')) / 'scenarios'
        if installed.is_dir():
            return installed
    except Exception:  # noqa: BLE001 - not installed, or no ament index: use the source tree
        pass
    return Path(__file__).resolve().parent.parent / 'scenarios'


def default_scenario_path() -> Path:
    return scenario_directory() / 'default.yaml'


def _section(data: Mapping[str, Any], key: str, where: str) -> Mapping[str, Any]:
    value = data.get(key, {})
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ScenarioError(f'{where}: "{key}" must be a mapping')
    return value


def _number(section: Mapping[str, Any], key: str, where: str, *, default: Any = None,
            positive: bool = False, nonnegative: bool = False) -> float:
    if key not in section:
        if default is None:
            raise ScenarioError(f'{where}: missing "{key}"')
        return float(default)
    value = section[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f'{where}: "{key}" must be a number, got {value!r}')
    value = float(value)
    if not math.isfinite(value):
        raise ScenarioError(f'{where}: "{key}" must be finite, got {value!r}')
    if positive and value <= 0.0:
        raise ScenarioError(f'{where}: "{key}" must be > 0, got {value!r}')
    if nonnegative and value < 0.0:
        raise ScenarioError(f'{where}: "{key}" must be >= 0, got {value!r}')
    return value


def _integer(section: Mapping[str, Any], key: str, where: str, *, default: Optional[int] = None,
             minimum: int = 1) -> int:
    if key not in section:
        if default is None:
            raise ScenarioError(f'{where}: missing "{key}"')
        return default
    value = section[key]
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ScenarioError(f'{where}: "{key}" must be an integer >= {minimum}, got {value!r}')
    return value


_DIRECTIONAL_KEYS = ('coulomb_torque_positive_nm', 'coulomb_torque_negative_nm')
_FRICTION_KEYS = ('model', 'coulomb_torque_nm', 'pre_rolling_displacement_m', 'shape_exponent')
_PLANT_KEYS = tuple(f.name for f in fields(NominalModel)) + (
    'friction', 'substeps_per_sample', 'encoder_resolution_m', 'initial_position_m',
    'initial_friction_direction', 'two_inertia', 'current_loop_time_constant_s',
    'encoder_noise_std_m', 'encoder_noise_seed')
_TOP_KEYS = ('name', 'description', 'sample_period_s', 'nominal_model', 'friction_model', 'plant',
             'controller', 'reference')
_CONTROLLER_KEYS = ('closed_loop_bandwidth_hz', 'current_limit_a', 'friction_table_resolution_m',
                    'friction_table_file')
_REFERENCE_KEYS = ('shape', 'amplitude_m', 'frequency_hz', 'cycles')
_CIRCLE_KEYS = ('shape', 'radius_m', 'feed_m_per_min', 'direction', 'turns', 'axis', 'lead_in_s',
                'lead_out_s')
MAX_TURNS = 10000                       # hours of simulated motion at any usable feed
CIRCLE_RADIUS_RANGE_M = (1e-4, 10.0)    # a grid encoder's 0.1 mm to the longest ballbar
MAX_FEED_M_PER_MIN = 200.0              # far above any machine tool's rapid traverse
MAX_LEAD_ARC_RAD = math.pi / 4          # each reversal at constant feed (module docstring)
# Bounds that keep a run sane (each with its reason in the error).
SAMPLE_PERIOD_RANGE_S = (1e-5, 0.1)     # 100 kHz .. 10 Hz control loops
MAX_SUBSTEPS_PER_SAMPLE = 10000         # the plant's cost grows with it; 100 is the paper's
MAX_CYCLES = 100000                     # ~28 h at the paper's 1 Hz
_TWO_INERTIA_KEYS = ('motor_inertia_kgm2', 'table_inertia_kgm2', 'stiffness_nm_per_rad',
                     'damping_nms_per_rad', 'motor_viscosity_nms_per_rad',
                     'table_viscosity_nms_per_rad', 'motor_side_friction_fraction')
# Two values given for one quantity (e.g. the total inertia and J_m + J_t) must agree this well.
_CONSISTENCY_RTOL = 1e-9


def _check_keys(section: Mapping[str, Any], allowed: Tuple[str, ...], where: str) -> None:
    """A misspelt key would silently run with a default (``cycle: 1`` two cycles): refuse it,
    naming the nearest known key."""
    for key in section:
        if key not in allowed:
            near = difflib.get_close_matches(str(key), allowed, n=1, cutoff=0.6)
            hint = f'did you mean "{near[0]}"? ' if near else ''
            raise ScenarioError(f'{where}: unknown key "{key}" ({hint}known: {", ".join(allowed)})')


def _model_name(section: Mapping[str, Any], where: str, base: Optional[FrictionParams]) -> str:
    """``model``: a name (which names exist is the plant's registry's to say)."""
    if 'model' not in section:
        return base.model if base is not None else DEFAULT_FRICTION_MODEL
    value = section['model']
    if not isinstance(value, str) or not re.fullmatch(r'[a-z][a-z0-9_]*', value):
        raise ScenarioError(f'{where}: "model" must be a friction model\'s name such as '
                            f'"{DEFAULT_FRICTION_MODEL}", got {value!r}')
    return value


def _friction(section: Mapping[str, Any], where: str,
              base: Optional[FrictionParams] = None, plant: bool = False) -> FrictionParams:
    def get(key: str, **kw: Any) -> float:
        default = getattr(base, key) if base is not None else None
        return _number(section, key, where, default=default, **kw)

    directional = [key for key in _DIRECTIONAL_KEYS if key in section]
    if directional and not plant:
        raise ScenarioError(f'{where}: "{directional[0]}" is a plant variant only (the '
                            'controller\'s friction model is odd-symmetric); put it in plant: friction')
    _check_keys(section, _FRICTION_KEYS + _DIRECTIONAL_KEYS, where)
    positive = negative = None
    if directional:
        if len(directional) != 2:
            raise ScenarioError(f'{where}: give both "coulomb_torque_positive_nm" and '
                                '"coulomb_torque_negative_nm", or neither')
        if 'coulomb_torque_nm' in section:
            raise ScenarioError(f'{where}: give either "coulomb_torque_nm" or the pair '
                                '"coulomb_torque_positive_nm" / "coulomb_torque_negative_nm"')
        positive = _number(section, 'coulomb_torque_positive_nm', where, nonnegative=True)
        negative = _number(section, 'coulomb_torque_negative_nm', where, nonnegative=True)
        coulomb = 0.5 * (positive + negative)
    else:
        coulomb = get('coulomb_torque_nm', nonnegative=True)

    params = FrictionParams(
        coulomb_torque_nm=coulomb,
        pre_rolling_displacement_m=get('pre_rolling_displacement_m', positive=True),
        shape_exponent=get('shape_exponent', positive=True),
        coulomb_torque_positive_nm=positive,
        coulomb_torque_negative_nm=negative,
        model=_model_name(section, where, base),
    )
    if params.shape_exponent < 1.0:
        # Below 1 the branch is convex: a negative density of slip elements, not physical.
        raise ScenarioError(f'{where}: "shape_exponent" must be >= 1, got {params.shape_exponent!r}')
    return params


def _agrees(a: float, b: float) -> bool:
    return abs(a - b) <= _CONSISTENCY_RTOL * max(abs(a), abs(b))


def _two_inertia(plant_section: Mapping[str, Any], where: str, inertia_kgm2: float,
                 viscosity_nms_per_rad: float) -> Tuple[Optional[TwoInertiaParams], float, float]:
    """(two-inertia parameters or None, total inertia, total viscosity) of the plant section.

    The plant's inertia_kgm2 / viscosity_nms_per_rad are the totals J_m + J_t and D_m + D_t:
    left out, they follow from the two_inertia section; given, they must agree with it. Left
    out, D_m and D_t split the total viscosity in proportion to the inertias (D_m / J_m =
    D_t / J_t: the rigid-body mode then decays as D / J, as in eq. (1)).
    """
    section = plant_section.get('two_inertia')
    if section is None:
        return None, inertia_kgm2, viscosity_nms_per_rad
    ti_where = f'{where}: two_inertia'
    if not isinstance(section, Mapping):
        raise ScenarioError(f'{where}: "two_inertia" must be a mapping (or null for the rigid stage)')
    _check_keys(section, _TWO_INERTIA_KEYS, ti_where)
    j_m = _number(section, 'motor_inertia_kgm2', ti_where, positive=True)
    j_t = _number(section, 'table_inertia_kgm2', ti_where, positive=True)
    k = _number(section, 'stiffness_nm_per_rad', ti_where, positive=True)
    c = _number(section, 'damping_nms_per_rad', ti_where, default=0.0, nonnegative=True)
    j_total = j_m + j_t
    if 'inertia_kgm2' in plant_section and not _agrees(inertia_kgm2, j_total):
        raise ScenarioError(f'{where}: "inertia_kgm2" {inertia_kgm2!r} must equal motor + table '
                            f'inertia {j_total!r} of two_inertia, or be left out')
    given = [key for key in ('motor_viscosity_nms_per_rad', 'table_viscosity_nms_per_rad')
             if key in section]
    if len(given) == 1:
        raise ScenarioError(f'{ti_where}: give both "motor_viscosity_nms_per_rad" and '
                            '"table_viscosity_nms_per_rad", or neither')
    if given:
        d_m = _number(section, 'motor_viscosity_nms_per_rad', ti_where, nonnegative=True)
        d_t = _number(section, 'table_viscosity_nms_per_rad', ti_where, nonnegative=True)
        d_total = d_m + d_t
        if not d_total > 0.0:
            raise ScenarioError(f'{ti_where}: motor + table viscosity must be > 0')
        if 'viscosity_nms_per_rad' in plant_section and not _agrees(viscosity_nms_per_rad,
                                                                    d_total):
            raise ScenarioError(f'{where}: "viscosity_nms_per_rad" {viscosity_nms_per_rad!r} '
                                f'must equal motor + table viscosity {d_total!r} of two_inertia, '
                                'or be left out')
    else:
        d_total = viscosity_nms_per_rad
        d_m, d_t = d_total * j_m / j_total, d_total * j_t / j_total
    fraction = _number(section, 'motor_side_friction_fraction', ti_where, default=0.0,
                       nonnegative=True)
    if fraction > 1.0:
        raise ScenarioError(f'{ti_where}: "motor_side_friction_fraction" must be in [0, 1], '
                            f'got {fraction!r}')
    params = TwoInertiaParams(
        motor_inertia_kgm2=j_m, table_inertia_kgm2=j_t, stiffness_nm_per_rad=k,
        damping_nms_per_rad=c, motor_viscosity_nms_per_rad=d_m, table_viscosity_nms_per_rad=d_t,
        motor_side_friction_fraction=fraction)
    return params, j_total, d_total


def _bounded_substeps(plant_section: Mapping[str, Any], where: str) -> int:
    substeps = _integer(plant_section, 'substeps_per_sample', where, default=100)
    if substeps > MAX_SUBSTEPS_PER_SAMPLE:
        raise ScenarioError(f'{where}: "substeps_per_sample" {substeps} exceeds '
                            f'{MAX_SUBSTEPS_PER_SAMPLE} (the plant would compute for hours per '
                            'simulated second; the paper integrates at Ts/100)')
    return substeps


def _plant(plant_section: Mapping[str, Any], where: str, nominal: NominalModel,
           friction: FrictionParams) -> PlantParams:
    _check_keys(plant_section, _PLANT_KEYS, where)
    direction = _integer(plant_section, 'initial_friction_direction', where,
                         default=-1, minimum=-1)
    if direction not in (-1, 1):
        raise ScenarioError(f'{where}: "initial_friction_direction" must be -1 or 1')
    linear = {f.name: _number(plant_section, f.name, where, default=getattr(nominal, f.name),
                              positive=True)
              for f in fields(NominalModel)}
    two_inertia, linear['inertia_kgm2'], linear['viscosity_nms_per_rad'] = _two_inertia(
        plant_section, where, linear['inertia_kgm2'], linear['viscosity_nms_per_rad'])
    return PlantParams(
        **linear,
        friction=_friction(_section(plant_section, 'friction', where),
                           f'{where}: friction', base=friction, plant=True),
        substeps_per_sample=_bounded_substeps(plant_section, where),
        encoder_resolution_m=_number(plant_section, 'encoder_resolution_m', where,
                                     default=1e-9, positive=True),
        initial_position_m=_number(plant_section, 'initial_position_m', where, default=0.0),
        initial_friction_direction=direction,
        two_inertia=two_inertia,
        current_loop_time_constant_s=_number(plant_section, 'current_loop_time_constant_s',
                                             where, default=0.0, nonnegative=True),
        encoder_noise_std_m=_number(plant_section, 'encoder_noise_std_m', where, default=0.0,
                                    nonnegative=True),
        encoder_noise_seed=_integer(plant_section, 'encoder_noise_seed', where, default=0,
                                    minimum=0),
    )


def _bandwidth_hz(section: Mapping[str, Any], where: str, nominal: NominalModel,
                  sample_period_s: float) -> float:
    """f_c of the quadruple pole at -2 pi f_c, within the range where the PID exists.

    With (s + wc)^4 as the closed loop of eq. (8), the PID's a1 = 4 wc - D_n / J_n must be
    > 0 (T_f = 1 / a1 a positive time constant); and f_c must be below the Nyquist frequency.
    """
    bandwidth_hz = _number(section, 'closed_loop_bandwidth_hz', where, positive=True)
    lowest_hz = nominal.viscosity_nms_per_rad / nominal.inertia_kgm2 / (8.0 * math.pi)
    nyquist_hz = 0.5 / sample_period_s
    if bandwidth_hz <= lowest_hz:
        raise ScenarioError(f'{where}: "closed_loop_bandwidth_hz" {bandwidth_hz!r} gives no PID: '
                            f'it must exceed D_n / (8 pi J_n) = {lowest_hz:.4g} Hz')
    if bandwidth_hz >= nyquist_hz:
        raise ScenarioError(f'{where}: "closed_loop_bandwidth_hz" {bandwidth_hz!r} must be below '
                            f'the Nyquist frequency {nyquist_hz:g} Hz of sample_period_s')
    return bandwidth_hz


def _choice(section: Mapping[str, Any], key: str, where: str, choices: Tuple[str, ...],
            default: Optional[str] = None) -> str:
    if key not in section:
        if default is None:
            raise ScenarioError(f'{where}: missing "{key}" (one of {", ".join(choices)})')
        return default
    value = section[key]
    if value not in choices:
        raise ScenarioError(f'{where}: "{key}" must be one of {", ".join(choices)}, got {value!r}')
    return str(value)


def _cosine_reference(section: Mapping[str, Any], where: str) -> ReferenceParams:
    _check_keys(section, _REFERENCE_KEYS, where)
    cycles = _integer(section, 'cycles', where, default=2)
    if cycles > MAX_CYCLES:
        raise ScenarioError(f'{where}: "cycles" {cycles} exceeds {MAX_CYCLES} '
                            '(days of simulated motion)')
    return ReferenceParams(
        amplitude_m=_number(section, 'amplitude_m', where, positive=True),
        frequency_hz=_number(section, 'frequency_hz', where, positive=True),
        cycles=cycles,
    )


def _check_circle(params: CircleReferenceParams, where: str) -> CircleReferenceParams:
    """The bounds of a circle's parameters, each with its reason (ScenarioError)."""
    low, high = CIRCLE_RADIUS_RANGE_M
    if not low <= params.radius_m <= high:
        raise ScenarioError(f'{where}: "radius_m" must be within [{low:g}, {high:g}] m, '
                            f'got {params.radius_m!r}')
    if not 0.0 < params.feed_m_per_min <= MAX_FEED_M_PER_MIN:
        raise ScenarioError(f'{where}: "feed_m_per_min" must be within (0, {MAX_FEED_M_PER_MIN:g}]'
                            f' m/min (the feed is in m/min), got {params.feed_m_per_min!r}')
    if params.direction not in CIRCLE_DIRECTIONS:
        raise ScenarioError(f'{where}: "direction" must be one of {", ".join(CIRCLE_DIRECTIONS)}, '
                            f'got {params.direction!r}')
    if params.axis not in CIRCLE_AXES:
        raise ScenarioError(f'{where}: "axis" must be one of {", ".join(CIRCLE_AXES)}, '
                            f'got {params.axis!r}')
    if isinstance(params.turns, bool) or not isinstance(params.turns, int) \
            or not 1 <= params.turns <= MAX_TURNS:
        raise ScenarioError(f'{where}: "turns" must be an integer in [1, {MAX_TURNS}], '
                            f'got {params.turns!r}')
    for key in ('lead_in_s', 'lead_out_s'):
        value = getattr(params, key)
        if not (math.isfinite(value) and value > 0.0):
            raise ScenarioError(f'{where}: "{key}" must be finite and > 0, got {value!r}')
    for key, arc in (('lead_in_s', params.lead_in_arc_rad),
                     ('lead_out_s', params.lead_out_arc_rad)):
        if not arc < MAX_LEAD_ARC_RAD:
            raise ScenarioError(
                f'{where}: "{key}" {getattr(params, key)!r} s gives a ramp arc of '
                f'{math.degrees(arc):.1f} deg at {params.angular_speed_rad_s:.4g} rad/s; it must '
                f'be below 45 deg (below {2 * MAX_LEAD_ARC_RAD / params.angular_speed_rad_s:.4g} '
                's) so that every reversal is at constant feed')
    return params


def _circle_reference(section: Mapping[str, Any], where: str) -> CircleReferenceParams:
    _check_keys(section, _CIRCLE_KEYS, where)
    lead_in = _number(section, 'lead_in_s', where, positive=True)
    return _check_circle(CircleReferenceParams(
        radius_m=_number(section, 'radius_m', where, positive=True),
        feed_m_per_min=_number(section, 'feed_m_per_min', where, positive=True),
        direction=_choice(section, 'direction', where, CIRCLE_DIRECTIONS),
        turns=_integer(section, 'turns', where, default=2),
        axis=_choice(section, 'axis', where, CIRCLE_AXES),
        lead_in_s=lead_in,
        lead_out_s=_number(section, 'lead_out_s', where, default=lead_in, positive=True)), where)


def _reference(section: Mapping[str, Any],
               where: str) -> Union[ReferenceParams, CircleReferenceParams]:
    shape = _choice(section, 'shape', where, REFERENCE_SHAPES, default='cosine')
    if shape == 'circle':
        return _circle_reference(section, where)
    return _cosine_reference(section, where)


def _from_mapping(data: Mapping[str, Any], where: str, base_dir: Path,
                  require_friction_table: bool = True) -> Scenario:
    _check_keys(data, _TOP_KEYS, where)
    sample_period_s = _number(data, 'sample_period_s', where, positive=True)
    low, high = SAMPLE_PERIOD_RANGE_S
    if not low <= sample_period_s <= high:
        raise ScenarioError(f'{where}: "sample_period_s" must be within [{low:g}, {high:g}] s '
                            f'(a servo loop of 10 Hz to 100 kHz), got {sample_period_s!r}')
    nominal_section = _section(data, 'nominal_model', where)
    _check_keys(nominal_section, tuple(f.name for f in fields(NominalModel)),
                f'{where}: nominal_model')
    nominal = NominalModel(**{
        f.name: _number(nominal_section, f.name, f'{where}: nominal_model', positive=True)
        for f in fields(NominalModel)
    })
    friction = _friction(_section(data, 'friction_model', where), f'{where}: friction_model')

    plant = _plant(_section(data, 'plant', where), f'{where}: plant', nominal, friction)

    ctrl_section = _section(data, 'controller', where)
    ctrl_where = f'{where}: controller'
    _check_keys(ctrl_section, _CONTROLLER_KEYS, ctrl_where)
    table_file = ctrl_section.get('friction_table_file', '') or ''
    if not isinstance(table_file, str):
        raise ScenarioError(f'{ctrl_where}: "friction_table_file" must be a path string')
    if table_file and not os.path.isabs(table_file):
        # Beside the scenario file; else in the bundled scenarios' folder, so that a copy of a
        # bundled scenario edited elsewhere keeps its table.
        beside = (base_dir / table_file).resolve()
        bundled = (scenario_directory() / table_file).resolve()
        table_file = str(bundled if not beside.is_file() and bundled.is_file() else beside)
    if table_file and require_friction_table and not os.path.isfile(table_file):
        raise ScenarioError(f'{ctrl_where}: friction_table_file {table_file} does not exist')
    controller = ControllerParams(
        closed_loop_bandwidth_hz=_bandwidth_hz(ctrl_section, ctrl_where, nominal, sample_period_s),
        current_limit_a=_number(ctrl_section, 'current_limit_a', ctrl_where, positive=True),
        friction_table_resolution_m=_number(ctrl_section, 'friction_table_resolution_m',
                                            ctrl_where, default=1e-7, positive=True),
        friction_table_file=table_file,
    )

    reference = _reference(_section(data, 'reference', where), f'{where}: reference')
    return Scenario(
        name=str(data.get('name', Path(where).stem)),
        description=str(data.get('description', '')),
        sample_period_s=sample_period_s,
        nominal_model=nominal,
        friction_model=friction,
        plant=plant,
        controller=controller,
        reference=reference,
        source_path=where if where != '<mapping>' else '',
    )


class _ScenarioLoader(yaml.SafeLoader):
    """YAML 1.1 reads ``1.0e6`` and ``5e-3`` as strings (it wants ``1.0e+6``); a person's
    spelling of a number is a number here."""


_ScenarioLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)(?:[eE][-+]?[0-9]+)?$'
               r'|^[-+]?\.(?:inf|Inf|INF)$|^\.(?:nan|NaN|NAN)$'),
    list('-+0123456789.'))


def read_scenario_yaml(text: str) -> Any:
    """The YAML of a scenario file, numbers read as a person writes them."""
    return yaml.load(text, Loader=_ScenarioLoader)  # noqa: S506 - a SafeLoader subclass


def load_scenario(path: Union[str, Path, None] = None, *,
                  require_friction_table: bool = True) -> Scenario:
    """Read and check a scenario file; ``None`` or ``''`` reads the default scenario.

    The friction table file it names (relative to the scenario file) must exist, unless
    ``require_friction_table`` is false (the tool that writes it).

    Raises ScenarioError with a one-line message on any problem.
    """
    resolved = Path(path) if path else default_scenario_path()
    data = _yaml_mapping(read_text(resolved, 'scenario file', ScenarioError), str(resolved))
    return _from_mapping(data, str(resolved), resolved.parent, require_friction_table)


def _yaml_mapping(text: str, where: str) -> Mapping[str, Any]:
    """The YAML mapping of a scenario's ``text``; ScenarioError naming ``where`` otherwise."""
    try:
        data = read_scenario_yaml(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(f'{where}: not valid YAML ({exc.__class__.__name__})') from None
    if not isinstance(data, Mapping):
        raise ScenarioError(f'{where}: a scenario must be a YAML mapping')
    return data


def scenario_from_text(text: str, where: str) -> Scenario:
    """A scenario from its YAML ``text`` (sent by another host: ``where`` names it in the
    messages); the friction table it names need not exist here (the controller's, not the
    plant's). ScenarioError with a one-line message on any problem."""
    return _from_mapping(_yaml_mapping(text, where), where,
                         Path(where).parent if where else scenario_directory(),
                         require_friction_table=False)


def scenario_from_mapping(data: Mapping[str, Any],
                          base_dir: Union[str, Path, None] = None) -> Scenario:
    """Build a scenario from an in-memory mapping (tests, sweeps). A relative
    ``friction_table_file`` is resolved in ``base_dir`` (default: the bundled scenarios' folder)."""
    return _from_mapping(data, '<mapping>',
                         Path(base_dir) if base_dir is not None else scenario_directory())
