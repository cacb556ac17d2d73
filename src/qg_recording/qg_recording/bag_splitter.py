"""One bag per episode of a graph that stays up: the recorder's split and pause, without rclpy.

The recorder node's ``~/split_bag`` (``qg_msgs/srv/SplitBag``) asks :meth:`BagSplitter.split`:
the bag open is closed (what DDS holds written first, up to each named topic's last step),
and recording goes on into the next bag named, or pauses (no name: nothing between two
episodes belongs to a bag) until a split names one. A bag that could not be finished cleanly
(a full disk, two graphs in one bag) fails the recorder: no further split is accepted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, List, Mapping, Protocol

from .bag_recorder import BagRecorder, RecordingError
from .recording_session import Log, ReaderGraph, RecordingSession, StopRules

__all__ = ['BagSplitter', 'SplitAnswer', 'SplitReaders']


class SplitReaders(ReaderGraph, Protocol):
    """The readers, which a paused recorder empties."""

    def discard_waiting(self) -> int:
        """Take and drop what every reader holds; the count."""


@dataclass
class SplitAnswer:
    """What a split did, as SplitBag's response says it."""

    success: bool
    message: str
    closed_bag: str = ''
    report: List[str] = field(default_factory=list)


class BagSplitter:
    """The recording session of the bag open now, and the split to the next one.

    ``new_bag(path)`` creates a bag (RecordingError when it cannot: the folder exists)."""

    def __init__(self, bag: BagRecorder, readers: SplitReaders, rules: StopRules, log: Log,
                 new_bag: Callable[[Path], BagRecorder]) -> None:
        self._readers, self._rules, self._log, self._new_bag = readers, rules, log, new_bag
        self.session = RecordingSession(bag, readers, rules, log)
        self.paused = False

    def split(self, output: str, last_steps: Mapping[str, int]) -> SplitAnswer:
        """Close the bag (each topic of ``last_steps`` recorded up to that step, absolute
        names) and record on into ``output``; '': record nothing until the next split."""
        session = self.session
        closed = '' if self.paused else str(session.bag.path)
        if session.failed or session.stop_requested:
            return SplitAnswer(False, 'the recorder is stopping', closed)
        try:
            bag = self._new_bag(Path(output)) if output else None
        except RecordingError as exc:
            self._log.error(f'split refused: {exc}')
            return SplitAnswer(False, str(exc), closed)
        report: List[str] = []
        if not self.paused:
            summary = session.close(target=session.target_at(last_steps) if last_steps else None)
            report = summary.lines() if summary is not None else []
            if session.exit_code != 0:   # the bag failed or mixes two graphs: the node ends
                session.failed = True
                if bag is not None:
                    bag.close()
                return SplitAnswer(False, f'{session.bag.path} could not be finished cleanly',
                                   closed, report)
        self.paused = bag is None
        if bag is not None:
            self.session = RecordingSession(bag, self._readers, self._rules, self._log)
        message = f'recording into {bag.path}' if bag else 'recording paused'
        self._log.info(f'bag {closed or "(none)"} closed; {message}')
        return SplitAnswer(True, message, closed, report)

    def poll(self) -> None:
        """Take what the readers hold into the bag; paused, take it and drop it."""
        if self.paused:
            self._readers.discard_waiting()
        else:
            self.session.poll()
