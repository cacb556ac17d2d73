"""The composed graph's command line (qg_stack.composed.split_sections, GraphConfig.composed_args)
and each node's exit code read back from the process's last line (qg_stack.graph.RoleView)."""

from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from qg_stack.composed import split_sections  # noqa: E402
from qg_stack.graph import EXIT_CODES_LINE, PLANT_ON_SIGNAL, GraphConfig, RoleView  # noqa: E402
from qg_stack.processes import with_namespace  # noqa: E402


def test_each_node_gets_its_own_section_and_the_namespace_is_every_nodes():
    config = GraphConfig(steps=100, bag=Path('/tmp/bag'), plant_mode='realtime')
    args = with_namespace(config.composed_args(plant_on_signal=True), 'cell_2')
    common, own, on_signal = split_sections(args)
    assert on_signal
    assert common[0] == '--ros-args' and '__ns:=/cell_2' in common and common[-1] == '--'
    assert list(own) == ['recorder', 'controller', 'plant']
    assert own['plant'] == config.plant_args() and 'mode:=realtime' in own['plant']
    assert own['controller'] == config.controller_args()
    assert 'stop_after_steps:=99' in own['controller'] and 'stop_after_steps:=100' in own['plant']
    assert own['recorder'] == config.recorder_args()


def test_without_a_bag_there_is_no_recorder_and_the_plant_does_not_wait():
    common, own, on_signal = split_sections(GraphConfig(steps=5).composed_args())
    assert list(own) == ['controller', 'plant'] and not on_signal
    assert PLANT_ON_SIGNAL not in common


@pytest.mark.parametrize('args', [['--node', 'plant'], ['--node', 'tuner', '--node', 'plant'],
                                  ['--node']])
def test_a_graph_without_controller_or_with_an_unknown_node_is_refused(args):
    with pytest.raises(SystemExit):
        split_sections(args)


class FinishedProcess:
    name, log_path, pid = 'graph', Path('/dev/null'), 1

    def __init__(self, code, text):
        self.returncode, self.text = code, text

    def log(self):
        return self.text

    def alive(self):
        return False


def test_each_role_has_its_own_exit_code_and_log_lines():
    text = ('[INFO] [1.5] [plant]: lockstep: 10 steps\n'
            '[ERROR] [1.6] [ns.controller]: following error |e| = 2 mm\n'
            f'{EXIT_CODES_LINE} recorder=0 controller=4 plant=0\n')
    process = FinishedProcess(4, text)
    views = {role: RoleView(process, role) for role in ('plant', 'controller', 'recorder')}
    assert {role: v.returncode for role, v in views.items()} == \
        {'plant': 0, 'controller': 4, 'recorder': 0}
    assert 'lockstep' in views['plant'].log() and 'following' not in views['plant'].log()
    assert 'following error' in views['controller'].log()
    assert EXIT_CODES_LINE in views['recorder'].log()
    # An error at start: no exit codes line, every role has the process's code.
    assert RoleView(FinishedProcess(2, 'error: bad scenario\n'), 'plant').returncode == 2
