"""The ``recorder`` node: the graph's topics into a rosbag2 bag (MCAP + metadata.yaml v9).

An adapter: it subscribes every topic raw (CDR bytes, undecoded) and hands what its readers
hold to :class:`~qg_recording.recording_session.RecordingSession`, which polls them, decides
when to stop and writes through :class:`~qg_recording.bag_recorder.BagRecorder`.
Parameters: ``PARAMETERS`` (all read-only; ``ros2 param describe /recorder NAME``), and
``scenario_file``, checked at start like every node's. SIGINT or SIGTERM (through ``main``)
ask it to stop: what DDS holds is written and the bag closed, so a bag on disk always opens.
No transport profile of its own: one would bypass ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST.
``~/split_bag`` (``qg_msgs/srv/SplitBag``) closes the bag and records on into the next one it
names: one bag per episode of a graph that stays up (:class:`~qg_recording.bag_splitter.BagSplitter`;
a request repeated with its ``request_id``, its answer lost, gets the first answer again).
"""

from __future__ import annotations

import importlib
import sys
from functools import partial
from pathlib import Path
from typing import Dict, List, Optional, Sequence

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from qg_common.errors import NodeConfigError
from qg_common.graph_guard import refuse_if_taken
from qg_common.node_runner import declare_scenario, run_node, stop_on_signals
from qg_common.parameters import ParameterSpec, ParameterTable
from qg_common.repeats import RepeatedRequests

from .bag_recorder import DEFAULT_TOPIC_NAMES, BagRecorder, RecordingError, TopicSpec, parse_topics
from .bag_splitter import BagSplitter
from .recording_session import TAKE_PERIOD_S, RecordingSession, StopRules

__all__ = ['PARAMETERS', 'RECORD_DEPTH', 'SPLIT_BAG_SERVICE', 'PolledReaders', 'RecorderNode',
           'main', 'message_class', 'record_qos', 'to_bag_qos']

SPLIT_BAG_SERVICE = '~/split_bag'    # /recorder/split_bag

# At 1 kHz, 10 s of backlog before anything is lost to a slow disk or a busy core.
RECORD_DEPTH = 10000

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
    """RELIABLE, VOLATILE and ``RECORD_DEPTH`` deep; a latched topic TRANSIENT_LOCAL, so the
    last message published before the recorder came (the tuning result) is recorded too."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=1 if spec.transient_local else RECORD_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local
                    else DurabilityPolicy.VOLATILE))


def message_class(msgtype: str) -> type:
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


class PolledReaders:
    """The node's raw subscriptions as the session's ``ReaderGraph``."""

    def __init__(self, node: Node, subscriptions: Dict[str, Subscription]) -> None:
        self._node = node
        self._subscriptions = subscriptions
        self._takers = {topic: (sub.handle, sub.msg_type) for topic, sub in subscriptions.items()}

    def take(self, topic: str) -> Optional[bytes]:
        handle, msg_type = self._takers[topic]
        try:
            with handle:
                taken = handle.take_message(msg_type, True)
        except Exception as exc:  # noqa: BLE001 - context or handle gone
            self._node.get_logger().debug(f'{topic}: cannot take ({exc})')
            return None
        return None if taken is None else taken[0]

    def discard_waiting(self) -> int:
        """Take and drop what every reader holds; the count."""
        dropped = 0
        for topic in self._takers:
            while self.take(topic) is not None:
                dropped += 1
        return dropped

    def publisher_count(self, topic: str) -> int:
        return self._subscriptions[topic].get_publisher_count()

    def publisher_nodes(self, topic: str) -> List[str]:
        return [f'{info.node_namespace.rstrip("/")}/{info.node_name}'
                for info in self._node.get_publishers_info_by_topic(topic)]


class RecorderNode(Node):
    """Subscribes raw and polls the readers into the bag; ``close()`` finishes it."""

    def __init__(self, **node_options) -> None:
        # node_options (rclpy Node keywords, e.g. cli_args): a composed graph gives each
        # node of its one process its own parameters (qg_stack.composed).
        super().__init__('recorder', **node_options)
        refuse_if_taken(self)        # started alone: not a second one of its name on the domain
        declare_scenario(self)       # a bad scenario ends the run before it starts
        params = ParameterTable(PARAMETERS).declare(self)
        if not params['output']:
            raise NodeConfigError('parameter output (the bag folder to create) is required')
        try:
            specs = parse_topics(list(params['topics']), resolve=self.resolve_topic_name)
        except RecordingError as exc:
            raise NodeConfigError(f'parameter topics: {exc}') from None
        classes = {spec.name: message_class(spec.msgtype) for spec in specs}
        self._specs = specs
        self._rules = StopRules(params['stop_after_messages'], params['duration_s'],
                                params['idle_timeout_s'])
        try:
            bag = self._new_bag(Path(params['output']))
        except RecordingError as exc:
            raise NodeConfigError(str(exc)) from None
        self._polled: Dict[str, Subscription] = {}
        try:
            for spec in specs:
                self._polled[spec.name] = self.create_subscription(
                    classes[spec.name], spec.name, partial(self._on_message, spec.name),
                    record_qos(spec), raw=True, event_callbacks=SubscriptionEventCallbacks(
                        matched=partial(self._on_matched, spec.name)))
        except Exception as exc:  # noqa: BLE001 - leave a closed (empty) bag, say why in one line
            bag.close()
            raise NodeConfigError(f'cannot subscribe to {spec.name}: '
                                  f'{" ".join(str(exc).split())}') from None
        # Polled: out of the executor's sight (rclpy has no public subscription outside the
        # wait set; destroy_node gives them back to be destroyed). Their matched events stay.
        for sub in self._polled.values():
            self._subscriptions.remove(sub)
        self.bags = BagSplitter(bag, PolledReaders(self, self._polled), self._rules,
                                self.get_logger(), self._new_bag)
        self.create_timer(TAKE_PERIOD_S, self.bags.poll)
        from qg_msgs.srv import SplitBag
        repeats = RepeatedRequests()
        self.create_service(SplitBag, SPLIT_BAG_SERVICE, lambda request, response:
                            repeats.answer(request, response, self._on_split))
        self.get_logger().info(
            f'recording {len(specs)} topics into {bag.path} (MCAP, metadata v9): '
            + ', '.join(spec.name for spec in specs))

    def _new_bag(self, path: Path) -> BagRecorder:
        return BagRecorder(path, self._specs, offered_qos=self._offered_qos,
                           clock_ns=lambda: self.get_clock().now().nanoseconds)

    @property
    def session(self) -> RecordingSession:
        """The recording session of the bag open now."""
        return self.bags.session

    def _on_split(self, request, response):
        """Close the bag (what DDS holds written first) and record on into ``output``; no
        output: record nothing until the next split names a bag."""
        answer = self.bags.split(request.output, {
            self.resolve_topic_name(topic): step
            for topic, step in zip(request.topics, request.last_steps)})
        response.success, response.message = answer.success, answer.message
        response.closed_bag, response.report = answer.closed_bag, answer.report
        return response

    def _on_message(self, topic: str, raw: bytes) -> None:
        """The subscription's callback; not called while the readers are polled."""
        self.session.receive(topic, raw)

    def _on_matched(self, topic: str, status) -> None:
        """Run by the executor, so only once ``__init__`` made the session."""
        self.session.publishers_matched(topic, status.current_count)

    def _offered_qos(self, topic: str) -> List[Qos]:
        return [to_bag_qos(info.qos_profile) for info in self.get_publishers_info_by_topic(topic)]

    @property
    def done(self) -> bool:
        return self.session.done

    @property
    def exit_code(self) -> int:
        return self.session.exit_code

    def close(self, wait_for_lagging: bool = True) -> None:
        """Write what is left, finish the bag and log its summary; idempotent."""
        self.session.close(wait_for_lagging)

    def destroy_node(self) -> None:
        polled = getattr(self, '_polled', {})   # (none if __init__ stopped early)
        self._subscriptions.extend(s for s in polled.values() if s not in self._subscriptions)
        super().destroy_node()


def main(args: Optional[Sequence[str]] = None) -> None:
    # SIGINT/SIGTERM ask the recorder to stop: what DDS holds is written, the bag closed.
    sys.exit(run_node(lambda: stop_on_signals(RecorderNode(),
                                              lambda node: node.session.request_stop()), args))


if __name__ == '__main__':
    main()
