"""The tuned step handed to a running graph (rclpy imported only here, when called): published
on /step_injection (transient local), waiting for its subscribers."""

from __future__ import annotations

import sys
import time
from typing import Dict, Optional

from qg_common.topics import namespace_prefix

from .tuning import TuningResult

__all__ = ['EXIT_NO_SUBSCRIBER', 'ros_missing', 'publish_results']

EXIT_NO_SUBSCRIBER = 4


def ros_missing() -> Optional[str]:
    """Why this Python cannot publish the step (None: it can): no rclpy, or no qg_msgs."""
    try:
        import rclpy  # noqa: F401
    except ImportError:
        return 'ROS 2 (rclpy) is not installed here'
    try:
        import qg_msgs.msg  # noqa: F401
    except ImportError:
        return 'the qg_msgs messages are not installed here (source ros2_ws/install/setup.bash)'
    return None


def publish_results(results: Dict[int, TuningResult], source: str, wait_s: float,
            require_subscriber: bool, min_subscribers: int = 1,
            namespace: Optional[str] = None) -> int:
    """Publish on /step_injection (transient local) and wait until it is acknowledged."""
    import rclpy

    from qg_common.graph_guard import claim_names
    from qg_common.qos import latched_qos
    from qg_common.topics import STEP_INJECTION_TOPIC
    from qg_msgs.msg import StepInjection, StepInjectionSet

    rclpy.init()
    node = rclpy.create_node('tuner', namespace=namespace_prefix(namespace) or None)
    # While it publishes, its name is claimed on this host as every node's of the project (a
    # run_stack starting meanwhile sees a graph there); taken by another tuner: it publishes all
    # the same (a tuner is meant to reach a running graph).
    claims, _ = claim_names(node.context.get_domain_id(), node.get_namespace(), ('tuner',))
    try:
        pub = node.create_publisher(StepInjectionSet, STEP_INJECTION_TOPIC, latched_qos())
        msg = StepInjectionSet()
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.source = source
        for direction, r in sorted(results.items()):
            msg.injections.append(StepInjection(
                reversal_direction=direction, tau_s=float(r.tau_s), g_s_a=float(r.g_s_a),
                relaxed=bool(r.relaxed), method=f'{r.method}; relaxation: {r.relaxation}',
                predicted_error_min_m=float(r.e_p_m.min()),
                predicted_error_max_m=float(r.e_p_m.max())))
        deadline = time.monotonic() + wait_s
        while pub.get_subscription_count() < min_subscribers and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        subscribers = pub.get_subscription_count()
        pub.publish(msg)
        if subscribers >= min_subscribers:
            pub.wait_for_all_acked(rclpy.duration.Duration(seconds=max(wait_s, 1.0)))
            print(f'published on {pub.topic_name} to {subscribers} subscriber(s)')
            return 0
        print(f'{subscribers} of {min_subscribers} subscriber(s) on {pub.topic_name} within '
              f'{wait_s:g} s: perhaps nothing applied live (load the parameter file instead)',
              file=sys.stderr)
        return EXIT_NO_SUBSCRIBER if require_subscriber else 0
    finally:
        for claim in claims.values():
            claim.close()
        node.destroy_node()
        rclpy.try_shutdown()
