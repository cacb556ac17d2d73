"""Rolling friction of the ball screw with memory of velocity reversals.

Model: the rate-independent generalized Maxwell-slip model (ref. [4] of the
paper) with a continuous distribution of elasto-slip elements (the Iwan form).
Such a model obeys Masing's rules, so it is evaluated in closed form from a
stack of turning points (return-point / wiping-out memory) at O(1) cost per
evaluation, with no element states.

Conventions
-----------
* Torques in N m at the motor shaft, positions and displacements in m of the
  table (x = R theta).
* The friction torque T_rf opposes motion: J theta'' + D theta' = K_T i - T_rf,
  and T_rf = +Tc while moving in +x in the rolling region.
* shape(u) = 1 - (1 - u)^n for 0 <= u <= 1, 1 for u > 1: concave, saturating
  exactly at u = 1 (with zero slope for n > 1).
* Branch after a reversal from the rolling region to +x, at displacement d >= 0
  from the reversal: T = -Tc + 2 Tc shape(d / d_pr).
* Virgin curve (Masing: branch = 2 F0(d / 2)): F0(delta) = Tc shape(2 delta / d_pr).

Direction-dependent Tc (a plant variant, DirectionalRollingFriction): +Tc_pos while rolling
in +x, -Tc_neg while rolling in -x. Masing's rules keep every branch the doubled virgin curve,
so the branch from a reversal in the rolling region spans the whole Tc_pos + Tc_neg over the
pre-rolling width: from -Tc_neg to +Tc_pos, T = -Tc_neg + (Tc_pos + Tc_neg) shape(d / d_pr),
and from +Tc_pos to -Tc_neg its mirror. That is exactly the symmetric model with the mean
Tc_m = (Tc_pos + Tc_neg) / 2 plus the constant T_b = (Tc_pos - Tc_neg) / 2: in the
Maxwell-slip picture, each element's slip window [-delta_i, delta_i] shifted by the same
fraction of its width. Nested reversals inside pre-rolling therefore close their loops and
wipe out exactly as in the symmetric model, with no jump. Physically T_b is a force of
constant sign on the table whatever its motion: the weight component of an inclined axis, the
pull of a cable carrier or a bellows cover, an asymmetric preload of the guide blocks.
"""

from __future__ import annotations

from typing import List, Tuple, Union

import numpy as np

__all__ = [
    'shape_function',
    'reversal_branch_torque_nm',
    'virgin_curve_torque_nm',
    'RollingFriction',
    'directional_branch_torque_nm',
    'DirectionalRollingFriction',
]

def _check_params(coulomb_torque_nm: float, pre_rolling_displacement_m: float,
                  shape_exponent: float) -> None:
    if not coulomb_torque_nm >= 0.0:
        raise ValueError(f'coulomb_torque_nm must be >= 0, got {coulomb_torque_nm!r}')
    if not pre_rolling_displacement_m > 0.0:
        raise ValueError(
            f'pre_rolling_displacement_m must be > 0, got {pre_rolling_displacement_m!r}')
    if not shape_exponent >= 1.0:
        # Below 1 the branch is convex: a negative density of slip elements, not physical.
        raise ValueError(f'shape_exponent must be >= 1, got {shape_exponent!r}')


def shape_function(u: Union[float, np.ndarray], shape_exponent: float) -> Union[float, np.ndarray]:
    """shape(u) = 1 - (1 - u)^n on [0, 1], 1 beyond; u < 0 is treated as 0.

    ``u`` is a displacement normalised by the pre-rolling width (dimensionless).
    Accepts a float (returns a float) or a numpy array (returns an array).
    """
    if isinstance(u, np.ndarray):
        w = 1.0 - np.clip(u, 0.0, 1.0)
        return 1.0 - w ** shape_exponent
    if u >= 1.0:
        return 1.0
    if u <= 0.0:
        return 0.0
    return 1.0 - (1.0 - u) ** shape_exponent


def reversal_branch_torque_nm(displacement_m: Union[float, np.ndarray], coulomb_torque_nm: float,
                              pre_rolling_displacement_m: float,
                              shape_exponent: float) -> Union[float, np.ndarray]:
    """Friction [N m] after a reversal from the rolling region to positive velocity.

    ``displacement_m`` [m] >= 0 is measured from the reversal point:
    T = -Tc + 2 Tc shape(d / d_pr); -Tc at d = 0, exactly +Tc at and beyond d_pr.
    Works on a float or a numpy array (the controller builds its table from it).
    The branch to negative velocity is the negative of this one (odd symmetry).
    """
    _check_params(coulomb_torque_nm, pre_rolling_displacement_m, shape_exponent)
    u = displacement_m / pre_rolling_displacement_m
    return -coulomb_torque_nm + 2.0 * coulomb_torque_nm * shape_function(u, shape_exponent)


def virgin_curve_torque_nm(delta_m: Union[float, np.ndarray], coulomb_torque_nm: float,
                           pre_rolling_displacement_m: float,
                           shape_exponent: float) -> Union[float, np.ndarray]:
    """Virgin (initial loading) curve F0(delta) = Tc shape(2 delta / d_pr) [N m].

    ``delta_m`` [m] >= 0; saturates at delta = d_pr / 2. Masing's rule gives every
    branch from a turning point as 2 F0(d / 2), d the displacement from that point.
    """
    _check_params(coulomb_torque_nm, pre_rolling_displacement_m, shape_exponent)
    u = 2.0 * delta_m / pre_rolling_displacement_m
    return coulomb_torque_nm * shape_function(u, shape_exponent)


class RollingFriction:
    """Stateful rolling friction evaluated by Masing's rules (plain floats, O(1)).

    State: direction s (+1 / -1, the sign of the last non-zero motion), last
    position [m], last torque [N m], and a stack of turning points (x_j, T_j).
    An empty stack is the rolling region (saturated): T = s Tc.

    ``torque_at(x)`` moves the state to position x and returns the friction there:
      1. a non-zero increment against s pushes (x_last, T_last) and flips s;
      2. wiping out: while >= 2 turning points remain and s (x - x_{k-1}) >= 0,
         the inner loop has closed at (x_{k-1}, T_{k-1}): pop the top two; with one
         left and s (x - x_0) >= d_pr the branch has saturated: pop it;
      3. T = s Tc on an empty stack, else T = T_k + 2 s Tc shape(s (x - x_k) / d_pr).
    The torque is continuous at every reversal and nested loops close exactly.
    """

    __slots__ = ('_coulomb', '_two_coulomb', '_width', '_inv_width', '_exponent',
                 '_direction', '_position', '_torque', '_stack')

    def __init__(self, coulomb_torque_nm: float, pre_rolling_displacement_m: float,
                 shape_exponent: float, initial_position_m: float = 0.0,
                 initial_direction: int = -1) -> None:
        """Start at rest in the rolling region having last moved in ``initial_direction``.

        Tc [N m], d_pr [m], n [-], initial position [m], initial direction +1 or -1
        (the initial friction is then initial_direction * Tc).
        """
        _check_params(coulomb_torque_nm, pre_rolling_displacement_m, shape_exponent)
        if initial_direction not in (1, -1):
            raise ValueError(f'initial_direction must be +1 or -1, got {initial_direction!r}')
        self._coulomb = float(coulomb_torque_nm)
        self._two_coulomb = 2.0 * self._coulomb
        self._width = float(pre_rolling_displacement_m)
        self._inv_width = 1.0 / self._width
        self._exponent = float(shape_exponent)
        self._direction = 1.0 if initial_direction > 0 else -1.0
        self._position = float(initial_position_m)
        self._torque = self._direction * self._coulomb
        # Flat list [x_0, T_0, x_1, T_1, ...]: no tuple allocated per reversal.
        self._stack: List[float] = []

    # -- hot path ---------------------------------------------------------------
    def torque_at(self, position_m: float) -> float:
        """Move to ``position_m`` [m] and return the friction torque there [N m]."""
        s = self._direction
        stack = self._stack
        if (position_m - self._position) * s < 0.0:
            # Rule 1, reversal: the last point becomes a turning point (T stays continuous).
            stack.append(self._position)
            stack.append(self._torque)
            s = -s
            self._direction = s
        self._position = position_m
        if not stack:  # rolling region: saturated
            torque = s * self._coulomb
            self._torque = torque
            return torque
        # Rule 2, wiping-out memory: closed inner loops and a saturated branch are forgotten.
        depth = len(stack)  # two floats per turning point
        while depth > 2 and s * (position_m - stack[-4]) >= 0.0:
            del stack[-4:]
            depth -= 4
        if depth == 2 and s * (position_m - stack[0]) >= self._width:
            del stack[:]
            depth = 0
        # Rule 3: the branch from the top turning point (or saturation).
        if depth == 0:
            torque = s * self._coulomb
        else:
            u = s * (position_m - stack[-2]) * self._inv_width
            if u >= 1.0:  # unreachable on a nested branch (they shrink); kept for robustness
                shape = 1.0
            else:
                shape = 1.0 - (1.0 - u) ** self._exponent
            torque = stack[-1] + s * self._two_coulomb * shape
        self._torque = torque
        return torque

    def rolling_torque_nm(self, direction: int) -> float:
        """The saturated friction while rolling in ``direction`` (+1: +Tc, -1: -Tc) [N m]."""
        return self._coulomb if direction > 0 else -self._coulomb

    def reset(self, position_m: float, direction: int) -> None:
        """At rest at ``position_m`` [m] in the rolling region, having last moved in
        ``direction`` (+1 or -1): no turning point remembered."""
        if direction not in (1, -1):
            raise ValueError(f'direction must be +1 or -1, got {direction!r}')
        self._direction = 1.0 if direction > 0 else -1.0
        self._position = float(position_m)
        self._torque = self._direction * self._coulomb
        del self._stack[:]

    # -- inspection -------------------------------------------------------------
    def reversal_branch_torque_nm(self, displacement_m: float) -> float:
        """The branch after a reversal from the rolling region to +x, ``displacement_m`` [m]
        from it: ``reversal_branch_torque_nm`` of this model's Tc, d_pr and n [N m]."""
        return float(reversal_branch_torque_nm(displacement_m, self._coulomb, self._width,
                                               self._exponent))

    @property
    def branch_formula(self) -> str:
        """The reversal branch with this model's parameters, as one line of text."""
        return (f'branch T = -Tc + 2 Tc (1 - (1 - d/d_pr)^n), Tc = {self._coulomb!r} N m, '
                f'd_pr = {self._width!r} m, n = {self._exponent!r}')

    @property
    def is_frictionless(self) -> bool:
        """True when Tc = 0: every torque of this model is zero."""
        return self._coulomb == 0.0

    @property
    def is_rolling(self) -> bool:
        """True in the rolling region (no turning point remembered): T = direction * Tc."""
        return not self._stack

    @property
    def direction(self) -> int:
        """Sign of the last non-zero motion, +1 or -1."""
        return 1 if self._direction > 0.0 else -1

    @property
    def torque_nm(self) -> float:
        """Friction torque at the last evaluated position [N m]."""
        return self._torque

    @property
    def position_m(self) -> float:
        """Last evaluated position [m]."""
        return self._position

    @property
    def coulomb_torque_nm(self) -> float:
        return self._coulomb

    @property
    def pre_rolling_displacement_m(self) -> float:
        return self._width

    @property
    def shape_exponent(self) -> float:
        return self._exponent

    @property
    def turning_points(self) -> Tuple[Tuple[float, float], ...]:
        """Remembered turning points ((x_j [m], T_j [N m]), ...), oldest first."""
        stack = self._stack
        return tuple((stack[i], stack[i + 1]) for i in range(0, len(stack), 2))

    def snapshot(self) -> Tuple[int, float, float, Tuple[Tuple[float, float], ...]]:
        """Immutable state (direction, last position [m], torque [N m], turning points)."""
        return (self.direction, self._position, self._torque, self.turning_points)

    def copy(self) -> 'RollingFriction':
        """An independent copy with the same parameters and state."""
        other = RollingFriction.__new__(RollingFriction)
        for name in RollingFriction.__slots__:
            setattr(other, name, getattr(self, name))
        other._stack = list(self._stack)
        return other

    def __repr__(self) -> str:
        return (f'RollingFriction(Tc={self._coulomb!r} Nm, d_pr={self._width!r} m, '
                f'n={self._exponent!r}, direction={self.direction}, x={self._position!r} m, '
                f'T={self._torque!r} Nm, turning_points={len(self._stack) // 2})')


def directional_branch_torque_nm(displacement_m: Union[float, np.ndarray], direction: int,
                                 coulomb_torque_positive_nm: float,
                                 coulomb_torque_negative_nm: float,
                                 pre_rolling_displacement_m: float,
                                 shape_exponent: float) -> Union[float, np.ndarray]:
    """Friction [N m] after a reversal from the rolling region, direction-dependent Tc.

    direction +1: from -Tc_neg (rolling in -x) to +Tc_pos, T = -Tc_neg + (Tc_pos + Tc_neg)
    shape(d / d_pr); direction -1: from +Tc_pos to -Tc_neg, T = Tc_pos - (Tc_pos + Tc_neg)
    shape(d / d_pr). ``displacement_m`` [m] >= 0 from the reversal, float or numpy array.
    """
    if direction not in (1, -1):
        raise ValueError(f'direction must be +1 or -1, got {direction!r}')
    if not (coulomb_torque_positive_nm >= 0.0 and coulomb_torque_negative_nm >= 0.0):
        raise ValueError('coulomb_torque_positive_nm and coulomb_torque_negative_nm must be >= 0')
    span = coulomb_torque_positive_nm + coulomb_torque_negative_nm
    _check_params(0.5 * span, pre_rolling_displacement_m, shape_exponent)
    shape = shape_function(displacement_m / pre_rolling_displacement_m, shape_exponent)
    if direction > 0:
        return -coulomb_torque_negative_nm + span * shape
    return coulomb_torque_positive_nm - span * shape


class DirectionalRollingFriction:
    """Rolling friction with a direction-dependent Tc: +Tc_pos rolling in +x, -Tc_neg in -x.

    Exactly RollingFriction with the mean Tc_m = (Tc_pos + Tc_neg) / 2 plus the constant
    T_b = (Tc_pos - Tc_neg) / 2 (module docstring), so it has the same state, memory of
    reversals and O(1) cost; with Tc_pos = Tc_neg it is RollingFriction plus 0.0. Same
    interface as RollingFriction (torque_at, is_rolling, direction, torque_nm, ...);
    coulomb_torque_nm is the mean Tc_m and ``symmetric`` the RollingFriction inside.
    """

    __slots__ = ('_symmetric', '_bias', '_positive', '_negative')

    def __init__(self, coulomb_torque_positive_nm: float, coulomb_torque_negative_nm: float,
                 pre_rolling_displacement_m: float, shape_exponent: float,
                 initial_position_m: float = 0.0, initial_direction: int = -1) -> None:
        if not (coulomb_torque_positive_nm >= 0.0 and coulomb_torque_negative_nm >= 0.0):
            raise ValueError('coulomb_torque_positive_nm and coulomb_torque_negative_nm must '
                             f'be >= 0, got {coulomb_torque_positive_nm!r}, '
                             f'{coulomb_torque_negative_nm!r}')
        self._positive = float(coulomb_torque_positive_nm)
        self._negative = float(coulomb_torque_negative_nm)
        self._bias = 0.5 * (self._positive - self._negative)
        self._symmetric = RollingFriction(0.5 * (self._positive + self._negative),
                                          pre_rolling_displacement_m, shape_exponent,
                                          initial_position_m, initial_direction)

    def torque_at(self, position_m: float) -> float:
        """Move to ``position_m`` [m] and return the friction torque there [N m]."""
        return self._symmetric.torque_at(position_m) + self._bias

    def rolling_torque_nm(self, direction: int) -> float:
        """The saturated friction while rolling in ``direction`` (+1: Tc_pos, -1: -Tc_neg)."""
        return self._positive if direction > 0 else -self._negative

    def reset(self, position_m: float, direction: int) -> None:
        """At rest at ``position_m`` [m] in the rolling region having last moved in ``direction``."""
        self._symmetric.reset(position_m, direction)

    def reversal_branch_torque_nm(self, displacement_m: float) -> float:
        """The odd-symmetric part of the branches after a reversal (the mean Tc_m's branch, T_b
        left out): what an odd-symmetric friction table of this friction holds [N m]."""
        return self._symmetric.reversal_branch_torque_nm(displacement_m)

    @property
    def branch_formula(self) -> str:
        """The odd-symmetric branch (``reversal_branch_torque_nm``) as one line of text."""
        return self._symmetric.branch_formula

    @property
    def is_frictionless(self) -> bool:
        """True when Tc_pos = Tc_neg = 0: every torque of this model is zero."""
        return self._positive == 0.0 and self._negative == 0.0

    @property
    def symmetric(self) -> RollingFriction:
        return self._symmetric

    @property
    def bias_torque_nm(self) -> float:
        """T_b = (Tc_pos - Tc_neg) / 2 [N m]."""
        return self._bias

    @property
    def is_rolling(self) -> bool:
        return self._symmetric.is_rolling

    @property
    def direction(self) -> int:
        return self._symmetric.direction

    @property
    def torque_nm(self) -> float:
        return self._symmetric.torque_nm + self._bias

    @property
    def position_m(self) -> float:
        return self._symmetric.position_m

    @property
    def coulomb_torque_nm(self) -> float:
        """The mean Tc_m [N m]."""
        return self._symmetric.coulomb_torque_nm

    @property
    def coulomb_torque_positive_nm(self) -> float:
        return self._positive

    @property
    def coulomb_torque_negative_nm(self) -> float:
        return self._negative

    @property
    def pre_rolling_displacement_m(self) -> float:
        return self._symmetric.pre_rolling_displacement_m

    @property
    def shape_exponent(self) -> float:
        return self._symmetric.shape_exponent

    @property
    def turning_points(self) -> Tuple[Tuple[float, float], ...]:
        """((x_j [m], T_j [N m]), ...) with the torques including T_b."""
        return tuple((x, t + self._bias) for x, t in self._symmetric.turning_points)

    def copy(self) -> 'DirectionalRollingFriction':
        other = DirectionalRollingFriction.__new__(DirectionalRollingFriction)
        other._positive, other._negative, other._bias = self._positive, self._negative, self._bias
        other._symmetric = self._symmetric.copy()
        return other

    def __repr__(self) -> str:
        return (f'DirectionalRollingFriction(Tc_pos={self._positive!r} Nm, '
                f'Tc_neg={self._negative!r} Nm, inner={self._symmetric!r})')
