"""The position reference of Fig. 6(a) and its velocity reversals, known exactly.

    r(t) = A (1 - cos 2 pi f t) [m]   for 0 <= t < cycles / f,   r = 0 otherwise.

Position, velocity and acceleration are continuous at t = 0 and at the end except the
acceleration (a step of A (2 pi f)^2), so the reference holds at 0 after the last cycle.

Reversals of the velocity are at t_m = m / (2 f), m = 1 .. 2 cycles - 1. The direction of a
reversal is the sign of the velocity AFTER it (design.md): odd m (top of the cosine,
positive to negative velocity) is -1, even m is +1. The end of the run is not a reversal (the
velocity goes to zero and stays). The start of motion at t = 0 is given as an anchor reversal
with direction +1 and ``is_start=True``: the stage starts from rest after a move in -x, so the
friction table needs it, while the metrics skip it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List

from qg_common.scenario import Scenario
from .errors import ReferenceSpecError

__all__ = ['ReferenceSpecError', 'Reversal', 'CosineReference', 'from_scenario']

# Times on the sample grid (k * Ts) are compared to reversal times with this slack [s].
_TIME_TOLERANCE_S = 1e-9


@dataclass(frozen=True)
class Reversal:
    """A velocity reversal of the reference: time [s], position [m], direction (+1 or -1).

    direction is the sign of the reference velocity after the reversal; is_start marks the
    anchor at the start of motion (t = 0), which is not a reversal of the paper.
    """

    time_s: float
    position_m: float
    direction: int
    is_start: bool = False


class CosineReference:
    """r(t) = A (1 - cos 2 pi f t) over ``cycles`` periods, then held at r = 0."""

    __slots__ = ('amplitude_m', 'frequency_hz', 'cycles', 'duration_s', '_omega',
                 '_start', '_last_index', '_last')

    def __init__(self, amplitude_m: float, frequency_hz: float, cycles: int) -> None:
        if not (math.isfinite(amplitude_m) and amplitude_m > 0.0):
            raise ReferenceSpecError(f'amplitude_m must be finite and > 0, got {amplitude_m!r}')
        if not (math.isfinite(frequency_hz) and frequency_hz > 0.0):
            raise ReferenceSpecError(f'frequency_hz must be finite and > 0, got {frequency_hz!r}')
        if isinstance(cycles, bool) or int(cycles) != cycles or cycles < 1:
            raise ReferenceSpecError(f'cycles must be an integer >= 1, got {cycles!r}')
        self.amplitude_m = float(amplitude_m)
        self.frequency_hz = float(frequency_hz)
        self.cycles = int(cycles)
        self.duration_s = self.cycles / self.frequency_hz
        self._omega = 2.0 * math.pi * self.frequency_hz
        self._start = Reversal(0.0, 0.0, +1, is_start=True)
        # Reversals are made on demand (a long run has millions); the last one is kept.
        self._last_index = 0
        self._last = self._start

    def _reversal(self, m: int) -> Reversal:
        """The m-th reversal (m = 1 .. 2 cycles - 1): t = m / 2f, odd m at the top (to -x)."""
        return Reversal(m / (2.0 * self.frequency_hz),
                        2.0 * self.amplitude_m if m % 2 else 0.0,
                        -1 if m % 2 else +1)

    def _moving(self, t: float) -> bool:
        return 0.0 <= t < self.duration_s

    def position_m(self, t: float) -> float:
        """r(t) [m]."""
        if not self._moving(t):
            return 0.0
        return self.amplitude_m * (1.0 - math.cos(self._omega * t))

    def velocity_mps(self, t: float) -> float:
        """r'(t) [m/s]."""
        if not self._moving(t):
            return 0.0
        return self.amplitude_m * self._omega * math.sin(self._omega * t)

    def acceleration_mps2(self, t: float) -> float:
        """r''(t) [m/s^2] (a step at t = 0 and at the end)."""
        if not self._moving(t):
            return 0.0
        return self.amplitude_m * self._omega * self._omega * math.cos(self._omega * t)

    def reversals(self) -> List[Reversal]:
        """The velocity reversals inside the run, in time order (the start anchor excluded)."""
        return [self._reversal(m) for m in range(1, 2 * self.cycles)]

    @property
    def start(self) -> Reversal:
        """The anchor at the start of motion (t = 0, direction +1, is_start=True)."""
        return self._start

    def last_reversal(self, t: float) -> Reversal:
        """The latest reversal at or before t (1 ns slack), else the start anchor. O(1)."""
        m = int(math.floor(2.0 * self.frequency_hz * (t + _TIME_TOLERANCE_S)))
        if m < 1:
            return self._start
        m = min(m, 2 * self.cycles - 1)
        if m != self._last_index:
            self._last_index, self._last = m, self._reversal(m)
        return self._last


def from_scenario(scenario: Scenario) -> CosineReference:
    """The scenario's reference."""
    ref = scenario.reference
    return CosineReference(ref.amplitude_m, ref.frequency_hz, ref.cycles)
