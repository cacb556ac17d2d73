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

VariantStageSimulator steps any of them with the structure of BallScrewSimulator: the
commanded current held over Ts, N substeps of h = Ts / N, the friction evaluated at the start
of each substep on the plant's own positions and held over it, the linear part advanced by its
exact ZOH (scipy cont2discrete of the 2-, 4- or 5-state model, inputs [i, T_table, T_motor]).

Rolling shortcut, kept exact for every variant: BallScrewSimulator's test (velocity of one sign
at both ends of the period) relies on the velocity of a first-order velocity equation being
monotone under a constant input, which neither the two-inertia stage (oscillatory) nor the
current lag (two time constants) satisfies. Here instead, when every friction part is in its
rolling region, the positions at all N substep starts and at the period end are computed at
once under the saturated friction (one (N+1) x (n+3) matrix product of precomputed rows
C Phi_h^j and C sum Phi_h^l Gamma_h). If each part's position is monotone in its direction s
over them, the friction was s Tc at every substep, so the N substeps compose into the one
exact ZOH step over Ts (equal to the substeps up to rounding, tested); otherwise the period is
stepped substep by substep. The shortcut is therefore exact with any linear part.
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass
from typing import Optional, Tuple, Union

import numpy as np
from scipy.signal import cont2discrete

from .dynamics import RigidStageModel, TwoInertiaStageModel
from .friction import DirectionalRollingFriction

__all__ = ['LinearPlant', 'linear_plant', 'EncoderNoise', 'VariantStageSimulator',
           'INPUT_CURRENT', 'INPUT_TABLE_FRICTION', 'INPUT_MOTOR_FRICTION']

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
        if not period_s > 0.0:
            raise ValueError(f'period_s must be > 0, got {period_s!r}')
        n = self.order
        C = np.zeros((1, n))
        C[0, self.table_position] = 1.0
        Phi, Gamma, _, _, _ = cont2discrete((self.A, self.B, C, np.zeros((1, 3))), period_s,
                                            method='zoh')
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


class VariantStageSimulator:
    """Ball-screw stage with any plant variant, stepped once per control period.

    Same interface as BallScrewSimulator (step, position_m, velocity_mps, encoder_counts,
    encoder_position_m, last_period_friction_nm, friction, ...): position_m / velocity_mps are
    the table's (what the linear encoder sees), friction_torque_nm and
    last_period_friction_nm the total friction of both sides [N m]. Also motor_position_m
    (R theta_m), motor_current_a (the lagged current; the command without a lag), state.

    The stage starts at rest at initial_position_m (the screw unstretched, the lagged
    current 0), every friction part in its rolling region having last moved in
    initial_friction_direction.
    """

    def __init__(self, model: StageModel, *, coulomb_torque_positive_nm: float,
                 coulomb_torque_negative_nm: float, pre_rolling_displacement_m: float,
                 shape_exponent: float, motor_side_friction_fraction: float = 0.0,
                 current_loop_time_constant_s: float = 0.0, substeps_per_sample: int = 100,
                 sample_period_s: float = 1e-3, encoder_resolution_m: float = 1e-9,
                 encoder_noise_std_m: float = 0.0, encoder_noise_seed: int = 0,
                 initial_position_m: float = 0.0, initial_friction_direction: int = -1,
                 rolling_shortcut: bool = True) -> None:
        """Tc_pos, Tc_neg [N m] (the total, split between the sides by
        motor_side_friction_fraction in [0, 1]; it must be 0 for a rigid model), d_pr [m],
        shape exponent n; tau_i [s] >= 0; N substeps; Ts [s]; encoder resolution [m/count];
        noise sigma [m] >= 0 and seed; initial position [m] and friction direction (+1 / -1).
        """
        if isinstance(substeps_per_sample, bool) or int(substeps_per_sample) != substeps_per_sample \
                or substeps_per_sample < 1:
            raise ValueError(f'substeps_per_sample must be an integer >= 1, '
                             f'got {substeps_per_sample!r}')
        if not sample_period_s > 0.0:
            raise ValueError(f'sample_period_s must be > 0, got {sample_period_s!r}')
        if not encoder_resolution_m > 0.0:
            raise ValueError(f'encoder_resolution_m must be > 0, got {encoder_resolution_m!r}')
        fraction = float(motor_side_friction_fraction)
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f'motor_side_friction_fraction must be in [0, 1], got {fraction!r}')
        if fraction > 0.0 and not isinstance(model, TwoInertiaStageModel):
            raise ValueError('motor_side_friction_fraction needs a two-inertia model')
        if initial_friction_direction not in (1, -1):
            raise ValueError(f'initial_friction_direction must be +1 or -1, '
                             f'got {initial_friction_direction!r}')
        self.model = model
        self.sample_period_s = float(sample_period_s)
        self.substeps_per_sample = n_sub = int(substeps_per_sample)
        self.encoder_resolution_m = float(encoder_resolution_m)
        self.rolling_shortcut = bool(rolling_shortcut)
        #: Number of periods taken by the rolling shortcut (diagnostics).
        self.rolling_shortcut_steps = 0
        self.plant = plant = linear_plant(model, current_loop_time_constant_s)
        self.current_loop_time_constant_s = float(current_loop_time_constant_s)

        def part(share: float) -> Optional[DirectionalRollingFriction]:
            pos, neg = share * coulomb_torque_positive_nm, share * coulomb_torque_negative_nm
            if pos == 0.0 and neg == 0.0:
                return None   # no friction on this side: nothing to evaluate or check
            return DirectionalRollingFriction(pos, neg, pre_rolling_displacement_m,
                                              shape_exponent, initial_position_m,
                                              initial_friction_direction)

        self._table_friction = part(1.0 - fraction)
        self._motor_friction = part(fraction)
        # The friction object shown as ``friction``: the table side (all of it by default).
        self._shown_friction = self._table_friction or self._motor_friction or \
            DirectionalRollingFriction(0.0, 0.0, pre_rolling_displacement_m, shape_exponent,
                                       initial_position_m, initial_friction_direction)
        self._it, self._im = plant.table_position, plant.motor_position
        self._iv = plant.table_velocity
        self._state = np.zeros(plant.order)
        self._state[self._it] = self._state[self._im] = float(initial_position_m)
        self._step_index = 0
        self._last_command = 0.0

        phi, gamma = plant.zoh(self.sample_period_s / n_sub)
        self._sub_phi = phi
        self._sub_gamma_i = gamma[:, INPUT_CURRENT].copy()
        self._sub_gamma_t = gamma[:, INPUT_TABLE_FRICTION].copy()
        self._sub_gamma_m = gamma[:, INPUT_MOTOR_FRICTION].copy()
        self._per_phi, self._per_gamma = plant.zoh(self.sample_period_s)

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

        self._noise = (EncoderNoise(encoder_noise_std_m, encoder_noise_seed)
                       if encoder_noise_std_m > 0.0 else None)
        self._noise_m = self._noise.draw() if self._noise is not None else 0.0

        self._friction_buf = array('d', [self.friction_torque_nm]) * n_sub
        self._rolling_fill = None   # total rolling friction to fill the buffer with, lazily

    # -- friction parts -----------------------------------------------------------
    def _rolling_inputs(self) -> Optional[Tuple[float, float]]:
        """(T_table, T_motor) when every friction part is rolling, else None."""
        ft = fm = 0.0
        table, motor = self._table_friction, self._motor_friction
        if table is not None:
            if not table.is_rolling:
                return None
            ft = table.rolling_torque_nm(table.symmetric._direction)
        if motor is not None:
            if not motor.is_rolling:
                return None
            fm = motor.rolling_torque_nm(motor.symmetric._direction)
        return ft, fm

    @staticmethod
    def _monotone(friction: Optional[DirectionalRollingFriction], positions: np.ndarray) -> bool:
        """True when the positions (from the last evaluated one on) never move against the
        friction's direction: it then stays saturated at every one of them."""
        if friction is None:
            return True
        s = friction.symmetric._direction
        steps = np.diff(positions) * s
        return bool(steps.min() >= 0.0) and (positions[0] - friction.position_m) * s >= 0.0

    # -- hot path -------------------------------------------------------------------
    def step(self, current_a: float) -> None:
        """Advance one control period Ts with ``current_a`` [A] held (ZOH)."""
        current = float(current_a)
        self._last_command = current
        self._step_index += 1
        state = self._state
        table, motor = self._table_friction, self._motor_friction

        # Invariant: every friction part has been evaluated at the end of the last period.
        if self.rolling_shortcut:
            rolling = self._rolling_inputs()
            if rolling is not None:
                u = np.array([current, rolling[0], rolling[1]])
                z = np.concatenate([state, u])
                ok = self._monotone(table, self._rows_table @ z) if table is not None else True
                if ok and motor is not None:
                    ok = self._monotone(motor, self._rows_motor @ z)
                if ok:
                    state = self._per_phi @ state + self._per_gamma @ u
                    self._state = state
                    if table is not None:
                        table.torque_at(float(state[self._it]))
                    if motor is not None:
                        motor.torque_at(float(state[self._im]))
                    self._rolling_fill = rolling[0] + rolling[1]
                    self.rolling_shortcut_steps += 1
                    self._sample_noise()
                    return

        phi = self._sub_phi
        drive = self._sub_gamma_i * current
        g_t, g_m = self._sub_gamma_t, self._sub_gamma_m
        it, im = self._it, self._im
        buf = self._friction_buf
        table_at = table.torque_at if table is not None else None
        motor_at = motor.torque_at if motor is not None else None
        for k in range(self.substeps_per_sample):
            # Sampled at the substep start, held over it.
            ft = table_at(float(state[it])) if table_at is not None else 0.0
            fm = motor_at(float(state[im])) if motor_at is not None else 0.0
            buf[k] = ft + fm
            state = phi @ state + drive
            if ft:
                state += g_t * ft
            if fm:
                state += g_m * fm
        self._state = state
        # Keep the invariant (next period's substep 0 would make this same call).
        if table_at is not None:
            table_at(float(state[it]))
        if motor_at is not None:
            motor_at(float(state[im]))
        self._rolling_fill = None
        self._sample_noise()

    def _sample_noise(self) -> None:
        if self._noise is not None:
            self._noise_m = self._noise.draw()

    # -- outputs ----------------------------------------------------------------------
    @property
    def position_m(self) -> float:
        """Table position x [m] (exact, unquantised, without noise)."""
        return float(self._state[self._it])

    @property
    def velocity_mps(self) -> float:
        """Table velocity [m/s]."""
        return float(self._state[self._iv])

    @property
    def motor_position_m(self) -> float:
        """Motor position R theta_m [m] (the table position for a rigid model)."""
        return float(self._state[self._im])

    @property
    def motor_current_a(self) -> float:
        """Current producing the torque [A]: the lagged i_a, or the last command without a lag."""
        index = self.plant.lagged_current
        return float(self._state[index]) if index is not None else self._last_command

    @property
    def state(self) -> np.ndarray:
        """A copy of the state vector (names in plant.state_names)."""
        return self._state.copy()

    @property
    def step_index(self) -> int:
        return self._step_index

    @property
    def time_s(self) -> float:
        return self._step_index * self.sample_period_s

    @property
    def encoder_noise_m(self) -> float:
        """The noise [m] of the current sample (0 without noise)."""
        return self._noise_m

    @property
    def encoder_counts(self) -> int:
        """Linear-encoder reading [counts] = round((x_table + noise) / resolution)."""
        return round((float(self._state[self._it]) + self._noise_m) / self.encoder_resolution_m)

    @property
    def encoder_position_m(self) -> float:
        return self.encoder_counts * self.encoder_resolution_m

    @property
    def friction_torque_nm(self) -> float:
        """Total friction (both sides) at the last evaluated positions [N m]."""
        total = 0.0
        if self._table_friction is not None:
            total += self._table_friction.torque_nm
        if self._motor_friction is not None:
            total += self._motor_friction.torque_nm
        return total

    @property
    def friction(self) -> DirectionalRollingFriction:
        """The table-side friction state (the motor side's when all of it is there)."""
        return self._shown_friction

    @property
    def table_friction(self) -> Optional[DirectionalRollingFriction]:
        return self._table_friction

    @property
    def motor_friction(self) -> Optional[DirectionalRollingFriction]:
        return self._motor_friction

    @property
    def last_period_friction_nm(self) -> array:
        """Total friction [N m] held over each of the N substeps of the last period (a reused
        array.array('d'); copy it if it must outlive the next ``step``)."""
        buf = self._friction_buf
        fill = self._rolling_fill
        if fill is not None:
            for k in range(len(buf)):
                buf[k] = fill
            self._rolling_fill = None
        return buf
