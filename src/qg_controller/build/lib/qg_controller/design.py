"""Feedback design of eq. (6): a PID with pseudo-derivative placed by pole placement.

    C_FB(s) = kp + ki/s + kd s/(1 + T_f s) = (b2 s^2 + b1 s + b0) / (s^2 + a1 s)

maps the tracking error e = r - x [m] to a current [A]; so kp is in A/m, ki in A/(m s),
kd in A s/m and T_f in s. The gains are chosen so that the continuous closed loop with the
nominal plant P_n(s) = R K_T / (J_n s^2 + D_n s) of eq. (1) has a quadruple pole at -wc:

    (J s^2 + D s)(s^2 + a1 s) + R K_T (b2 s^2 + b1 s + b0) = J (s + wc)^4

solved as a linear (Sylvester-type) system, then discretized by Tustin over Ts. The tuner
builds its e_us model (eqs. 7-9) from the same functions, so there is one design only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Tuple

import numpy as np

if TYPE_CHECKING:  # python-control is imported where its transfer functions are built
    import control

from qg_common.scenario import NominalModel, Scenario

from .discretization import tustin_transfer_function
from .errors import DesignError

__all__ = [
    'DesignError', 'PidDesign', 'design_pid', 'design_from_scenario', 'nominal_plant_tf',
    'feedback_tf', 'discrete_feedback_tf', 'sensitivity_times_plant_tf',
    'closed_loop_characteristic_polynomial', 'solve_diophantine',
]


@dataclass(frozen=True)
class PidDesign:
    """A pole-placement PID of eq. (6) and its Tustin discretization.

    Continuous form: kp [A/m], ki [A/(m s)], kd [A s/m], T_f_s [s]; rational form
    (b2 s^2 + b1 s + b0)/(s^2 + a1 s) with a1 [1/s], b2 [A/m], b1 [A/(m s)], b0 [A/(m s^2)].
    wc_rad_s: the quadruple closed-loop pole is at -wc. Discrete form: C(z) = num(z)/den(z),
    coefficients in descending powers of z, den[0] == 1, for sample period sample_period_s.
    """

    kp: float
    ki: float
    kd: float
    T_f_s: float
    a1: float
    b0: float
    b1: float
    b2: float
    wc_rad_s: float
    sample_period_s: float
    discrete_num: Tuple[float, ...]
    discrete_den: Tuple[float, ...]

    @property
    def wc(self) -> float:
        """Alias of wc_rad_s [rad/s]."""
        return self.wc_rad_s

    def describe(self) -> str:
        """One line for the log."""
        return (f'PID by pole placement (4 x -{self.wc_rad_s:.4g} rad/s, '
                f'{self.wc_rad_s / (2.0 * math.pi):.4g} Hz), Tustin Ts={self.sample_period_s:g} s: '
                f'kp={self.kp:.6g} A/m, ki={self.ki:.6g} A/(m s), kd={self.kd:.6g} A s/m, '
                f'T_f={self.T_f_s:.6g} s')


def nominal_plant_tf(nominal_model: NominalModel) -> 'control.TransferFunction':
    """P_n(s) = R K_T / (J_n s^2 + D_n s) of eq. (1): current [A] to position [m]."""
    import control
    gain = nominal_model.lead_m_per_rad * nominal_model.torque_constant_nm_per_a
    return control.tf([gain], [nominal_model.inertia_kgm2, nominal_model.viscosity_nms_per_rad, 0.0])


def solve_diophantine(nominal_model: NominalModel, wc_rad_s: float) -> Tuple[float, float, float, float]:
    """(a1, b0, b1, b2) such that A(s) L(s) + B(s) P(s) = J (s + wc)^4.

    A = J s^2 + D s, B = R K_T, L = s^2 + a1 s (monic, integrator imposed: l0 = 0),
    P = b2 s^2 + b1 s + b0. Matching the coefficients of s^3..s^0 is linear in the unknowns;
    each column of the matrix is the coefficient vector of the polynomial an unknown multiplies.
    """
    J = nominal_model.inertia_kgm2
    D = nominal_model.viscosity_nms_per_rad
    B = nominal_model.lead_m_per_rad * nominal_model.torque_constant_nm_per_a
    A = np.array([J, D, 0.0])                       # descending powers of s

    def coeffs(poly: np.ndarray) -> np.ndarray:     # pad to degree 4, descending
        return np.concatenate([np.zeros(5 - len(poly)), poly])

    columns = [
        coeffs(np.polymul(A, [1.0, 0.0])),          # a1 multiplies A(s) s
        coeffs(np.array([B])),                      # b0 multiplies B
        coeffs(np.array([B, 0.0])),                 # b1 multiplies B s
        coeffs(np.array([B, 0.0, 0.0])),            # b2 multiplies B s^2
    ]
    sylvester = np.column_stack(columns)
    target = J * np.poly([-wc_rad_s] * 4)            # J (s + wc)^4
    known = coeffs(np.polymul(A, [1.0, 0.0, 0.0]))  # the monic s^2 of L times A
    rhs = target - known
    # Row 0 (s^4) is J = J for every solution; the unknowns fix rows s^3..s^0.
    matrix = sylvester[1:, :]
    try:
        a1, b0, b1, b2 = np.linalg.solve(matrix, rhs[1:])
    except np.linalg.LinAlgError:
        raise DesignError('pole placement: singular Diophantine system') from None
    residual = sylvester @ np.array([a1, b0, b1, b2]) + known - target
    if not np.allclose(residual, 0.0, atol=1e-9 * float(np.max(np.abs(target)))):
        raise DesignError('pole placement: Diophantine system has no exact solution')
    return float(a1), float(b0), float(b1), float(b2)


def design_pid(nominal_model: NominalModel, wc_rad_s: float, sample_period_s: float) -> PidDesign:
    """Design the PID of eq. (6) for a quadruple closed-loop pole at -wc [rad/s], Tustin over Ts [s]."""
    for name, value in (('wc_rad_s', wc_rad_s), ('sample_period_s', sample_period_s)):
        if not (math.isfinite(value) and value > 0.0):
            raise DesignError(f'{name} must be finite and > 0, got {value!r}')
    a1, b0, b1, b2 = solve_diophantine(nominal_model, wc_rad_s)
    if a1 <= 0.0:
        # T_f = 1/a1 must be a positive time constant: wc too low for this D/J.
        raise DesignError(f'pole placement gives a1={a1:.6g} <= 0 (wc too small for D/J); '
                          'no proper PID with positive T_f')
    # (b2 s^2 + b1 s + b0)/(s^2 + a1 s) = kp + ki/s + kd s/(1 + T_f s) with T_f = 1/a1.
    T_f = 1.0 / a1
    ki = b0 / a1
    kp = (b1 - ki) / a1
    kd = (b2 - kp) / a1
    # python-control's c2d gives the same (tested); importing it costs the controller and the
    # tuner about 1 s of start-up, so only the functions returning its transfer functions do.
    num, den = tustin_transfer_function([b2, b1, b0], [1.0, a1, 0.0], sample_period_s)
    return PidDesign(kp=kp, ki=ki, kd=kd, T_f_s=T_f, a1=a1, b0=b0, b1=b1, b2=b2,
                     wc_rad_s=float(wc_rad_s), sample_period_s=float(sample_period_s),
                     discrete_num=tuple(float(c) for c in num),
                     discrete_den=tuple(float(c) for c in den))


def design_from_scenario(scenario: Scenario) -> PidDesign:
    """design_pid with the scenario's nominal model, wc and Ts."""
    return design_pid(scenario.nominal_model, scenario.controller.closed_loop_pole_rad_s,
                      scenario.sample_period_s)


def feedback_tf(design: PidDesign) -> 'control.TransferFunction':
    """Continuous C_FB(s) of eq. (6): error [m] to current [A]."""
    import control
    return control.tf([design.b2, design.b1, design.b0], [1.0, design.a1, 0.0])


def discrete_feedback_tf(design: PidDesign) -> 'control.TransferFunction':
    """Tustin C_FB(z) over design.sample_period_s: error [m] to current [A]."""
    import control
    return control.tf(list(design.discrete_num), list(design.discrete_den), design.sample_period_s)


def closed_loop_characteristic_polynomial(nominal_model: NominalModel, design: PidDesign) -> np.ndarray:
    """(J s^2 + D s)(s^2 + a1 s) + R K_T (b2 s^2 + b1 s + b0), descending powers of s."""
    A = [nominal_model.inertia_kgm2, nominal_model.viscosity_nms_per_rad, 0.0]
    B = nominal_model.lead_m_per_rad * nominal_model.torque_constant_nm_per_a
    return np.polyadd(np.polymul(A, [1.0, design.a1, 0.0]),
                      B * np.array([design.b2, design.b1, design.b0]))


def sensitivity_times_plant_tf(nominal_model: NominalModel, design: PidDesign) -> 'control.TransferFunction':
    """S_n P_n = P_n/(1 + C_FB P_n) of eq. (8): input-disturbance current [A] to position [m].

    Built from polynomials so the cancellation is exact:
    R K_T (s^2 + a1 s) / [(J s^2 + D s)(s^2 + a1 s) + R K_T (b2 s^2 + b1 s + b0)],
    which is (R K_T / J)(s^2 + a1 s)/(s + wc)^4 for the pole-placement design. The error due to
    an input disturbance d is e = -S_n P_n d (e = r - x).
    """
    import control
    B = nominal_model.lead_m_per_rad * nominal_model.torque_constant_nm_per_a
    return control.tf(B * np.array([1.0, design.a1, 0.0]),
                      closed_loop_characteristic_polynomial(nominal_model, design))
