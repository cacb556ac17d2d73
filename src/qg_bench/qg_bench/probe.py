"""A low-cost topic probe in the bench process: DDS time stamps and publication counts.

It is one more (raw, reliable) subscriber in the bench process, and it reads the DDS *source*
time stamp of each message (the wall time at which the publisher wrote it, set by Fast DDS in
C++), so the per-step times do not depend on when the bench process gets round to taking them.
It takes in batches (no executor, no callback per message), which keeps its own CPU cost to a
few microseconds per message.
"""

from __future__ import annotations

import struct
import time
from array import array
from typing import Dict, Sequence

__all__ = ['TopicProbe']

_CLOCK = struct.Struct('<iI')


class TopicProbe:
    """Raw reliable subscriptions in the bench process on its own rclpy Context.

    ``timed`` topics (KEEP_LAST 10000): per message the DDS source and receive time stamps
    [ns, system clock] and, for /clock, the simulated stamp [ns] read from the CDR bytes.
    ``counted`` topics (KEEP_LAST 1): only the last message and its publication sequence
    number, which is the number of messages its publisher wrote (one writer per topic here).
    ``drain()`` takes what is waiting, without an executor.
    """

    def __init__(self, domain_id: int, timed: Sequence[str] = (),
                 counted: Sequence[str] = (), depth: int = 10000) -> None:
        import rclpy
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        from qg_msgs.msg import CurrentCommand, EncoderSample, PlantDiagnostics, TrackingError
        types = {'/clock': Clock, '/encoder': EncoderSample, '/plant/diagnostics': PlantDiagnostics,
                 '/current_command': CurrentCommand, '/tracking_error': TrackingError}
        self.rclpy = rclpy
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(f'bench_probe_{domain_id}', context=self.context)

        def qos(d):
            return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=d,
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
        self.types = {t: types[t] for t in (*timed, *counted)}
        self.timed = tuple(timed)
        self.counted = tuple(counted)
        self.subs = {t: self.node.create_subscription(
            self.types[t], t, lambda _m: None, qos(depth if t in self.timed else 1), raw=True)
            for t in self.types}
        self.source_ns = {t: array('q') for t in timed}
        self.received_ns = {t: array('q') for t in timed}
        self.clock_ns = array('q')
        self.last_raw: Dict[str, bytes] = {}
        self.last_sequence: Dict[str, int] = {}
        self.take_s = 0.0          # the probe's own cost: time spent in drain()
        self._closed = False

    def drain(self) -> int:
        t0 = time.perf_counter()
        taken = 0
        for topic, sub in self.subs.items():
            timed = topic in self.source_ns
            if timed:
                src, rcv = self.source_ns[topic], self.received_ns[topic]
            is_clock = topic == '/clock'
            with sub.handle:
                take = sub.handle.take_message
                msg_type = sub.msg_type
                while True:
                    result = take(msg_type, True)
                    if result is None:
                        break
                    raw, info = result
                    taken += 1
                    if timed:
                        src.append(info['source_timestamp'])
                        rcv.append(info['received_timestamp'])
                        if is_clock:
                            sec, nanosec = _CLOCK.unpack_from(raw, 4)
                            self.clock_ns.append(sec * 1_000_000_000 + nanosec)
                            continue
                    self.last_raw[topic] = raw
                    sequence = info.get('publication_sequence_number')
                    if sequence is not None:
                        self.last_sequence[topic] = int(sequence)
        self.take_s += time.perf_counter() - t0
        return taken

    def count(self, topic: str, publishers: bool) -> int:
        return (self.node.count_publishers(topic) if publishers
                else self.node.count_subscribers(topic))

    def last_message(self, topic: str):
        raw = self.last_raw.get(topic)
        if raw is None:
            return None
        from rclpy.serialization import deserialize_message
        return deserialize_message(raw, self.types[topic])

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self.node.destroy_node()
        finally:
            self.rclpy.try_shutdown(context=self.context)
