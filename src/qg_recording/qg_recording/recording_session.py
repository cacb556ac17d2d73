"""What the ``recorder`` node decides, without rclpy: when to take, when to stop, its exit code.

A :class:`RecordingSession` feeds a :class:`~qg_recording.bag_recorder.BagRecorder` from the
DDS readers, which it sees only through a :class:`ReaderGraph` (take one message, count and
name the publishers of a topic); the node supplies that and calls :meth:`poll`, :attr:`done`
and :meth:`close`.

Polled, not called back: every ``TAKE_PERIOD_S`` the readers give what DDS holds, at most
``BATCH_LIMIT`` messages (so the executor still runs), topics taking turns ``TAKE_ROUND``
messages each (one busy topic must not starve the others: a starved reader falls hundreds of
steps behind on a loaded machine). An executor event and a callback per message cost more
than writing it. A recorder starved of CPU loses nothing: what overflows its receive queue is
sent again from the publishers' history (RELIABLE).

Stopping: a stop request, a write that failed (a full disk: exit 1), a second publisher on a
streamed topic (two graphs on one domain and namespace, the bag would mix them: exit 3),
``stop_after_messages``, ``idle_timeout_s`` once every streamed publisher left, ``duration_s``.
At the close what DDS holds is taken and written, and a topic lagging the others is waited
for (at most ``DRAIN_LIMIT_S``) while its publisher is there to re-send what it missed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, Dict, Iterable, Mapping, Optional, Protocol, Sequence, Tuple

from .bag_recorder import BagRecorder, BagSummary, TopicStats
from .errors import RecordingError

__all__ = ['BATCH_LIMIT', 'DRAIN_LIMIT_S', 'EXIT_FOREIGN_PUBLISHER', 'EXIT_WRITE_FAILED',
           'PUBLISHER_CHECK_S', 'TAKE_PERIOD_S', 'TAKE_ROUND', 'CatchUpTarget', 'Log',
           'ReaderGraph', 'RecordingSession', 'StopRules', 'catch_up_target']

TAKE_PERIOD_S = 0.01     # the readers are polled this often (at 1 kHz: 50 messages a time) [s]
BATCH_LIMIT = 2000       # messages taken per poll at most, so the executor still runs
TAKE_ROUND = 64          # messages one topic takes before the next topic's turn
DRAIN_LIMIT_S = 5.0      # at close, take what DDS holds for at most this long [s]
DRAIN_WAIT_S = 0.01      # ... looking again this often for a lagging topic [s]
PUBLISHER_CHECK_S = 1.0  # publishers counted for a foreign one at most this often [s]
EXIT_WRITE_FAILED = 1    # the bag could not be written (full disk) or finished
EXIT_FOREIGN_PUBLISHER = 3   # another graph's publisher on a recorded topic: the bag is mixed

# Per streamed topic: the step (or for /clock the stamp [ns]) it must reach before the close.
CatchUpTarget = Dict[str, Tuple[Optional[int], Optional[int]]]


class Log(Protocol):
    """Where the session's lines go (an rclpy logger)."""

    def debug(self, message: str) -> Any: ...
    def info(self, message: str) -> Any: ...
    def error(self, message: str) -> Any: ...


class ReaderGraph(Protocol):
    """The recorder's DDS readers, one a topic. ``publisher_count`` and ``publisher_nodes``
    may raise once the ROS context is gone."""

    def take(self, topic: str) -> Optional[bytes]:
        """The next CDR message DDS holds for ``topic``; None when none (or it cannot take)."""

    def publisher_count(self, topic: str) -> int:
        """Publishers the topic's reader is matched with now."""

    def publisher_nodes(self, topic: str) -> Iterable[str]:
        """The publishing nodes' full names (``/ns/name``)."""


@dataclass(frozen=True)
class StopRules:
    """When the recorder stops by itself; 0: never."""

    stop_after_messages: int = 0
    duration_s: float = 0.0          # wall clock from the start [s]
    idle_timeout_s: float = 0.0      # wall clock without a streamed message, publishers gone [s]


def _reaches(stats: TopicStats, step: int) -> Optional[Tuple[Optional[int], Optional[int]]]:
    """What ``stats``' topic must reach to hold ``step``: the step itself, or for /clock the
    tick of that step (step k at k times its tick period); None when that cannot be said."""
    if stats.has_step:
        return (step, None)
    if stats.ticks and stats.period_ns:
        return (None, step * stats.period_ns)
    return None


def catch_up_target(streamed: Sequence[TopicStats]) -> CatchUpTarget:
    """Per streamed topic that has messages: the highest step any streamed topic reached; what
    the graph had published when the stop came."""
    steps = [s.last_step for s in streamed if s.has_step and s.last_step is not None]
    if not steps:
        return {}
    target: CatchUpTarget = {}
    for s in streamed:
        reach = _reaches(s, max(steps)) if s.count else None
        if reach is not None:
            target[s.topic] = (reach[0], None if reach[1] is None else max(s.last_ns, reach[1]))
    return target


class RecordingSession:
    """The bag being recorded from ``graph``'s readers; ``exit_code`` is the process's."""

    def __init__(self, bag: BagRecorder, graph: ReaderGraph, rules: StopRules, log: Log,
                 monotonic: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.bag = bag
        self.rules = rules
        self.exit_code = 0
        self.stop_requested = False
        self.failed = False
        self.closed = False
        self._graph = graph
        self._log = log
        self._monotonic = monotonic
        self._sleep = sleep
        self._topics = [spec.name for spec in bag.topics]
        # A latched message is not the graph running, and its publisher stays after the run.
        self._streamed = [spec.name for spec in bag.topics if not spec.transient_local]
        self._latched = {spec.name for spec in bag.topics if spec.transient_local}
        self._most_publishers: Dict[str, int] = {}     # topic -> the most matched at once
        now = monotonic()
        self._deadline = now + rules.duration_s if rules.duration_s > 0 else None
        self._next_publisher_check = now + PUBLISHER_CHECK_S
        self._last_message_at: Optional[float] = None

    # -- messages --------------------------------------------------------------------------
    def publishers_matched(self, topic: str, count: int) -> None:
        """A reader now knows ``count`` publishers: nothing they send is lost to discovery, so
        a script may wait for this line before starting the loop."""
        self._log.info(f'{topic}: matched {count} publisher{"" if count == 1 else "s"}')
        self._most_publishers[topic] = max(self._most_publishers.get(topic, 0), count)

    def receive(self, topic: str, raw: bytes) -> None:
        """One message delivered by a callback (written unless the session has ended)."""
        if not (self.closed or self.failed):
            self.write(topic, raw)

    def poll(self) -> None:
        if not (self.closed or self.failed):
            self.take_waiting(BATCH_LIMIT)

    def write(self, topic: str, raw: bytes) -> bool:
        """Into the bag; False when it cannot be written (e.g. a full disk): the session
        stops with exit code 1 and the bag keeps what came before."""
        if topic not in self._latched:
            self._last_message_at = self._monotonic()
        try:
            self.bag.write(topic, raw)
            return True
        except (RecordingError, OSError, ValueError) as exc:
            cause = (f'{exc.strerror}: {exc.filename or self.bag.path}'
                     if isinstance(exc, OSError) and exc.strerror else str(exc))
            self._log.error(f'cannot write to {self.bag.path}: {cause}; stopping')
            self.failed = True
            self.exit_code = EXIT_WRITE_FAILED
            return False

    def take_waiting(self, limit: int) -> int:
        """Take and write what DDS already holds, at most ``limit`` messages, topics taking
        turns ``TAKE_ROUND`` messages each; the count taken."""
        taken = 0
        active = list(self._topics)
        while active and taken < limit and not self.failed:
            for topic in list(active):
                for _ in range(min(TAKE_ROUND, limit - taken)):
                    raw = self._graph.take(topic)
                    if raw is None or not self.write(topic, raw):
                        active.remove(topic)
                        break
                    taken += 1
                if taken >= limit or self.failed:
                    break
        return taken

    # -- stopping --------------------------------------------------------------------------
    def request_stop(self) -> None:
        self.stop_requested = True

    @property
    def done(self) -> bool:
        """True once asked to stop or failed, or when a stop rule is met."""
        if self.stop_requested or self.failed:
            return True
        foreign = self._foreign_publishers()
        if foreign is not None:
            self._log.error(foreign)
            self.failed = True
            self.exit_code = EXIT_FOREIGN_PUBLISHER
            return True
        rules, now = self.rules, self._monotonic()
        if rules.stop_after_messages and self.bag.message_count >= rules.stop_after_messages:
            return True
        if (rules.idle_timeout_s and self._last_message_at is not None
                and now - self._last_message_at >= rules.idle_timeout_s
                and self._publishers_gone()):
            return True
        return self._deadline is not None and now >= self._deadline

    def _foreign_publishers(self) -> Optional[str]:
        """One line when a streamed topic has more than one publisher, else None; looked at
        most once every ``PUBLISHER_CHECK_S``."""
        now = self._monotonic()
        if now < self._next_publisher_check:
            return None
        self._next_publisher_check = now + PUBLISHER_CHECK_S
        for topic in self._streamed:
            count = self._graph.publisher_count(topic)
            if count <= 1:
                continue
            try:
                who = ', '.join(sorted(set(self._graph.publisher_nodes(topic))))
            except Exception:  # noqa: BLE001 - the names are a courtesy
                who = 'unknown'
            return (f'{count} publishers on {topic} ({who}): another graph on this '
                    'ROS_DOMAIN_ID and namespace; the bag would mix them: stopping '
                    '(use another ROS_DOMAIN_ID or run_stack --namespace)')
        return None

    def _publishers_gone(self) -> bool:
        """Every publisher of the streamed topics has left. A publisher of this graph leaves
        only once its subscribers acknowledged everything (qg_common.node_runner's
        wait_until_delivered), so the bag then holds it all, retransmissions included."""
        return all(self._graph.publisher_count(topic) == 0 for topic in self._streamed)

    def _behind(self, target: CatchUpTarget) -> bool:
        """Some streamed topic whose publisher is still there is below its ``target`` (a topic
        whose publishers left has sent all it will)."""
        for topic, (step, stamp_ns) in target.items():
            try:
                if self._graph.publisher_count(topic) == 0:
                    continue
            except Exception:  # noqa: BLE001 - the context is gone: nothing more will come
                return False
            stats = self.bag.stats(topic)
            if step is not None and (stats.last_step is None or stats.last_step < step):
                return True
            if stamp_ns is not None and (stats.last_ns is None or stats.last_ns < stamp_ns):
                return True
        return False

    def _drain(self, wait_for_lagging: bool, target: Optional[CatchUpTarget] = None) -> int:
        """Take what DDS holds for every topic (nothing received is lost), and wait, at most
        ``DRAIN_LIMIT_S`` in all, for a lagging topic: its reliable writer re-sends what the
        reader missed, which can take a heartbeat period or more."""
        deadline = self._monotonic() + DRAIN_LIMIT_S
        if target is None:
            target = (catch_up_target([self.bag.stats(topic) for topic in self._streamed])
                      if wait_for_lagging else {})
        taken = 0
        while self._monotonic() < deadline:
            burst = self.take_waiting(BATCH_LIMIT)
            taken += burst
            if burst == 0:
                if not self._behind(target):
                    break
                self._sleep(DRAIN_WAIT_S)
        return taken

    def target_at(self, last_steps: Mapping[str, int]) -> CatchUpTarget:
        """``last_steps`` (topic -> the last step the bag must hold, the end of an episode)
        as a close's target; a topic this bag does not record is left out."""
        target: CatchUpTarget = {}
        for topic, step in last_steps.items():
            reach = _reaches(self.bag.stats(topic), int(step)) if topic in self._topics else None
            if reach is not None:
                target[topic] = reach
        return target

    def close(self, wait_for_lagging: bool = True,
              target: Optional[CatchUpTarget] = None) -> Optional[BagSummary]:
        """Write what is left, finish the bag and log its summary; idempotent. None when the bag
        could not be finished (exit code 1).

        ``wait_for_lagging`` False: the publishers are in this process and stopped (a composed
        graph), so what they sent is in the queues already; nothing is worth waiting for.
        ``target``: the step (or stamp) each topic must reach, known to the caller (the end
        of an episode, whose publishers stay), instead of the one guessed from the others."""
        if self.closed:
            return None
        self.closed = True
        drained = 0
        try:
            drained = self._drain(wait_for_lagging, target)
        finally:
            try:
                summary = self.bag.close()
            except RecordingError as exc:
                self._log.error(str(exc))
                self.exit_code = EXIT_WRITE_FAILED
                return None
        if drained:
            self._log.info(f'{drained} messages taken from the queues at the end')
        for line in summary.lines():
            self._log.info(line)
        # Repeats while two publishers were matched at once: a second graph's publisher (a
        # restarted node, one at a time, repeats steps legitimately).
        repeated = [t.topic for t in summary.topics
                    if t.repeated and self._most_publishers.get(t.topic, 0) > 1]
        if repeated and self.exit_code == 0:
            self._log.error(f'repeated steps on {", ".join(repeated)}: a second publisher '
                            '(another graph on this ROS_DOMAIN_ID?); this bag mixes two runs')
            self.exit_code = EXIT_FOREIGN_PUBLISHER
        return summary
