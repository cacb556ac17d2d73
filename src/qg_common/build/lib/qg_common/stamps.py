"""Stamps of simulated time, exact on the sample grid (integer nanoseconds, no drift)."""

from __future__ import annotations

from builtin_interfaces.msg import Time

__all__ = ['sim_stamp', 'step_stamp', 'stamp_to_s']


def sim_stamp(time_s: float) -> Time:
    """builtin_interfaces/Time of a simulated time [s], exact on the 1 ms grid."""
    nanoseconds = int(round(time_s * 1e9))
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def step_stamp(step: int, sample_period_s: float) -> Time:
    """Stamp of control step k: t = k Ts, computed in integer nanoseconds (no drift)."""
    nanoseconds = step * int(round(sample_period_s * 1e9))
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def stamp_to_s(stamp: Time) -> float:
    """A builtin_interfaces/Time as seconds [s]."""
    return stamp.sec + stamp.nanosec * 1e-9
