"""The injected step of Section IV (Fig. 7): a current step of size g_s at tau_s after a reversal.

tau [s] is the time since the last reversal of the reference; d the reversal's direction (the
sign of the reference velocity after it, design.md). g_s is the paper's signed size for that
direction: at the paper's reversal (t = 0.5 s, d = -1) the inverse response is positive, a
positive current step gives e_us <= 0 (eq. 9), and g_s > 0 (0.1379 A at tau_s = 9 ms in the
paper's simulation). tau_s is meant to lie on the Ts grid (1 ns slack).

Two waveforms, for a motion with many reversals:

* ``square`` (default): at tau_s after a reversal of direction d the injected current switches
  to -d g_s(d) / 2 and holds through the next reversal until that one's tau_s. Each switch is
  then a step of size (g_s(+) + g_s(-)) / 2 in the direction the paper asks for, which is the
  paper's step when both directions have the same size, and no other step is ever added: the
  superposition of eq. (4) holds at every reversal (the level held in between is a constant
  input disturbance, which the PID's integrator rejects). With an injection for one direction
  only there is no second level, and that direction gets the plain ``step``.
* ``step``: Fig. 7 literally, -d g_s from tau_s until the next reversal, then 0. Exact for a
  single reversal; in a repetitive motion the release at the next reversal is one more step,
  at tau = 0, which enlarges that reversal's glitch (measured: +19 % on the default scenario).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional
from .errors import StepInjectionError

__all__ = ['StepInjectionError', 'StepInjection', 'StepInjectionSet', 'validate_step_injection',
           'TIME_TOLERANCE_S', 'WAVEFORMS']

WAVEFORMS = ('square', 'step')

TIME_TOLERANCE_S = 1e-9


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

    def current_a(self, time_since_reversal_s: float, direction: int,
                  waveform: str = 'square', after_start: bool = False) -> float:
        """Injected current [A] at tau [s] after a reversal of ``direction`` (+1 / -1).

        after_start: the last "reversal" is the start of motion, so no earlier level is held.
        """
        injection = self.to_positive if direction > 0 else self.to_negative
        previous = self.to_negative if direction > 0 else self.to_positive
        # A square wave needs both levels; with one direction only, that one is a plain step.
        square = waveform == 'square' and injection is not None and previous is not None
        if injection is not None and time_since_reversal_s >= injection.tau_s - TIME_TOLERANCE_S:
            size = 0.5 * injection.g_s_a if square else injection.g_s_a
            return -size if direction > 0 else size
        if not square or after_start:
            return 0.0
        # The level of the previous reversal (direction -d) holds until this one's tau_s.
        return 0.5 * previous.g_s_a if direction > 0 else -0.5 * previous.g_s_a


@dataclass(frozen=True)
class TunedStepInjection:
    """A step injection for one reversal direction with how it was obtained (what
    /step_injection carries): direction +1 / -1, the step, and the tuner's report."""

    direction: int
    injection: StepInjection
    relaxed: bool = False
    method: str = 'manual'
    predicted_error_min_m: float = math.nan   # min of e_p of eq. (4) [m]; NaN: not predicted
    predicted_error_max_m: float = math.nan   # max of e_p of eq. (4) [m]; NaN: not predicted

    def __post_init__(self) -> None:
        if self.direction not in (1, -1):
            raise StepInjectionError(f'reversal direction must be +1 or -1, got {self.direction!r}')
