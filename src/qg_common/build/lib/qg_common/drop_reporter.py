"""Counting dropped messages and logging them without flooding the log (no rclpy).

A node at 1 kHz that drops every message of a faulty publisher would write a thousand lines a
second; :class:`DropReporter` writes the first few of each kind, then one in ``every`` with the
count so far, and keeps the totals for the line at the end of a run.
"""

from __future__ import annotations

from typing import Dict, Protocol

__all__ = ['DropReporter', 'Logger']


class Logger(Protocol):
    """What DropReporter needs of a logger: an rclpy logger, or anything with these methods."""

    def debug(self, message: str) -> object: ...

    def info(self, message: str) -> object: ...

    def warning(self, message: str) -> object: ...

    def error(self, message: str) -> object: ...


class DropReporter:
    """Counts the messages a node drops, per kind, and logs them without flooding the log.

    The first ``first`` drops of each kind are logged (one line each, at the given level),
    then every ``every``-th with the count so far: a faulty publisher at 1 kHz costs a few
    lines, not a thousand per second.
    """

    def __init__(self, logger: Logger, first: int = 10, every: int = 1000) -> None:
        self._logger = logger
        self._first = first
        self._every = every
        self.counts: Dict[str, int] = {}

    @property
    def total(self) -> int:
        """Messages dropped so far, all kinds together."""
        return sum(self.counts.values())

    def drop(self, kind: str, text: str, level: str = 'warning') -> None:
        """Count one dropped message of ``kind``; log ``text`` at ``level`` if it is its turn."""
        count = self.counts.get(kind, 0) + 1
        self.counts[kind] = count
        if count <= self._first:
            getattr(self._logger, level)(text)
        elif count % self._every == 0:
            getattr(self._logger, level)(f'{text} ({count} {kind} messages dropped so far)')
