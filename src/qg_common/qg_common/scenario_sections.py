"""The scenario's sections read from a YAML mapping (no file access but the friction table's
lookup): typed readers of one key (``_number``, ``_integer``, ``_choice``), one parser per
section (nominal model, friction, plant, controller, reference), each ScenarioError one line
naming the section and key.
"""

from __future__ import annotations

import difflib
import math
import os
import re
from dataclasses import fields
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Tuple, Union

from .errors import ScenarioError
from .scenario_types import (
    CIRCLE_AXES,
    CIRCLE_DIRECTIONS,
    DEFAULT_FRICTION_MODEL,
    MAX_CYCLES,
    MAX_SUBSTEPS_PER_SAMPLE,
    REFERENCE_SHAPES,
    CircleReferenceParams,
    ControllerParams,
    FrictionParams,
    NominalModel,
    PlantParams,
    ReferenceParams,
    TwoInertiaParams,
    check_circle,
)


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


def _circle_reference(section: Mapping[str, Any], where: str) -> CircleReferenceParams:
    _check_keys(section, _CIRCLE_KEYS, where)
    lead_in = _number(section, 'lead_in_s', where, positive=True)
    return check_circle(CircleReferenceParams(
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


def _nominal(section: Mapping[str, Any], where: str) -> NominalModel:
    _check_keys(section, tuple(f.name for f in fields(NominalModel)), where)
    return NominalModel(**{f.name: _number(section, f.name, where, positive=True)
                           for f in fields(NominalModel)})


def _controller(section: Mapping[str, Any], where: str, nominal: NominalModel,
                sample_period_s: float, base_dir: Path, require_friction_table: bool,
                scenario_directory: Callable[[], Path]) -> ControllerParams:
    _check_keys(section, _CONTROLLER_KEYS, where)
    table_file = section.get('friction_table_file', '') or ''
    if not isinstance(table_file, str):
        raise ScenarioError(f'{where}: "friction_table_file" must be a path string')
    if table_file and not os.path.isabs(table_file):
        # Beside the scenario file; else in the bundled scenarios' folder, so that a copy of a
        # bundled scenario edited elsewhere keeps its table.
        beside = (base_dir / table_file).resolve()
        bundled = (scenario_directory() / table_file).resolve()
        table_file = str(bundled if not beside.is_file() and bundled.is_file() else beside)
    if table_file and require_friction_table and not os.path.isfile(table_file):
        raise ScenarioError(f'{where}: friction_table_file {table_file} does not exist')
    return ControllerParams(
        closed_loop_bandwidth_hz=_bandwidth_hz(section, where, nominal, sample_period_s),
        current_limit_a=_number(section, 'current_limit_a', where, positive=True),
        friction_table_resolution_m=_number(section, 'friction_table_resolution_m',
                                            where, default=1e-7, positive=True),
        friction_table_file=table_file,
    )
