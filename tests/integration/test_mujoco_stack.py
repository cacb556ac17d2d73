"""run_stack on a MuJoCo stage (qg_mujoco), as a user runs it: the paper's stage
(models/paper_stage.xml) and an MJCF the project does not ship, by ``--model`` alone."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from readme import kept_graph_shell, new_terminal_env, shell_blocks, typed_lines
from ros2cli import ros2_executable, run_interrupted

from qg_bench.soak import child_pids
from qg_stack.processes import fresh_domain_id, ros_env, wait_until

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]
CASES = ('none', 'conventional', 'proposed', 'time_offset', 'time_offset_and_step')

# A user's axis: a slide in metres (not the paper's hinge), its own names, gear 3 (not 1), a
# carriage of 4300 kg (the paper's J_n / R^2 is 4112 kg), a rolling friction of 1500 N
# (2.87 Nm at the motor, not 3.4) through its own pre-rolling element (balls_x, 8 um wide).
USER_AXIS = """<mujoco model="user_axis">
  <option timestep="2e-5" integrator="implicitfast"/>
  <worldbody>
    <body name="carriage">
      <joint name="carriage_x" type="slide" axis="1 0 0" damping="27400"/>
      <geom type="box" size="0.1 0.05 0.02" mass="4300" contype="0" conaffinity="0"/>
      <body name="balls">
        <joint name="balls_x" type="slide" axis="1 0 0" stiffness="3.75e8" damping="4.4e5"
               armature="274"/>
        <geom type="box" size="0.01 0.01 0.01" mass="1e-6" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="rolling" frictionloss="1500" solreffriction="4e-5 1"
           solimpfriction="0.9999 0.9999 0.001">
      <joint joint="carriage_x" coef="1"/><joint joint="balls_x" coef="1"/>
    </fixed>
  </tendon>
  <actuator><motor name="drive" joint="carriage_x" gear="3"/></actuator>
</mujoco>
"""


def run_stack(tmp_path: Path, *options: str, timeout: float = 1500):
    out, summary_path = tmp_path / 'run', tmp_path / 'summary.json'
    result = subprocess.run(
        [sys.executable, str(REPO / 'scripts' / 'run_stack.py'), *options, '--out', str(out),
         '--json', str(summary_path)],
        env=ros_env(fresh_domain_id()), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        universal_newlines=True, timeout=timeout)
    assert result.returncode == 0, result.stdout[-4000:]
    return out, json.loads(summary_path.read_text())


def check_the_flow(out: Path, summary: dict, model_file: str) -> None:
    """The plant named, the table identified on it, every case, one process per node, and a
    proposed case cutting the inverse response by >= 50 % at every reversal, its glitch at
    most 5 % larger."""
    assert summary['plant']['name'] == 'mujoco'
    assert summary['plant']['model_file'] == model_file
    assert 'nominal model' in summary['plant']['note']
    assert summary['friction_table']['source'] == 'identified'
    assert set(CASES) <= set(summary['cases'])
    # The cases' graph (a kept graph's two nodes start after it: *_keep_running.log).
    assert sorted(p.name for p in (out / 'logs').iterdir() if 'keep_running' not in p.name) \
        == ['controller.log', 'plant.log', 'recorder.log']
    assert 'MuJoCo stage' in (out / 'logs' / 'plant.log').read_text()
    conventional = summary['cases']['conventional']['reversals']
    for name in [c for c in summary['cases'] if c.startswith('proposed')][:1]:
        for c, p in zip(conventional, summary['cases'][name]['reversals']):
            assert c['inverse_peak_um'] > 0.1, c          # an inverse response to cut
            assert p['inverse_peak_um'] <= 0.5 * c['inverse_peak_um'], (c, p)
            assert p['glitch_um'] <= 1.05 * c['glitch_um'], (c, p)


def mujoco_positions(model_file: str, currents, control_per_amp: float, metres_per_unit: float):
    """MuJoCo's own loop: the model at its initial state, each current's control held over
    Ts / timestep mj_step calls; the axis' position after each period [m]."""
    m = mujoco.MjModel.from_xml_path(model_file)
    d = mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    mujoco.mj_forward(m, d)
    n = round(1e-3 / m.opt.timestep)
    out = []
    for i in currents:
        d.ctrl[0] = float(i) * control_per_amp
        for _ in range(n):
            mujoco.mj_step(m, d)
        out.append(float(d.qpos[0]) * metres_per_unit)
    return np.array(out)


GUIDE, SECTION = 'docs/guides/mujoco.md', '## The stage as a joint, live'


def test_run_stack_on_the_paper_stage_in_mujoco_and_the_guides_joint_blocks(tmp_path):
    """The flow on the paper's MuJoCo stage, kept running as the guide's first block does; the
    guide's second block as printed with the real ros2: /joint_states at 1 kHz; Ctrl-C ends
    every node."""
    from qg_mujoco.node import paper_stage_file
    from qg_recording.bag import read_plant_diagnostics
    ros2_executable()                               # installs ros2cli, or skips with the reason
    run_block, watch_block = shell_blocks(GUIDE, SECTION)[:2]
    run_line = run_block.strip().splitlines()[0].split('#')[0].strip()
    printed = ['python', 'scripts/run_stack.py', '--plant', 'mujoco', '--keep-running']
    assert run_line.split() == printed, run_line
    out, summary_path, log_path = tmp_path / 'run', tmp_path / 'summary.json', tmp_path / 'run.log'
    with kept_graph_shell(f'{run_line} --out {out} --json {summary_path}', log_path) as (
            shell1, env, domain_id):
        summary = json.loads(summary_path.read_text())
        check_the_flow(out, summary, str(paper_stage_file()))
        # The graph's plant is MuJoCo's own loop: the case's true positions from the commands
        # it held, exactly (a later episode: the data rebuilt at the initial state).
        diagnostics = read_plant_diagnostics(summary['bags']['conventional'])
        assert diagnostics.friction_substeps_a.shape[1] == 100
        expected = mujoco_positions(str(paper_stage_file()), diagnostics.current_total_a,
                                    0.715, 1.91e-3)
        np.testing.assert_array_equal(diagnostics.position_true_m[1:], expected[:-1])

        # Shell 2, a new terminal: the block's lines one by one, the printed id for <id>.
        user_env, outputs = new_terminal_env(env), {}
        for _, command, prefix, streams in typed_lines(watch_block, domain_id):
            result = run_interrupted(['bash', '-c', f'{prefix}{command}'], user_env,
                                     15.0 if streams else 120.0, cwd=REPO)
            assert 'Traceback' not in result.stdout, (command, result.stdout)
            if not streams:
                assert result.returncode == 0, (command, result.stdout)
            outputs[command.split()[2]] = result.stdout
        [echo, hz] = outputs.values()
        assert '- x_axis' in echo and 'position:' in echo and 'effort:' in echo, echo
        rates = [float(r) for r in re.findall(r'average rate: ([\d.]+)', hz)]
        # Paced at real-time factor 1: never faster than 1 kHz; ros2 topic hz takes a core of
        # the two itself, so the graph may run below it while it measures.
        assert rates and max(rates) >= 100.0 and all(r <= 1100.0 for r in rates), hz

        children = child_pids(shell1.pid)
        assert len(children) >= 2, children               # the kept plant and controller
        os.killpg(shell1.pid, signal.SIGINT)
        assert shell1.wait(timeout=30) == 130, log_path.read_text()[-3000:]
        assert wait_until(lambda: not any(os.path.exists(f'/proc/{p}') for p in children), 5.0)
        assert 'Traceback' not in log_path.read_text()
    # Composed in one process: the same numbers.
    (tmp_path / 'composed').mkdir()
    _, composed = run_stack(tmp_path / 'composed', '--plant', 'mujoco', '--composed')
    assert composed['cases'] == summary['cases'] and composed['tuning'] == summary['tuning']


def test_run_stack_on_a_users_mjcf_by_model_alone(tmp_path):
    model = tmp_path / 'user_axis.xml'
    model.write_text(USER_AXIS)
    out, summary = run_stack(tmp_path, '--model', str(model))
    check_the_flow(out, summary, str(model))
    assert summary['plant']['joint'] == ''                 # found by the file alone
    assert 'joint carriage_x (slide), actuator drive' in (out / 'logs' / 'plant.log').read_text()


@pytest.mark.parametrize('options, wanted', [
    (['--model', '{tmp}/none.xml'], 'model_file {tmp}/none.xml: no such file'),
    (['--model', '{tmp}/bad.xml'], 'model_file {tmp}/bad.xml: XML parse error'),
    (['--model', '{tmp}/user.xml', '--joint', 'y'], "the model has no joint named 'y'"),
])
def test_a_model_run_stack_cannot_run_is_one_line_before_any_node(tmp_path, options, wanted):
    (tmp_path / 'bad.xml').write_text('<mujoco><worldbody><body></worldbody></mujoco>')
    (tmp_path / 'user.xml').write_text(USER_AXIS)
    options = [o.format(tmp=tmp_path) for o in options]
    result = subprocess.run(
        [sys.executable, str(REPO / 'scripts' / 'run_stack.py'), *options,
         '--out', str(tmp_path / 'run')], env=ros_env(fresh_domain_id()),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, universal_newlines=True, timeout=300)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert wanted.format(tmp=tmp_path) in lines[-1] and 'Traceback' not in result.stderr, lines
    assert not (tmp_path / 'run').exists()             # nothing started, nothing written


def test_the_node_refuses_a_bad_model_in_one_line(tmp_path):
    """``python -m qg_mujoco.node`` alone: a model with two actuators and no name, exit 2."""
    path = tmp_path / 'two.xml'
    path.write_text('<mujoco><worldbody><body><joint name="a" type="slide"/><geom size="0.1"/>'
                    '</body></worldbody><actuator><motor joint="a"/><motor joint="a"/>'
                    '</actuator></mujoco>')
    result = subprocess.run(
        [sys.executable, '-m', 'qg_mujoco.node', '--ros-args', '-p', f'model_file:={path}'],
        env=ros_env(fresh_domain_id()), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        universal_newlines=True, timeout=120)
    assert result.returncode == 2
    errors = [line for line in result.stderr.splitlines() if line.startswith('error:')]
    assert errors == ['error: the model has 2 actuators (#0, #1): name the stage\'s one with the '
                      'parameter actuator'], result.stderr
