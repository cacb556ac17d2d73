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

__all__ = ['FilterError', 'DiscreteFilter', 'pid_filter']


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
