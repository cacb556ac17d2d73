"""Position references of one axis and their velocity reversals, known exactly.

Every reference offers position_m(t), velocity_mps(t), acceleration_mps2(t), duration_s,
reversals(), start, last_reversal(t) (O(1)) and reversal_acceleration_mps2(rev): what the
control law, the multirate feedforward (position and velocity at the frame ends) and the
step-injection table need. Two shapes, chosen by the scenario's ``reference: shape``:

**cosine** (the default; Fig. 6(a) of the paper)

    r(t) = A (1 - cos 2 pi f t) [m]   for 0 <= t < cycles / f,   r = 0 otherwise.

Position, velocity and acceleration are continuous at t = 0 and at the end except the
acceleration (a step of A (2 pi f)^2), so the reference holds at 0 after the last cycle.

Reversals of the velocity are at t_m = m / (2 f), m = 1 .. 2 cycles - 1. The direction of a
reversal is the sign of the velocity AFTER it: odd m (top of the cosine,
positive to negative velocity) is -1, even m is +1. The end of the run is not a reversal (the
velocity goes to zero and stays). The start of motion at t = 0 is given as an anchor reversal
with direction +1 and ``is_start=True``: the stage starts from rest after a move in -x, so the
friction table needs it, while the metrics skip it.

**circle** (one axis of an ISO 230-4 circular test; ``CircleReference``, ``CirclePath``)

The tool point runs on a circle of radius R at the feed v = F / 60, counter-clockwise (s = +1)
or clockwise (s = -1), at the angle theta(t) = theta_0 + s phi(t) about the circle's centre.
It starts at rest at theta_0 = -45 deg (ccw) or 135 deg (cw): the diagonal where both axes
leave in + from rest, as the cosine does, so the start anchor (direction +1) and the stage's
default rest state (last moved in -x) hold for either axis. The travelled angle phi(t):

* lead-in, 0 <= t < T_in: phi'' = (omega / T_in) (1 - cos 2 pi t / T_in), from rest to the
  angular speed omega = v / R with a continuous tangential acceleration (a raised cosine);
  the lead-in arc is omega T_in / 2;
* constant feed: phi(t) = omega (t - T_in / 2);
* lead-out over T_out, the mirror image, ending at rest after ``turns`` whole turns, back at
  the start point, where the reference holds.

Axis positions are relative to the start point (both axes start at 0, as the stage does):
x = R (cos theta - cos theta_0), y = R (sin theta - sin theta_0); the circle's centre is at
(-R cos theta_0, -R sin theta_0). x reverses at theta = 0 (direction -1) and 180 deg (+1), y
at 90 (-1) and 270 deg (+1). Both ramp arcs are below 45 deg (checked), so every reversal is
at constant feed and exact in closed form: the first at t_0 = T_in / 2 + phi_1 / omega
(phi_1 = 45 or 135 deg), then every T_half = pi / omega, with the acceleration v^2 / R (the
centripetal one; the tangential one is 0 there).

reversal_acceleration_mps2(rev) is the magnitude of the reference's acceleration at a reversal
(A (2 pi f)^2 for the cosine, v^2 / R for the circle); for the start anchor it is that of the
reversals that follow (the same for both shapes), since what the start prepares is their
injected step (qg_controller.step_injection.StepInjectionTable).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Union

from qg_common.scenario import CircleReferenceParams, Scenario

from .errors import ReferenceSpecError

__all__ = ['ReferenceSpecError', 'Reversal', 'Reference', 'CosineReference', 'CirclePath',
           'CircleReference', 'from_scenario', 'circle_from_params']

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

    def reversal_acceleration_mps2(self, reversal: Reversal) -> float:
        """|r''| at a reversal [m/s^2]: A (2 pi f)^2 at every one (the start anchor included)."""
        return self.amplitude_m * self._omega * self._omega

    def last_reversal(self, t: float) -> Reversal:
        """The latest reversal at or before t (1 ns slack), else the start anchor. O(1)."""
        m = int(math.floor(2.0 * self.frequency_hz * (t + _TIME_TOLERANCE_S)))
        if m < 1:
            return self._start
        m = min(m, 2 * self.cycles - 1)
        if m != self._last_index:
            self._last_index, self._last = m, self._reversal(m)
        return self._last


class CirclePath:
    """The angle law of a circle (module docstring), shared by its two axes.

    radius_m R, feed_m_per_min F, direction 'ccw' / 'cw', turns (whole turns, ramps
    included), lead_in_s T_in and lead_out_s T_out (> 0; each ramp's arc below 45 deg).
    """

    __slots__ = ('radius_m', 'feed_m_per_min', 'direction', 'turns', 'lead_in_s', 'lead_out_s',
                 'speed_mps', 'angular_speed_rad_s', 'reversal_acceleration_mps2', 'sense',
                 'start_angle_rad', 'duration_s', 'constant_feed_start_s', 'constant_feed_end_s',
                 'total_angle_rad', '_w_in', '_w_out', '_c_in', '_c_out')

    def __init__(self, radius_m: float, feed_m_per_min: float, direction: str, turns: int,
                 lead_in_s: float, lead_out_s: float) -> None:
        for name, value in (('radius_m', radius_m), ('feed_m_per_min', feed_m_per_min),
                            ('lead_in_s', lead_in_s), ('lead_out_s', lead_out_s)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not (math.isfinite(value) and value > 0.0):
                raise ReferenceSpecError(f'{name} must be finite and > 0, got {value!r}')
        if direction not in ('ccw', 'cw'):
            raise ReferenceSpecError(f'direction must be ccw or cw, got {direction!r}')
        if isinstance(turns, bool) or int(turns) != turns or turns < 1:
            raise ReferenceSpecError(f'turns must be an integer >= 1, got {turns!r}')
        self.radius_m = float(radius_m)
        self.feed_m_per_min = float(feed_m_per_min)
        self.direction = direction
        self.turns = int(turns)
        self.lead_in_s = float(lead_in_s)
        self.lead_out_s = float(lead_out_s)
        self.speed_mps = self.feed_m_per_min / 60.0
        omega = self.speed_mps / self.radius_m
        self.angular_speed_rad_s = omega
        self.reversal_acceleration_mps2 = self.speed_mps ** 2 / self.radius_m
        for name, ramp in (('lead_in_s', self.lead_in_s), ('lead_out_s', self.lead_out_s)):
            if not 0.5 * omega * ramp < 0.25 * math.pi:
                raise ReferenceSpecError(
                    f'{name} {ramp!r} s gives a ramp arc of {math.degrees(0.5 * omega * ramp):.1f}'
                    ' deg; it must be below 45 deg so that every reversal is at constant feed')
        self.sense = 1 if direction == 'ccw' else -1
        self.start_angle_rad = -0.25 * math.pi if direction == 'ccw' else 0.75 * math.pi
        self.total_angle_rad = 2.0 * math.pi * self.turns
        self.duration_s = (self.total_angle_rad / omega
                           + 0.5 * (self.lead_in_s + self.lead_out_s))
        self.constant_feed_start_s = self.lead_in_s
        self.constant_feed_end_s = self.duration_s - self.lead_out_s
        self._w_in = omega / self.lead_in_s
        self._w_out = omega / self.lead_out_s
        self._c_in = self.lead_in_s / (2.0 * math.pi)
        self._c_out = self.lead_out_s / (2.0 * math.pi)

    def angle(self, t: float):
        """(phi, phi', phi'') at t: travelled angle [rad], its rates [rad/s, rad/s^2]."""
        if t <= 0.0:
            return 0.0, 0.0, 0.0
        if t < self.lead_in_s:
            c, w = self._c_in, self._w_in
            s = math.sin(0.5 * t / c)
            # t^2 / 2 - c^2 (1 - cos(t / c)), with 1 - cos = 2 sin^2 (no cancellation near 0)
            return (w * (0.5 * t * t - 2.0 * c * c * s * s), w * (t - c * math.sin(t / c)),
                    2.0 * w * s * s)
        omega = self.angular_speed_rad_s
        if t < self.constant_feed_end_s:
            return omega * (t - 0.5 * self.lead_in_s), omega, 0.0
        if t < self.duration_s:
            u = self.duration_s - t
            c, w = self._c_out, self._w_out
            s = math.sin(0.5 * u / c)
            return (self.total_angle_rad - w * (0.5 * u * u - 2.0 * c * c * s * s),
                    w * (u - c * math.sin(u / c)), -2.0 * w * s * s)
        return self.total_angle_rad, 0.0, 0.0

    def theta(self, t: float) -> float:
        """The angle about the centre [rad] (not wrapped)."""
        return self.start_angle_rad + self.sense * self.angle(t)[0]

    @property
    def centre_m(self):
        """(x, y) of the circle's centre in axis coordinates (the start point is (0, 0)) [m]."""
        return (-self.radius_m * math.cos(self.start_angle_rad),
                -self.radius_m * math.sin(self.start_angle_rad))

    def first_reversal_angle_rad(self, axis: str) -> float:
        """phi_1 of an axis: the travelled angle of its first reversal (45 or 135 deg)."""
        first_x = self.direction == 'ccw'      # ccw from -45 deg meets 0 deg first
        return 0.25 * math.pi if (axis == 'x') == first_x else 0.75 * math.pi


class CircleReference:
    """One axis ('x' or 'y') of a CirclePath (module docstring)."""

    __slots__ = ('path', 'axis', 'duration_s', '_R', '_c0', '_s0', '_theta0', '_sense',
                 '_start', '_first_s', '_half_s', '_count', '_top_m', '_bottom_m', '_last_index',
                 '_last', '_is_x')

    def __init__(self, path: CirclePath, axis: str) -> None:
        if axis not in ('x', 'y'):
            raise ReferenceSpecError(f'axis must be x or y, got {axis!r}')
        self.path = path
        self.axis = axis
        self._is_x = axis == 'x'
        self.duration_s = path.duration_s
        self._R = path.radius_m
        self._theta0 = path.start_angle_rad
        self._c0 = math.cos(self._theta0)
        self._s0 = math.sin(self._theta0)
        self._sense = path.sense
        base = self._c0 if self._is_x else self._s0
        self._top_m = self._R * (1.0 - base)
        self._bottom_m = self._R * (-1.0 - base)
        omega = path.angular_speed_rad_s
        self._first_s = 0.5 * path.lead_in_s + path.first_reversal_angle_rad(axis) / omega
        self._half_s = math.pi / omega
        self._count = 2 * path.turns
        self._start = Reversal(0.0, 0.0, +1, is_start=True)
        self._last_index = -1
        self._last = self._start

    # Kept for the tools that read a reference's parameters by name.
    @property
    def radius_m(self) -> float:
        return self._R

    @property
    def reversal_time_step_s(self) -> float:
        """T_half = pi / omega [s] between consecutive reversals of the axis."""
        return self._half_s

    def _reversal(self, m: int) -> Reversal:
        """The m-th reversal (m = 0 .. 2 turns - 1): even m at the top (to -), odd at the bottom."""
        top = m % 2 == 0
        return Reversal(self._first_s + m * self._half_s,
                        self._top_m if top else self._bottom_m, -1 if top else +1)

    def position_m(self, t: float) -> float:
        if not 0.0 < t < self.duration_s:
            return 0.0
        theta = self._theta0 + self._sense * self.path.angle(t)[0]
        if self._is_x:
            return self._R * (math.cos(theta) - self._c0)
        return self._R * (math.sin(theta) - self._s0)

    def velocity_mps(self, t: float) -> float:
        if not 0.0 < t < self.duration_s:
            return 0.0
        phi, dphi, _ = self.path.angle(t)
        theta = self._theta0 + self._sense * phi
        if self._is_x:
            return -self._R * math.sin(theta) * self._sense * dphi
        return self._R * math.cos(theta) * self._sense * dphi

    def acceleration_mps2(self, t: float) -> float:
        if not 0.0 < t < self.duration_s:
            return 0.0
        phi, dphi, ddphi = self.path.angle(t)
        theta = self._theta0 + self._sense * phi
        c, s = math.cos(theta), math.sin(theta)
        if self._is_x:
            return -self._R * (c * dphi * dphi + self._sense * s * ddphi)
        return self._R * (-s * dphi * dphi + self._sense * c * ddphi)

    def reversals(self) -> List[Reversal]:
        """The velocity reversals inside the run, in time order (the start anchor excluded)."""
        return [self._reversal(m) for m in range(self._count)]

    @property
    def start(self) -> Reversal:
        return self._start

    def reversal_acceleration_mps2(self, reversal: Reversal) -> float:
        """v^2 / R at every reversal of the axis (the start anchor: that of the reversals)."""
        return self.path.reversal_acceleration_mps2

    def last_reversal(self, t: float) -> Reversal:
        """The latest reversal at or before t (1 ns slack), else the start anchor. O(1)."""
        m = int(math.floor((t + _TIME_TOLERANCE_S - self._first_s) / self._half_s))
        if m < 0:
            return self._start
        m = min(m, self._count - 1)
        if m != self._last_index:
            self._last_index, self._last = m, self._reversal(m)
        return self._last


Reference = Union[CosineReference, CircleReference]


def circle_from_params(params: CircleReferenceParams) -> CircleReference:
    """The CircleReference of a scenario's ``reference: shape: circle`` section."""
    path = CirclePath(params.radius_m, params.feed_m_per_min, params.direction,
                      params.turns, params.lead_in_s, params.lead_out_s)
    return CircleReference(path, params.axis)


def from_scenario(scenario: Scenario) -> Reference:
    """The scenario's reference (cosine or one axis of a circle)."""
    ref = scenario.reference
    if ref.shape == 'circle':
        return circle_from_params(ref)
    return CosineReference(ref.amplitude_m, ref.frequency_hz, ref.cycles)
