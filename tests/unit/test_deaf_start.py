"""qg_common.deaf_start: a loop subscription that hears nothing at the start is made again."""

from __future__ import annotations

import time

import pytest
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

from qg_common.deaf_start import MAX_WAIT_S, REMAKE_AFTER_S, DeafStart
from qg_stack.processes import fresh_domain_id, release_domain_id


class Log:
    def __init__(self):
        self.lines = []

    def warning(self, line):
        self.lines.append(line)

    info = error = warning


class Graph:
    """Subscriptions made and destroyed, the publishers discovered, a clock [s]."""

    def __init__(self):
        self.made, self.destroyed, self.publishers, self.now_s = [], [], 0, 50.0

    def make(self, on_message):
        self.made.append(on_message)
        return f'subscription {len(self.made)}'

    def start(self, got, log, **kwargs):
        return DeafStart(self.make, self.destroyed.append, lambda: self.publishers, got.append,
                         log, '/encoder', clock=lambda: self.now_s,
                         matched=lambda subscription: 0, **kwargs)


def test_a_subscription_deaf_to_a_discovered_peer_is_made_again_each_period():
    graph, got, log = Graph(), [], Log()
    start = graph.start(got, log)
    assert start.subscription == 'subscription 1'
    graph.now_s += 10.0                    # no publisher yet: waiting is not deafness
    assert start.check() is False and graph.destroyed == []
    graph.publishers = 1
    assert start.check() is False          # discovered now: the time runs from here
    graph.now_s += REMAKE_AFTER_S - 0.01
    assert start.check() is False and graph.destroyed == []
    graph.now_s += 0.01
    assert start.check() is False
    assert graph.destroyed == ['subscription 1'] and start.subscription == 'subscription 2'
    assert start.remakes == 1 and len(log.lines) == 1
    assert log.lines[0].startswith(
        f'/encoder: nothing heard {REMAKE_AFTER_S:.1f} s after its publisher was discovered (its '
        f'reader matched 0 of 1); subscription made again (1; the next after '
        f'{2 * REMAKE_AFTER_S:g} s')
    graph.now_s += 2 * REMAKE_AFTER_S - 0.01   # twice as long each time
    start.check()
    assert start.remakes == 1
    graph.now_s += 0.01
    start.check()
    assert start.subscription == 'subscription 3' and start.remakes == 2
    for _ in range(10):
        graph.now_s += MAX_WAIT_S
        start.check()
    assert start.remakes == 12 and f'the next after {MAX_WAIT_S:g} s more' in log.lines[-1]


def test_the_first_message_ends_the_checks_and_reaches_the_callback():
    graph, got, log = Graph(), [], Log()
    start = graph.start(got, log)
    graph.publishers = 1
    start.check()
    graph.made[-1](b'sample 0')            # the executor calls the subscription's callback
    assert got == [b'sample 0'] and start.heard
    graph.now_s += 10 * REMAKE_AFTER_S
    assert start.check() is True and graph.destroyed == [] and log.lines == []


def test_nothing_due_starts_the_wait_again():
    graph, got, log = Graph(), [], Log()
    start = graph.start(got, log)
    graph.publishers = 1
    start.check()
    for _ in range(5):                     # an episode not started: nothing is due
        graph.now_s += REMAKE_AFTER_S
        start.not_due()
    start.check()
    graph.now_s += REMAKE_AFTER_S - 0.01
    assert start.check() is False and start.remakes == 0
    graph.now_s += 0.01
    start.check()
    assert start.remakes == 1


def test_a_peer_lost_before_anything_was_heard_starts_the_wait_again():
    graph, got, log = Graph(), [], Log()
    start = graph.start(got, log, after_s=1.0)
    graph.publishers = 1
    start.check()
    graph.now_s += 0.9
    graph.publishers = 0
    start.check()
    graph.publishers = 1
    graph.now_s += 0.2
    start.check()                          # discovered again: 0 s since
    graph.now_s += 0.9
    assert start.check() is False and start.remakes == 0
    graph.now_s += 0.1
    start.check()
    assert start.remakes == 1


@pytest.mark.integration   # rclpy nodes on DDS, the EventsExecutor of every qg node
def test_a_real_deaf_reader_is_made_again_and_hears_on_the_running_executor(monkeypatch):
    """Deafness made on purpose: the first reader asks for reliable samples of a best-effort
    publisher (QoS incompatible: never matched, yet the publisher is discovered); the one
    made again asks for best effort and hears, on the executor that is spinning."""
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    domain = fresh_domain_id()
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = Node('deaf_start_test', context=context)
        executor = EventsExecutor(context=context)     # every qg node's (node_runner)
        executor.add_node(node)
        qos = iter([QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)]
                   + [QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)] * 9)
        got, log = [], Log()
        start = DeafStart(lambda on_message: node.create_subscription(
                              Float64, 'deaf', on_message, next(qos)),
                          node.destroy_subscription, lambda: node.count_publishers('deaf'),
                          got.append, log, '/deaf', after_s=0.5,
                          matched=lambda subscription: subscription.get_publisher_count())
        pub = node.create_publisher(Float64, 'deaf', QoSProfile(
            depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        node.create_timer(0.05, lambda: pub.publish(Float64(data=1.5)))
        node.create_timer(0.1, start.check)
        deadline = time.monotonic() + 15.0
        while not got and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert got and got[0].data == 1.5, log.lines
        assert start.remakes == 1 and start.heard, log.lines
        assert '(its reader matched 0 of 1); subscription made again (1;' in log.lines[0]
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
        release_domain_id(domain)
