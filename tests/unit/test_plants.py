"""Which plant the graph starts (qg_stack.plants): its module and parameters in the graph's
configuration, separate processes and composed."""

from pathlib import Path

import pytest

from qg_stack.composed import split_sections
from qg_stack.graph import PLANT_MODULE_OPTION, GraphConfig
from qg_stack.plants import PlantChoice, plant_choice, plant_node_class


def test_the_default_plant_is_qg_plant_sim_and_its_arguments_unchanged():
    choice = plant_choice('qg_plant_sim')
    assert choice == PlantChoice() and choice.module == 'qg_plant_sim.node'
    assert choice.as_json() == {'name': 'qg_plant_sim', 'model_file': None}
    config = GraphConfig(steps=10)
    assert config.composed_args()[0] == '--ros-args'        # no module option: as before


def test_a_mujoco_plant_carries_its_model_to_the_processes_and_the_composed_graph(tmp_path):
    model = tmp_path / 'axis.xml'
    choice = plant_choice('mujoco', model, joint='x')
    assert choice.module == 'qg_mujoco.node'
    assert choice.params == {'model_file': str(model.resolve()), 'joint': 'x'}
    assert choice.as_json()['model_file'] == str(model.resolve())
    config = GraphConfig(steps=10, plant_module=choice.module, plant_params=choice.params)
    assert f'model_file:={model.resolve()}' in config.plant_args()
    args = config.composed_args(plant_on_signal=True)
    assert args[:2] == [PLANT_MODULE_OPTION, 'qg_mujoco.node']
    _, sections, on_signal = split_sections(args[2:])
    assert on_signal and f'model_file:={model.resolve()}' in dict(sections)['plant']


def test_the_default_model_is_the_papers_stage():
    choice = plant_choice('mujoco')
    assert Path(choice.model_file).name == 'paper_stage.xml' and Path(choice.model_file).is_file()
    assert 'joint' not in choice.params        # its motor names its joint


def test_the_plant_classes():
    from qg_mujoco.node import MujocoStageNode
    from qg_plant_sim.node import PlantNode
    assert plant_node_class('qg_mujoco.node') is MujocoStageNode
    assert plant_node_class('qg_plant_sim.node') is PlantNode
    assert issubclass(MujocoStageNode, PlantNode)
    with pytest.raises(SystemExit, match='no plant module'):
        plant_node_class('os')


def test_run_stack_s_plant_options():
    from qg_stack.run_stack import parse_args
    assert parse_args([]).plant == 'qg_plant_sim'
    assert parse_args(['--model', 'axis.xml']).plant == 'mujoco'      # the model alone
    assert parse_args(['--plant', 'mujoco', '--joint', 'x']).joint == 'x'


@pytest.mark.parametrize('argv, wanted', [
    (['--plant', 'qg_plant_sim', '--model', 'a.xml'], '--model: options of --plant mujoco'),
    (['--actuator', 'm', '--plant', 'qg_plant_sim'], '--actuator: options of --plant mujoco'),
    (['--plant', 'gazebo'], "invalid choice: 'gazebo'")])
def test_run_stack_refuses_model_options_without_mujoco(argv, wanted, capsys):
    from qg_stack.run_stack import parse_args
    with pytest.raises(SystemExit) as end:
        parse_args(argv)
    assert end.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert 'error:' in last and wanted in last, last
