"""An in-test rclpy node on its own Context that collects what the node graph publishes."""

from __future__ import annotations

from typing import Dict

import rclpy
from qg_msgs.msg import StepInjectionSet, TrackingError
from rclpy.executors import SingleThreadedExecutor

from qg_common.qos import latched_qos, loop_qos
from qg_common.topics import STEP_INJECTION_TOPIC, TRACKING_ERROR_TOPIC
from qg_stack.processes import get_node_parameters, wait_until


class GraphProbe:
    def __init__(self, domain_id: int, subscribe_step_injection: bool = False) -> None:
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('graph_probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.errors: Dict[int, TrackingError] = {}
        self.error_sub = self.node.create_subscription(
            TrackingError, TRACKING_ERROR_TOPIC, self._on_error, loop_qos(10000))
        self.injection_pub = self.node.create_publisher(StepInjectionSet, STEP_INJECTION_TOPIC,
                                                        latched_qos())
        self.step_injections = []
        if subscribe_step_injection:
            self.node.create_subscription(StepInjectionSet, STEP_INJECTION_TOPIC,
                                          self.step_injections.append, latched_qos())

    def _on_error(self, msg: TrackingError) -> None:
        self.errors[msg.step] = msg

    def spin_until(self, predicate, timeout: float) -> bool:
        def spun() -> bool:
            self.executor.spin_once(timeout_sec=0.01)
            return predicate()
        return wait_until(spun, timeout, interval=0.0)

    def wait_for_controller(self, timeout: float = 30.0) -> bool:
        return self.spin_until(lambda: self.error_sub.get_publisher_count() > 0, timeout)

    def controller_parameters(self, names, timeout: float = 10.0) -> dict:
        """The controller's current values of ``names`` (as ``ros2 param get`` would)."""
        return get_node_parameters(self.node, self.executor, names, timeout_s=timeout) or {}

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
