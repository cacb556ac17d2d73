"""What the bench reads from the nodes' logs: rclpy log lines and the recorder's summary."""

from __future__ import annotations

import re
from typing import Dict, List, Optional, Tuple

__all__ = ['log_events', 'first_event', 'recorder_summary']

_LOG_LINE = re.compile(r'^\[(\w+)\] \[(\d+\.\d+)\] \[([^\]]+)\]: (.*)$')


def log_events(text: str) -> List[Tuple[float, str, str]]:
    """(wall time [s, system clock], level, message) of each rclpy log line."""
    events = []
    for line in text.splitlines():
        m = _LOG_LINE.match(line.strip())
        if m:
            events.append((float(m.group(2)), m.group(1), m.group(4)))
    return events


def first_event(events, needle: str) -> Optional[Tuple[float, str]]:
    for t, _level, message in events:
        if needle in message:
            return t, message
    return None


_RECORDED_STEPS = re.compile(
    r'^(?P<topic>/\S+): recorded (?P<count>\d+) of (?P<published>\d+) published '
    r'\(steps (?P<first>\d+)\.\.(?P<last>\d+), (?P<missing>\d+) missing'
    r'(?:, (?P<repeated>\d+) repeated)?')
_RECORDED_PLAIN = re.compile(r'^(?P<topic>/\S+): recorded (?P<count>\d+) messages?$')


def recorder_summary(text: str) -> Dict[str, dict]:
    """The recorder's per-topic summary lines, parsed."""
    topics: Dict[str, dict] = {}
    for _t, _level, message in log_events(text):
        m = _RECORDED_STEPS.match(message)
        if m:
            topics[m.group('topic')] = {
                'recorded': int(m.group('count')), 'published_by_steps': int(m.group('published')),
                'first_step': int(m.group('first')), 'last_step': int(m.group('last')),
                'missing': int(m.group('missing')), 'repeated': int(m.group('repeated') or 0),
                'line': message}
            continue
        m = _RECORDED_PLAIN.match(message)
        if m:
            topics[m.group('topic')] = {'recorded': int(m.group('count')), 'line': message}
    return topics
