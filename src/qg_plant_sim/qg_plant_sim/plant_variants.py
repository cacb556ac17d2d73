"""Plant variants: the simulated stage differing from the controller's design model.

The controller and the tuner are designed on the rigid model P_n of eq. (1) and on the
friction table of ``friction_model``. A real stage differs (Section V-B of the paper: the tuned
step is 1.73 A at 5 ms instead of 0.138 A at 9 ms, and the tuner had to ignore e_c after
40 ms). The variants below are the physically motivated differences, each selected and
parameterised in the scenario's ``plant`` section (units in the key names):

* inertia and viscosity other than J_n, D_n (``inertia_kgm2``, ``viscosity_nms_per_rad``):
  load on the table, lubricant temperature; already the rigid simulator;
* friction other than the table (``friction: coulomb_torque_nm``, ``shape_exponent``,
  ``pre_rolling_displacement_m``): preload and lubrication change Tc and the pre-rolling
  shape; already the rigid simulator;
* direction-dependent Tc (``friction: coulomb_torque_positive_nm / _negative_nm``):
  qg_plant_sim.friction.DirectionalRollingFriction;
* two-inertia stage (``two_inertia:``): qg_plant_sim.dynamics.TwoInertiaStageModel, with the
  linear encoder on the table and the rolling friction where it acts: the balls of the
  ball-screw nut and of the linear-guide blocks roll against the table's motion (the nut
  travels with the table, the guide blocks carry it), so that friction is evaluated on the
  table position x_t and enters the table's equation; the screw's support bearings and the
  motor bearings turn with the motor, so their share (``motor_side_friction_fraction``, 0 by
  default: the nut and guides dominate the rolling friction of such a stage) is evaluated on
  the motor position R theta_m and enters the motor's equation, with the same pre-rolling
  shape (its width read as the table-equivalent rotation R theta);
* a first-order current loop (``current_loop_time_constant_s`` tau_i): the motor current
  follows the command through 1 / (tau_i s + 1), so the torque is K_T i_a with
  tau_i i_a' = i - i_a; one more state, integrated exactly by the same ZOH (the paper
  assumes the current loop infinitely fast, Section II);
* encoder noise (``encoder_noise_std_m`` sigma, ``encoder_noise_seed``): Gaussian, added to the
  table position before the 1 nm quantisation, one draw per sample, from numpy's PCG64 seeded
  with the seed (the same seed gives the same run).

VariantStageSimulator is the ``stepping.StageStepper`` of any of them: its linear part is a
StateSpaceZohStep, the exact ZOH (``dynamics.zoh_matrices``) of the 2-, 4- or 5-state model
with inputs [i, T_table, T_motor], and its friction models act on the table and the motor side.

Rolling shortcut of a state-space part: the rigid part's test (velocity of one sign at both
ends of the period) relies on the velocity of a first-order velocity equation being monotone
under a constant input, which neither the two-inertia stage (oscillatory) nor the current lag
(two time constants) satisfies. Here instead the positions at all N substep starts and at the
period end are computed at once under the rolling friction (one (N+1) x (n+3) matrix product
of precomputed rows C Phi_h^j and C sum Phi_h^l Gamma_h). If each side's position is monotone
in its direction s over them, the friction was its rolling torque at every substep, so the N
substeps compose into the one exact ZOH step over Ts (equal to the substeps up to rounding,
tested). The shortcut is therefore exact with any linear part.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple, Union

import numpy as np

from .dynamics import RigidStageModel, TwoInertiaStageModel, zoh_matrices
from .friction import DirectionalRollingFriction
from .friction_model import FrictionModel
from .stepping import StageStepper, checked_sampling

__all__ = ['LinearPlant', 'linear_plant', 'EncoderNoise', 'StateSpaceZohStep',
           'VariantStageSimulator', 'INPUT_CURRENT', 'INPUT_TABLE_FRICTION',
           'INPUT_MOTOR_FRICTION']

StageModel = Union[RigidStageModel, TwoInertiaStageModel]

# Columns of LinearPlant.B.
INPUT_CURRENT = 0          # commanded current i [A]
INPUT_TABLE_FRICTION = 1   # friction torque acting on the table side [N m] (enters with -)
INPUT_MOTOR_FRICTION = 2   # friction torque acting on the motor side [N m] (enters with -)

_NOISE_BLOCK = 1024


@dataclass(frozen=True, eq=False)
class LinearPlant:
    """Continuous linear part of a variant: x' = A x + B [i, T_table, T_motor].

    state_names: what each state is; table_position / table_velocity / motor_position /
    lagged_current: their indices (motor_position equals table_position for the rigid stage;
    lagged_current is None without a current lag).
    """

    A: np.ndarray
    B: np.ndarray
    state_names: Tuple[str, ...]
    table_position: int
    table_velocity: int
    motor_position: int
    lagged_current: Optional[int]

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def zoh(self, period_s: float) -> Tuple[np.ndarray, np.ndarray]:
        """Exact ZOH over ``period_s`` [s] with the three inputs held: (Phi n x n, Gamma n x 3)."""
        Phi, Gamma = zoh_matrices(self.A, self.B, period_s)
        return np.asarray(Phi, dtype=float), np.asarray(Gamma, dtype=float)


def linear_plant(model: StageModel, current_loop_time_constant_s: float = 0.0) -> LinearPlant:
    """The continuous linear part of a rigid or two-inertia stage, with the current lag.

    Rigid: state [x, v]; both frictions act on the one body. Two-inertia: state
    [x_m, v_m, x_t, v_t]. With tau_i > 0 the lagged current i_a [A] is appended:
    i_a' = (i - i_a) / tau_i and the motor torque is K_T i_a; with tau_i = 0 it is K_T i.
    """
    tau = float(current_loop_time_constant_s)
    if not tau >= 0.0:
        raise ValueError(f'current_loop_time_constant_s must be >= 0, got {tau!r}')
    kt = model.torque_constant_nm_per_a
    if isinstance(model, TwoInertiaStageModel):
        A, B_tau, _, _ = model.state_space()
        b_motor, b_table = B_tau[:, 0], B_tau[:, 1]
        names = ('x_motor_m', 'v_motor_mps', 'x_table_m', 'v_table_mps')
        table_position, table_velocity, motor_position = 2, 3, 0
    elif isinstance(model, RigidStageModel):
        A, B_tau, _, _ = model.state_space()
        b_motor = b_table = B_tau[:, 0]
        names = ('x_m', 'v_mps')
        table_position, table_velocity, motor_position = 0, 1, 0
    else:
        raise TypeError(f'expected a RigidStageModel or TwoInertiaStageModel, got {model!r}')
    n = A.shape[0]
    if tau == 0.0:
        B = np.column_stack([kt * b_motor, -b_table, -b_motor])
        return LinearPlant(A, B, names, table_position, table_velocity, motor_position, None)
    A_aug = np.zeros((n + 1, n + 1))
    A_aug[:n, :n] = A
    A_aug[:n, n] = kt * b_motor
    A_aug[n, n] = -1.0 / tau
    B = np.zeros((n + 1, 3))
    B[n, INPUT_CURRENT] = 1.0 / tau
    B[:n, INPUT_TABLE_FRICTION] = -b_table
    B[:n, INPUT_MOTOR_FRICTION] = -b_motor
    return LinearPlant(A_aug, B, names + ('i_motor_a',), table_position, table_velocity,
                       motor_position, n)


class EncoderNoise:
    """Gaussian encoder noise [m]: sigma * N(0, 1) from numpy's PCG64 seeded with ``seed``,
    drawn in blocks of 1024 (so a seed always gives the same sequence)."""

    __slots__ = ('std_m', 'seed', '_rng', '_block', '_index')

    def __init__(self, std_m: float, seed: int = 0) -> None:
        if not std_m >= 0.0:
            raise ValueError(f'encoder noise std must be >= 0, got {std_m!r}')
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f'encoder noise seed must be an integer >= 0, got {seed!r}')
        self.std_m = float(std_m)
        self.seed = seed
        self._rng = np.random.Generator(np.random.PCG64(seed))
        self._block: list = []
        self._index = 0

    def draw(self) -> float:
        """The next noise sample [m]."""
        if self._index >= len(self._block):
            self._block = (self.std_m * self._rng.standard_normal(_NOISE_BLOCK)).tolist()
            self._index = 0
        value = self._block[self._index]
        self._index += 1
        return value


class StateSpaceZohStep:
    """Exact ZOH of a LinearPlant, its state a numpy vector (a ``stepping.LinearStep``).

    Starts at rest with the table and the motor at ``initial_position_m`` [m] (the screw
    unstretched, the lagged current 0).
    """

    has_motor_side = True

    def __init__(self, plant: LinearPlant, sample_period_s: float, substeps_per_sample: int,
                 initial_position_m: float) -> None:
        self.plant = plant
        n_sub = substeps_per_sample
        self._it, self._im, self._iv = plant.table_position, plant.motor_position, \
            plant.table_velocity
        self._state = np.zeros(plant.order)
        self._state[self._it] = self._state[self._im] = float(initial_position_m)
        self._current_a = 0.0
        self._drive: Optional[np.ndarray] = None   # Gamma_h i of the period, when substepped

        phi, gamma = plant.zoh(sample_period_s / n_sub)
        self._sub_phi = phi
        self._sub_gamma_i = gamma[:, INPUT_CURRENT].copy()
        self._sub_gamma_t = gamma[:, INPUT_TABLE_FRICTION].copy()
        self._sub_gamma_m = gamma[:, INPUT_MOTOR_FRICTION].copy()
        self._per_phi, self._per_gamma = plant.zoh(sample_period_s)

        # Shortcut rows: positions at substep starts j = 0..N (N: the period end) under inputs
        # held over the whole period: p_j = C Phi^j x0 + C (sum_{l<j} Phi^l) Gamma u.
        n = plant.order
        powers = np.empty((n_sub + 1, n, n))
        sums = np.empty((n_sub + 1, n, 3))
        powers[0] = np.eye(n)
        sums[0] = 0.0
        for j in range(1, n_sub + 1):
            sums[j] = sums[j - 1] + powers[j - 1] @ gamma
            powers[j] = powers[j - 1] @ phi
        self._rows_table = np.hstack([powers[:, self._it, :], sums[:, self._it, :]])
        self._rows_motor = np.hstack([powers[:, self._im, :], sums[:, self._im, :]])

    def hold_current(self, current_a: float) -> None:
        self._current_a = current_a
        self._drive = None

    def advance_substep(self, table_friction_nm: float, motor_friction_nm: float) -> float:
        drive = self._drive
        if drive is None:
            drive = self._drive = self._sub_gamma_i * self._current_a
        state = self._sub_phi @ self._state + drive
        if table_friction_nm:
            state += self._sub_gamma_t * table_friction_nm
        if motor_friction_nm:
            state += self._sub_gamma_m * motor_friction_nm
        self._state = state
        return float(state[self._it])

    @staticmethod
    def _monotone(friction: FrictionModel, positions: np.ndarray) -> bool:
        """True when the positions (from the last evaluated one on) never move against the
        friction's direction: it then stays at its rolling torque at every one of them."""
        s = friction.direction
        steps = np.diff(positions) * s
        return bool(steps.min() >= 0.0) and (positions[0] - friction.position_m) * s >= 0.0

    def advance_rolling_period(self, table: Optional[FrictionModel],
                               motor: Optional[FrictionModel]) -> bool:
        """The monotone-positions test of the module docstring."""
        table_nm = table.rolling_torque_nm(table.direction) if table is not None else 0.0
        motor_nm = motor.rolling_torque_nm(motor.direction) if motor is not None else 0.0
        state = self._state
        u = np.array([self._current_a, table_nm, motor_nm])
        z = np.concatenate([state, u])
        ok = self._monotone(table, self._rows_table @ z) if table is not None else True
        if ok and motor is not None:
            ok = self._monotone(motor, self._rows_motor @ z)
        if ok:
            self._state = self._per_phi @ state + self._per_gamma @ u
        return ok

    @property
    def state(self) -> np.ndarray:
        """The state vector (names in plant.state_names); the stepping replaces it, never
        writes into it."""
        return self._state

    @property
    def table_position_m(self) -> float:
        return float(self._state[self._it])

    @property
    def table_velocity_mps(self) -> float:
        return float(self._state[self._iv])

    @property
    def motor_position_m(self) -> float:
        return float(self._state[self._im])

    @property
    def current_a(self) -> float:
        """The current of the period (the command held)."""
        return self._current_a


class VariantStageSimulator(StageStepper):
    """Ball-screw stage with any plant variant, stepped once per control period.

    Same interface as BallScrewSimulator (both are ``stepping.StageStepper``): position_m /
    velocity_mps are the table's (what the linear encoder sees), friction_torque_nm and
    last_period_friction_nm the total friction of both sides [N m]. Also motor_position_m
    (R theta_m), motor_current_a (the lagged current; the command without a lag), state.

    The stage starts at rest at initial_position_m (the screw unstretched, the lagged
    current 0), every friction model in its rolling region having last moved in
    initial_friction_direction.
    """

    __slots__ = ('model', 'plant', 'current_loop_time_constant_s', '_shown_friction', '_zoh_step')

    def __init__(self, model: StageModel, *, coulomb_torque_positive_nm: Optional[float] = None,
                 coulomb_torque_negative_nm: Optional[float] = None,
                 pre_rolling_displacement_m: Optional[float] = None,
                 shape_exponent: Optional[float] = None, motor_side_friction_fraction: float = 0.0,
                 table_friction: Optional[FrictionModel] = None,
                 motor_friction: Optional[FrictionModel] = None,
                 current_loop_time_constant_s: float = 0.0, substeps_per_sample: int = 100,
                 sample_period_s: float = 1e-3, encoder_resolution_m: float = 1e-9,
                 encoder_noise_std_m: float = 0.0, encoder_noise_seed: int = 0,
                 initial_position_m: float = 0.0, initial_friction_direction: int = -1,
                 rolling_shortcut: bool = True) -> None:
        """The friction: ``table_friction`` and ``motor_friction`` (FrictionModel objects at
        rest at initial_position_m, each side's share; None: none on that side), or the
        Maxwell-slip parameters Tc_pos, Tc_neg [N m] (the total, split between the sides by
        motor_side_friction_fraction in [0, 1]; it must be 0 for a rigid model), d_pr [m],
        shape exponent n. tau_i [s] >= 0; N substeps; Ts [s]; encoder resolution [m/count];
        noise sigma [m] >= 0 and seed; initial position [m] and friction direction (+1 / -1).
        """
        n_sub, period_s, _ = checked_sampling(substeps_per_sample, sample_period_s,
                                              encoder_resolution_m)
        fraction = float(motor_side_friction_fraction)
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f'motor_side_friction_fraction must be in [0, 1], got {fraction!r}')
        if fraction > 0.0 and not isinstance(model, TwoInertiaStageModel):
            raise ValueError('motor_side_friction_fraction needs a two-inertia model')
        if initial_friction_direction not in (1, -1):
            raise ValueError(f'initial_friction_direction must be +1 or -1, '
                             f'got {initial_friction_direction!r}')
        maxwell_slip = (coulomb_torque_positive_nm, coulomb_torque_negative_nm,
                        pre_rolling_displacement_m, shape_exponent)
        if table_friction is None and motor_friction is None:
            if None in maxwell_slip:
                raise TypeError('give table_friction / motor_friction, or coulomb_torque_positive_nm, '
                                'coulomb_torque_negative_nm, pre_rolling_displacement_m and '
                                'shape_exponent')

            def side(share: float) -> DirectionalRollingFriction:
                return DirectionalRollingFriction(
                    share * coulomb_torque_positive_nm, share * coulomb_torque_negative_nm,
                    pre_rolling_displacement_m, shape_exponent, initial_position_m,
                    initial_friction_direction)

            table_friction, motor_friction = side(1.0 - fraction), side(fraction)
        elif maxwell_slip != (None, None, None, None) or fraction > 0.0:
            raise TypeError('give table_friction / motor_friction or the Maxwell-slip '
                            'parameters and motor_side_friction_fraction, not both')
        if motor_friction is not None and not motor_friction.is_frictionless \
                and not isinstance(model, TwoInertiaStageModel):
            raise ValueError('a motor-side friction needs a two-inertia model')
        self.model = model
        self.plant = plant = linear_plant(model, current_loop_time_constant_s)
        self.current_loop_time_constant_s = float(current_loop_time_constant_s)
        # A side without friction has nothing to evaluate or check.
        table = None if table_friction is None or table_friction.is_frictionless else table_friction
        motor = None if motor_friction is None or motor_friction.is_frictionless else motor_friction
        # The friction object shown as ``friction``: the table side (all of it by default).
        self._shown_friction = table or motor or table_friction or motor_friction
        noise = (EncoderNoise(encoder_noise_std_m, encoder_noise_seed).draw
                 if encoder_noise_std_m > 0.0 else None)
        self._zoh_step = StateSpaceZohStep(plant, period_s, n_sub, initial_position_m)
        super().__init__(self._zoh_step, table, motor, substeps_per_sample=substeps_per_sample,
                         sample_period_s=sample_period_s, encoder_resolution_m=encoder_resolution_m,
                         rolling_shortcut=rolling_shortcut, encoder_noise=noise)

    # -- outputs of a variant ---------------------------------------------------------
    @property
    def motor_position_m(self) -> float:
        """Motor position R theta_m [m] (the table position for a rigid model)."""
        return self._zoh_step.motor_position_m

    @property
    def motor_current_a(self) -> float:
        """Current producing the torque [A]: the lagged i_a, or the last command without a lag."""
        index = self.plant.lagged_current
        return float(self._zoh_step.state[index]) if index is not None else self._zoh_step.current_a

    @property
    def state(self) -> np.ndarray:
        """A copy of the state vector (names in plant.state_names)."""
        return self._zoh_step.state.copy()

    @property
    def friction(self) -> FrictionModel:
        """The table-side friction state (the motor side's when all of it is there)."""
        return self._shown_friction
