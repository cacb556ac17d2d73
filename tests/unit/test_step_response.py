"""e_us, the error caused by a unit current step: eq. (9) and the sampled loop."""

import control
import numpy as np
import pytest
from scipy.linalg import expm

from qg_controller.design import sensitivity_times_plant_tf
from qg_controller.feedback import pid_filter
from qg_tuner.step_response import (
    StepResponseError,
    continuous_model_tf,
    continuous_unit_step_error,
    unit_step_error,
)

N = 400


@pytest.fixture(scope='module')
def continuous(scenario, design, model):
    return unit_step_error(design, model, scenario.sample_period_s, N, 'continuous')


@pytest.fixture(scope='module')
def sampled(scenario, design, model):
    return unit_step_error(design, model, scenario.sample_period_s, N, 'sampled')


def test_eq9_equals_the_step_response_of_minus_sn_pn(scenario, design, model, continuous):
    times = np.arange(N) * scenario.sample_period_s
    reference = -np.squeeze(control.step_response(sensitivity_times_plant_tf(model, design),
                                                  T=times).outputs)
    peak = np.max(np.abs(reference))
    assert np.max(np.abs(continuous - reference)) <= 1e-9 * peak
    via_helper = np.squeeze(control.step_response(continuous_model_tf(design, model),
                                                  T=times).outputs)
    assert np.max(np.abs(continuous - via_helper)) <= 1e-9 * peak


def test_eq9_shape_and_sign(design, model, continuous):
    assert continuous[0] == 0.0
    assert np.all(continuous[1:] < 0.0)          # a1 > wc: e_us < 0 for every tau > 0
    assert continuous_unit_step_error(design, model, np.array([-1e-3, -1.0]))[0] == 0.0
    # Section III-B: two integrators in the loop (plant + PID) -> the step error integrates to 0
    # and decays to 0; the sampled window is long enough for both.
    assert abs(continuous[-1]) < 1e-12 * np.max(np.abs(continuous))


def test_sampled_model_is_close_to_eq9(sampled, continuous):
    peak = np.max(np.abs(continuous))
    difference = np.max(np.abs(sampled - continuous))
    print(f'max |e_us sampled - eq. (9)| = {difference:.4g} m/A = {difference / peak:.2%} of the '
          f'peak {peak:.4g} m/A')
    assert sampled[0] == 0.0
    assert difference < 0.1 * peak
    # Same shape: one negative lobe, peaks within a sample or two of each other.
    assert abs(int(np.argmin(sampled)) - int(np.argmin(continuous))) <= 2
    assert np.max(sampled) < 1e-3 * peak


def test_sampled_model_equals_a_direct_simulation_of_the_discrete_loop(scenario, design, model,
                                                                       sampled):
    """Plant: exact ZOH of P_n in (x, v); PID: the controller's own Tustin filter; r = 0."""
    period = scenario.sample_period_s
    a = model.viscosity_nms_per_rad / model.inertia_kgm2
    b = model.lead_m_per_rad * model.torque_constant_nm_per_a / model.inertia_kgm2
    block = np.zeros((3, 3))
    block[:2, :2] = [[0.0, 1.0], [0.0, -a]]
    block[:2, 2] = [0.0, b]
    phi = expm(block * period)
    A_d, B_d = phi[:2, :2], phi[:2, 2]
    pid = pid_filter(design)
    state = np.zeros(2)
    direct = np.empty(N)
    for k in range(N):
        error = -state[0]                       # e = r - x with r = 0
        direct[k] = error
        current = pid.step(error) + 1.0          # the unit step enters with sample 0
        state = A_d @ state + B_d * current
    assert np.max(np.abs(sampled - direct)) <= 1e-9 * np.max(np.abs(direct))


@pytest.mark.parametrize('kwargs, match', [
    ({'model': 'exact'}, 'step model'),
    ({'n_samples': 0}, 'n_samples'),
    ({'n_samples': 2.5}, 'n_samples'),
    ({'sample_period_s': 2e-3}, 'differs'),
    ({'sample_period_s': float('nan')}, 'sample_period_s'),
])
def test_bad_arguments_raise(scenario, design, model, kwargs, match):
    args = {'sample_period_s': scenario.sample_period_s, 'n_samples': 10, 'model': 'sampled'}
    args.update(kwargs)
    with pytest.raises(StepResponseError, match=match):
        unit_step_error(design, model, args['sample_period_s'], args['n_samples'], args['model'])
