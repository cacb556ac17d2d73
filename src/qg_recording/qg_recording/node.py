"""The ``recorder`` node: records the graph's topics into a rosbag2 bag (MCAP + metadata.yaml v9).

Subscribes every topic with ``raw=True`` and hands the CDR bytes, undecoded, to
``qg_recording.bag_recorder.BagRecorder`` (time stamps, counts, gap detection, the bag itself).
The bag embeds the message definitions, so another machine decodes it without qg_msgs;
``ros2 bag info``, rosbags' AnyReader and the mcap readers open it.

Parameters (all read-only; declared from ``PARAMETERS``):
  scenario_file        the graph's scenario, checked at start like every node's (empty: default).
  output               bag folder to create; must not exist yet.
  topics               string array: ``/name`` (one of the graph's topics) or
                       ``/name:pkg/msg/Type``; default: every topic of the graph.
  stop_after_messages  stop by itself after this many messages in all (0: never).
  duration_s           stop by itself after this long, wall clock [s] (0: never).
  idle_timeout_s       stop by itself when, after the first message, every publisher of the
                       recorded topics has gone and nothing arrived for this long, wall
                       clock [s] (0: never): the end of a run, everything delivered.

QoS: RELIABLE, KEEP_LAST 10000 (at 1 kHz, 10 s of backlog before anything is lost),
VOLATILE; /step_injection TRANSIENT_LOCAL, so the last tuning result is recorded too.
The readers are polled, not called back: a timer every ``TAKE_PERIOD_S`` takes and writes
whatever DDS holds, topics taking turns. An executor event and a callback per message cost
more than the writing (five messages per step: the composed graph with the recorder ran at
1.7-2.2x real time with callbacks, 4.1-4.5x polled, against 4.8x without the recorder; issue
14). A recorder starved of CPU loses nothing either: what overflows its receive queue is sent
again from the publishers' history (RELIABLE, 10 s deep in this graph).
(No transport profile of its own: one would bypass ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.)

Readiness: when a subscription matches a publisher the node logs
``/tracking_error: matched 1 publisher``; a script that must not lose the first samples
waits for that line (the publisher seeing the recorder is not enough: discovery is two
one-way matches).

Cost measured here (2 cores, Fast DDS shared memory, py-spy of ``scripts/bench.py
--profile``): about 20 us per message to take it and 22 us to write it into the bag (rosbags'
MCAP writer), five messages per control step.

Stopping: SIGINT or SIGTERM (when started through ``main``) only ask the node to stop;
the spin loop ends after the current callback, the messages already received by DDS
are taken and written, and the bag is closed. So no signal lands in the middle of a
write, and a bag on disk opens after either signal. A per-topic summary, e.g.
``/tracking_error: recorded 5000 of 5000 published (steps 0..4999, 0 missing)``, is
logged at the end.
"""

from __future__ import annotations

import importlib
import signal
import sys
import time
from pathlib import Path
from typing import List, Optional, Sequence

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from qg_common.errors import NodeConfigError
from qg_common.graph_guard import refuse_if_taken
from qg_common.node_runner import declare_scenario, run_node
from qg_common.parameters import ParameterSpec, ParameterTable

from .bag_recorder import DEFAULT_TOPIC_NAMES, BagRecorder, RecordingError, TopicSpec, parse_topics

RECORD_DEPTH = 10000
DRAIN_LIMIT_S = 5.0      # at close, take what DDS holds for at most this long
TAKE_PERIOD_S = 0.01     # the readers are polled this often (at 1 kHz: 50 messages a time) [s]
BATCH_LIMIT = 2000       # messages taken per poll at most, so the executor still runs
TAKE_ROUND = 64          # messages one topic takes before the next topic's turn
EXIT_FOREIGN = 3         # another graph's publisher on a recorded topic: the bag is mixed
PUBLISHER_CHECK_S = 1.0

# Every parameter of the recorder; all read-only (set on the command line).
PARAMETERS = (
    ParameterSpec('output', '', 'bag folder to create (must not exist yet)', read_only=True),
    ParameterSpec('topics', DEFAULT_TOPIC_NAMES, 'topics to record: /name or name '
                  '(relative: under the node\'s namespace), or /name:pkg/msg/Type for a topic '
                  'outside the graph', read_only=True),
    ParameterSpec('stop_after_messages', 0, 'stop after this many messages in all (0: never)',
                  read_only=True, integer_range=(0, 2**62)),
    ParameterSpec('duration_s', 0.0, 'stop after this long, wall clock [s] (0: never)',
                  read_only=True, float_range=(0.0, 1e9)),
    ParameterSpec('idle_timeout_s', 0.0, 'stop when, after the first message, every publisher '
                  'has gone and nothing arrived for this long, wall clock [s] (0: never): the '
                  'end of a run', read_only=True, float_range=(0.0, 1e9)),
)


def record_qos(spec: TopicSpec) -> QoSProfile:
    """RELIABLE and deep enough that a 1 kHz stream survives a slow disk or a busy core."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1 if spec.transient_local else RECORD_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local
                    else DurabilityPolicy.VOLATILE))


def message_class(msgtype: str):
    """The rclpy message class of ``pkg/msg/Type``."""
    package, kind, name = msgtype.split('/')
    try:
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError):
        raise NodeConfigError(f'message type {msgtype} is not installed (source the '
                              'workspace that builds it)') from None


def _qos_time(duration) -> QosTime:
    nanoseconds = int(duration.nanoseconds)
    return QosTime(nanoseconds // 1_000_000_000, nanoseconds % 1_000_000_000)


def to_bag_qos(profile: QoSProfile) -> Qos:
    """An rclpy QoS profile as rosbags stores it in metadata.yaml (same enum numbers)."""
    def enum(kind, value, unknown):
        try:
            return kind(int(value))
        except ValueError:
            return unknown
    return Qos(
        history=enum(QosHistory, profile.history, QosHistory.UNKNOWN),
        depth=int(profile.depth),
        reliability=enum(QosReliability, profile.reliability, QosReliability.UNKNOWN),
        durability=enum(QosDurability, profile.durability, QosDurability.UNKNOWN),
        deadline=_qos_time(profile.deadline),
        lifespan=_qos_time(profile.lifespan),
        liveliness=enum(QosLiveliness, profile.liveliness, QosLiveliness.UNKNOWN),
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


class RecorderNode(Node):
    """Subscribes raw, writes every message into the bag, closes it on ``close()``."""

    def __init__(self, **node_options) -> None:
        # node_options (rclpy Node keywords, e.g. cli_args): a composed graph gives each
        # node of its one process its own parameters (qg_stack.composed).
        super().__init__('recorder', **node_options)
        refuse_if_taken(self)        # started alone: not a second one of its name on the domain
        # The graph's scenario, checked like every node's: a bad one ends the run before it starts.
        declare_scenario(self)
        params = ParameterTable(PARAMETERS).declare(self)
        output, topics = params['output'], params['topics']
        self.stop_after_messages = params['stop_after_messages']
        self.duration_s = params['duration_s']
        self.idle_timeout_s = params['idle_timeout_s']
        if not output:
            raise NodeConfigError('parameter output (the bag folder to create) is required')
        try:
            specs = parse_topics(list(topics), resolve=self.resolve_topic_name)
        except RecordingError as exc:
            raise NodeConfigError(f'parameter topics: {exc}') from None
        classes = {spec.name: message_class(spec.msgtype) for spec in specs}
        try:
            self.bag = BagRecorder(Path(output), specs, offered_qos=self._offered_qos,
                                   clock_ns=lambda: self.get_clock().now().nanoseconds)
        except RecordingError as exc:
            raise NodeConfigError(str(exc)) from None

        self._subscriptions_by_topic = {}
        self._most_publishers = {}          # topic -> the most publishers matched at once
        try:
            for spec in specs:
                self._subscriptions_by_topic[spec.name] = self.create_subscription(
                    classes[spec.name], spec.name, self._writer_for(spec.name), record_qos(spec),
                    raw=True, event_callbacks=SubscriptionEventCallbacks(
                        matched=self._matched_logger(spec.name)))
        except Exception as exc:  # noqa: BLE001 - leave a closed (empty) bag, say why in one line
            self.bag.close()
            raise NodeConfigError(f'cannot subscribe to {spec.name}: '
                                  f'{" ".join(str(exc).split())}') from None
        self._takers = [(name, sub.handle, sub.msg_type)
                        for name, sub in self._subscriptions_by_topic.items()]
        # Polled: out of the executor's sight (rclpy has no public subscription outside the
        # wait set; destroy_node gives them back to be destroyed). Their matched events stay.
        for sub in self._subscriptions_by_topic.values():
            self._subscriptions.remove(sub)
        self.create_timer(TAKE_PERIOD_S, self._poll)
        self.stop_requested = False
        self._failed = False
        self.exit_code = 0
        self._deadline = time.monotonic() + self.duration_s if self.duration_s > 0 else None
        self._last_message_wall: Optional[float] = None
        self._latched_topics = {spec.name for spec in specs if spec.transient_local}
        self._closed = False
        self._next_publisher_check = time.monotonic() + PUBLISHER_CHECK_S
        self.get_logger().info(
            f'recording {len(specs)} topics into {self.bag.path} (MCAP, metadata v9): '
            + ', '.join(spec.name for spec in specs))

    # -- messages ------------------------------------------------------------------
    def _writer_for(self, topic: str):
        """The subscription's callback; not called while the readers are polled."""
        def on_message(raw: bytes) -> None:
            if not (self._closed or self._failed):
                self._write(topic, raw)
        return on_message

    def _poll(self) -> None:
        if not (self._closed or self._failed):
            self._take_waiting(BATCH_LIMIT)

    def destroy_node(self) -> None:
        polled = getattr(self, '_subscriptions_by_topic', {})   # (none if __init__ stopped early)
        self._subscriptions.extend(s for s in polled.values() if s not in self._subscriptions)
        super().destroy_node()

    def _write(self, topic: str, raw: bytes) -> bool:
        if topic not in self._latched_topics:  # a latched message is not the graph running
            self._last_message_wall = time.monotonic()
        try:
            self.bag.write(topic, raw)
            return True
        except (RecordingError, OSError, ValueError) as exc:   # e.g. disk full: stop, keep the bag
            cause = (f'{exc.strerror}: {exc.filename or self.bag.path}'
                     if isinstance(exc, OSError) and exc.strerror else str(exc))
            self.get_logger().error(f'cannot write to {self.bag.path}: {cause}; stopping')
            self._failed = True
            self.exit_code = 1
            return False

    def _matched_logger(self, topic: str):
        def on_matched(status) -> None:
            # 'matched': this reader now knows the publisher, so nothing it sends is lost to
            # discovery; a script may wait for this line before starting the loop.
            self.get_logger().info(f'{topic}: matched {status.current_count} publisher'
                                   f'{"" if status.current_count == 1 else "s"}')
            self._most_publishers[topic] = max(self._most_publishers.get(topic, 0),
                                               status.current_count)
        return on_matched

    def _offered_qos(self, topic: str) -> List[Qos]:
        return [to_bag_qos(info.qos_profile) for info in self.get_publishers_info_by_topic(topic)]

    # -- stopping ----------------------------------------------------------------------
    def _foreign_publishers(self) -> Optional[str]:
        """One line when a streamed topic has more than one publisher (two graphs on one
        domain and namespace: the bag would mix them), else None; at most once a second."""
        now = time.monotonic()
        if now < self._next_publisher_check:
            return None
        self._next_publisher_check = now + PUBLISHER_CHECK_S
        for name, sub in self._subscriptions_by_topic.items():
            if name in self._latched_topics or sub.get_publisher_count() <= 1:
                continue
            try:
                who = ', '.join(sorted({f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                                        for i in self.get_publishers_info_by_topic(name)}))
            except Exception:  # noqa: BLE001 - the names are a courtesy
                who = 'unknown'
            return (f'{sub.get_publisher_count()} publishers on {name} ({who}): another graph '
                    'on this ROS_DOMAIN_ID and namespace; the bag would mix them: stopping '
                    '(use another ROS_DOMAIN_ID or run_stack --namespace)')
        return None

    @property
    def done(self) -> bool:
        """True once asked to stop (signal), or when a stop parameter is reached."""
        if self.stop_requested or self._failed:
            return True
        foreign = self._foreign_publishers()
        if foreign is not None:
            self.get_logger().error(foreign)
            self._failed = True
            self.exit_code = EXIT_FOREIGN
            return True
        if self.stop_after_messages and self.bag.message_count >= self.stop_after_messages:
            return True
        if (self.idle_timeout_s and self._last_message_wall is not None
                and time.monotonic() - self._last_message_wall >= self.idle_timeout_s
                and self._publishers_gone()):
            return True
        return self._deadline is not None and time.monotonic() >= self._deadline

    def _publishers_gone(self) -> bool:
        """Every publisher of the streamed topics has left. A publisher of this graph leaves only
        once its subscribers acknowledged everything (qg_common.node_runner.wait_until_delivered), so the
        bag then holds it all, retransmissions included (which can come seconds late)."""
        return all(sub.get_publisher_count() == 0
                   for name, sub in self._subscriptions_by_topic.items()
                   if name not in self._latched_topics)

    def request_stop(self) -> None:
        self.stop_requested = True

    def _take_waiting(self, limit: int) -> int:
        """Take and write what DDS already holds, at most ``limit`` messages. Topics take turns,
        ``TAKE_ROUND`` messages each: one busy topic must not starve the others (a starved
        reader falls hundreds of steps behind on a loaded machine)."""
        taken = 0
        active = list(self._takers)
        while active and taken < limit and not self._failed:
            for entry in list(active):
                name, handle, msg_type = entry
                for _ in range(min(TAKE_ROUND, limit - taken)):
                    try:
                        with handle:
                            result = handle.take_message(msg_type, True)
                    except Exception as exc:  # noqa: BLE001 - context or handle gone
                        self.get_logger().debug(f'{name}: cannot take ({exc})')
                        result = None
                    if result is None or not self._write(name, result[0]):
                        active.remove(entry)
                        break
                    taken += 1
                if taken >= limit or self._failed:
                    break
        return taken

    def _behind(self, target: dict) -> bool:
        """Some streamed topic whose publisher is still there has its last step (or /clock its
        last tick) below ``target`` (a topic whose publishers left has sent all it will)."""
        for name, (step, stamp_ns) in target.items():
            try:
                if self._subscriptions_by_topic[name].get_publisher_count() == 0:
                    continue
            except Exception:  # noqa: BLE001 - the context is gone: nothing more will come
                return False
            stats = self.bag.stats(name)
            if step is not None and (stats.last_step is None or stats.last_step < step):
                return True
            if stamp_ns is not None and (stats.last_ns is None or stats.last_ns < stamp_ns):
                return True
        return False

    def _catch_up_target(self) -> dict:
        """Per streamed topic that has messages: the highest step any streamed topic reached
        (for /clock, the tick of that step: step k at k times its tick period); what the graph
        had published when the stop came."""
        stats = {t.name: self.bag.stats(t.name) for t in self.bag.topics
                 if t.name not in self._latched_topics}
        steps = [s.last_step for s in stats.values() if s.has_step and s.last_step is not None]
        top_step = max(steps) if steps else None
        target = {}
        for name, s in stats.items():
            if not s.count:
                continue
            if s.has_step:
                target[name] = (top_step, None)
            elif s.ticks and s.period_ns and top_step is not None:
                target[name] = (None, max(s.last_ns, top_step * s.period_ns))
        return target

    def _drain(self, wait_for_lagging: bool = True) -> int:
        """At the end: take what DDS holds for every topic (nothing received is lost), and wait
        (at most DRAIN_LIMIT_S in all) for a topic that lags the others: its reliable writer
        re-sends what the reader missed, which can take a heartbeat period or more."""
        deadline = time.monotonic() + DRAIN_LIMIT_S
        target = self._catch_up_target() if wait_for_lagging else {}
        taken = 0
        while time.monotonic() < deadline:
            burst = self._take_waiting(BATCH_LIMIT)
            taken += burst
            if burst == 0:
                if not self._behind(target):
                    break
                time.sleep(0.01)
        return taken

    def close(self, wait_for_lagging: bool = True) -> None:
        """Write what is left, finish the bag (metadata.yaml) and log the summary; idempotent.

        ``wait_for_lagging`` False: the publishers are in this process and stopped (a composed
        graph), so what they sent is in the queues already; nothing is worth waiting for."""
        if self._closed:
            return
        self._closed = True
        drained = 0
        try:
            drained = self._drain(wait_for_lagging)
        finally:
            try:
                summary = self.bag.close()
            except RecordingError as exc:
                self.get_logger().error(str(exc))
                self.exit_code = 1
                return
        logger = self.get_logger()
        if drained:
            logger.info(f'{drained} messages taken from the queues at the end')
        for line in summary.lines():
            logger.info(line)
        repeated = [t.topic for t in summary.topics
                    if t.repeated and self._most_publishers.get(t.topic, 0) > 1]
        if repeated and self.exit_code == 0:
            # Repeats while two publishers were matched at once: a second graph's publisher
            # (a restarted node, one at a time, repeats steps legitimately).
            logger.error(f'repeated steps on {", ".join(repeated)}: a second publisher (another '
                         'graph on this ROS_DOMAIN_ID?); this bag mixes two runs')
            self.exit_code = EXIT_FOREIGN


def _stop_on_signals(node: RecorderNode) -> RecorderNode:
    """SIGINT/SIGTERM ask the node to stop; a second one ends the process the usual way."""
    def on_signal(signum, frame) -> None:
        if node.stop_requested:
            raise KeyboardInterrupt
        node.request_stop()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, on_signal)
    return node


def main(args: Optional[Sequence[str]] = None) -> None:
    sys.exit(run_node(lambda: _stop_on_signals(RecorderNode()), args))


if __name__ == '__main__':
    main()
