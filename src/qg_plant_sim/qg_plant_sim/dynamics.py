"""Linear part of the ball-screw stage: the rigid model of eq. (1), and the two-inertia variant.

Kept apart from the stepping (``stepping``), Drake style: this module only
describes the system and its exact discretisations (``zoh_matrices``).

In table coordinates x = R theta, J theta'' + D theta' = tau gives

    x'' = (R / J) tau - (D / J) x',    tau = K_T i - T_rf  [N m],

with state [x [m], v [m/s]] and input tau [N m]. From current i [A] to
position x [m] (no friction) this is P_n(s) = R K_T / (J s^2 + D s), eq. (1).

TwoInertiaStageModel (a plant variant, ref. [11] of the paper): the motor side (rotor,
coupling, screw; J_m, D_m) and the table side (table mass M as J_t = M R^2; linear guides D_t)
coupled by the axial / torsional stiffness k and damping c of the screw, nut and support
bearings, both in table coordinates x_m = R theta_m, x_t = x:

    x_m'' = (R / J_m) tau_m - (D_m / J_m) x_m' - (k / J_m)(x_m - x_t) - (c / J_m)(x_m' - x_t')
    x_t'' = (R / J_t) tau_t - (D_t / J_t) x_t' + (k / J_t)(x_m - x_t) + (c / J_t)(x_m' - x_t')

with state [x_m, v_m, x_t, v_t] [m, m/s] and inputs the torques on each side [N m]:
tau_m = K_T i - T_rf,motor (support bearings), tau_t = -T_rf,table (nut and guides). The
encoder is the linear encoder on the table: output x_t. Undamped, the pole pair is at
w_r = sqrt(k (J_m + J_t) / (J_m J_t)) and motor torque -> motor angle has its zero pair at
w_ar = sqrt(k / J_t); as k -> inf it becomes eq. (1) with J = J_m + J_t, D = D_m + D_t.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Tuple

import numpy as np

if TYPE_CHECKING:  # python-control is imported where a transfer function is built
    import control
# scipy.linalg, not scipy.signal: the plant node starts without scipy.signal's seconds of imports.
from scipy.linalg import expm

__all__ = ['zoh_matrices', 'RigidStageModel', 'TwoInertiaStageModel']


def zoh_matrices(A: np.ndarray, B: np.ndarray, period_s: float) -> Tuple[np.ndarray, np.ndarray]:
    """Exact ZOH of x' = A x + B u over ``period_s`` [s], u held: (Phi, Gamma).

    exp([[A, B], [0, 0]] period_s) = [[Phi, Gamma], [0, I]]: the computation of
    scipy.signal.cont2discrete(..., method='zoh'), operation for operation (the same
    bits, tested), and Phi and Gamma are views of that one matrix as there.
    """
    if not period_s > 0.0:
        raise ValueError(f'period_s must be > 0, got {period_s!r}')
    n, m = A.shape[0], B.shape[1]
    augmented = np.vstack((np.hstack((A, B)), np.hstack((np.zeros((m, n)), np.zeros((m, m))))))
    upper = expm(period_s * augmented)[:n, :]
    return upper[:, 0:n], upper[:, n:]


@dataclass(frozen=True)
class RigidStageModel:
    """Rigid ball-screw stage of eq. (1).

    lead_m_per_rad: R, rotation-to-translation ratio [m/rad].
    torque_constant_nm_per_a: K_T [N m/A].
    inertia_kgm2: J, total inertia at the motor shaft [kg m^2].
    viscosity_nms_per_rad: D, total viscous coefficient [N m s/rad].
    """

    lead_m_per_rad: float
    torque_constant_nm_per_a: float
    inertia_kgm2: float
    viscosity_nms_per_rad: float

    def __post_init__(self) -> None:
        for name in ('lead_m_per_rad', 'torque_constant_nm_per_a', 'inertia_kgm2',
                     'viscosity_nms_per_rad'):
            value = getattr(self, name)
            if not value > 0.0:
                raise ValueError(f'{name} must be > 0, got {value!r}')

    @property
    def viscous_pole_rad_s(self) -> float:
        """a = D / J [1/s]: the plant's poles are 0 and -a."""
        return self.viscosity_nms_per_rad / self.inertia_kgm2

    @property
    def torque_gain_mps2_per_nm(self) -> float:
        """b = R / J [(m/s^2)/(N m)]: table acceleration per shaft torque."""
        return self.lead_m_per_rad / self.inertia_kgm2

    def state_space(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Continuous (A, B, C, D): state [x m, v m/s], input torque [N m], output x [m]."""
        a = self.viscous_pole_rad_s
        b = self.torque_gain_mps2_per_nm
        A = np.array([[0.0, 1.0], [0.0, -a]])
        B = np.array([[0.0], [b]])
        C = np.array([[1.0, 0.0]])
        D = np.zeros((1, 1))
        return A, B, C, D

    def transfer_function(self) -> 'control.TransferFunction':
        """python-control TF of eq. (1): current i [A] -> position x [m]."""
        import control  # imported here: only design code and tests need it

        return control.tf([self.lead_m_per_rad * self.torque_constant_nm_per_a],
                          [self.inertia_kgm2, self.viscosity_nms_per_rad, 0.0])

    def zoh(self, period_s: float) -> Tuple[np.ndarray, np.ndarray]:
        """Exact ZOH discretisation over ``period_s`` [s] with the torque [N m] held.

        Returns (Phi 2x2, Gamma shape (2,)) with [x, v]_{k+1} = Phi [x, v]_k + Gamma tau_k.
        """
        A, B, _, _ = self.state_space()
        Phi, Gamma = zoh_matrices(A, B, period_s)
        return np.asarray(Phi, dtype=float), np.asarray(Gamma, dtype=float).reshape(2)


@dataclass(frozen=True)
class TwoInertiaStageModel:
    """Two-inertia ball-screw stage (module docstring), all at the motor shaft.

    lead_m_per_rad R [m/rad], torque_constant_nm_per_a K_T [N m/A], motor_inertia_kgm2 J_m,
    table_inertia_kgm2 J_t [kg m^2], stiffness_nm_per_rad k [N m/rad] > 0,
    damping_nms_per_rad c, motor_viscosity_nms_per_rad D_m, table_viscosity_nms_per_rad D_t
    [N m s/rad] >= 0.
    """

    lead_m_per_rad: float
    torque_constant_nm_per_a: float
    motor_inertia_kgm2: float
    table_inertia_kgm2: float
    stiffness_nm_per_rad: float
    damping_nms_per_rad: float = 0.0
    motor_viscosity_nms_per_rad: float = 0.0
    table_viscosity_nms_per_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ('lead_m_per_rad', 'torque_constant_nm_per_a', 'motor_inertia_kgm2',
                     'table_inertia_kgm2', 'stiffness_nm_per_rad'):
            value = getattr(self, name)
            if not value > 0.0:
                raise ValueError(f'{name} must be > 0, got {value!r}')
        for name in ('damping_nms_per_rad', 'motor_viscosity_nms_per_rad',
                     'table_viscosity_nms_per_rad'):
            value = getattr(self, name)
            if not value >= 0.0:
                raise ValueError(f'{name} must be >= 0, got {value!r}')

    # The rigid-body view (what eq. (1) sees at low frequency).
    @property
    def inertia_kgm2(self) -> float:
        """J = J_m + J_t [kg m^2]."""
        return self.motor_inertia_kgm2 + self.table_inertia_kgm2

    @property
    def viscosity_nms_per_rad(self) -> float:
        """D = D_m + D_t [N m s/rad]."""
        return self.motor_viscosity_nms_per_rad + self.table_viscosity_nms_per_rad

    @property
    def anti_resonance_rad_s(self) -> float:
        """w_ar = sqrt(k / J_t) [rad/s] (undamped)."""
        return math.sqrt(self.stiffness_nm_per_rad / self.table_inertia_kgm2)

    @property
    def resonance_rad_s(self) -> float:
        """w_r = sqrt(k (J_m + J_t) / (J_m J_t)) [rad/s] (undamped)."""
        jm, jt = self.motor_inertia_kgm2, self.table_inertia_kgm2
        return math.sqrt(self.stiffness_nm_per_rad * (jm + jt) / (jm * jt))

    def state_space(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Continuous (A 4x4, B 4x2, C 1x4, D 1x2): state [x_m, v_m, x_t, v_t] [m, m/s],
        inputs [tau_m, tau_t] [N m] (motor side, table side), output x_t [m]."""
        r = self.lead_m_per_rad
        jm, jt = self.motor_inertia_kgm2, self.table_inertia_kgm2
        k, c = self.stiffness_nm_per_rad, self.damping_nms_per_rad
        dm, dt = self.motor_viscosity_nms_per_rad, self.table_viscosity_nms_per_rad
        A = np.array([
            [0.0, 1.0, 0.0, 0.0],
            [-k / jm, -(dm + c) / jm, k / jm, c / jm],
            [0.0, 0.0, 0.0, 1.0],
            [k / jt, c / jt, -k / jt, -(dt + c) / jt],
        ])
        B = np.array([[0.0, 0.0], [r / jm, 0.0], [0.0, 0.0], [0.0, r / jt]])
        C = np.array([[0.0, 0.0, 1.0, 0.0]])
        D = np.zeros((1, 2))
        return A, B, C, D

    def transfer_function(self, output: str = 'table') -> 'control.TransferFunction':
        """python-control TF from current i [A] to the table position x_t (``'table'``, the
        linear encoder) or to the motor position R theta_m (``'motor'``) [m]."""
        import control  # imported here: only design code and tests need it

        if output not in ('table', 'motor'):
            raise ValueError(f"output must be 'table' or 'motor', got {output!r}")
        A, B, _, _ = self.state_space()
        C = np.array([[0.0, 0.0, 1.0, 0.0]]) if output == 'table' else np.array([[1.0, 0.0, 0.0, 0.0]])
        ss = control.ss(A, B[:, :1] * self.torque_constant_nm_per_a, C, np.zeros((1, 1)))
        return control.ss2tf(ss)

    def zoh(self, period_s: float) -> Tuple[np.ndarray, np.ndarray]:
        """Exact ZOH over ``period_s`` [s] with both torques held: (Phi 4x4, Gamma 4x2)."""
        A, B, _, _ = self.state_space()
        Phi, Gamma = zoh_matrices(A, B, period_s)
        return np.asarray(Phi, dtype=float), np.asarray(Gamma, dtype=float)
