"""The plant's friction-table tool: the table files the bundled scenarios name are its output."""

from pathlib import Path

import pytest

from qg_common.friction_table_file import read_table_file
from qg_common.scenario import load_scenario, scenario_directory
from qg_plant_sim.friction_table_writer import FrictionTableWriterError, main, model_friction_table


def test_model_table_resolution(scenario):
    grid, _ = model_friction_table(scenario.friction_model, 3e-6)   # 10 um not a multiple
    assert grid == pytest.approx([0.0, 3e-6, 6e-6, 9e-6, 10e-6])
    with pytest.raises(FrictionTableWriterError):
        model_friction_table(scenario.friction_model, 0.0)


# The bundled scenarios whose table is their own friction_model's; experiment.yaml and
# circle_x.yaml name paper_n2's table (the n = 2 curve they were designed around).
SCENARIOS_WITH_OWN_TABLE = ('default.yaml', 'paper_n2.yaml', 'circle_y.yaml')


@pytest.mark.parametrize('name', SCENARIOS_WITH_OWN_TABLE)
def test_committed_table_is_the_tools_output(tmp_path, name):
    """The file in the scenario folder is exactly what the tool writes (no hand edits)."""
    scenario = load_scenario(scenario_directory() / name)
    out = tmp_path / 'table.csv'
    assert main(['--out', str(out), '--scenario', scenario.source_path]) == 0
    committed = scenario.controller.friction_table_file
    with open(committed, 'rb') as a, open(out, 'rb') as b:
        assert a.read() == b.read()
    grid, torque = read_table_file(out)
    assert (grid, torque) == model_friction_table(scenario.friction_model,
                                                  scenario.controller.friction_table_resolution_m)


@pytest.mark.parametrize('name', ['experiment.yaml', 'circle_x.yaml'])
def test_scenarios_on_paper_n2s_table_have_its_friction_model(name):
    scenario, n2 = (load_scenario(scenario_directory() / f) for f in (name, 'paper_n2.yaml'))
    assert scenario.controller.friction_table_file == n2.controller.friction_table_file
    assert scenario.friction_model == n2.friction_model
    assert (scenario.controller.friction_table_resolution_m
            == n2.controller.friction_table_resolution_m)


def test_every_bundled_table_is_named_by_a_scenario():
    """No table left over: each file in friction_tables/ is the table of some scenario."""
    named = {Path(load_scenario(path).controller.friction_table_file).name
             for path in scenario_directory().glob('*.yaml')}
    assert {path.name for path in (scenario_directory() / 'friction_tables').iterdir()} == named


def test_plant_friction_of_the_experiment_differs_from_its_nominal(tmp_path):
    path = scenario_directory() / 'experiment.yaml'
    out = tmp_path / 'plant.csv'
    assert main(['--out', str(out), '--scenario', str(path), '--friction', 'plant']) == 0
    _, torque = read_table_file(out)
    nominal = load_scenario(path).friction_model.coulomb_torque_nm
    assert torque[-1] < 0.9 * nominal   # the stand-in's friction is below the table's


def test_bad_scenario_is_one_line(tmp_path, capsys):
    assert main(['--out', str(tmp_path / 't.csv'), '--scenario', str(tmp_path / 'no.yaml')]) == 2
    err = capsys.readouterr().err
    assert err.startswith('error: ') and err.count('\n') == 1
