"""Rigid stage model of eq. (1) and its exact ZOH discretisation."""

import math

import numpy as np
import pytest

from qg_plant_sim.dynamics import RigidStageModel

R, KT, J, D = 1.91e-3, 0.715, 0.015, 0.1
MODEL = RigidStageModel(lead_m_per_rad=R, torque_constant_nm_per_a=KT, inertia_kgm2=J,
                        viscosity_nms_per_rad=D)
A_POLE = D / J


def phi_k(z, k):
    """phi_k(z) = sum_j z^j / (j + k)!: e.g. phi_1 = (e^z - 1)/z, without cancellation."""
    return sum(z ** j / math.factorial(j + k) for j in range(40))


def closed_form_zoh(period):
    e = math.exp(-A_POLE * period)
    phi = np.array([[1.0, (1.0 - e) / A_POLE], [0.0, e]])
    gamma = (R / J) * np.array([(period - (1.0 - e) / A_POLE) / A_POLE, (1.0 - e) / A_POLE])
    return phi, gamma


def test_state_space():
    A, B, C, Dm = MODEL.state_space()
    assert np.array_equal(A, [[0.0, 1.0], [0.0, -A_POLE]])
    assert np.allclose(B, [[0.0], [R / J]], rtol=1e-15)
    assert np.array_equal(C, [[1.0, 0.0]]) and np.array_equal(Dm, [[0.0]])


@pytest.mark.parametrize('period', [1e-5, 1e-3, 0.05])
def test_zoh_equals_closed_form(period):
    phi, gamma = MODEL.zoh(period)
    assert phi.shape == (2, 2) and gamma.shape == (2,)
    z = -A_POLE * period
    # Cancellation-free closed form: Phi_xv = T phi_1, Gamma = (R/J) [T^2 phi_2, T phi_1].
    assert phi[0, 0] == 1.0 and phi[1, 0] == 0.0
    assert phi[0, 1] == pytest.approx(period * phi_k(z, 1), rel=1e-13)
    assert phi[1, 1] == pytest.approx(math.exp(z), rel=1e-14)
    assert gamma[0] == pytest.approx((R / J) * period ** 2 * phi_k(z, 2), rel=1e-12)
    assert gamma[1] == pytest.approx((R / J) * period * phi_k(z, 1), rel=1e-13)
    # The textbook form (loses digits to cancellation at small a T).
    phi_c, gamma_c = closed_form_zoh(period)
    assert np.allclose(phi, phi_c, rtol=1e-10, atol=0.0)
    assert np.allclose(gamma, gamma_c, rtol=1e-6, atol=0.0)


def test_discrete_step_response_equals_continuous_step_response_at_samples():
    period, current = 1e-3, 2.5
    phi, gamma = MODEL.zoh(period)
    state = np.zeros(2)
    for k in range(1, 2001):
        state = phi @ state + gamma * (KT * current)
        t = k * period
        exact = (R * KT / D) * (t - (1.0 - math.exp(-A_POLE * t)) / A_POLE) * current
        assert state[0] == pytest.approx(exact, rel=1e-10, abs=1e-18)
    t = 2000 * period
    assert state[1] == pytest.approx((R * KT / D) * (1.0 - math.exp(-A_POLE * t)) * current,
                                     rel=1e-10)


def test_transfer_function_frequency_response():
    tf = MODEL.transfer_function()
    for w in np.logspace(-1, 4, 25):
        s = 1j * w
        assert complex(tf(s)) == pytest.approx(R * KT / (J * s ** 2 + D * s), rel=1e-12)
    # Poles 0 and -D/J.
    assert np.allclose(np.sort(tf.poles().real), [-A_POLE, 0.0])


def test_rejects_nonpositive_parameters():
    with pytest.raises(ValueError):
        RigidStageModel(R, KT, 0.0, D)
    with pytest.raises(ValueError):
        MODEL.zoh(0.0)
