"""The injected step of Section IV (Fig. 7): a current step of size g_s at tau_s after a reversal.

tau [s] is the time since the last reversal of the reference. For a reversal of direction d
(the sign of the reference velocity after it, design.md) the applied current is

    i_s(tau) = -d * g_s   for tau >= tau_s  (1 ns slack: tau_s is meant to lie on the Ts grid)
    i_s(tau) = 0          before,

held until the next reversal. So g_s is the paper's signed size for that direction: at the
paper's reversal (t = 0.5 s, d = -1) the inverse response is positive, a positive current step
gives e_us <= 0 (eq. 9), and g_s > 0 (0.1379 A at tau_s = 9 ms in the paper's simulation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

__all__ = ['StepInjectionError', 'StepInjection', 'StepInjectionSet', 'validate_step_injection',
           'TIME_TOLERANCE_S']

TIME_TOLERANCE_S = 1e-9


class StepInjectionError(ValueError):
    """An invalid step injection (the message says why)."""


def validate_step_injection(tau_s: float, g_s_a: float, current_limit_a: float) -> Optional[str]:
    """None when (tau_s [s], g_s [A]) is usable under current_limit_a [A], else the reason."""
    for name, value in (('tau_s', tau_s), ('g_s', g_s_a)):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f'{name} must be a number, got {value!r}'
        if not math.isfinite(value):
            return f'{name} must be finite, got {value!r}'
    if tau_s < 0.0:
        return f'tau_s must be >= 0 s, got {tau_s!r}'
    if abs(g_s_a) > current_limit_a:
        return f'|g_s| = {abs(g_s_a):.6g} A exceeds the current limit {current_limit_a:.6g} A'
    return None


@dataclass(frozen=True)
class StepInjection:
    """tau_s [s] >= 0 after the reversal, g_s_a [A] signed as in the module docstring."""

    tau_s: float
    g_s_a: float

    def __post_init__(self) -> None:
        reason = validate_step_injection(self.tau_s, self.g_s_a, math.inf)
        if reason is not None:
            raise StepInjectionError(reason)

    def current_a(self, time_since_reversal_s: float, direction: int) -> float:
        """Injected current [A] at tau [s] after a reversal of ``direction`` (+1 / -1)."""
        if time_since_reversal_s >= self.tau_s - TIME_TOLERANCE_S:
            return -self.g_s_a if direction > 0 else self.g_s_a
        return 0.0


@dataclass(frozen=True)
class StepInjectionSet:
    """One optional injection per reversal direction (None: no injection for that direction)."""

    to_positive: Optional[StepInjection] = None
    to_negative: Optional[StepInjection] = None

    def for_direction(self, direction: int) -> Optional[StepInjection]:
        return self.to_positive if direction > 0 else self.to_negative

    def with_direction(self, direction: int, injection: Optional[StepInjection]) -> 'StepInjectionSet':
        """A copy with the injection of ``direction`` replaced."""
        if direction > 0:
            return StepInjectionSet(injection, self.to_negative)
        return StepInjectionSet(self.to_positive, injection)

    def current_a(self, time_since_reversal_s: float, direction: int) -> float:
        """Injected current [A] at tau [s] after a reversal of ``direction``."""
        injection = self.to_positive if direction > 0 else self.to_negative
        if injection is None:
            return 0.0
        return injection.current_a(time_since_reversal_s, direction)
