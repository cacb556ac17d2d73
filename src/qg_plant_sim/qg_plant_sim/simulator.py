"""The rigid ball-screw stage of eq. (1) with rolling friction, stepped by ``stepping``.

:class:`RigidZohStep` is the exact ZOH of the rigid linear part in plain Python floats (no
numpy per step); :class:`BallScrewSimulator` is the ``StageStepper`` of it with one friction
model, the default scenario's plant.

Rolling shortcut of the rigid part: in the rolling region in direction s, if the velocity at
the start of the period and the velocity at its end computed with the one-step Ts ZOH (torque
K_T i - T_roll(s)) both have sign s, then the velocity, monotone under a constant input, keeps
sign s over the whole period: the position moves monotonically in direction s.
"""

from __future__ import annotations

from typing import Optional

from .dynamics import RigidStageModel
from .friction import RollingFriction
from .friction_model import FrictionModel
from .stepping import StageStepper, checked_sampling

__all__ = ['RigidZohStep', 'BallScrewSimulator']


class RigidZohStep:
    """Exact ZOH of the rigid stage, state [x m, v m/s] as floats (a ``stepping.LinearStep``).

    Phi_xx = 1 and Phi_vx = 0 for this plant, so only the other four entries are kept, for the
    substep h = Ts / N and for the whole period Ts. The motor torque is K_T i.
    """

    has_motor_side = False

    __slots__ = ('_torque_constant', '_x', '_v', '_drive',
                 '_sub_phi_xv', '_sub_phi_vv', '_sub_gamma_x', '_sub_gamma_v',
                 '_per_phi_xv', '_per_phi_vv', '_per_gamma_x', '_per_gamma_v')

    def __init__(self, model: RigidStageModel, sample_period_s: float, substeps_per_sample: int,
                 initial_position_m: float) -> None:
        self._torque_constant = float(model.torque_constant_nm_per_a)
        self._x = float(initial_position_m)
        self._v = 0.0
        self._drive = 0.0
        phi, gamma = model.zoh(sample_period_s / substeps_per_sample)
        self._sub_phi_xv, self._sub_phi_vv = float(phi[0, 1]), float(phi[1, 1])
        self._sub_gamma_x, self._sub_gamma_v = float(gamma[0]), float(gamma[1])
        phi, gamma = model.zoh(sample_period_s)
        self._per_phi_xv, self._per_phi_vv = float(phi[0, 1]), float(phi[1, 1])
        self._per_gamma_x, self._per_gamma_v = float(gamma[0]), float(gamma[1])

    def hold_current(self, current_a: float) -> None:
        self._drive = self._torque_constant * current_a

    def advance_substep(self, table_friction_nm: float, motor_friction_nm: float) -> float:
        torque = self._drive - table_friction_nm
        x, v = self._x, self._v
        self._x = x = x + self._sub_phi_xv * v + self._sub_gamma_x * torque
        self._v = self._sub_phi_vv * v + self._sub_gamma_v * torque
        return x

    def advance_rolling_period(self, table: Optional[FrictionModel],
                               motor: Optional[FrictionModel]) -> bool:
        """The velocity test of the module docstring (``motor`` is always None here)."""
        s = table.direction
        v = self._v
        if v * s > 0.0:
            torque = self._drive - table.rolling_torque_nm(s)
            v_end = self._per_phi_vv * v + self._per_gamma_v * torque
            if v_end * s > 0.0:
                self._x = self._x + self._per_phi_xv * v + self._per_gamma_x * torque
                self._v = v_end
                return True
        return False

    @property
    def table_position_m(self) -> float:
        return self._x

    @property
    def table_velocity_mps(self) -> float:
        return self._v

    @property
    def motor_position_m(self) -> float:
        return self._x


class BallScrewSimulator(StageStepper):
    """Ball-screw stage of eq. (1) with rolling friction, stepped once per control period.

    Units: position [m], velocity [m/s], current [A], torque [N m], time [s].
    Sign convention: friction opposes motion, J theta'' + D theta' = K_T i - T_rf.
    The stage starts at rest at ``initial_position_m``, in the rolling region
    having last moved in ``initial_friction_direction`` (+1 or -1).
    """

    __slots__ = ('model',)

    def __init__(self, model: RigidStageModel, *, coulomb_torque_nm: Optional[float] = None,
                 pre_rolling_displacement_m: Optional[float] = None,
                 shape_exponent: Optional[float] = None,
                 friction: Optional[FrictionModel] = None,
                 substeps_per_sample: int = 100, sample_period_s: float = 1e-3,
                 encoder_resolution_m: float = 1e-9, initial_position_m: float = 0.0,
                 initial_friction_direction: int = -1, rolling_shortcut: bool = True) -> None:
        """Build the plant.

        model: linear part (R, K_T, J, D). The friction: ``friction``, any FrictionModel at
        rest at ``initial_position_m``, or the Maxwell-slip model of coulomb_torque_nm Tc
        [N m] (0 disables friction), pre_rolling_displacement_m d_pr [m] and shape_exponent
        n [-]. substeps_per_sample N; sample_period_s Ts [s]; encoder_resolution_m
        [m/count]; rolling_shortcut enables the exact one-step update in the rolling region.
        """
        n_sub, period_s, _ = checked_sampling(substeps_per_sample, sample_period_s,
                                              encoder_resolution_m)
        maxwell_slip = (coulomb_torque_nm, pre_rolling_displacement_m, shape_exponent)
        if friction is None:
            if None in maxwell_slip:
                raise TypeError('give friction, or coulomb_torque_nm, pre_rolling_displacement_m '
                                'and shape_exponent')
            friction = RollingFriction(coulomb_torque_nm, pre_rolling_displacement_m,
                                       shape_exponent, initial_position_m,
                                       initial_friction_direction)
        elif maxwell_slip != (None, None, None):
            raise TypeError('give friction or the Maxwell-slip parameters, not both')
        self.model = model
        super().__init__(RigidZohStep(model, period_s, n_sub, initial_position_m), friction, None,
                         substeps_per_sample=substeps_per_sample, sample_period_s=sample_period_s,
                         encoder_resolution_m=encoder_resolution_m,
                         rolling_shortcut=rolling_shortcut)
