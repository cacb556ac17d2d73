"""run_stack on several hosts: which roles this host runs, which it expects on the network.

    python scripts/run_stack.py --roles plant                        (the drive's host)
    python scripts/run_stack.py --roles controller,recorder --json S.json   (the coordinator)

A graph is its ROS domain and namespace (``--namespace``: the graph id). Each side starts only
its own roles' nodes and expects the others on the network, found by DDS discovery with the
user's ``ROS_AUTOMATIC_DISCOVERY_RANGE`` and ``ROS_STATIC_PEERS`` (LOCALHOST when the range is
unset, as run_stack always did: roles on another host then need SUBNET or static peers on both
sides). The guards tell this graph's remote nodes from a second graph by role: in the graph's
namespace each role is one node, on one side; a node of a role this host runs (or a second
coordinator, a second plant side) is a second graph, refused naming what was seen.

The coordinator (the controller and the recorder, its process the tuner's and the report's)
waits for the plant, runs every case as an episode on it (``qg_stack.episodes``), writes the
JSON and figures and ends. The plant side serves episodes until the coordinator's node has
left the graph (the run is over: exit 0), or its own plant exits (exit 1).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Dict, FrozenSet, List, Optional, Sequence

from qg_common.graph_guard import PROJECT_NODES, discovery_hint, normalized_namespace

__all__ = ['ALL_ROLES', 'COORDINATOR', 'PLANT_SIDE', 'PLANT_SIDE_NODE', 'RolesError',
           'parse_roles', 'remote_roles', 'graph_nodes', 'refusal', 'RemoteNode',
           'RolesLauncher', 'PEER_TIMEOUT_S', 'wait_for_nodes', 'not_found_text', 'serve_plant']

ALL_ROLES: FrozenSet[str] = frozenset({'plant', 'controller', 'recorder'})
COORDINATOR: FrozenSet[str] = frozenset({'controller', 'recorder'})
PLANT_SIDE: FrozenSet[str] = frozenset({'plant'})
COORDINATOR_NODE = 'run_stack'          # the coordinator's own node (qg_stack.monitor)
PLANT_SIDE_NODE = 'run_stack_plant'     # the plant side's own node
# A remote role may start minutes after this side (a person at the other host) [s].
PEER_TIMEOUT_S = 120.0
# A node of the graph not seen for this long [s] has left it (DDS drops a participant after
# its lease, 20 s in Fast DDS; a cut link shorter than that is not a departure).
GONE_AFTER_S = 2.0
NODE_OF_ROLE = {'plant': 'plant', 'controller': 'controller', 'recorder': 'recorder'}


class RolesError(ValueError):
    """--roles names no set of roles run_stack can split at (one line)."""


def parse_roles(text: Optional[str]) -> FrozenSet[str]:
    """``plant`` | ``controller,recorder`` | all three (None: all)."""
    if text is None:
        return ALL_ROLES
    roles = frozenset(r.strip() for r in text.split(',') if r.strip())
    unknown = sorted(roles - ALL_ROLES)
    if unknown:
        raise RolesError(f'--roles {text}: unknown role {", ".join(unknown)} (plant, controller, '
                         'recorder)')
    if roles not in (ALL_ROLES, COORDINATOR, PLANT_SIDE):
        raise RolesError(f'--roles {text}: run_stack splits the graph as plant | '
                         'controller,recorder (the coordinator) | all three')
    return roles


def remote_roles(roles: FrozenSet[str]) -> List[str]:
    """The roles this side expects on the network, sorted."""
    return sorted(ALL_ROLES - roles)


def own_node(roles: FrozenSet[str]) -> str:
    """This side's run_stack node: the coordinator's, or the plant side's."""
    return PLANT_SIDE_NODE if roles == PLANT_SIDE else COORDINATOR_NODE


def _allowed(roles: FrozenSet[str]) -> FrozenSet[str]:
    """The node names of the graph this side accepts on the network: the other side's."""
    if roles == ALL_ROLES:
        return frozenset()
    other = COORDINATOR_NODE if roles == PLANT_SIDE else PLANT_SIDE_NODE
    return frozenset(NODE_OF_ROLE[r] for r in remote_roles(roles)) | {other}


def graph_nodes(node, namespace: Optional[str]) -> List[str]:
    """The full names of this project's nodes (run_stack's sides included) in ``namespace``,
    one entry per node (a name twice: two nodes of that name), ``node`` itself left out."""
    ns = normalized_namespace(namespace)
    me = (node.get_name(), normalized_namespace(node.get_namespace()))
    entries = [(name, normalized_namespace(n_ns))
               for name, n_ns in node.get_node_names_and_namespaces()]
    if me in entries:
        entries.remove(me)
    names = set(PROJECT_NODES) | {PLANT_SIDE_NODE}
    return sorted(f'{n_ns.rstrip("/")}/{name}' for name, n_ns in entries
                  if name in names and n_ns == ns)


def refusal(found: Sequence[str], roles: FrozenSet[str]) -> List[str]:
    """The nodes of ``found`` that make it a second graph for a side running ``roles``: a node
    not of the other side's roles, or one seen twice."""
    allowed = _allowed(roles)
    short = [name.rsplit('/', 1)[-1] for name in found]
    return sorted({full for full, name in zip(found, short)
                   if name not in allowed or short.count(name) > 1})


def wait_for_nodes(node, spin: Callable[[float], object], names: Sequence[str],
                   namespace: Optional[str], timeout_s: float,
                   alive: Callable[[], Optional[str]] = lambda: None) -> List[str]:
    """Until every node of ``names`` (short names) is seen in ``namespace``; the ones still
    missing after ``timeout_s`` [s] (empty: all found). ``alive()``: a reason to stop early."""
    deadline = time.monotonic() + timeout_s
    while True:
        seen = {n.rsplit('/', 1)[-1] for n in graph_nodes(node, namespace)}
        missing = [n for n in names if n not in seen]
        if not missing or time.monotonic() > deadline or alive() is not None:
            return missing
        spin(0.1)


def not_found_text(missing: Sequence[str], namespace: Optional[str], waited_s: float) -> str:
    ns = normalized_namespace(namespace).rstrip('/')
    return (f'no {", ".join(f"{ns}/{m}" for m in missing)} discovered in {waited_s:.0f} s '
            f'{discovery_hint()}; start the other side (run_stack --roles ...), or wait longer '
            '(--peer-timeout)')


class RemoteNode:
    """A node of the graph that runs on another host, as a ``qg_stack.graph.GraphProcess``:
    alive while discovery sees it (a gap under GONE_AFTER_S is not a departure); no log here."""

    remote = True

    def __init__(self, role: str, monitor, namespace: Optional[str]) -> None:
        self.role = role
        self.name = f'{role} (on another host)'
        self.monitor = monitor
        self.namespace = namespace
        self.full_name = normalized_namespace(namespace).rstrip('/') + '/' + NODE_OF_ROLE[role]
        self.log_path = Path(f'<the log of {self.full_name} is on its own host>')
        self.pid = -1
        self._last_seen = time.monotonic()

    def _seen(self) -> bool:
        if self.full_name in graph_nodes(self.monitor.node, self.namespace):
            self._last_seen = time.monotonic()
            return True
        return time.monotonic() - self._last_seen < GONE_AFTER_S

    def alive(self) -> bool:
        return self._seen()

    @property
    def returncode(self) -> Optional[int]:
        return None

    def gone_text(self) -> str:
        return (f'{self.full_name} (on another host) left the graph: stopped there, or the link '
                f'to its host is down ({discovery_hint()})')

    def wait(self, timeout: float) -> Optional[int]:
        return None                      # ended by its own side, not from here

    def stop(self, sig: int = 0, timeout: float = 0.0) -> Optional[int]:
        return None

    def log(self) -> str:
        return ''


class RolesLauncher:
    """A ``qg_stack.graph.Launcher``: this side's roles started by ``group`` (a ProcessGroup),
    the others a :class:`RemoteNode` each."""

    MODULE_ROLES: Dict[str, str] = {'qg_plant_sim.node': 'plant', 'qg_mujoco.node': 'plant',
                                    'qg_controller.node': 'controller',
                                    'qg_recording.node': 'recorder'}

    def __init__(self, group, roles: FrozenSet[str], monitor, namespace: Optional[str]) -> None:
        self.group, self.roles, self.monitor, self.namespace = group, roles, monitor, namespace
        self.remote: Dict[str, RemoteNode] = {}

    def start(self, module: str, *args: str, name: Optional[str] = None):
        role = self.MODULE_ROLES.get(module)
        if role is None or role in self.roles:
            return self.group.start(module, *args, name=name)
        self.remote[role] = RemoteNode(role, self.monitor, self.namespace)
        return self.remote[role]

    def remote_name(self, role: str) -> str:
        return normalized_namespace(self.namespace).rstrip('/') + '/' + NODE_OF_ROLE[role]

    def __getattr__(self, attribute: str):
        return getattr(self.group, attribute)      # domain_id, env, log_dir, stop_all


def serve_plant(out_dir: Path, scenario_path: Path, namespace: Optional[str], realtime: bool,
                steps: int, say: Callable[[str], None], peer_timeout_s: float = PEER_TIMEOUT_S,
                max_wall_s: Optional[float] = None, plant_choice=None) -> int:
    """The plant side: its plant serving episodes, with the parameters the one-host graph
    gives it, until the coordinator's node has left the graph (0) or the plant exits (1).
    Each node of the graph is said as it is found; the plant's warnings and errors (a
    controller not discovered, a lost one) on the console as they come. ``plant_choice``: a
    ``qg_stack.plants.PlantChoice`` (None: qg_plant_sim's)."""
    import os
    from dataclasses import replace

    from .graph import GraphConfig
    from .monitor import Monitor
    from .processes import ProcessGroup

    domain = int(os.environ.get('ROS_DOMAIN_ID', '0') or '0')
    (out_dir / 'logs').mkdir(parents=True, exist_ok=True)
    group = ProcessGroup(out_dir / 'logs', domain_id=domain, force_localhost=False,
                         namespace=namespace)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = group.env['ROS_AUTOMATIC_DISCOVERY_RANGE']
    monitor = Monitor(namespace, domain_id=domain, watch_clock=False, name=PLANT_SIDE_NODE)
    # The one-host graph's plant (qg_stack.episodes.EpisodeGraph): a recorder expected.
    config = GraphConfig(steps=steps, scenario_file=scenario_path, bag=out_dir / 'unused',
                         plant_mode='realtime' if realtime else 'lockstep')
    module, params = (('qg_plant_sim.node', {}) if plant_choice is None
                      else (plant_choice.module, plant_choice.params))
    config = replace(config, plant_params={**config.plant_params, **params, 'episodes': True})
    try:
        plant = group.start(module, *config.plant_args(), name='plant')
        ns = normalized_namespace(namespace).rstrip('/')
        say(f'plant side: {ns}/plant serving episodes on ROS_DOMAIN_ID={domain}; expecting '
            f'{", ".join(f"{ns}/{n}" for n in ("controller", "recorder", COORDINATOR_NODE))} '
            f'on the network ({discovery_hint()})')
        started = time.monotonic()
        seen_lines = 0
        found: List[str] = []
        coordinator_seen_s: Optional[float] = None
        warned = False
        while max_wall_s is None or time.monotonic() - started < max_wall_s:
            monitor.spin(0.2)
            lines = plant.log().splitlines()
            for line in lines[seen_lines:]:
                if '[ERROR]' in line or '[WARN]' in line:
                    say(f'  plant: {line}')
            seen_lines = len(lines)
            if not plant.alive():
                say(f'error: the plant exited with code {plant.returncode}; log: {plant.log_path}')
                return 1
            now_seen = [n for n in graph_nodes(monitor.node, namespace) if n != f'{ns}/plant']
            for name in now_seen:
                if name not in found:
                    found.append(name)
                    say(f'found {name} on the network')
            if f'{ns}/{COORDINATOR_NODE}' in now_seen:
                coordinator_seen_s = time.monotonic()
            elif coordinator_seen_s is not None and time.monotonic() - coordinator_seen_s > GONE_AFTER_S:
                say(f'{ns}/{COORDINATOR_NODE} has left the graph: the run is over; stopping the plant')
                return 0
            if not warned and not found and time.monotonic() - started > peer_timeout_s:
                warned = True
                say('warning: ' + not_found_text(['controller', 'recorder', COORDINATOR_NODE],
                                                 namespace, peer_timeout_s)
                    + '; still serving')
        return 0
    finally:
        group.stop_all()
        monitor.close()
