"""run_stack's own node: progress from /clock, the controller's parameters, the held step.

It owns no signal handling (run_stack stops every node itself on SIGINT / SIGTERM), and it
is the graph's observer: it subscribes /clock, so the plant waits for it there.
"""

from __future__ import annotations

import time
from typing import Dict, Iterable, List, Optional

from qg_common.topics import CLOCK_TOPIC, STEP_INJECTION_TOPIC
from qg_controller.step_injection import TunedStepInjection

from .graph import GraphError
from .processes import get_node_parameters

__all__ = ['Monitor', 'OBSERVED']

OBSERVED = {CLOCK_TOPIC: 1}       # what the monitor subscribes, per topic


class Monitor:
    """One rclpy node on a Context of its own, spun by the caller between checks."""

    def __init__(self, namespace: Optional[str] = None, domain_id: Optional[int] = None,
                 watch_clock: bool = True, name: str = 'run_stack') -> None:
        """namespace: the graph's (run_stack --namespace); domain_id: None, ROS_DOMAIN_ID;
        watch_clock False: no /clock subscription (no progress; ~20 % of a core saved);
        name: the node's (run_stack's plant side: ``run_stack_plant``, qg_stack.roles)."""
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock

        from qg_common.topics import namespace_remaps

        self.rclpy = rclpy
        self.context = rclpy.context.Context()
        # run_stack handles SIGINT/SIGTERM itself (stop every node); rclpy must not take them.
        remaps = namespace_remaps(namespace)      # run_stack --namespace: the graph's, /clock too
        rclpy.init(args=['run_stack', '--ros-args', *remaps] if remaps else None,
                   context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_time_s = 0.0        # the last /clock [s]
        self.clock_sub = (self.node.create_subscription(Clock, CLOCK_TOPIC, self._on_clock, 10)
                          if watch_clock else None)
        self.injection_pub = None
        self.plant_status = None     # the last /plant/status (1 Hz), once watched
        self.tracking_alarm = None   # the first /tracking_error with current_limited, once watched
        self.episode_status: Dict[str, object] = {}   # node's full name -> its last EpisodeStatus
        self._news = False             # an episode status arrived during the last spin
        self._episode_subs: Dict[str, object] = {}
        self._status_sub = None

    def watch_plant_status(self) -> None:
        """Subscribe the plant's 1 Hz /plant/status instead of the 1 kHz /clock (a /clock
        subscription costs this process ~20 % of a core on a graph kept running for hours)."""
        from qg_msgs.msg import PlantStatus
        from qg_plant_sim.node import PLANT_STATUS_TOPIC
        if self._status_sub is not None:
            return

        def on_status(msg) -> None:
            self.plant_status = msg
        self._status_sub = self.node.create_subscription(PlantStatus, PLANT_STATUS_TOPIC,
                                                         on_status, 10)
        if self.clock_sub is not None:
            self.node.destroy_subscription(self.clock_sub)
            self.clock_sub = None

    def watch_episode_status(self, topic: Optional[str] = None) -> None:
        """Subscribe a graph's latched episode_status (qg_common.episodes; ``topic``: another
        than this node's own, e.g. an axis' ``/x/episode_status``): the last of each node in
        ``episode_status``, by the node's full name (``/plant``, ``/x/plant``)."""
        from qg_common.episodes import EPISODE_STATUS_TOPIC
        from qg_common.qos import latched_qos
        from qg_msgs.msg import EpisodeStatus
        topic = topic or EPISODE_STATUS_TOPIC
        if topic in self._episode_subs:
            return

        def on_status(msg) -> None:
            self.episode_status[msg.node] = msg
            self._news = True
        self._episode_subs[topic] = self.node.create_subscription(
            EpisodeStatus, topic, on_status, latched_qos(depth=10))

    def _on_clock(self, msg) -> None:
        self.sim_time_s = msg.clock.sec + msg.clock.nanosec * 1e-9

    def spin(self, seconds: float, until_news: bool = False) -> None:
        """Take and handle what arrives for ``seconds`` [s] (``until_news``: or until an
        episode's end arrived)."""
        deadline = time.monotonic() + seconds
        self._news = False
        while time.monotonic() < deadline and not (until_news and self._news):
            self.executor.spin_once(timeout_sec=max(0.0, min(0.05, deadline - time.monotonic())))

    def idle(self) -> None:
        """50 ms of what arrives, less when an episode's end arrives (the caller looks)."""
        self.spin(0.05, until_news=True)

    def count(self, topic: str, publishers: bool) -> int:
        return (self.node.count_publishers(topic) if publishers
                else self.node.count_subscribers(topic))

    def controller_parameters(self, names: List[str], timeout_s: float = 10.0) -> Dict[str, object]:
        """The controller's values of ``names``; GraphError when it does not answer."""
        values = get_node_parameters(self.node, self.executor, names, timeout_s=timeout_s)
        if values is None:
            raise GraphError('the controller does not answer /controller/get_parameters')
        return values

    def hold_step_injection(self, steps: Iterable[TunedStepInjection], source: str) -> None:
        """Keep ``steps`` on /step_injection (transient local) while the stack runs, so a
        controller started later (or restarted) gets them too."""
        from qg_common.qos import latched_qos
        from qg_controller.messages import step_injection_set_msg
        from qg_msgs.msg import StepInjectionSet
        self.injection_pub = self.node.create_publisher(StepInjectionSet, STEP_INJECTION_TOPIC,
                                                        latched_qos())
        self.injection_pub.publish(step_injection_set_msg(
            steps, source, stamp=self.node.get_clock().now().to_msg()))

    def close(self) -> None:
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)
