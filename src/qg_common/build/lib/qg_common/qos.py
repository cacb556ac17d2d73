"""QoS of the graph's topics, in one place."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['PUBLISHER_DEPTH', 'loop_qos', 'latched_qos']

# Writer history of the graph's topics: 10 s at 1 kHz, so that a recorder that falls behind
# under load catches up instead of losing samples (RELIABLE keeps them until acknowledged).
PUBLISHER_DEPTH = 10000


def loop_qos(depth: int = PUBLISHER_DEPTH) -> QoSProfile:
    """RELIABLE: one lost message would stall a lockstep loop. The depth lets a recorder catch up."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def latched_qos(depth: int = 1) -> QoSProfile:
    """TRANSIENT_LOCAL depth 1: a late subscriber gets the last message (step-injection
    parameters); a subscriber of several such publishers keeps ``depth`` messages."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
