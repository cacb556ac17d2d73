"""Pole-placement PID of eq. (6), its Tustin filter, and the integral relations of Section III-B."""

import math

import control
import numpy as np
import pytest
from scipy.signal import lfilter

from qg_common.scenario import NominalModel
from qg_controller.design import (
    DesignError,
    closed_loop_characteristic_polynomial,
    design_pid,
    discrete_feedback_tf,
    feedback_tf,
    nominal_plant_tf,
    sensitivity_times_plant_tf,
)
from qg_controller.feedback import DiscreteFilter, FilterError, pid_filter


def _constants(model):
    return (model.inertia_kgm2, model.viscosity_nms_per_rad,
            model.lead_m_per_rad * model.torque_constant_nm_per_a)


def _tf_coeffs(sys):
    return (np.atleast_1d(np.squeeze(sys.num[0][0])), np.atleast_1d(np.squeeze(sys.den[0][0])))


def test_wc_is_2pi_25(design):
    assert design.wc_rad_s == pytest.approx(2.0 * math.pi * 25.0, rel=1e-15)


def test_coefficients_equal_the_closed_forms(model, design):
    J, D, RK = _constants(model)
    wc = design.wc_rad_s
    a1 = 4.0 * wc - D / J
    assert design.a1 == pytest.approx(a1, rel=1e-12)
    assert design.b0 == pytest.approx(J * wc ** 4 / RK, rel=1e-12)
    assert design.b1 == pytest.approx(4.0 * J * wc ** 3 / RK, rel=1e-12)
    assert design.b2 == pytest.approx((6.0 * J * wc ** 2 - D * a1) / RK, rel=1e-12)


def test_closed_loop_polynomial_from_python_control_is_quadruple_pole(model, design):
    J, _, _ = _constants(model)
    loop = feedback_tf(design) * nominal_plant_tf(model)       # C_FB P_n
    num, den = _tf_coeffs(loop)
    characteristic = np.polyadd(den, num)                       # 1 + L = 0, unity feedback
    characteristic = characteristic / characteristic[0] * J     # same scaling as J (s + wc)^4
    expected = J * np.poly([-design.wc_rad_s] * 4)
    assert characteristic.shape == expected.shape
    scale = np.max(np.abs(expected))
    assert np.max(np.abs(characteristic - expected)) / scale < 1e-9
    # The module's own polynomial agrees too.
    own = closed_loop_characteristic_polynomial(model, design)
    assert np.max(np.abs(own - expected)) / scale < 1e-9
    # And the feedback poles: a quadruple root is only found to ~eps^(1/4) relative.
    poles = control.poles(control.feedback(nominal_plant_tf(model), feedback_tf(design)))
    assert len(poles) == 4
    assert np.max(np.abs(poles + design.wc_rad_s)) < 1e-3 * design.wc_rad_s


def test_pid_gains_reproduce_the_rational_form(design):
    C = feedback_tf(design)
    for s in (1j * 1.0, 1j * 157.0, 2.0 + 30j, 1e3 + 1e3j, -50.0 + 5j):
        pid = design.kp + design.ki / s + design.kd * s / (1.0 + design.T_f_s * s)
        assert complex(C(s)) == pytest.approx(pid, rel=1e-12)
    assert design.T_f_s == pytest.approx(1.0 / design.a1)


def test_discrete_coefficients_are_tustin_of_c_fb(design):
    reference = control.c2d(feedback_tf(design), design.sample_period_s, 'tustin')
    num, den = _tf_coeffs(reference)
    num, den = num / den[0], den / den[0]
    np.testing.assert_allclose(design.discrete_num, num, rtol=1e-12)
    np.testing.assert_allclose(design.discrete_den, den, rtol=1e-12, atol=1e-15)
    assert design.discrete_den[0] == 1.0
    # Tustin keeps the integrator at z = 1 and maps -a1 to a stable real pole.
    poles = np.roots(design.discrete_den)
    assert np.min(np.abs(poles - 1.0)) < 1e-12
    assert np.all(np.abs(poles) <= 1.0 + 1e-12)


def test_sensitivity_times_plant_is_eq_8(model, design):
    J, _, RK = _constants(model)
    wc = design.wc_rad_s
    SP = sensitivity_times_plant_tf(model, design)
    via_feedback = control.feedback(nominal_plant_tf(model), feedback_tf(design))
    for w in (0.3, 6.28, 100.0, 157.0, 1e3, 1e4):
        s = 1j * w
        eq8 = RK / J * (s ** 2 + design.a1 * s) / (s + wc) ** 4
        assert complex(SP(s)) == pytest.approx(eq8, rel=1e-9)
        assert complex(via_feedback(s)) == pytest.approx(eq8, rel=1e-7)


def test_describe_is_one_line(design):
    text = design.describe()
    assert '\n' not in text and 'kp=' in text and 'T_f=' in text


def test_bad_design_inputs_raise():
    model = NominalModel(1.91e-3, 0.715, 0.015, 0.1)
    with pytest.raises(DesignError):
        design_pid(model, float('nan'), 1e-3)
    with pytest.raises(DesignError):
        design_pid(model, 157.0, 0.0)
    with pytest.raises(DesignError):       # 4 wc < D/J: a1 < 0, no proper PID
        design_pid(NominalModel(1.91e-3, 0.715, 0.015, 100.0), 157.0, 1e-3)


# -- the discrete filter ---------------------------------------------------------------------

def _run(filt, u):
    return np.array([filt.step(float(v)) for v in u])


def test_filter_matches_c2d_forced_response(design):
    Ts = design.sample_period_s
    reference = control.c2d(feedback_tf(design), Ts, 'tustin')
    n = 400
    T = np.arange(n) * Ts
    for u in (np.r_[1.0, np.zeros(n - 1)],                     # unit pulse (Kronecker)
              np.ones(n),                                        # unit step
              np.sin(2 * np.pi * 7.0 * T) * 1e-6):              # a micrometre sine
        expected = control.forced_response(reference, T, u).outputs
        got = _run(pid_filter(design), u)
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * np.max(np.abs(expected)))


def test_filter_impulse_response_matches_python_control(design):
    Ts = design.sample_period_s
    reference = control.c2d(feedback_tf(design), Ts, 'tustin')
    T = np.arange(300) * Ts
    expected = control.impulse_response(reference, T).outputs * Ts   # python-control: area 1
    got = _run(pid_filter(design), np.r_[1.0, np.zeros(299)])
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-6)


def test_filter_general_order_matches_lfilter():
    rng = np.random.default_rng(1)
    num = [0.2, -0.1, 0.05, 0.01]
    den = [2.0, -1.0, 0.3, -0.05]                      # not normalized on purpose
    u = rng.standard_normal(500)
    np.testing.assert_allclose(_run(DiscreteFilter(num, den), u), lfilter(num, den, u),
                               rtol=1e-12, atol=1e-12)
    # strictly proper (shorter numerator) and static gain
    np.testing.assert_allclose(_run(DiscreteFilter([0.5], [1.0, -0.5]), u),
                               lfilter([0.0, 0.5], [1.0, -0.5], u), rtol=1e-12, atol=1e-12)
    assert DiscreteFilter([3.0], [2.0]).step(2.0) == 3.0


def test_filter_state_copy_and_reset(design):
    f = pid_filter(design)
    for v in (1e-6, -2e-6, 3e-6):
        f.step(v)
    twin = f.copy()
    saved = f.state
    a = [f.step(1e-6) for _ in range(5)]
    b = [twin.step(1e-6) for _ in range(5)]
    assert a == b
    f.set_state(saved)
    assert [f.step(1e-6) for _ in range(5)] == a
    f.reset()
    assert f.state == (0.0, 0.0)
    assert f.step(0.0) == 0.0


def test_filter_rejects_bad_coefficients():
    with pytest.raises(FilterError):
        DiscreteFilter([1.0, 2.0, 3.0], [1.0, 0.5])
    with pytest.raises(FilterError):
        DiscreteFilter([1.0], [0.0])
    with pytest.raises(FilterError):
        DiscreteFilter([float('nan')], [1.0, 0.5])


# -- Section III-B: integrators and input disturbances ---------------------------------------

def test_continuous_impulse_disturbance_error_integrates_to_zero(model, design):
    SP = sensitivity_times_plant_tf(model, design)
    T = np.linspace(0.0, 0.4, 40001)                   # 60 time constants of 1/wc, 10 us steps
    e = -control.impulse_response(SP, T).outputs       # e = -S_n P_n d, d = delta [A s]
    integral = np.trapezoid(e, T)
    assert abs(integral) < 1e-6 * np.trapezoid(np.abs(e), T)
    # ... while the error itself is not zero: a positive lobe and a negative lobe.
    assert e.min() < 0.0 < e.max()


def test_continuous_step_disturbance_error_vanishes_but_not_its_integral(model, design):
    J, _, RK = _constants(model)
    SP = sensitivity_times_plant_tf(model, design)
    T = np.linspace(0.0, 0.4, 40001)
    e = -control.step_response(SP, T).outputs          # unit step of current [A]
    assert abs(e[-1]) < 1e-9 * np.max(np.abs(e))       # lim e_s = 0 (i >= 1)
    # One integrator only: the integral is -(S_n P_n / s)(0) = -R K_T a1 / (J wc^4) != 0.
    expected = -RK * design.a1 / (J * design.wc_rad_s ** 4)
    assert np.trapezoid(e, T) == pytest.approx(expected, rel=1e-5)
    # The step error is eq. (9): e_us = -(RK/J) e^{-wc t} (t^2/2 + (a1 - wc) t^3 / 6).
    wc = design.wc_rad_s
    eq9 = -RK / J * np.exp(-wc * T) * (T ** 2 / 2 + (design.a1 - wc) * T ** 3 / 6)
    np.testing.assert_allclose(e, eq9, atol=1e-9 * np.max(np.abs(eq9)))


def _sampled_loop(model, design):
    """Discrete S P of the sampled-data loop: ZOH plant, Tustin PID, disturbance at the input."""
    P_d = control.c2d(nominal_plant_tf(model), design.sample_period_s, 'zoh')
    return control.feedback(P_d, discrete_feedback_tf(design))


def test_discrete_pulse_disturbance_error_sums_to_zero(model, design):
    SP_d = _sampled_loop(model, design)
    n = 2000
    T = np.arange(n) * design.sample_period_s
    pulse = np.r_[1.0, np.zeros(n - 1)]                # one sample of 1 A held by the ZOH
    e = -control.forced_response(SP_d, T, pulse).outputs
    assert abs(np.sum(e)) < 1e-6 * np.sum(np.abs(e))
    assert e.min() < 0.0 < e.max()
    step = -control.forced_response(SP_d, T, np.ones(n)).outputs
    assert abs(step[-1]) < 1e-9 * np.max(np.abs(step))
