"""One scenario file, read by every node and by the tuner.

A scenario is a plain YAML file (see ``scenarios/default.yaml``). It holds every
physical constant of a run once: the nominal model P_n used for design, the
nominal rolling-friction model, the simulated plant (which may differ from the
nominal model), the controller settings and the reference. Units are in the key
names (``_m``, ``_s``, ``_a``, ``_nm``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Mapping, Optional, Union

import yaml

__all__ = [
    'ScenarioError', 'NominalModel', 'FrictionParams', 'PlantParams',
    'ControllerParams', 'ReferenceParams', 'Scenario', 'load_scenario',
    'default_scenario_path', 'scenario_directory',
]


class ScenarioError(ValueError):
    """A scenario file is missing, unreadable or holds an invalid value."""


@dataclass(frozen=True)
class NominalModel:
    """P_n(s) = R K_T / (J_n s^2 + D_n s) of eq. (1), current [A] to position [m]."""

    lead_m_per_rad: float
    torque_constant_nm_per_a: float
    inertia_kgm2: float
    viscosity_nms_per_rad: float


@dataclass(frozen=True)
class FrictionParams:
    """Rolling friction: Tc in the rolling region, pre-rolling width and shape."""

    coulomb_torque_nm: float
    pre_rolling_displacement_m: float
    shape_exponent: float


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
    """r(t) = A (1 - cos 2 pi f t) [m], run for ``cycles`` periods."""

    amplitude_m: float
    frequency_hz: float
    cycles: int

    @property
    def duration_s(self) -> float:
        return self.cycles / self.frequency_hz


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    sample_period_s: float
    nominal_model: NominalModel
    friction_model: FrictionParams
    plant: PlantParams
    controller: ControllerParams
    reference: ReferenceParams
    source_path: str = ''

    def with_reference(self, **changes: Any) -> 'Scenario':
        """A copy with some reference fields changed (e.g. ``cycles=1``)."""
        return replace(self, reference=replace(self.reference, **changes))


def scenario_directory() -> Path:
    """Folder of the scenario files: the installed share/ of qg_plant_sim, else the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory
        installed = Path(get_package_share_directory('qg_plant_sim')) / 'scenarios'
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


def _friction(section: Mapping[str, Any], where: str,
              base: Optional[FrictionParams] = None) -> FrictionParams:
    def get(key: str, **kw: Any) -> float:
        default = getattr(base, key) if base is not None else None
        return _number(section, key, where, default=default, **kw)

    params = FrictionParams(
        coulomb_torque_nm=get('coulomb_torque_nm', nonnegative=True),
        pre_rolling_displacement_m=get('pre_rolling_displacement_m', positive=True),
        shape_exponent=get('shape_exponent', positive=True),
    )
    if params.shape_exponent < 1.0:
        # Below 1 the branch is convex: a negative density of slip elements, not physical.
        raise ScenarioError(f'{where}: "shape_exponent" must be >= 1, got {params.shape_exponent!r}')
    return params


def _from_mapping(data: Mapping[str, Any], where: str) -> Scenario:
    nominal_section = _section(data, 'nominal_model', where)
    nominal = NominalModel(**{
        f.name: _number(nominal_section, f.name, f'{where}: nominal_model', positive=True)
        for f in fields(NominalModel)
    })
    friction = _friction(_section(data, 'friction_model', where), f'{where}: friction_model')

    plant_section = _section(data, 'plant', where)
    plant_where = f'{where}: plant'
    direction = _integer(plant_section, 'initial_friction_direction', plant_where,
                         default=-1, minimum=-1)
    if direction not in (-1, 1):
        raise ScenarioError(f'{plant_where}: "initial_friction_direction" must be -1 or 1')
    plant = PlantParams(
        **{f.name: _number(plant_section, f.name, plant_where,
                           default=getattr(nominal, f.name), positive=True)
           for f in fields(NominalModel)},
        friction=_friction(_section(plant_section, 'friction', plant_where),
                           f'{plant_where}: friction', base=friction),
        substeps_per_sample=_integer(plant_section, 'substeps_per_sample', plant_where, default=100),
        encoder_resolution_m=_number(plant_section, 'encoder_resolution_m', plant_where,
                                     default=1e-9, positive=True),
        initial_position_m=_number(plant_section, 'initial_position_m', plant_where, default=0.0),
        initial_friction_direction=direction,
    )

    ctrl_section = _section(data, 'controller', where)
    ctrl_where = f'{where}: controller'
    table_file = ctrl_section.get('friction_table_file', '') or ''
    if not isinstance(table_file, str):
        raise ScenarioError(f'{ctrl_where}: "friction_table_file" must be a path string')
    if table_file and not os.path.isabs(table_file) and where != '<mapping>':
        table_file = str((Path(where).parent / table_file).resolve())
    controller = ControllerParams(
        closed_loop_bandwidth_hz=_number(ctrl_section, 'closed_loop_bandwidth_hz', ctrl_where,
                                         positive=True),
        current_limit_a=_number(ctrl_section, 'current_limit_a', ctrl_where, positive=True),
        friction_table_resolution_m=_number(ctrl_section, 'friction_table_resolution_m',
                                            ctrl_where, default=1e-7, positive=True),
        friction_table_file=table_file,
    )

    ref_section = _section(data, 'reference', where)
    ref_where = f'{where}: reference'
    reference = ReferenceParams(
        amplitude_m=_number(ref_section, 'amplitude_m', ref_where, positive=True),
        frequency_hz=_number(ref_section, 'frequency_hz', ref_where, positive=True),
        cycles=_integer(ref_section, 'cycles', ref_where, default=2),
    )

    sample_period_s = _number(data, 'sample_period_s', where, positive=True)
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


def load_scenario(path: Union[str, Path, None] = None) -> Scenario:
    """Read and check a scenario file; ``None`` or ``''`` reads the default scenario.

    Raises ScenarioError with a one-line message on any problem.
    """
    resolved = Path(path) if path else default_scenario_path()
    try:
        text = resolved.read_text(encoding='utf-8')
    except OSError as exc:
        raise ScenarioError(f'cannot read scenario file {resolved}: {exc.strerror or exc}') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(f'{resolved}: not valid YAML ({exc.__class__.__name__})') from None
    if not isinstance(data, Mapping):
        raise ScenarioError(f'{resolved}: a scenario must be a YAML mapping')
    return _from_mapping(data, str(resolved))


def scenario_from_mapping(data: Mapping[str, Any]) -> Scenario:
    """Build a scenario from an in-memory mapping (tests, sweeps)."""
    return _from_mapping(data, '<mapping>')
