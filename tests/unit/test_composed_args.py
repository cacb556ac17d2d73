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
    common, sections, on_signal = split_sections(args)
    own = dict(sections)
    assert on_signal
    assert common[0] == '--ros-args' and '__ns:=/cell_2' in common and common[-1] == '--'
    assert [role for role, _ in sections] == ['recorder', 'controller', 'plant']
    assert own['plant'] == config.plant_args() and 'mode:=realtime' in own['plant']
    assert own['controller'] == config.controller_args()
    assert 'stop_after_steps:=99' in own['controller'] and 'stop_after_steps:=100' in own['plant']
    assert own['recorder'] == config.recorder_args()


def test_without_a_bag_there_is_no_recorder_and_the_plant_does_not_wait():
    common, sections, on_signal = split_sections(GraphConfig(steps=5).composed_args())
    assert [role for role, _ in sections] == ['controller', 'plant'] and not on_signal
    assert PLANT_ON_SIGNAL not in common


def test_the_axes_of_an_xy_stage_each_have_their_controller_and_plant_in_order():
    args = ['--ros-args', '--', '--node', 'recorder', '-p', 'r:=1']
    for axis in ('x', 'y'):
        args += ['--node', 'controller', '--ros-args', '-r', f'__ns:=/{axis}',
                 '--node', 'plant', '--ros-args', '-r', f'__ns:=/{axis}']
    common, sections, _ = split_sections(args)
    assert common == ['--ros-args', '--']
    assert [role for role, _ in sections] == ['recorder', 'controller', 'plant', 'controller',
                                              'plant']
    assert sections[3][1] == ['--ros-args', '-r', '__ns:=/y']


@pytest.mark.parametrize('args', [['--node', 'plant'], ['--node', 'tuner', '--node', 'plant'],
                                  ['--node'],
                                  ['--node', 'controller', '--node', 'plant', '--node', 'plant'],
                                  ['--node', 'recorder', '--node', 'recorder',
                                   '--node', 'controller', '--node', 'plant']])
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
    # Several plants in one process: each by its name in the graph.
    xy = FinishedProcess(0, '[INFO] [1.5] [x.plant]: lockstep: 10 steps\n'
                            '[INFO] [1.5] [y.plant]: lockstep: 12 steps\n'
                            f'{EXIT_CODES_LINE} recorder=0 x.controller=0 y.controller=3 '
                            'x.plant=0 y.plant=0\n')
    assert RoleView(xy, 'y.controller').returncode == 3
    assert RoleView(xy, 'x.plant').returncode == 0
    assert '10 steps' in RoleView(xy, 'x.plant').log()
    assert '12 steps' not in RoleView(xy, 'x.plant').log()
    # An error at start: no exit codes line, every role has the process's code.
    assert RoleView(FinishedProcess(2, 'error: bad scenario\n'), 'plant').returncode == 2


class SpinRecorder:
    """An executor that records the waits it was asked for."""

    def __init__(self) -> None:
        self.waits = []

    def spin_once(self, timeout_sec):
        self.waits.append(timeout_sec)


class LoopOf:
    """A plant whose loop waits ``waits`` in turn, then returns ``code``; ``trace`` the order."""

    def __init__(self, name, waits, code, trace) -> None:
        self.name, self.waits, self.code, self.trace = name, waits, code, trace

    def steps(self):
        for wait in self.waits:
            self.trace.append(self.name)
            yield wait
        return self.code


def test_several_plants_loops_run_in_turn_on_one_executor_each_to_its_end():
    from qg_stack.composed import run_plants
    trace, executor = [], SpinRecorder()
    x, y = LoopOf('x', [0.05, 0.05, 0.05], 0, trace), LoopOf('y', [0.02], 3, trace)
    codes = run_plants(executor, [x, y])
    assert codes == {x: 0, y: 3}
    # one spin per turn, as long as the shortest wait asked; each loop resumed after each spin
    assert executor.waits == [0.02, 0.05, 0.05]
    assert trace == ['x', 'y', 'x', 'x']
    one, alone = SpinRecorder(), LoopOf('x', [0.05, 0.02], 0, [])
    assert run_plants(one, [alone]) == {alone: 0} and one.waits == [0.05, 0.02]
