"""The plant's friction-table tool: the table file the default scenario names is its output."""

import pytest

from qg_common.friction_table_file import read_table_file
from qg_common.scenario import load_scenario
from qg_plant_sim.friction_table_writer import FrictionTableWriterError, main, model_friction_table


def test_model_table_resolution(scenario):
    grid, _ = model_friction_table(scenario.friction_model, 3e-6)   # 10 um not a multiple
    assert grid == pytest.approx([0.0, 3e-6, 6e-6, 9e-6, 10e-6])
    with pytest.raises(FrictionTableWriterError):
        model_friction_table(scenario.friction_model, 0.0)


def test_committed_default_table_is_the_tools_output(tmp_path, scenario):
    """The file in the scenario folder is exactly what the tool writes (no hand edits)."""
    out = tmp_path / 'table.csv'
    assert main(['--out', str(out), '--scenario', scenario.source_path]) == 0
    committed = scenario.controller.friction_table_file
    with open(committed, 'rb') as a, open(out, 'rb') as b:
        assert a.read() == b.read()
    grid, torque = read_table_file(out)
    assert (grid, torque) == model_friction_table(scenario.friction_model, 1e-7)


def test_plant_friction_of_the_experiment_differs_from_its_nominal(tmp_path):
    from qg_common.scenario import scenario_directory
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
