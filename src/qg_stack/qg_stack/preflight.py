"""run_stack's checks before any node starts: each mistake one ``error:`` line, exit 2.

In this order: ``--json`` and ``--out`` (a folder that can be written, not a file, not a
read-only place), the ROS environment (``ROS_DOMAIN_ID`` 0..232 so Fast DDS's ports fit,
an installed ``RMW_IMPLEMENTATION``, a ``ROS_AUTOMATIC_DISCOVERY_RANGE`` on which the
graph's processes find each other), the scenario (loaded, strict), the estimated wall time
(beyond ``WALL_LIMIT_S`` only with ``--yes``), and last the domain itself: a graph of this
project already running there (same namespace) is refused, naming what was seen.
"""

from __future__ import annotations

import errno
import os
import re
import sys
import time
from pathlib import Path
from typing import Dict, List, Mapping, Optional, Tuple

from qg_common.errors import QgError

__all__ = ['PreflightError', 'check_json', 'check_out', 'check_ros_env', 'check_namespace',
           'estimate_wall_s', 'check_wall_time', 'check_domain_free', 'WALL_LIMIT_S',
           'MAX_DOMAIN_ID']

MAX_DOMAIN_ID = 232            # Fast DDS: 7400 + 250 * domain + participant ports <= 65535
DISCOVERY_RANGES = ('SUBNET', 'LOCALHOST', 'SYSTEM_DEFAULT')
WALL_LIMIT_S = 30 * 60.0       # a longer run needs --yes
# Measured on the 2-core machine (python scripts/run_stack.py, one graph, idle): the case runs
# (none, conventional, proposed, three time-offset trials, offset and step) and the 8 s
# identification motion at 2.2-3.5x real time in lockstep, about 0.3 s per case between two
# episodes; about 8 s once: the graph's start, the tuner, the identification, the figures.
CASE_RUNS = 7
CASE_OVERHEAD_S = 0.3
LOCKSTEP_WALL_PER_SIM = 0.45
IDENTIFICATION_SIM_S = 8.0
FIXED_S = 8.0
_NAMESPACE = re.compile(r'^[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$')


class PreflightError(QgError, ValueError):
    """An option, the environment or the domain refuses the run (one line)."""


def _writable_dir(folder: Path, what: str) -> None:
    """``folder`` or its nearest existing ancestor is a folder this process can write in."""
    probe = folder
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise PreflightError(f'{what}: {probe} is a file, not a folder')
    if not os.access(probe, os.W_OK | os.X_OK):
        raise PreflightError(f'{what}: cannot write in {probe} (permission denied or read-only)')
    try:                       # a read-only mount passes os.access for root: try for real
        fd = os.open(probe, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fstatvfs(fd)
        finally:
            os.close(fd)
        if os.statvfs(probe).f_flag & os.ST_RDONLY:
            raise PreflightError(f'{what}: {probe} is on a read-only file system')
    except OSError as exc:
        raise PreflightError(f'{what}: {probe}: {exc.strerror}') from None


def check_json(path: Optional[Path]) -> None:
    """--json: a file (not a folder) in an existing folder that can be written."""
    if path is None:
        return
    path = Path(path)
    if path.is_dir():
        raise PreflightError(f'--json {path}: is a folder; give a file name')
    if not path.parent.is_dir():
        raise PreflightError(f'--json {path}: folder {path.parent} does not exist')
    if path.exists() and not os.access(path, os.W_OK):
        raise PreflightError(f'--json {path}: cannot write it (permission denied)')
    _writable_dir(path.parent, f'--json {path}')


def check_out(out_dir: Path) -> None:
    """--out: a new or empty folder where this process can write."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise PreflightError(f'--out {out_dir}: is a file, not a folder')
    if out_dir.is_dir() and any(out_dir.iterdir()):
        raise PreflightError(f'--out {out_dir}: exists and is not empty; give a new folder')
    _writable_dir(out_dir, f'--out {out_dir}')


def _rmw_installed(name: str, env: Mapping[str, str]) -> bool:
    folders = [Path(sys.prefix) / 'lib']
    for var in ('LD_LIBRARY_PATH',):
        folders += [Path(p) for p in env.get(var, '').split(os.pathsep) if p]
    for var in ('AMENT_PREFIX_PATH',):
        folders += [Path(p) / 'lib' for p in env.get(var, '').split(os.pathsep) if p]
    for prefix in (Path(sys.prefix), *[Path(p) for p in env.get('AMENT_PREFIX_PATH', '')
                                       .split(os.pathsep) if p]):
        marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / name
        if marker.exists():
            return True
    return any((folder / f'lib{name}.so').exists() for folder in folders)


def check_ros_env(env: Mapping[str, str] = os.environ) -> int:
    """The domain id (0..232), an installed RMW and a discovery range that can work; returns
    the domain id."""
    raw = env.get('ROS_DOMAIN_ID', '').strip()
    if raw == '':
        domain = 0
    else:
        try:
            domain = int(raw)
        except ValueError:
            raise PreflightError(f'ROS_DOMAIN_ID={raw!r} is not a number: use 0..'
                                 f'{MAX_DOMAIN_ID}') from None
        if not 0 <= domain <= MAX_DOMAIN_ID:
            raise PreflightError(f'ROS_DOMAIN_ID={domain} is out of range: use 0..{MAX_DOMAIN_ID} '
                                 '(Fast DDS ports 7400 + 250 x id must stay below 65536)')
    rmw = env.get('RMW_IMPLEMENTATION', '').strip()
    if rmw and not _rmw_installed(rmw, env):
        raise PreflightError(f'RMW_IMPLEMENTATION={rmw} is not installed here (use '
                             'rmw_fastrtps_cpp, or unset it)')
    scope = env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').strip()
    if scope == 'OFF' and not env.get('ROS_STATIC_PEERS', '').strip():
        raise PreflightError('ROS_AUTOMATIC_DISCOVERY_RANGE=OFF: the graph\'s nodes would not '
                             'find each other; use LOCALHOST (or unset it), or set '
                             'ROS_STATIC_PEERS=127.0.0.1')
    if scope and scope not in DISCOVERY_RANGES + ('OFF',):
        raise PreflightError(f'ROS_AUTOMATIC_DISCOVERY_RANGE={scope} is not one of '
                             + ', '.join(DISCOVERY_RANGES + ('OFF',)))
    return domain


def check_namespace(namespace: Optional[str]) -> Optional[str]:
    """--namespace NAME: a valid ROS namespace ('a' or 'a/b'); returned without slashes."""
    if namespace is None:
        return None
    text = namespace.strip().strip('/')
    if not _NAMESPACE.match(text):
        raise PreflightError(f'--namespace {namespace!r}: use letters, digits and _ '
                             '(not starting with a digit), parts separated by /')
    return text


def estimate_wall_s(duration_s: float, realtime: bool) -> float:
    """The wall time [s] of run_stack's cases, identification and tuning for a reference of
    ``duration_s`` simulated seconds (measured rates; real time: 1.0x)."""
    per_sim = 1.0 if realtime else LOCKSTEP_WALL_PER_SIM
    return (FIXED_S + per_sim * IDENTIFICATION_SIM_S
            + CASE_RUNS * (CASE_OVERHEAD_S + per_sim * duration_s))


def _duration_text(seconds: float) -> str:
    if seconds < 120:
        return f'{seconds:.0f} s'
    if seconds < 2 * 3600:
        return f'{seconds / 60:.0f} min'
    if seconds < 3 * 86400:
        return f'{seconds / 3600:.1f} h'
    return f'{seconds / 86400:.1f} days'


def check_wall_time(duration_s: float, realtime: bool, yes: bool,
                    limit_s: float = WALL_LIMIT_S) -> float:
    """The estimate; PreflightError beyond ``limit_s`` unless ``yes``."""
    estimate = estimate_wall_s(duration_s, realtime)
    if estimate > limit_s and not yes:
        raise PreflightError(
            f'this run would take about {_duration_text(estimate)} of wall time '
            f'({CASE_RUNS} case runs of {duration_s:g} s simulated), more than '
            f'{_duration_text(limit_s)}: fewer --cycles, or add --yes to run it anyway')
    return estimate


_held_claims: Dict[Tuple[int, str, str], object] = {}   # (domain, namespace, name) -> claim


def check_domain_free(domain_id: int, namespace: Optional[str] = None,
                      wait_s: Optional[float] = None, roles=None,
                      env: Mapping[str, str] = os.environ) -> List[str]:
    """PreflightError when this project's nodes already run on the domain in ``namespace``.

    First the names claimed on this host (``qg_common.graph_guard.claim_names``: every node of
    this project holds its own): one taken is refused at once. This side's own node's name
    (``run_stack``, the plant side's ``run_stack_plant``) is then held by this process until it
    ends (a second one is refused by it). With discovery on the loopback only
    (``claims_cover_discovery``) and the whole graph on this host that is the whole look;
    otherwise DDS is looked at for ``wait_s`` (default ``DISCOVERY_WAIT_S``) as well: a graph of
    another host.

    ``roles`` (``qg_stack.roles``; None: all): a side of a graph split across hosts claims only
    its own roles' names, accepts the other side's nodes, one of each (returned, by full name),
    and refuses any other after the whole wait: a node of its own roles, a second of a name (a
    second graph)."""
    import rclpy

    from qg_common.graph_guard import (
        DISCOVERY_WAIT_S,
        PROJECT_NODES,
        claim_names,
        claims_cover_discovery,
        graph_nodes_seen,
        taken_message,
    )

    from .roles import ALL_ROLES, NODE_OF_ROLE, graph_nodes, own_node, refusal
    split = roles is not None and roles != ALL_ROLES
    own_name = own_node(roles) if split else 'run_stack'
    names = ([NODE_OF_ROLE[r] for r in sorted(roles)] + [own_name] if split
             else list(PROJECT_NODES))
    key = (domain_id, namespace or '', own_name)
    names = [n for n in names if not (n == own_name and key in _held_claims)]  # held already
    held, taken = claim_names(domain_id, namespace, names)
    found: List[str] = []
    try:
        if taken:
            raise PreflightError(taken_message(taken, domain_id, '/' + (namespace or '')))
        context = rclpy.context.Context()
        try:
            rclpy.init(context=context, domain_id=domain_id,
                       signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        except Exception as exc:  # noqa: BLE001 - the middleware refused: say so in one line
            raise PreflightError(f'ROS 2 cannot start on ROS_DOMAIN_ID={domain_id}: '
                                 f'{" ".join(str(exc).split())}') from None
        try:
            if split or not claims_cover_discovery(env):
                node = rclpy.create_node(f'qg_preflight_{os.getpid()}', context=context,
                                         namespace='/' + (namespace or ''))
                wait_s = DISCOVERY_WAIT_S if wait_s is None else wait_s
                try:
                    if split:   # the other side's nodes are expected: look for the whole wait
                        deadline = time.monotonic() + wait_s
                        while time.monotonic() < deadline:
                            time.sleep(0.1)
                        found = graph_nodes(node, namespace)
                    else:
                        found = graph_nodes_seen(node, wait_s=wait_s)
                finally:
                    node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)
        refused = refusal(found, roles) if split else found
        if refused:
            raise PreflightError(taken_message(refused, domain_id, '/' + (namespace or '')))
    finally:
        own = held.pop(own_name, None)
        for claim in held.values():        # the graph's nodes claim their own names
            claim.close()
    if own is not None:
        _held_claims[key] = own
    return found


def is_disk_full(exc: BaseException) -> bool:
    return isinstance(exc, OSError) and exc.errno == errno.ENOSPC
