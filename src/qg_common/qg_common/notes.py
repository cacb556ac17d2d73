"""What a procedure (the tuner, the identification, a bag reader) says as it goes, collected
by one small object instead of ``lines`` and ``warnings`` lists handed down as output
parameters: ``say`` a line, ``warn`` a warning (its text starts with 'warning:'), ``note``
either by that prefix."""

from __future__ import annotations

from typing import Iterable, List

__all__ = ['Notes']


class Notes:
    """The lines and the warnings of one run, in the order they were said."""

    def __init__(self, notes: Iterable[str] = ()) -> None:
        self.lines: List[str] = []
        self.warnings: List[str] = []
        for text in notes:
            self.note(text)

    def say(self, line: str) -> None:
        self.lines.append(line)

    def warn(self, line: str) -> None:
        self.warnings.append(line)

    def note(self, text: str) -> None:
        """A line or, when it starts with 'warning:', a warning."""
        (self.warnings if text.startswith('warning:') else self.lines).append(text)

    def extend(self, other: 'Notes', prefix: str = '') -> None:
        """Another run's notes after these, each line prefixed (warnings as they are)."""
        self.lines += [prefix + line for line in other.lines]
        self.warnings += other.warnings
