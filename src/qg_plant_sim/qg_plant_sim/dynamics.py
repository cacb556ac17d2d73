"""Linear part of the ball-screw stage: the rigid model of eq. (1).

Kept apart from the stepping (simulator.py), Drake style: this module only
describes the system and its exact discretisations.

In table coordinates x = R theta, J theta'' + D theta' = tau gives

    x'' = (R / J) tau - (D / J) x',    tau = K_T i - T_rf  [N m],

with state [x [m], v [m/s]] and input tau [N m]. From current i [A] to
position x [m] (no friction) this is P_n(s) = R K_T / (J s^2 + D s), eq. (1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import numpy as np
from scipy.signal import cont2discrete

__all__ = ['RigidStageModel']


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
        if not period_s > 0.0:
            raise ValueError(f'period_s must be > 0, got {period_s!r}')
        Phi, Gamma, _, _, _ = cont2discrete(self.state_space(), period_s, method='zoh')
        return np.asarray(Phi, dtype=float), np.asarray(Gamma, dtype=float).reshape(2)
