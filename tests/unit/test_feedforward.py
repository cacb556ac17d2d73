"""Multirate feedforward of ref. [12]: exact ZOH model, frame equations, perfect tracking."""

import math

import numpy as np
import pytest

from qg_controller.feedforward import MultirateFeedforward, zoh_state_space
from qg_controller.reference import from_scenario as reference_from_scenario


@pytest.fixture(scope='module')
def ff(scenario):
    return MultirateFeedforward(scenario.nominal_model, scenario.sample_period_s,
                                reference_from_scenario(scenario))


def _closed_form_zoh(model, T):
    """ZOH of x'' = -a x' + b i by hand (independent of scipy)."""
    a = model.viscosity_nms_per_rad / model.inertia_kgm2
    b = model.lead_m_per_rad * model.torque_constant_nm_per_a / model.inertia_kgm2
    q = math.exp(-a * T)
    A = np.array([[1.0, (1 - q) / a], [0.0, q]])
    B = np.array([[b * (T - (1 - q) / a) / a], [b * (1 - q) / a]])
    return A, B


def test_zoh_is_exact_not_euler(scenario):
    A_d, B_d = zoh_state_space(scenario.nominal_model, scenario.sample_period_s)
    A, B = _closed_form_zoh(scenario.nominal_model, scenario.sample_period_s)
    np.testing.assert_allclose(A_d, A, rtol=1e-12)
    np.testing.assert_allclose(B_d, B, rtol=1e-9)
    assert B_d[0, 0] != 0.0          # Euler would give 0 here


def test_frame_inputs_reach_the_reference_state(scenario, ff):
    A, B = _closed_form_zoh(scenario.nominal_model, scenario.sample_period_s)
    ref = ff.reference
    for i in (0, 1, 100, 249, 250, 251, 500, 999, 1000, 1500):
        t0, t1 = 2 * i * 1e-3, 2 * (i + 1) * 1e-3
        x = np.array([ref.position_m(t0), ref.velocity_mps(t0)])
        u0, u1 = ff.current_a(2 * i), ff.current_a(2 * i + 1)
        x = A @ x + B[:, 0] * u0
        x = A @ x + B[:, 0] * u1
        assert x[0] == pytest.approx(ref.position_m(t1), abs=1e-15)
        assert x[1] == pytest.approx(ref.velocity_mps(t1), abs=1e-13)


def test_current_is_a_pure_function_of_k(ff):
    in_order = [ff.current_a(k) for k in range(40)]
    shuffled = {k: ff.current_a(k) for k in (39, 3, 0, 17, 16, 2, 1, 38)}
    for k, value in shuffled.items():
        assert value == in_order[k]
    assert ff.current_a(-1) == 0.0
    assert ff.current_a(10 ** 6) == 0.0             # reference held at rest after the end


def test_current_follows_the_continuous_inverse(scenario, ff):
    """Away from the acceleration step at t = 0, the held current is close to the ideal
    J/(R K_T) r'' + D/(R K_T) r' at the middle of its hold interval."""
    m = scenario.nominal_model
    RK = m.lead_m_per_rad * m.torque_constant_nm_per_a
    ref = ff.reference
    worst = 0.0
    peak = 0.0
    for k in range(20, 1980):
        t = (k + 0.5) * 1e-3
        ideal = (m.inertia_kgm2 * ref.acceleration_mps2(t)
                 + m.viscosity_nms_per_rad * ref.velocity_mps(t)) / RK
        worst = max(worst, abs(ff.current_a(k) - ideal))
        peak = max(peak, abs(ideal))
    assert worst < 0.01 * peak


def test_open_loop_perfect_tracking_at_frame_boundaries(scenario, ff):
    A, B = _closed_form_zoh(scenario.nominal_model, scenario.sample_period_s)
    ref = ff.reference
    x = np.zeros(2)
    worst_even = worst_odd = 0.0
    for k in range(2200):
        err = abs(ref.position_m(k * 1e-3) - x[0])
        if k % 2:
            worst_odd = max(worst_odd, err)
        else:
            worst_even = max(worst_even, err)
        x = A @ x + B[:, 0] * ff.current_a(k)
    print(f'open-loop feedforward: max |e| at even samples {worst_even:.3g} m, odd {worst_odd:.3g} m')
    assert worst_even < 1e-12
    assert worst_odd < 1e-9
