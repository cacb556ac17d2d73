"""Stepping of the simulated ball-screw stage: rigid model + rolling friction.

One control period Ts holds the motor current (ZOH). It is split into N
substeps of h = Ts / N; at the start of each substep the friction is evaluated
on the plant's own position and held over that substep, and the linear part is
advanced by its exact ZOH discretisation with torque K_T i - T_rf. This is the
paper's simulation (Section III-A: control period Ts, calculation period Ts/100).

Rolling shortcut (exactly equivalent, up to rounding): in the rolling region in
direction s, if the velocity at the start of the period and the velocity at its
end computed with the one-step Ts ZOH (torque K_T i - s Tc) both have sign s,
then the velocity, monotone under a constant input, keeps sign s over the whole
period. The position then moves monotonically in direction s, the friction
stays s Tc at every substep, and N substeps compose into one exact Ts step.

The hot path uses plain Python floats only (no numpy per step).
"""

from __future__ import annotations

from array import array

from .dynamics import RigidStageModel
from .friction import RollingFriction

__all__ = ['BallScrewSimulator']


class BallScrewSimulator:
    """Ball-screw stage of eq. (1) with rolling friction, stepped once per control period.

    Units: position [m], velocity [m/s], current [A], torque [N m], time [s].
    Sign convention: friction opposes motion, J theta'' + D theta' = K_T i - T_rf.
    The stage starts at rest at ``initial_position_m``, in the rolling region
    having last moved in ``initial_friction_direction`` (+1 or -1).
    """

    __slots__ = (
        'model', 'sample_period_s', 'substeps_per_sample', 'encoder_resolution_m',
        'rolling_shortcut', 'rolling_shortcut_steps',
        '_friction', '_torque_constant', '_coulomb', '_x', '_v', '_step_index',
        '_sub_phi_xv', '_sub_phi_vv', '_sub_gamma_x', '_sub_gamma_v',
        '_per_phi_xv', '_per_phi_vv', '_per_gamma_x', '_per_gamma_v',
        '_friction_buf', '_rolling_fill_sign', '_rolling_fill_plus', '_rolling_fill_minus',
    )

    def __init__(self, model: RigidStageModel, *, coulomb_torque_nm: float,
                 pre_rolling_displacement_m: float, shape_exponent: float,
                 substeps_per_sample: int = 100, sample_period_s: float = 1e-3,
                 encoder_resolution_m: float = 1e-9, initial_position_m: float = 0.0,
                 initial_friction_direction: int = -1, rolling_shortcut: bool = True) -> None:
        """Build the plant.

        model: linear part (R, K_T, J, D). coulomb_torque_nm Tc [N m] (0 disables
        friction), pre_rolling_displacement_m d_pr [m], shape_exponent n [-]: the
        rolling friction. substeps_per_sample N; sample_period_s Ts [s];
        encoder_resolution_m [m/count]; rolling_shortcut enables the exact
        one-step update in the rolling region.
        """
        if isinstance(substeps_per_sample, bool) or int(substeps_per_sample) != substeps_per_sample \
                or substeps_per_sample < 1:
            raise ValueError(f'substeps_per_sample must be an integer >= 1, '
                             f'got {substeps_per_sample!r}')
        if not sample_period_s > 0.0:
            raise ValueError(f'sample_period_s must be > 0, got {sample_period_s!r}')
        if not encoder_resolution_m > 0.0:
            raise ValueError(f'encoder_resolution_m must be > 0, got {encoder_resolution_m!r}')
        self.model = model
        self.sample_period_s = float(sample_period_s)
        self.substeps_per_sample = int(substeps_per_sample)
        self.encoder_resolution_m = float(encoder_resolution_m)
        self.rolling_shortcut = bool(rolling_shortcut)
        #: Number of periods taken by the rolling shortcut (diagnostics).
        self.rolling_shortcut_steps = 0

        self._friction = RollingFriction(coulomb_torque_nm, pre_rolling_displacement_m,
                                         shape_exponent, initial_position_m,
                                         initial_friction_direction)
        self._torque_constant = float(model.torque_constant_nm_per_a)
        self._coulomb = float(coulomb_torque_nm)
        self._x = float(initial_position_m)
        self._v = 0.0
        self._step_index = 0

        # Exact ZOH matrices as plain floats (Phi_xx = 1, Phi_vx = 0 for this plant).
        phi, gamma = model.zoh(self.sample_period_s / self.substeps_per_sample)
        self._sub_phi_xv, self._sub_phi_vv = float(phi[0, 1]), float(phi[1, 1])
        self._sub_gamma_x, self._sub_gamma_v = float(gamma[0]), float(gamma[1])
        phi, gamma = model.zoh(self.sample_period_s)
        self._per_phi_xv, self._per_phi_vv = float(phi[0, 1]), float(phi[1, 1])
        self._per_gamma_x, self._per_gamma_v = float(gamma[0]), float(gamma[1])

        # Reused buffer of the substep friction; in the shortcut it is filled lazily.
        self._friction_buf = array('d', [self._friction.torque_nm]) * self.substeps_per_sample
        self._rolling_fill_sign = 0.0
        self._rolling_fill_plus = array('d', [self._coulomb]) * self.substeps_per_sample
        self._rolling_fill_minus = array('d', [-self._coulomb]) * self.substeps_per_sample

    # -- hot path ---------------------------------------------------------------
    def step(self, current_a: float) -> None:
        """Advance one control period Ts with ``current_a`` [A] held (ZOH)."""
        friction = self._friction
        x = self._x
        v = self._v
        drive = self._torque_constant * float(current_a)  # keep the state plain floats
        self._step_index += 1

        # Invariant: the friction has been evaluated at x (the end of the last period),
        # so its rolling state here is what substep 0 of this period would see.
        if self.rolling_shortcut and friction.is_rolling:
            s = friction._direction  # package-internal: the float sign, no int conversion
            if v * s > 0.0:
                torque = drive - s * self._coulomb
                v_end = self._per_phi_vv * v + self._per_gamma_v * torque
                if v_end * s > 0.0:
                    # Velocity keeps sign s all period: friction stays s Tc (see module doc).
                    x = x + self._per_phi_xv * v + self._per_gamma_x * torque
                    self._x = x
                    self._v = v_end
                    friction.torque_at(x)  # monotone motion: only moves the last position
                    self._rolling_fill_sign = s
                    self.rolling_shortcut_steps += 1
                    return

        torque_at = friction.torque_at
        phi_xv = self._sub_phi_xv
        phi_vv = self._sub_phi_vv
        gamma_x = self._sub_gamma_x
        gamma_v = self._sub_gamma_v
        buf = self._friction_buf
        for k in range(self.substeps_per_sample):
            friction_nm = torque_at(x)  # sampled at the substep start, held over it
            buf[k] = friction_nm
            torque = drive - friction_nm
            x, v = x + phi_xv * v + gamma_x * torque, phi_vv * v + gamma_v * torque
        self._x = x
        self._v = v
        # Keep the invariant (next period's substep 0 would make this same call).
        torque_at(x)
        self._rolling_fill_sign = 0.0

    # -- outputs ----------------------------------------------------------------
    @property
    def position_m(self) -> float:
        """Table position x [m] (exact, unquantised)."""
        return self._x

    @property
    def velocity_mps(self) -> float:
        """Table velocity v [m/s]."""
        return self._v

    @property
    def step_index(self) -> int:
        """Number of control periods stepped so far."""
        return self._step_index

    @property
    def time_s(self) -> float:
        """Simulated time [s] = step_index * Ts (no accumulated rounding)."""
        return self._step_index * self.sample_period_s

    @property
    def encoder_counts(self) -> int:
        """Linear-encoder reading [counts] = round(x / resolution)."""
        return round(self._x / self.encoder_resolution_m)

    @property
    def encoder_position_m(self) -> float:
        """Quantised position [m] = encoder_counts * resolution."""
        return self.encoder_counts * self.encoder_resolution_m

    @property
    def friction_torque_nm(self) -> float:
        """Friction at the last evaluated position [N m]."""
        return self._friction.torque_nm

    @property
    def friction(self) -> RollingFriction:
        """The friction state (read it; stepping it from outside desynchronises the plant)."""
        return self._friction

    @property
    def last_period_friction_nm(self) -> array:
        """Friction [N m] held over each of the N substeps of the last period.

        A reused array.array('d') of length N (in the rolling shortcut, N copies
        of s Tc): copy it if it must outlive the next ``step``.
        """
        buf = self._friction_buf
        s = self._rolling_fill_sign
        if s:
            buf[:] = self._rolling_fill_plus if s > 0.0 else self._rolling_fill_minus  # memcpy
            self._rolling_fill_sign = 0.0
        return buf
