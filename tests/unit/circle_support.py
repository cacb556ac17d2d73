"""Scenarios of the circular test for the tests: the bundled files, changed in memory."""

import copy

import yaml

from qg_common.scenario import scenario_directory, scenario_from_mapping
from qg_stack.circle import CircleScenarios


def circle_mapping(axis):
    """The bundled circle_<axis>.yaml as a mapping."""
    return yaml.safe_load((scenario_directory() / f'circle_{axis}.yaml').read_text())


def frictionless_circle(encoder_resolution_m=None, **reference):
    """Both bundled axes without rolling friction (plant and model; the table made in memory),
    reference keys changed as given."""
    scenarios = []
    for axis in ('x', 'y'):
        data = copy.deepcopy(circle_mapping(axis))
        data['friction_model']['coulomb_torque_nm'] = 0.0
        data['controller']['friction_table_file'] = ''
        data['reference'].update(reference)
        if encoder_resolution_m is not None:
            data['plant']['encoder_resolution_m'] = encoder_resolution_m
        scenarios.append(scenario_from_mapping(data))
    return CircleScenarios(*scenarios)
