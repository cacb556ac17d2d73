"""The one stepping of the simulated stage: a linear part and friction models, period by period.

Drake style, the dynamics are apart from the stepping: a :class:`LinearStep` is the exact ZOH
discretisation of a linear part (``simulator.RigidZohStep``: the rigid stage of eq. (1) in plain
floats; ``plant_variants.StateSpaceZohStep``: any state space, e.g. two-inertia with a current
lag), the friction models are :class:`qg_plant_sim.friction_model.FrictionModel` objects on the
table side and, for a linear part with a motor side, on the motor side.

One control period Ts holds the motor current (ZOH). It is split into N substeps of h = Ts / N;
at the start of each substep every friction model is evaluated on the plant's own position of
its side and held over that substep, and the linear part is advanced by its exact ZOH step with
those torques. This is the paper's simulation (Section III-A: control period Ts, calculation
period Ts / 100).

Rolling shortcut (exact, up to rounding): when every friction model is in its rolling region,
the linear part is asked to advance the whole period at once with each friction held at its
rolling torque. It does so only when it can show that each side's position moves monotonically
in that side's direction over the period (how depends on the linear part; each says so); the
friction then stays at its rolling torque at every substep, and the N substeps compose into one
exact Ts step. Otherwise the period is stepped substep by substep.
"""

from __future__ import annotations

from array import array
from typing import Callable, Dict, Optional, Protocol, Tuple

from .friction_model import FrictionModel

__all__ = ['LinearStep', 'StageStepper', 'checked_sampling']


class LinearStep(Protocol):
    """The exact ZOH discretisation of a linear part, stepped by :class:`StageStepper`.

    Inputs: the motor current [A], held over the period (``hold_current``), and the friction
    torques of the table side and of the motor side [N m], each held over a substep.
    ``has_motor_side``: the part has a motor side with its own friction input (then the
    stage's friction is the sum of both sides, an absent one 0.0).
    """

    has_motor_side: bool

    def hold_current(self, current_a: float) -> None:
        """The current [A] of the period to come."""
        ...

    def advance_substep(self, table_friction_nm: float, motor_friction_nm: float) -> float:
        """One substep h with the friction torques held; returns the table position [m]."""
        ...

    def advance_rolling_period(self, table: Optional[FrictionModel],
                               motor: Optional[FrictionModel]) -> bool:
        """One whole period Ts with every given (rolling) friction held at its rolling torque,
        if each side's position provably moves monotonically in its direction over it: then
        advanced, True; else nothing changed, False."""
        ...

    @property
    def table_position_m(self) -> float: ...

    @property
    def table_velocity_mps(self) -> float: ...

    @property
    def motor_position_m(self) -> float: ...


def checked_sampling(substeps_per_sample: int, sample_period_s: float,
                     encoder_resolution_m: float) -> Tuple[int, float, float]:
    """(N, Ts [s], encoder resolution [m/count]) as int and floats, or ValueError."""
    if isinstance(substeps_per_sample, bool) or int(substeps_per_sample) != substeps_per_sample \
            or substeps_per_sample < 1:
        raise ValueError(f'substeps_per_sample must be an integer >= 1, '
                         f'got {substeps_per_sample!r}')
    if not sample_period_s > 0.0:
        raise ValueError(f'sample_period_s must be > 0, got {sample_period_s!r}')
    if not encoder_resolution_m > 0.0:
        raise ValueError(f'encoder_resolution_m must be > 0, got {encoder_resolution_m!r}')
    return int(substeps_per_sample), float(sample_period_s), float(encoder_resolution_m)


class StageStepper:
    """A ball-screw stage stepped once per control period (module docstring).

    Units: position [m], velocity [m/s], current [A], torque [N m], time [s]. ``linear``: the
    discretised linear part, at rest at its initial position; ``table_friction`` /
    ``motor_friction``: the friction of each side (None: none on that side), evaluated at that
    position; ``encoder_noise``: a source of one noise value [m] per sample (None: no noise).
    The encoder reads the table position plus the noise, quantised to ``encoder_resolution_m``.
    """

    __slots__ = (
        'sample_period_s', 'substeps_per_sample', 'encoder_resolution_m', 'rolling_shortcut',
        'rolling_shortcut_steps', '_linear', '_table_friction', '_motor_friction',
        '_two_sided', '_step_index', '_noise', '_noise_m', '_friction_buf',
        '_rolling_fill_key', '_rolling_fills',
    )

    def __init__(self, linear: LinearStep, table_friction: Optional[FrictionModel],
                 motor_friction: Optional[FrictionModel], *, substeps_per_sample: int,
                 sample_period_s: float, encoder_resolution_m: float, rolling_shortcut: bool,
                 encoder_noise: Optional[Callable[[], float]] = None) -> None:
        self.substeps_per_sample, self.sample_period_s, self.encoder_resolution_m = \
            checked_sampling(substeps_per_sample, sample_period_s, encoder_resolution_m)
        if motor_friction is not None and not linear.has_motor_side:
            raise ValueError('a motor-side friction needs a linear part with a motor side')
        self.rolling_shortcut = bool(rolling_shortcut)
        #: Number of periods taken by the rolling shortcut (diagnostics).
        self.rolling_shortcut_steps = 0
        self._linear = linear
        self._table_friction = table_friction
        self._motor_friction = motor_friction
        self._two_sided = bool(linear.has_motor_side)
        self._step_index = 0
        self._noise = encoder_noise
        self._noise_m = encoder_noise() if encoder_noise is not None else 0.0
        # Reused buffer of the substep friction; after the shortcut it is filled lazily.
        self._friction_buf = array('d', [self.friction_torque_nm]) * self.substeps_per_sample
        self._rolling_fill_key: Optional[Tuple[int, int]] = None
        self._rolling_fills: Dict[Tuple[int, int], array] = {}

    # -- hot path ---------------------------------------------------------------
    def step(self, current_a: float) -> None:
        """Advance one control period Ts with ``current_a`` [A] held (ZOH)."""
        current = float(current_a)   # keep the state plain floats
        self._step_index += 1
        linear = self._linear
        linear.hold_current(current)
        table, motor = self._table_friction, self._motor_friction

        # Invariant: every friction model has been evaluated at the end of the last period, so
        # its rolling state here is what substep 0 of this period would see.
        if (self.rolling_shortcut and (table is None or table.is_rolling)
                and (motor is None or motor.is_rolling)
                and linear.advance_rolling_period(table, motor)):
            # Monotone motion: these calls only move each model's last position.
            if table is not None:
                table.torque_at(linear.table_position_m)
            if motor is not None:
                motor.torque_at(linear.motor_position_m)
            self._rolling_fill_key = (table.direction if table is not None else 0,
                                      motor.direction if motor is not None else 0)
            self.rolling_shortcut_steps += 1
        else:
            self._substeps(table, motor)
            self._rolling_fill_key = None
        if self._noise is not None:
            self._noise_m = self._noise()

    def _substeps(self, table: Optional[FrictionModel], motor: Optional[FrictionModel]) -> None:
        linear = self._linear
        advance = linear.advance_substep
        table_at = table.torque_at if table is not None else None
        motor_at = motor.torque_at if motor is not None else None
        two_sided = self._two_sided
        buf = self._friction_buf
        table_x = linear.table_position_m
        for k in range(self.substeps_per_sample):
            # Sampled at the substep start, held over it.
            table_nm = table_at(table_x) if table_at is not None else 0.0
            motor_nm = motor_at(linear.motor_position_m) if motor_at is not None else 0.0
            buf[k] = table_nm + motor_nm if two_sided else table_nm
            table_x = advance(table_nm, motor_nm)
        # Keep the invariant (next period's substep 0 would make these same calls).
        if table_at is not None:
            table_at(table_x)
        if motor_at is not None:
            motor_at(linear.motor_position_m)

    # -- outputs ----------------------------------------------------------------
    @property
    def position_m(self) -> float:
        """Table position x [m] (exact, unquantised, without noise)."""
        return self._linear.table_position_m

    @property
    def velocity_mps(self) -> float:
        """Table velocity v [m/s]."""
        return self._linear.table_velocity_mps

    @property
    def step_index(self) -> int:
        """Number of control periods stepped so far."""
        return self._step_index

    @property
    def time_s(self) -> float:
        """Simulated time [s] = step_index * Ts (no accumulated rounding)."""
        return self._step_index * self.sample_period_s

    @property
    def encoder_noise_m(self) -> float:
        """The noise [m] of the current sample (0 without noise)."""
        return self._noise_m

    @property
    def encoder_counts(self) -> int:
        """Linear-encoder reading [counts] = round((x_table + noise) / resolution)."""
        return round((self._linear.table_position_m + self._noise_m) / self.encoder_resolution_m)

    @property
    def encoder_position_m(self) -> float:
        """Quantised position [m] = encoder_counts * resolution."""
        return self.encoder_counts * self.encoder_resolution_m

    @property
    def friction_torque_nm(self) -> float:
        """Friction of the stage (both sides) at the last evaluated positions [N m]."""
        table, motor = self._table_friction, self._motor_friction
        if not self._two_sided:
            return table.torque_nm if table is not None else 0.0
        total = 0.0
        if table is not None:
            total += table.torque_nm
        if motor is not None:
            total += motor.torque_nm
        return total

    @property
    def table_friction(self) -> Optional[FrictionModel]:
        """The friction model of the table side (None: none there)."""
        return self._table_friction

    @property
    def motor_friction(self) -> Optional[FrictionModel]:
        """The friction model of the motor side (None: none there)."""
        return self._motor_friction

    @property
    def friction(self) -> Optional[FrictionModel]:
        """The table side's friction state, else the motor side's (read it; stepping it from
        outside desynchronises the plant)."""
        return self._table_friction if self._table_friction is not None else self._motor_friction

    @property
    def last_period_friction_nm(self) -> array:
        """Friction [N m] of the stage held over each of the N substeps of the last period.

        A reused array.array('d') of length N (after the rolling shortcut, N copies of the
        rolling torque): copy it if it must outlive the next ``step``.
        """
        buf = self._friction_buf
        key = self._rolling_fill_key
        if key is not None:
            fill = self._rolling_fills.get(key)
            if fill is None:
                fill = self._rolling_fills[key] = array(
                    'd', [self._rolling_torque_nm(key)]) * self.substeps_per_sample
            buf[:] = fill   # memcpy
            self._rolling_fill_key = None
        return buf

    def _rolling_torque_nm(self, directions: Tuple[int, int]) -> float:
        table, motor = self._table_friction, self._motor_friction
        table_nm = table.rolling_torque_nm(directions[0]) if table is not None else 0.0
        if not self._two_sided:
            return table_nm
        return table_nm + (motor.rolling_torque_nm(directions[1]) if motor is not None else 0.0)
