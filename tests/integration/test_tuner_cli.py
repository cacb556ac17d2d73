"""The tuner command on bags from another writer, on bad bags, and live to a running controller;
its parameter file loaded by a renamed, namespaced controller."""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip('rclpy')
pytestmark = pytest.mark.integration   # starts node processes over DDS

from graph_probe import GraphProbe  # noqa: E402

from qg_common.scenario import load_scenario  # noqa: E402
from qg_recording.axis_recording import AxisRecording  # noqa: E402
from qg_recording.bag_types import ENCODER_SAMPLE_TYPE  # noqa: E402
from qg_recording.bag_writing import write_messages, write_tracking_error_bag  # noqa: E402
from qg_stack.closed_loop import simulate  # noqa: E402
from qg_stack.processes import get_node_parameters, ros_params  # noqa: E402
from qg_tuner.parameter_file import read_parameter_file  # noqa: E402
from qg_tuner.tune_recording import loop_from_scenario, tune_recording  # noqa: E402


@pytest.fixture(scope='module')
def scenario():
    return load_scenario()


@pytest.fixture(scope='module')
def conventional(scenario):
    return simulate(scenario, 'conventional')


@pytest.fixture
def good_bag(tmp_path, scenario, conventional):
    """e_c of the conventional compensation, written by rosbags' Writer (not by qg's recorder)."""
    return write_tracking_error_bag(tmp_path / 'conventional', conventional, 'conventional',
                                    scenario.sample_period_s)


def tune(args, env=None, tmp_path=None):
    return subprocess.run([sys.executable, '-m', 'qg_tuner.cli', *map(str, args)], env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, universal_newlines=True,
                          timeout=120, cwd=tmp_path)


def test_tunes_a_bag_from_another_writer(tmp_path, good_bag, scenario, conventional):
    out = tmp_path / 'step.yaml'
    result = tune([good_bag, '--output', out, '--dry-run'], tmp_path=tmp_path)
    assert result.returncode == 0, result.stderr
    assert 'dry run: nothing published' in result.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ['conventional', 'step.yaml']
    params = read_parameter_file(out)
    assert params.mode == 'proposed' and params.node == '/**'
    expected = tune_recording(AxisRecording(t_s=conventional.t_s, reference_m=conventional.reference_m,
                                        error_m=conventional.error_m), loop_from_scenario(scenario))
    for direction in (1, -1):
        assert params.steps[direction] == (expected.results[direction].tau_s,
                                           expected.results[direction].g_s_a)
    # the older layout is still there for its readers
    assert yaml.safe_load(out.read_text())['controller']['ros__parameters']['mode'] == 'proposed'


def bad_bags(tmp_path: Path, good_bag: Path, scenario, conventional) -> dict:
    bags = {}
    mcap = next(good_bag.glob('*.mcap'))
    truncated = tmp_path / 'truncated'
    truncated.mkdir()
    data = mcap.read_bytes()
    (truncated / 'cut.mcap').write_bytes(data[:len(data) // 2])
    bags['truncated'] = truncated / 'cut.mcap'
    bags['not a bag'] = tmp_path / 'notes.txt'
    bags['not a bag'].write_text('this is not a bag\n')
    bags['no /tracking_error'] = write_messages(tmp_path / 'other', [], topic='/encoder',
                                                msgtype=ENCODER_SAMPLE_TYPE)
    bags['no reversal'] = write_tracking_error_bag(tmp_path / 'short', conventional, 'conventional',
                                                   scenario.sample_period_s, steps=400)
    error_with_nan = conventional.error_m.copy()
    error_with_nan[700] = np.nan
    nan = replace(conventional, error_m=error_with_nan)
    bags['NaN'] = write_tracking_error_bag(tmp_path / 'nan', nan, 'conventional',
                                           scenario.sample_period_s)
    return bags


def test_bad_bags_give_one_line_and_publish_nothing(tmp_path, good_bag, scenario, conventional,
                                                    ros_processes):
    probe = GraphProbe(ros_processes.domain_id, subscribe_step_injection=True)
    try:
        for name, bag in bad_bags(tmp_path, good_bag, scenario, conventional).items():
            result = tune([bag, '--output', tmp_path / 'out.yaml', '--wait-s', '1'],
                          env=ros_processes.env, tmp_path=tmp_path)
            assert result.returncode == 2, (name, result.stdout, result.stderr)
            lines = result.stderr.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith('error: '), (name, result.stderr)
            assert 'Traceback' not in result.stderr + result.stdout
            assert not (tmp_path / 'out.yaml').exists(), name
        probe.spin_until(lambda: False, timeout=1.0)
        assert probe.step_injections == []
    finally:
        probe.close()


def test_publishes_to_a_running_controller(tmp_path, good_bag, ros_processes):
    controller = ros_processes.start('qg_controller.node', *ros_params(mode='proposed'))
    probe = GraphProbe(ros_processes.domain_id)
    try:
        assert probe.wait_for_controller(), controller.log()
        # --min-subscribers: one controller is not the two asked (a recorder too): exit 4
        short = tune([good_bag, '--output', tmp_path / 'two.yaml', '--require-subscriber',
                      '--min-subscribers', '2', '--wait-s', '3'], env=ros_processes.env,
                     tmp_path=tmp_path)
        assert short.returncode == 4, short.stdout + short.stderr
        # (the controller's subscription seen or not yet: the command waited for two)
        assert re.search(r'\b[01] of 2 subscriber\(s\) on /step_injection within 3 s', short.stderr)
        result = tune([good_bag, '--output', tmp_path / 'step.yaml', '--require-subscriber',
                       '--wait-s', '20'], env=ros_processes.env, tmp_path=tmp_path)
        assert result.returncode == 0, result.stdout + result.stderr
        assert 'published on /step_injection' in result.stdout
        params = read_parameter_file(tmp_path / 'step.yaml').step_injection()
        names = {f'step_injection.{d}.{f}': params[d][f]
                 for d in ('to_positive', 'to_negative') for f in ('tau_s', 'g_s_a')}
        assert probe.spin_until(lambda: probe.controller_parameters(list(names)) == names,
                                timeout=20.0), probe.controller_parameters(list(names))
    finally:
        probe.close()
    assert controller.alive()


def test_a_renamed_namespaced_controller_loads_the_parameter_file(tmp_path, good_bag,
                                                                 ros_processes):
    """The /** key: a controller named /axis_x/x_controller gets the tuned step from the file."""
    out = tmp_path / 'step.yaml'
    result = tune([good_bag, '--output', out, '--dry-run', '--node', '/**'], tmp_path=tmp_path)
    assert result.returncode == 0, result.stderr
    assert list(yaml.safe_load(out.read_text())) == ['/**']
    steps = read_parameter_file(out).step_injection()
    controller = ros_processes.start('qg_controller.node', '--ros-args', '-r', '__ns:=/axis_x',
                                     '-r', '__node:=x_controller', '--params-file', str(out))
    probe = GraphProbe(ros_processes.domain_id)
    try:
        # Its topics are under /axis_x: ask its parameter service (waited for) directly.
        names = {f'step_injection.{d}.{f}': steps[d][f]
                 for d in ('to_positive', 'to_negative') for f in ('tau_s', 'g_s_a')}
        names['mode'] = 'proposed'
        got = get_node_parameters(probe.node, probe.executor, list(names),
                                  target='/axis_x/x_controller', timeout_s=20.0)
        assert got == names, (got, controller.log())
    finally:
        probe.close()
    assert controller.alive()
