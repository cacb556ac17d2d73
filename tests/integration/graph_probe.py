"""An in-test rclpy node on its own Context that collects what the node graph publishes.

It is the observer of a ``qg_stack.graph`` run (``graph()``): the graph's publishers wait
until its subscriptions are matched, and it is spun between the graph's checks.
"""

from __future__ import annotations

import threading
from typing import Dict, Optional

import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter

from qg_common.qos import latched_qos, loop_qos
from qg_common.topics import STEP_INJECTION_TOPIC, TRACKING_ERROR_TOPIC
from qg_controller.messages import step_injection_set_msg
from qg_controller.step_injection import StepInjection, TunedStepInjection
from qg_msgs.msg import StepInjectionSet, TrackingError
from qg_stack.graph import Graph, GraphConfig
from qg_stack.processes import ProcessGroup, get_node_parameters, wait_until

DIRECTIONS = {'to_positive': 1, 'to_negative': -1}


class GraphProbe:
    observed = {TRACKING_ERROR_TOPIC: 1}      # this node's subscriptions on the graph's topics

    def __init__(self, domain_id: int, subscribe_step_injection: bool = False) -> None:
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('graph_probe', context=self.context)
        # The nodes' executor: a SingleThreadedExecutor (a wait set per spin) fell more than
        # the plant's 10 s of delivery behind a graph running at several kHz.
        self.executor = EventsExecutor(context=self.context)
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

    def idle(self) -> None:
        self.executor.spin_once(timeout_sec=0.01)

    def spin_in_background(self) -> None:
        """Spin in a thread of its own until ``stop_background`` (a probe spun only between a
        test's steps falls behind the 1 kHz stream). Not ``executor.spin``: an executor spinning
        in another thread need not return from ``shutdown`` (an EventsExecutor's does not)."""
        self._spinning = True

        def spin() -> None:
            while self._spinning:
                self.executor.spin_once(timeout_sec=0.05)
        self._spinner: Optional[threading.Thread] = threading.Thread(target=spin, daemon=True)
        self._spinner.start()

    def stop_background(self) -> None:
        if getattr(self, '_spinner', None) is not None:
            self._spinning = False
            self._spinner.join(timeout=10)
            self._spinner = None

    def count(self, topic: str, publishers: bool) -> int:
        return (self.node.count_publishers(topic) if publishers
                else self.node.count_subscribers(topic))

    def graph(self, group: ProcessGroup, **config) -> Graph:
        """A graph run of ``group``'s processes with this probe as its observer."""
        return Graph(GraphConfig(observers=self.observed, **config), group, self, idle=self.idle)

    def spin_until(self, predicate, timeout: float) -> bool:
        def spun() -> bool:
            self.idle()
            return predicate()
        return wait_until(spun, timeout, interval=0.0)

    def wait_for_controller(self, timeout: float = 30.0) -> bool:
        return self.spin_until(lambda: self.error_sub.get_publisher_count() > 0, timeout)

    def controller_parameters(self, names, timeout: float = 10.0) -> dict:
        """The controller's current values of ``names`` (as ``ros2 param get`` would)."""
        return get_node_parameters(self.node, self.executor, names, timeout_s=timeout) or {}

    def _call(self, srv_type, service: str, request, timeout: float = 10.0):
        client = self.node.create_client(srv_type, service)
        try:
            assert client.wait_for_service(timeout_sec=timeout), f'no service {service}'
            future = client.call_async(request)
            self.executor.spin_until_future_complete(future, timeout_sec=timeout)
            assert future.done(), f'{service} did not answer'
            return future.result()
        finally:
            self.node.destroy_client(client)

    def set_parameters(self, atomically: bool = False, **values):
        """As ``ros2 param set /controller name value``: the results (successful, reason)."""
        from rcl_interfaces.srv import SetParameters, SetParametersAtomically
        params = [Parameter(name.replace('__', '.'), value=value).to_parameter_msg()
                  for name, value in values.items()]
        if atomically:
            return [self._call(SetParametersAtomically, '/controller/set_parameters_atomically',
                               SetParametersAtomically.Request(parameters=params)).result]
        return self._call(SetParameters, '/controller/set_parameters',
                          SetParameters.Request(parameters=params)).results

    def injection_message(self, source: str, **by_direction) -> StepInjectionSet:
        """/step_injection with (tau_s, g_s) per direction name, stamped now."""
        steps = [TunedStepInjection(DIRECTIONS[name], StepInjection(tau, g))
                 for name, (tau, g) in by_direction.items()]
        return step_injection_set_msg(steps, source, stamp=self.node.get_clock().now().to_msg())

    def publish_injection(self, source: str, **by_direction) -> None:
        """(tau_s, g_s) per direction name; kept by this node's latched publisher."""
        self.injection_pub.publish(self.injection_message(source, **by_direction))

    def close(self) -> None:
        self.stop_background()
        # The executor first: it may keep its nodes' entities (an EventsExecutor's DDS readers
        # stay matched to the graph) until it is shut down.
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
