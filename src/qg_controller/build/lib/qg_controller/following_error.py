"""The following-error limit of a servo drive, without ROS.

When the tracking error |e| = |r - x| exceeds the limit, something is wrong that the control
law cannot fix (a jammed axis, a broken encoder, a wrong friction table, an absurd injected
step): the drive stops the motion. ``qg_controller.law.Controller`` checks the limit once per
sample and, from the first sample over it, commands 0 A (the drive is disabled) until it is
reset, like a drive's latched following-error alarm. This module holds what describes it.

The default, 1 mm, is far above any error of the paper's runs (the largest, ~30 um, is the
glitch without friction compensation) and far below the 10 mm stroke of the reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

__all__ = ['DEFAULT_FOLLOWING_ERROR_LIMIT_M', 'FollowingErrorAlarm',
           'validate_following_error_limit']

DEFAULT_FOLLOWING_ERROR_LIMIT_M = 1e-3


def validate_following_error_limit(limit_m: float) -> Optional[str]:
    """None when ``limit_m`` [m] is usable (finite and >= 0; 0 disables the check), else why not."""
    if isinstance(limit_m, bool) or not isinstance(limit_m, (int, float)):
        return f'following_error_limit_m must be a number, got {limit_m!r}'
    if not math.isfinite(limit_m) or limit_m < 0.0:
        return f'following_error_limit_m must be finite and >= 0 m (0 disables), got {limit_m!r}'
    return None


@dataclass(frozen=True)
class FollowingErrorAlarm:
    """The sample at which |e| first exceeded the limit: step k, t = k Ts [s], e [m], limit [m]."""

    step: int
    time_s: float
    error_m: float
    limit_m: float

    def describe(self) -> str:
        """One line: what happened, where, and what the drive does now."""
        return (f'following error |e| = {abs(self.error_m) * 1e3:.6g} mm at step {self.step} '
                f'(t = {self.time_s:.6g} s, e = {self.error_m:.6g} m) exceeds the limit '
                f'{self.limit_m * 1e3:.6g} mm: motion stopped, 0 A commanded from now on '
                '(latched)')
