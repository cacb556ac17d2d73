"""One graph of this project per ROS domain and namespace: what is already there, refused.

Two graphs on one domain and namespace exchange messages (two plants on ``encoder``, two
controllers on ``current_command``): every number of both runs is wrong and nothing says so.
Before starting, run_stack looks at the domain (``graph_nodes_seen``); a node started alone can
do the same in its constructor (``refuse_if_taken``) and a node that expects one publisher on
a topic can ask ``publishers_beyond``. A launcher that has claimed the domain for one graph
(qg_stack.processes: run_stack after its own look, a test on a domain of its own) says so in
its children's environment (``CLAIMED_DOMAIN_ENV``), and they skip the wait.

Names claimed on this host (``claim_names``): every node of this project, and run_stack,
binds an abstract Unix socket named after its domain, namespace and name for as long as it
lives, so a second one of a name is refused at once, whatever DDS has discovered yet. The
kernel releases it however the process ends (SIGKILL included). Abstract sockets belong to a
network namespace, as the loopback does: with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (and
no ``ROS_STATIC_PEERS``) every graph a node could exchange messages with is in that namespace,
so the claims are the whole look (``claims_cover_discovery``) and nobody waits for DDS; with
another range a graph on another host is looked for on DDS as well.
"""

from __future__ import annotations

import errno
import hashlib
import os
import socket
import time
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from .errors import NodeConfigError

__all__ = ['PROJECT_NODES', 'DISCOVERY_WAIT_S', 'CLAIMED_DOMAIN_ENV', 'graph_nodes_seen', 'taken_message',
           'refuse_if_taken', 'publishers_beyond', 'normalized_namespace', 'discovery_hint',
           'claim_names', 'claims_cover_discovery', 'full_name']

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


def full_name(namespace: Optional[str], name: str) -> str:
    """'/ns/name' ('/name' in the root namespace)."""
    return f'{normalized_namespace(namespace).rstrip("/")}/{name}'


def _claim_address(domain_id: int, namespace: Optional[str], name: str) -> bytes:
    """The abstract socket address of node ``name`` in ``namespace`` on ``domain_id`` (Linux
    caps it at 107 bytes: a long namespace is hashed)."""
    text = f'qg-node/{int(domain_id)}{full_name(namespace, name)}'
    if len(text) > 100:
        text = 'qg-node/' + hashlib.sha1(text.encode()).hexdigest()
    return b'\0' + text.encode()


def claim_names(domain_id: int, namespace: Optional[str], names: Sequence[str]
                ) -> Tuple[Dict[str, socket.socket], List[str]]:
    """Bind each of ``names`` in ``namespace`` on ``domain_id`` on this host: (the claims
    held, name -> its socket, which holds it until closed or the process ends; the full names
    of those another process holds). Where the system has no abstract sockets (not Linux),
    nothing is held and nothing is found."""
    held: Dict[str, socket.socket] = {}
    taken: List[str] = []
    for name in names:
        try:
            sock = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        except (AttributeError, OSError):
            break
        try:
            sock.bind(_claim_address(domain_id, namespace, name))
        except OSError as exc:
            sock.close()
            if exc.errno == errno.EADDRINUSE:
                taken.append(full_name(namespace, name))
                continue
            break                              # no abstract namespace here: DDS only
        held[name] = sock
    return held, taken


def claims_cover_discovery(env: Mapping[str, str] = os.environ) -> bool:
    """True when discovery reaches this host's loopback only (LOCALHOST, no static peers, or
    the old ROS_LOCALHOST_ONLY=1): then the claims see every graph DDS could reach."""
    if env.get('ROS_STATIC_PEERS', '').strip():
        return False
    scope = env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').strip()
    return scope == 'LOCALHOST' or (not scope and env.get('ROS_LOCALHOST_ONLY', '') == '1')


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
    the same namespace on this domain (a second plant, controller or recorder). The node's
    name is claimed on this host first (``claim_names``; held as ``node.qg_name_claim`` for
    its life); the look on DDS is skipped when the claim covers discovery (LOCALHOST) or the
    launcher claimed this domain (``CLAIMED_DOMAIN_ENV``)."""
    domain = node.context.get_domain_id()
    held, taken = claim_names(domain, node.get_namespace(), (node.get_name(),))
    if taken:
        raise NodeConfigError(taken_message(taken, domain, node.get_namespace()))
    node.qg_name_claim = held.get(node.get_name())
    if os.environ.get(CLAIMED_DOMAIN_ENV) == str(domain) or claims_cover_discovery():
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
