"""One graph of this project per ROS domain and namespace: what is already there, refused.

Two graphs on one domain and namespace exchange messages (two plants on ``encoder``, two
controllers on ``current_command``): every number of both runs is wrong and nothing says so.
Before starting, run_stack looks at the domain (``graph_nodes_seen``); a node started alone can
do the same in its constructor (``refuse_if_taken``) and a node that expects one publisher on
a topic can ask ``publishers_beyond``. A launcher that has claimed the domain for one graph
(qg_stack.processes: run_stack after its own look, a test on a domain of its own) says so in
its children's environment (``CLAIMED_DOMAIN_ENV``), and they skip the wait.
"""

from __future__ import annotations

import time
from typing import Callable, List, Optional, Sequence

from .errors import NodeConfigError

__all__ = ['PROJECT_NODES', 'DISCOVERY_WAIT_S', 'CLAIMED_DOMAIN_ENV', 'graph_nodes_seen', 'taken_message',
           'refuse_if_taken', 'publishers_beyond', 'normalized_namespace', 'discovery_hint']

# The names of this project's nodes (qg_plant_sim, qg_controller, qg_tuner, qg_stack).
PROJECT_NODES = ('plant', 'controller', 'recorder', 'run_stack', 'tuner')
# Discovery of a running graph on localhost [s]. Fast DDS announces a new participant in a burst
# and then every 3 s: a node whose burst was missed (seen when two start within a second) is
# found at the next announcement, so the wait must outlast that period.
DISCOVERY_WAIT_S = 4.0
CLAIMED_DOMAIN_ENV = 'QG_CLAIMED_DOMAIN_ID'   # the domain id its launcher claimed for one graph


def normalized_namespace(namespace: Optional[str]) -> str:
    """'' / None -> '/'; 'a' -> '/a'; '/a/' -> '/a'."""
    text = (namespace or '').strip().strip('/')
    return '/' + text if text else '/'


def graph_nodes_seen(node, namespace: Optional[str] = None, wait_s: float = DISCOVERY_WAIT_S,
                     spin: Optional[Callable[[float], object]] = None,
                     names: Sequence[str] = PROJECT_NODES) -> List[str]:
    """The fully qualified names of this project's nodes in ``namespace`` (default: the
    node's own) other than ``node``, after ``wait_s`` [s] of discovery (``spin(seconds)``
    runs meanwhile; default: sleep)."""
    ns = normalized_namespace(node.get_namespace() if namespace is None else namespace)
    me = (node.get_name(), normalized_namespace(node.get_namespace()))
    deadline = time.monotonic() + wait_s
    while True:
        entries = [(name, normalized_namespace(n_ns))
                   for name, n_ns in node.get_node_names_and_namespaces()]
        if me in entries:
            entries.remove(me)              # the node itself (a second of its name stays)
        found = sorted({f'{n_ns.rstrip("/")}/{name}' for name, n_ns in entries
                        if name in names and n_ns == ns})
        left = deadline - time.monotonic()
        if found or left <= 0:
            return found
        (spin or time.sleep)(min(0.1, left))


def taken_message(found: Sequence[str], domain_id: object, namespace: str) -> str:
    """The one line that refuses a second graph."""
    return (f'a qg graph is already running on ROS_DOMAIN_ID={domain_id} in namespace '
            f'{normalized_namespace(namespace)} (seen: {", ".join(found)}): stop it, or use '
            'another ROS_DOMAIN_ID, or run_stack --namespace NAME')


def refuse_if_taken(node, wait_s: float = DISCOVERY_WAIT_S) -> None:
    """In a node's constructor: NodeConfigError when another node of the same name runs in
    the same namespace on this domain (a second plant, controller or recorder). Skipped when
    the launcher claimed this domain (``CLAIMED_DOMAIN_ENV``)."""
    import os
    domain = os.environ.get('ROS_DOMAIN_ID', '0') or '0'
    if os.environ.get(CLAIMED_DOMAIN_ENV) == domain:
        return
    found = graph_nodes_seen(node, wait_s=wait_s, names=(node.get_name(),))
    if found:
        raise NodeConfigError(taken_message(found, domain, node.get_namespace()))


def publishers_beyond(node, topic: str, expected: int = 1) -> Optional[str]:
    """One line when ``topic`` has more publishers than ``expected`` (another graph on the
    domain), else None."""
    count = node.count_publishers(topic)
    if count <= expected:
        return None
    infos = node.get_publishers_info_by_topic(topic)
    who = ', '.join(sorted({f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in infos}))
    return (f'{count} publishers on {topic} where {expected} was expected ({who}): another '
            'graph on this ROS_DOMAIN_ID? use another ROS_DOMAIN_ID or run_stack --namespace')


def discovery_hint(env=None) -> str:
    """Why a peer may not be discovered, from the discovery settings in ``env`` (default the
    process's environment), for a wait that has found none: 'on ROS_DOMAIN_ID=7 with
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: ...'. One line, no newline."""
    import os
    env = os.environ if env is None else env
    raw = (env.get('ROS_DOMAIN_ID') or '0').strip()
    scope = (env.get('ROS_AUTOMATIC_DISCOVERY_RANGE') or '').strip()
    peers = (env.get('ROS_STATIC_PEERS') or '').strip()
    text = (f'on ROS_DOMAIN_ID={raw} with ROS_AUTOMATIC_DISCOVERY_RANGE='
            + (scope or 'unset (SUBNET)') + (f', ROS_STATIC_PEERS={peers}' if peers else ''))
    causes = ['is it running, on the same ROS_DOMAIN_ID?']
    if scope == 'LOCALHOST' and not peers:
        causes.insert(0, 'LOCALHOST finds nodes of this host only: for one on another host set '
                         'SUBNET or ROS_STATIC_PEERS=<its address> on both hosts')
    elif scope == 'OFF' and not peers:
        causes.insert(0, 'OFF finds nothing without ROS_STATIC_PEERS')
    try:
        base = 7400 + 250 * int(raw)          # Fast DDS's ports of the domain
        causes.append(f'a firewall must let UDP {base}-{base + 249} and multicast 239.255.0.1 '
                      'through')
    except ValueError:
        pass
    return text + ': ' + '; '.join(causes)
