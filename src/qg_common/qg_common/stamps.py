"""Stamps of simulated time, exact on the sample grid (integer nanoseconds, no drift)."""

from __future__ import annotations

from typing import Tuple

from builtin_interfaces.msg import Time

__all__ = ['sim_stamp', 'step_stamp', 'stamp_to_s', 'period_ns', 'step_sec_nanosec']


def sim_stamp(time_s: float) -> Time:
    """builtin_interfaces/Time of a simulated time [s], exact on the 1 ms grid."""
    nanoseconds = int(round(time_s * 1e9))
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def period_ns(sample_period_s: float) -> int:
    """The control period Ts in integer nanoseconds, the grid of every stamp."""
    return int(round(sample_period_s * 1e9))


def step_sec_nanosec(step: int, period_ns: int) -> Tuple[int, int]:
    """(sec, nanosec) of control step k: t = k Ts in integer nanoseconds (``period_ns``)."""
    return divmod(step * period_ns, 1_000_000_000)


def step_stamp(step: int, sample_period_s: float) -> Time:
    """Stamp of control step k: t = k Ts, computed in integer nanoseconds (no drift)."""
    sec, nanosec = step_sec_nanosec(step, period_ns(sample_period_s))
    return Time(sec=sec, nanosec=nanosec)


def stamp_to_s(stamp: Time) -> float:
    """A builtin_interfaces/Time as seconds [s]."""
    return stamp.sec + stamp.nanosec * 1e-9
