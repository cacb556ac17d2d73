"""/diagnostics from a node: the adapter of ``qg_common.diagnostics`` (the levels are there).

A wall-clock (steady) timer looks at the health ten times a second; a DiagnosticArray with the
node's one DiagnosticStatus goes out once a second, and at once when the level got worse (a
lost peer is seen within 0.1 s + ``diagnostics.peer_timeout_s``, not at the next full second).
"""

from __future__ import annotations

import time
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from .diagnostics import DIAGNOSTICS_TOPIC, HealthMonitor, HealthThresholds, LoopCounts, LoopView
from .topics import AXIS_FRAME_ID

__all__ = ['DiagnosticsPublisher']

CHECK_PERIOD_S = 0.1
REPORT_PERIOD_S = 1.0


class DiagnosticsPublisher:
    """The node's DiagnosticStatus from ``counts`` and ``view``: named ``qg: <node>`` (with its
    namespace, e.g. ``qg: x/plant``), hardware_id the axis frame."""

    def __init__(self, node: Node, thresholds: HealthThresholds, counts: LoopCounts,
                 view: Callable[[], LoopView]) -> None:
        self._node = node
        self._name = 'qg: ' + node.get_fully_qualified_name().lstrip('/')
        self._view = view
        now = time.monotonic()
        self.monitor = HealthMonitor(thresholds, counts, now)
        self._level = -1
        self._next_report_s = now
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._timer = node.create_timer(CHECK_PERIOD_S, self._check,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _check(self) -> None:
        now = time.monotonic()
        window_end = now >= self._next_report_s
        report = self.monitor.report(self._view(), now, window_end=window_end)
        if not window_end and report.level <= self._level:
            return
        if window_end:
            self._next_report_s = max(self._next_report_s + REPORT_PERIOD_S, now)
        self._level = report.level
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [DiagnosticStatus(
            level=bytes([report.level]), name=self._name, message=report.message,
            hardware_id=AXIS_FRAME_ID,
            values=[KeyValue(key=key, value=value) for key, value in report.values])]
        self._pub.publish(msg)

    def destroy(self) -> None:
        self._node.destroy_timer(self._timer)
        self._node.destroy_publisher(self._pub)
