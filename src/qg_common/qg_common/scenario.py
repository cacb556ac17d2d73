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

The schema is ``scenario_types``, the sections' parsers ``scenario_sections``; this module finds
the files and reads them (and re-exports the schema: import from here).
"""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path
from typing import Any, Mapping, Optional, Union

import yaml

from .errors import ScenarioError
from .scenario_sections import (
    _TOP_KEYS,
    _check_keys,
    _controller,
    _friction,
    _nominal,
    _number,
    _plant,
    _reference,
    _section,
)

# The schema, importable from here as before (scenario_types' __all__).
from .scenario_types import *  # noqa: F403
from .scenario_types import SAMPLE_PERIOD_RANGE_S, Scenario
from .scenario_types import __all__ as _SCHEMA
from .text_file import read_text

__all__ = list(_SCHEMA) + ['load_scenario', 'scenario_from_text', 'scenario_from_mapping',
                           'read_scenario_yaml', 'default_scenario_path', 'scenario_directory']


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


def _from_mapping(data: Mapping[str, Any], where: str, base_dir: Path,
                  require_friction_table: bool = True) -> Scenario:
    _check_keys(data, _TOP_KEYS, where)
    sample_period_s = _number(data, 'sample_period_s', where, positive=True)
    low, high = SAMPLE_PERIOD_RANGE_S
    if not low <= sample_period_s <= high:
        raise ScenarioError(f'{where}: "sample_period_s" must be within [{low:g}, {high:g}] s '
                            f'(a servo loop of 10 Hz to 100 kHz), got {sample_period_s!r}')
    nominal = _nominal(_section(data, 'nominal_model', where), f'{where}: nominal_model')
    friction = _friction(_section(data, 'friction_model', where), f'{where}: friction_model')
    plant = _plant(_section(data, 'plant', where), f'{where}: plant', nominal, friction)
    controller = _controller(_section(data, 'controller', where), f'{where}: controller', nominal,
                             sample_period_s, base_dir, require_friction_table, scenario_directory)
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
