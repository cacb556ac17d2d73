"""A ROS domain of the bench's own: none of this run's, no other node seen on it."""

from __future__ import annotations

import os
import time
from typing import Dict, List, Sequence

__all__ = ['QUIET_DOMAIN_CANDIDATES', 'foreign_nodes', 'pick_quiet_domain', 'intruders', 'DomainWatch']

# Domains 215..232 are valid for Fast DDS (ports up to 65535) and lie above Linux's ephemeral
# port range, like 0..101; the project's tests take 1..100 (qg_stack.processes.fresh_domain_id).
QUIET_DOMAIN_CANDIDATES = tuple(range(215, 233)) + tuple(range(1, 102))


def foreign_nodes(node, ours: Sequence[str] = ()) -> List[str]:
    """Names of the nodes of the domain other than ``node`` itself and ``ours``."""
    mine = node.get_name()
    return sorted(f'{ns.rstrip("/")}/{name}' for name, ns in node.get_node_names_and_namespaces()
                  if name != mine and name not in ours)


def pick_quiet_domain(used: Sequence[int] = (), listen_s: float = 1.0) -> int:
    """A domain id on which no ROS node is seen for ``listen_s``: another run or test on this
    machine with the same id would exchange messages with ours. Prefers 215..232 not used yet
    by this run, then those used longest ago (their processes are gone), the last one never;
    1..101 (the tests' range) only when all of those are busy. Each is claimed first as the
    tests claim theirs (qg_stack.processes.claim_domain_id: its lock free, no node of this
    project on it on this host), and the one picked stays claimed while this process lives, so
    that a test started meanwhile does not take it."""
    import random

    import rclpy

    from qg_stack.processes import claim_domain_id, release_domain_id
    order = {d: i for i, d in enumerate(used)}
    last = used[-1] if used else None
    high = [d for d in QUIET_DOMAIN_CANDIDATES if d >= 215 and d != last]
    random.shuffle(high)
    high.sort(key=lambda d: order.get(d, -1))        # never used first, then oldest use
    low = [d for d in QUIET_DOMAIN_CANDIDATES if d < 215 and d != last]
    random.shuffle(low)
    for domain in high + low:
        if domain not in used and not claim_domain_id(domain):
            continue                    # a used one is this run's own claim already
        context = rclpy.context.Context()
        rclpy.init(context=context, domain_id=domain)
        try:
            node = rclpy.create_node(f'bench_domain_check_{os.getpid()}', context=context)
            try:
                time.sleep(listen_s)
                if not foreign_nodes(node) and not [t for t, _ in node.get_topic_names_and_types()
                                                    if t not in ('/rosout', '/parameter_events')]:
                    return domain
            finally:
                node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)
        if domain not in used:
            release_domain_id(domain)
    raise RuntimeError('no quiet ROS domain found')


def intruders(node, ours: Sequence[str], publishers: Dict[str, int]) -> List[str]:
    """What on the domain is not ours: other nodes, or more publishers on a topic than ours."""
    found = [f'node {name}' for name in foreign_nodes(node, ours)]
    for topic, count in publishers.items():
        seen = node.count_publishers(topic)
        if seen > count:
            found.append(f'{seen} publishers on {topic}')
    return found


OUR_NODES = ('plant', 'controller', 'recorder')
OUR_PUBLISHERS = {'/encoder': 1, '/clock': 1, '/plant/diagnostics': 1, '/current_command': 1,
                  '/tracking_error': 1, '/step_injection': 0}


class DomainWatch:
    """What else was seen on a run's domain (another graph would pollute its figures)."""

    def __init__(self, node, every_s: float = 1.0) -> None:
        self.node = node
        self.every_s = every_s
        self.seen: Dict[str, None] = {}          # in the order first seen
        self._last = time.monotonic()

    def check(self) -> None:
        """Nodes not ours, or more publishers than ours; at most every ``every_s`` [s]."""
        if time.monotonic() - self._last > self.every_s:
            self._last = time.monotonic()
            for what in intruders(self.node, OUR_NODES, OUR_PUBLISHERS):
                self.seen.setdefault(what)

    def final(self) -> List[str]:
        """Nodes not ours seen after the run (ours have gone), and all seen before."""
        for what in intruders(self.node, OUR_NODES, {}):
            self.seen.setdefault(what)
        return list(self.seen)
