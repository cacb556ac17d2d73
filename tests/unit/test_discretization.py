"""qg_controller.discretization: ZOH and Tustin bit for bit as scipy.signal.cont2discrete, and
the controller's start without scipy.signal."""

import os
import subprocess
import sys

import control
import numpy as np
import pytest
from scipy.signal import cont2discrete

from qg_common.scenario import load_scenario
from qg_controller.design import design_pid
from qg_controller.discretization import tustin_transfer_function, zoh_matrices
from qg_controller.feedforward import zoh_state_space

SCENARIOS = [os.path.join(os.path.dirname(__file__), '..', '..', 'src', 'qg_common', 'scenarios',
                          name) for name in ('default.yaml', 'experiment.yaml')]
SAMPLE_PERIODS_S = (1e-3, 5e-4, 2e-3, 1e-4)


def _nominal_state_space(model):
    J, D = model.inertia_kgm2, model.viscosity_nms_per_rad
    gain = model.lead_m_per_rad * model.torque_constant_nm_per_a
    return np.array([[0.0, 1.0], [0.0, -D / J]]), np.array([[0.0], [gain / J]])


def _scipy_tustin(num, den, sample_period_s):
    num_z, den_z, _ = cont2discrete((num, den), sample_period_s, method='bilinear')
    num_z = np.atleast_1d(np.squeeze(num_z)).astype(float)
    den_z = np.atleast_1d(np.squeeze(den_z)).astype(float)
    return num_z / den_z[0], den_z / den_z[0]


@pytest.mark.parametrize('path', SCENARIOS, ids=os.path.basename)
@pytest.mark.parametrize('sample_period_s', SAMPLE_PERIODS_S)
def test_zoh_of_the_nominal_plant_is_cont2discretes_bit_for_bit(path, sample_period_s):
    model = load_scenario(path).nominal_model
    a, b = _nominal_state_space(model)
    a_d, b_d, _, _, _ = cont2discrete((a, b, np.array([[1.0, 0.0]]), np.zeros((1, 1))),
                                      sample_period_s, method='zoh')
    ours = zoh_state_space(model, sample_period_s)
    assert np.array_equal(ours[0], a_d) and np.array_equal(ours[1], b_d)


def test_zoh_of_a_larger_system_is_cont2discretes_bit_for_bit():
    rng = np.random.default_rng(7)
    a, b = rng.normal(size=(3, 3)), rng.normal(size=(3, 2))
    a_d, b_d, _, _, _ = cont2discrete((a, b, np.eye(3), np.zeros((3, 2))), 0.01, method='zoh')
    ours = zoh_matrices(a, b, 0.01)
    assert np.array_equal(ours[0], a_d) and np.array_equal(ours[1], b_d)


@pytest.mark.parametrize('path', SCENARIOS, ids=os.path.basename)
@pytest.mark.parametrize('sample_period_s', SAMPLE_PERIODS_S)
@pytest.mark.parametrize('wc_hz', (10.0, 25.0, 60.0))
def test_tustin_pid_is_cont2discretes_bit_for_bit(path, sample_period_s, wc_hz):
    design = design_pid(load_scenario(path).nominal_model, 2.0 * np.pi * wc_hz, sample_period_s)
    num_s, den_s = [design.b2, design.b1, design.b0], [1.0, design.a1, 0.0]
    num_z, den_z = _scipy_tustin(num_s, den_s, sample_period_s)
    assert np.array_equal(design.discrete_num, num_z)
    assert np.array_equal(design.discrete_den, den_z)
    # python-control stays the textbook oracle.
    oracle = control.c2d(control.tf(num_s, den_s), sample_period_s, method='tustin')
    np.testing.assert_allclose(design.discrete_num, np.squeeze(oracle.num[0][0]), rtol=1e-9)
    np.testing.assert_allclose(design.discrete_den, np.squeeze(oracle.den[0][0]), rtol=1e-12)


@pytest.mark.parametrize('num, den', [([1.0], [2.0, 3.0]), ([1.0, 0.5], [1.0, 4.0, 3.0]),
                                      ([0.3, 2.0, 1.0, 5.0], [2.0, 1.0, 7.0, 0.5])])
def test_tustin_of_other_transfer_functions_is_cont2discretes_bit_for_bit(num, den):
    ours = tustin_transfer_function(num, den, 0.05)
    theirs = _scipy_tustin(num, den, 0.05)
    assert np.array_equal(ours[0], theirs[0]) and np.array_equal(ours[1], theirs[1])


@pytest.mark.parametrize('num, den', [([1.0], [1.0]), ([1.0, 2.0, 3.0], [1.0, 2.0]),
                                      ([1.0], [0.0, 1.0])])
def test_tustin_refuses_what_is_not_a_proper_transfer_function(num, den):
    with pytest.raises(ValueError, match='proper'):
        tustin_transfer_function(num, den, 1e-3)


def test_the_controller_node_starts_without_scipy_signal_or_matplotlib():
    pytest.importorskip('rclpy')
    loaded = subprocess.run(
        [sys.executable, '-c', 'import sys, qg_controller.node; print(sorted(m for m in '
         'sys.modules if m.startswith(("scipy.signal", "matplotlib", "control"))))'],
        capture_output=True, text=True, check=True).stdout.strip()
    assert loaded == '[]'
