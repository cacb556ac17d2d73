"""A SISO discrete transfer function run one sample at a time (the feedback C_FB(z)).

Direct form II transposed in plain Python floats: the controller calls ``step`` once per
control period (1 ms), where numpy's per-call overhead would cost more than the arithmetic.
For the PID the input is the error e = r - x [m] and the output the current [A].
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Sequence, Tuple

from .errors import FilterError

if TYPE_CHECKING:  # design imports python-control; the hot path does not need it
    from .design import PidDesign

__all__ = ['FilterError', 'DiscreteFilter', 'ParallelPid', 'parallel_pid', 'pid_filter']


class DiscreteFilter:
    """y/u = (n0 z^m + ... + n_m) / (d0 z^m + ... + d_m), coefficients in descending powers of z.

    The denominator is normalized so that d0 = 1; a numerator shorter than the denominator is a
    strictly proper filter (padded with leading zeros). The state starts at zero.
    """

    __slots__ = ('_b', '_a', '_order', '_state')

    def __init__(self, num: Sequence[float], den: Sequence[float]) -> None:
        num_f = [float(c) for c in num]
        den_f = [float(c) for c in den]
        while len(den_f) > 1 and den_f[0] == 0.0:
            den_f.pop(0)
        while len(num_f) > 1 and num_f[0] == 0.0:
            num_f.pop(0)
        if not den_f or den_f[0] == 0.0:
            raise FilterError('denominator must have a nonzero leading coefficient')
        if not num_f:
            raise FilterError('numerator is empty')
        if len(num_f) > len(den_f):
            raise FilterError('improper transfer function: numerator degree > denominator degree')
        if not all(math.isfinite(c) for c in num_f + den_f):
            raise FilterError('coefficients must be finite')
        lead = den_f[0]
        order = len(den_f) - 1
        num_f = [0.0] * (order + 1 - len(num_f)) + num_f
        self._b = tuple(c / lead for c in num_f)
        self._a = tuple(c / lead for c in den_f)
        self._order = order
        self._state = [0.0] * order

    @property
    def num(self) -> Tuple[float, ...]:
        """Normalized numerator (length order + 1)."""
        return self._b

    @property
    def den(self) -> Tuple[float, ...]:
        """Normalized denominator, den[0] == 1."""
        return self._a

    @property
    def state(self) -> Tuple[float, ...]:
        """The DF-II-T state (a copy); restore it with ``set_state``."""
        return tuple(self._state)

    def set_state(self, state: Sequence[float]) -> None:
        if len(state) != self._order:
            raise FilterError(f'state must have {self._order} values, got {len(state)}')
        self._state = [float(v) for v in state]

    def reset(self) -> None:
        """Zero the state (as at rest before the first sample)."""
        self._state = [0.0] * self._order

    def copy(self) -> 'DiscreteFilter':
        """An independent filter with the same coefficients and state."""
        twin = DiscreteFilter.__new__(DiscreteFilter)
        twin._b, twin._a, twin._order = self._b, self._a, self._order
        twin._state = list(self._state)
        return twin

    __copy__ = copy

    def step(self, u: float) -> float:
        """Feed one input sample, return the output of the same sample."""
        b = self._b
        a = self._a
        s = self._state
        n = self._order
        if n == 0:
            return b[0] * u
        y = b[0] * u + s[0]
        for i in range(n - 1):
            s[i] = b[i + 1] * u - a[i + 1] * y + s[i + 1]
        s[n - 1] = b[n] * u - a[n] * y
        return y


def pid_filter(design: 'PidDesign') -> DiscreteFilter:
    """The Tustin PID of a ``qg_controller.design.PidDesign`` as a DiscreteFilter."""
    return DiscreteFilter(design.discrete_num, design.discrete_den)


class ParallelPid:
    """The same Tustin PID as :func:`pid_filter`, in parallel form, with anti-windup.

    C(z) = kp + ki T/2 (z + 1)/(z - 1) + 2 kd (z - 1)/((T + 2 T_f) z + (T - 2 T_f)): each part
    of kp + ki/s + kd s/(1 + T_f s) discretized by Tustin on its own; Tustin is a substitution,
    so their sum is the transfer function of ``pid_filter`` (equal to rounding, tested). The
    integrator is a state of its own, so it can stop integrating while the current limit clips
    (conditional integration, :meth:`hold_integrator`): without it, the integral of a long
    clip winds up and overshoots when the clip ends.
    """

    __slots__ = ('_kp', '_ki_half_t', '_d_gain', '_d_pole', '_integral', '_derivative',
                 '_last_e', '_last_increment')

    def __init__(self, kp: float, ki: float, kd: float, T_f_s: float, sample_period_s: float) -> None:
        T = float(sample_period_s)
        values = (kp, ki, kd, T_f_s, T)
        if not all(math.isfinite(v) for v in values) or T <= 0.0 or T_f_s < 0.0:
            raise FilterError(f'PID gains must be finite, T > 0, T_f >= 0: {values}')
        self._kp = float(kp)
        self._ki_half_t = float(ki) * T / 2.0
        self._d_gain = 2.0 * float(kd) / (T + 2.0 * T_f_s)
        self._d_pole = (2.0 * T_f_s - T) / (T + 2.0 * T_f_s)
        self.reset()

    def reset(self) -> None:
        """At rest: the state before the first sample."""
        self._integral = 0.0
        self._derivative = 0.0
        self._last_e = 0.0
        self._last_increment = 0.0

    @property
    def state(self) -> Tuple[float, ...]:
        """(integral [A], filtered derivative [A], last error [m])."""
        return (self._integral, self._derivative, self._last_e)

    def set_state(self, state: Sequence[float]) -> None:
        if len(state) != 3:
            raise FilterError(f'state must have 3 values, got {len(state)}')
        self._integral, self._derivative, self._last_e = (float(v) for v in state)
        self._last_increment = 0.0

    def copy(self) -> 'ParallelPid':
        twin = ParallelPid.__new__(ParallelPid)
        for name in self.__slots__:
            setattr(twin, name, getattr(self, name))
        return twin

    __copy__ = copy

    @property
    def integral(self) -> float:
        """The integrator's output [A]."""
        return self._integral

    def step(self, e: float) -> float:
        """Feed the error of one sample [m], return the current of the same sample [A]."""
        last = self._last_e
        increment = self._ki_half_t * (e + last)
        self._integral += increment
        self._last_increment = increment
        self._derivative = self._d_pole * self._derivative + self._d_gain * (e - last)
        self._last_e = e
        return self._kp * e + self._integral + self._derivative

    def hold_integrator(self, clipped_sign: float) -> bool:
        """Conditional integration: the current limit clipped this sample's command on the side
        ``clipped_sign`` (+1 above +limit, -1 below -limit); undo this sample's integration if
        it pushed further into that side. True when it was undone."""
        increment = self._last_increment
        if increment * clipped_sign > 0.0:
            self._integral -= increment
            self._last_increment = 0.0
            return True
        return False


def parallel_pid(design: 'PidDesign') -> ParallelPid:
    """The Tustin PID of a ``qg_controller.design.PidDesign`` in parallel form (anti-windup)."""
    return ParallelPid(design.kp, design.ki, design.kd, design.T_f_s, design.sample_period_s)
