"""The controller parameter file: the /** key (any controller name), and one reader for any key."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import yaml

from qg_tuner.parameter_file import ParameterFileError, parameter_file_text, read_parameter_file

RESULTS = {d: SimpleNamespace(tau_s=0.012, g_s_a=0.148 + 0.001 * d, method='Fig. 8',
                              relaxation='none') for d in (1, -1)}


def test_written_under_the_wildcard_and_read_back(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text(parameter_file_text(RESULTS, 'bag', comments=['closed loop: ...']))
    data = yaml.safe_load(path.read_text())
    assert list(data) == ['/**', 'controller']
    assert data['controller'] == data['/**']          # the older layout reads the same
    params = data['/**']['ros__parameters']
    assert params['mode'] == 'proposed'
    assert params['step_injection']['to_positive'] == {'tau_s': 0.012, 'g_s_a': 0.149}
    read = read_parameter_file(path)
    assert read.node == '/**' and read.mode == 'proposed'
    assert read.steps == {1: (0.012, 0.149), -1: (0.012, 0.147)}
    assert read.step_injection()['to_negative'] == {'tau_s': 0.012, 'g_s_a': 0.147}


@pytest.mark.parametrize('text, node', [
    ('controller:\n  ros__parameters:\n    step_injection:\n      to_negative: {tau_s: 0.01, g_s_a: 0.2}\n',
     'controller'),
    ('/axis_x/controller:\n  ros__parameters:\n    step_injection.to_negative.tau_s: 0.01\n'
     '    step_injection.to_negative.g_s_a: 0.2\n', '/axis_x/controller'),
    ('axis_x:\n  controller:\n    ros__parameters:\n      step_injection:\n        to_negative:\n'
     '          tau_s: 0.01\n          g_s_a: 0.2\n', 'axis_x/controller'),
])
def test_any_key_reads(tmp_path, text, node):
    path = tmp_path / 'p.yaml'
    path.write_text(text)
    read = read_parameter_file(path)
    assert read.node == node and read.steps == {-1: (0.01, 0.2)} and read.mode is None


def test_only_the_wildcard(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text(parameter_file_text(RESULTS, 'bag', node='/**'))
    assert list(yaml.safe_load(path.read_text())) == ['/**']


def test_a_named_node_and_bad_files(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text(parameter_file_text(RESULTS, 'bag', node='/axis_x/controller'))
    assert list(yaml.safe_load(path.read_text())) == ['/axis_x/controller']
    assert read_parameter_file(path, node='axis_x/controller').steps[1] == (0.012, 0.149)
    with pytest.raises(ParameterFileError, match='no step_injection parameters for node plant'):
        read_parameter_file(path, node='plant')
    path.write_text('controller:\n  ros__parameters:\n    mode: none\n')
    with pytest.raises(ParameterFileError, match='no step_injection'):
        read_parameter_file(path)
    path.write_text(': [')
    with pytest.raises(ParameterFileError, match='not YAML'):
        read_parameter_file(path)
