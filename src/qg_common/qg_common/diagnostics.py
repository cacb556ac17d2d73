"""The loop's health as ROS's /diagnostics reports it: a level (OK, WARN, ERROR) and key values.

The core, without rclpy: a node counts (:class:`LoopCounts`, cumulative, cheap on the 1 kHz
path) and :class:`HealthMonitor` turns two looks at them (once a second of wall time, and at
each quicker check) into rates and a :class:`HealthReport`; ``qg_common.diagnostics_ros``
only fills the DiagnosticArray. No hysteresis: the rates are over the window since the last
report, so a level recovers at the first report whose window is clean, and a lost peer (no
message for ``peer_timeout_s`` while one is expected, or none discovered) is ERROR until a
message arrives again.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Tuple

from .parameters import ParameterSpec

__all__ = ['DIAGNOSTICS_PARAMETERS', 'DIAGNOSTICS_TOPIC', 'ERROR', 'HealthMonitor', 'LoopView',
           'HealthReport', 'HealthThresholds', 'LoopCounts', 'OK', 'WARN']

DIAGNOSTICS_TOPIC = '/diagnostics'
OK, WARN, ERROR = 0, 1, 2          # diagnostic_msgs/DiagnosticStatus levels
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR'}

def _threshold(name: str, default: float, description: str, top: float) -> ParameterSpec:
    return ParameterSpec(f'diagnostics.{name}', default, '/diagnostics: ' + description,
                         read_only=True, float_range=(0.0, top))


DIAGNOSTICS_PARAMETERS = (
    _threshold('warn_missed_deadlines_per_s', 1.0, 'WARN at this many missed deadlines per '
               'second (0: never)', 1e6),
    _threshold('error_missed_deadlines_per_s', 100.0, 'ERROR at this many missed deadlines per '
               'second (0: never)', 1e6),
    _threshold('warn_late_commands_per_s', 1.0, 'WARN at this many late or dropped commands '
               '(the controller: samples it could not answer) per second (0: never)', 1e6),
    _threshold('error_late_commands_per_s', 100.0, 'ERROR at this many late or dropped commands '
               '(the controller: samples it could not answer) per second (0: never)', 1e6),
    _threshold('warn_following_error_m', 1e-3, 'WARN when |e| exceeded this over the last '
               'second [m] (0: never)', 1.0),
    _threshold('warn_saturated_fraction', 0.5, 'WARN when at least this fraction of the last '
               'second\'s commands hit the current limit', 1.0),
    _threshold('peer_timeout_s', 0.3, 'ERROR when no message came from the peer (the plant, the '
               'controller) for this long while one is expected [s]', 3600.0),
)


@dataclass(frozen=True)
class HealthThresholds:
    """The levels' thresholds (``DIAGNOSTICS_PARAMETERS``, by their names without the prefix)."""

    warn_missed_deadlines_per_s: float = 1.0
    error_missed_deadlines_per_s: float = 100.0
    warn_late_commands_per_s: float = 1.0
    error_late_commands_per_s: float = 100.0
    warn_following_error_m: float = 1e-3
    warn_saturated_fraction: float = 0.5
    peer_timeout_s: float = 0.3

    @classmethod
    def from_parameters(cls, values: Dict[str, Any]) -> 'HealthThresholds':
        return cls(**{spec.name.split('.', 1)[1]: float(values[spec.name])
                      for spec in DIAGNOSTICS_PARAMETERS})


@dataclass
class LoopCounts:
    """What a node counts as it runs (cumulative, from its start); the 1 kHz path touches only
    :meth:`answered` and :meth:`heard`."""

    samples: int = 0
    saturated: int = 0
    missed_deadlines: int = 0
    late_commands: int = 0
    max_abs_error_m: float = 0.0     # since the last report (reset by the monitor)
    last_heard_s: Optional[float] = None   # wall time of the peer's last message

    def answered(self, error_m: float, saturated: bool) -> None:
        self.samples += 1
        if saturated:
            self.saturated += 1
        if abs(error_m) > self.max_abs_error_m:
            self.max_abs_error_m = abs(error_m)

    def heard(self, now_s: float) -> None:
        self.last_heard_s = now_s


@dataclass(frozen=True)
class LoopView:
    """What the node says of its state at a report, besides its counts."""

    state: str                       # the lifecycle state's label, e.g. 'active'
    peers: int                       # publishers of what it takes in
    expecting: bool                  # a loop runs: the peer should be sending
    real_time_factor: Optional[float] = None
    fault: Optional[str] = None      # a latched fault (one line): ERROR


@dataclass(frozen=True)
class HealthReport:
    level: int
    message: str
    values: Tuple[Tuple[str, str], ...]


class HealthMonitor:
    """Levels from :class:`LoopCounts` between two reports (module docstring)."""

    def __init__(self, thresholds: HealthThresholds, counts: LoopCounts, now_s: float) -> None:
        self.thresholds = thresholds
        self.counts = counts
        self._mark = (now_s, counts.missed_deadlines, counts.late_commands, counts.samples,
                      counts.saturated)
        self._started_s = now_s

    def report(self, view: LoopView, now_s: float, window_end: bool = True) -> HealthReport:
        """The level now; ``window_end``: the rates' window closes here (the 1 Hz report),
        else a quick look (the rates of the open window, the peer's silence)."""
        t = self.thresholds
        c = self.counts
        mark_s, missed0, late0, samples0, saturated0 = self._mark
        span_s = max(now_s - mark_s, 1e-3)
        missed = (c.missed_deadlines - missed0) / span_s
        late = (c.late_commands - late0) / span_s
        samples = c.samples - samples0
        saturated = (c.saturated - saturated0) / samples if samples else 0.0
        error_m = c.max_abs_error_m
        heard = c.last_heard_s if c.last_heard_s is not None else self._started_s
        silent_s = now_s - heard
        problems: List[Tuple[int, str]] = []
        if view.fault:
            problems.append((ERROR, view.fault))
        if view.expecting and view.peers == 0:
            problems.append((ERROR, 'no peer discovered'))
        elif view.expecting and silent_s >= t.peer_timeout_s:
            problems.append((ERROR, f'peer silent for {silent_s:.1f} s'))
        problems += _rated('missed deadlines', missed, t.warn_missed_deadlines_per_s,
                           t.error_missed_deadlines_per_s)
        problems += _rated('late commands', late, t.warn_late_commands_per_s,
                           t.error_late_commands_per_s)
        if t.warn_following_error_m > 0.0 and error_m > t.warn_following_error_m:
            problems.append((WARN, f'|e| {error_m * 1e3:.3g} mm'))
        if samples and saturated >= t.warn_saturated_fraction:
            problems.append((WARN, f'{saturated:.0%} of commands at the current limit'))
        level = max((lv for lv, _ in problems), default=OK)
        message = '; '.join(text for lv, text in problems if lv == level) if problems else (
            view.state if view.state != 'active' else 'running' if view.expecting else 'ready')
        values = (('state', view.state), ('peers', str(view.peers)),
                  ('missed deadlines per s', f'{missed:.3g}'),
                  ('late commands per s', f'{late:.3g}'),
                  ('following error max [m]', f'{error_m:.6g}'),
                  ('saturated fraction', f'{saturated:.3g}'),
                  ('peer silent [s]', f'{silent_s:.3g}'))
        if view.real_time_factor is not None:
            values += (('real-time factor', f'{view.real_time_factor:.4g}'),)
        if window_end:
            self._mark = (now_s, c.missed_deadlines, c.late_commands, c.samples, c.saturated)
            c.max_abs_error_m = 0.0
        return HealthReport(level, message, values)


def _rated(what: str, per_s: float, warn: float, error: float) -> List[Tuple[int, str]]:
    if error > 0.0 and per_s >= error:
        return [(ERROR, f'{what} {per_s:.3g}/s')]
    if warn > 0.0 and per_s >= warn:
        return [(WARN, f'{what} {per_s:.3g}/s')]
    return []
