"""Start the graph's nodes as separate processes (no launch), and end every one of them.

Used by ``qg_stack.graph`` (run_stack, the bench) and by the integration tests. Every
process of a group runs with the group's ``ROS_DOMAIN_ID`` and, unless the caller's
environment chose another range, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; ``stop_all``
ends them (SIGINT, then SIGTERM, then SIGKILL), whatever happened before.
"""

from __future__ import annotations

import fcntl
import itertools
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

from qg_common.graph_guard import CLAIMED_DOMAIN_ENV, PROJECT_NODES, claim_names

PR_SET_PDEATHSIG = 1               # linux/prctl.h

_domains = itertools.count()
_held: Dict[int, int] = {}         # domain id -> the open, locked file that claims it
# Domain ids this process has claimed, in the order of their claims: one given back is taken
# again only once every other is, so that what a test left on it (a node still ending, a
# participant DDS still remembers after a SIGKILL) is not the next test's graph.
_claimed_order: List[int] = []
RELEASE_COOLDOWN_S = 30.0          # a domain given back is taken again after this, if others are free
DOMAIN_IDS = 100                   # 1..100, below Linux's ephemeral ports like the bench's


def domain_lock_path(domain_id: int) -> str:
    """The file whose flock claims ``domain_id`` on this machine."""
    return os.path.join(tempfile.gettempdir(), f'qg-ros-domain-{domain_id}.lock')


def project_nodes_running(domain_id: int) -> List[str]:
    """The nodes of this project some process of this host runs on ``domain_id`` in the root
    namespace, by their name claims (qg_common.graph_guard.claim_names, each probed and let go
    at once): a graph started without a claim of its domain (a bench, a straggler of a test)."""
    held, taken = claim_names(domain_id, None, PROJECT_NODES)
    for sock in held.values():
        sock.close()
    return taken


def claim_domain_id(domain_id: int) -> bool:
    """Claim ``domain_id`` for this process as ``fresh_domain_id`` does (its flock, held until
    ``release_domain_id`` or the end of this process) where no other process holds it and no
    node of this project runs on it on this host; False, nothing held, otherwise."""
    if domain_id in _held:
        return False
    fd = os.open(domain_lock_path(domain_id), os.O_CREAT | os.O_RDWR, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return False
    if project_nodes_running(domain_id):
        os.close(fd)                    # its flock goes with it
        return False
    _held[domain_id] = fd
    if domain_id in _claimed_order:
        _claimed_order.remove(domain_id)
    _claimed_order.append(domain_id)
    return True


def fresh_domain_id() -> int:
    """A domain id not used by another test of this run, nor claimed by another process on
    this machine that took its id here (other test runs share the machine: two graphs on one
    domain would exchange messages), nor one a node of this project runs on here
    (``claim_domain_id``). The claim is an flock held until ``release_domain_id`` or the end
    of this process; with every id claimed, one is shared."""
    start = (os.getpid() * 7 + next(_domains)) % DOMAIN_IDS
    candidates = [1 + (start + offset) % DOMAIN_IDS for offset in range(DOMAIN_IDS)]
    age = {domain: i for i, domain in enumerate(_claimed_order)}
    now = time.time()

    def released_lately(domain: int) -> bool:      # by any process: its nodes may linger
        try:
            return now - os.stat(domain_lock_path(domain)).st_mtime < RELEASE_COOLDOWN_S
        except OSError:
            return False
    # Never claimed here first, then the oldest claim; one given back lately by any process last.
    candidates.sort(key=lambda domain: (released_lately(domain), age.get(domain, -1)))
    for domain in candidates:
        if claim_domain_id(domain):
            return domain
    return 1 + start


def release_domain_id(domain_id: int) -> None:
    """Give back a claim of ``fresh_domain_id`` (nothing if this process holds none)."""
    fd = _held.pop(domain_id, None)
    if fd is not None:
        os.utime(fd)        # when it was given back (fresh_domain_id's cool-down)
        os.close(fd)        # closing the file releases its flock


def ros_env(domain_id: Optional[int] = None, force_localhost: bool = True) -> Dict[str, str]:
    """The caller's environment with a domain (None: keep the caller's) and loopback discovery.

    Tests force LOCALHOST; run_stack keeps a range the user set (force_localhost=False).
    """
    env = dict(os.environ)
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    if force_localhost or not env.get('ROS_AUTOMATIC_DISCOVERY_RANGE'):
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


def ros_params(**params: object) -> List[str]:
    """``--ros-args -p name:=value ...`` (booleans as true / false, '' as YAML's '')."""
    args = ['--ros-args']
    for name, value in params.items():
        if isinstance(value, bool):
            value = 'true' if value else 'false'
        elif value == '':
            value = "''"               # YAML's empty string: 'name:=' does not parse
        args += ['-p', f'{name}:={value}']
    return args


def die_with_parent(parent_pid: Optional[int] = None) -> Callable[[], None]:
    """A ``preexec_fn``: the child gets SIGTERM when its parent dies, however it dies
    (SIGKILL included): ``prctl(PR_SET_PDEATHSIG, SIGTERM)`` in the child before exec. If the
    parent died already between fork and prctl, the child ends at once.

    (The kernel sends it when the parent's *thread* that forked ends: start children from
    the main thread, as run_stack does.)"""
    parent = os.getpid() if parent_pid is None else parent_pid

    def preexec() -> None:
        try:
            import ctypes
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        except Exception:  # noqa: BLE001 - not Linux: nothing more can be done here
            return
        if os.getppid() != parent:
            os._exit(1)
    return preexec


def with_namespace(args: Sequence[str], namespace: Optional[str],
                   own_clock: bool = True) -> List[str]:
    """``args`` with the remap rules of ``namespace`` after ``--ros-args`` (added if none);
    own_clock False keeps /clock (``qg_common.topics.namespace_remaps``)."""
    from qg_common.topics import namespace_remaps
    remaps = namespace_remaps(namespace, own_clock)
    args = list(args)
    if not remaps:
        return args
    if '--ros-args' in args:
        at = args.index('--ros-args') + 1
        return args[:at] + remaps + args[at:]
    return args + ['--ros-args', *remaps]


class NodeProcess:
    """A node started as ``python -m MODULE --ros-args ...``, its output kept in a log file."""

    def __init__(self, module: str, args: Sequence[str], env: Dict[str, str], log_dir: Path,
                 name: Optional[str] = None) -> None:
        self.name = name or module.split('.')[0]
        self.log_path = Path(log_dir) / f'{self.name}.log'
        self._log = open(self.log_path, 'w')
        self.proc = subprocess.Popen([sys.executable, '-m', module, *args], env=env,
                                     stdout=self._log, stderr=subprocess.STDOUT,
                                     start_new_session=True, preexec_fn=die_with_parent())

    @property
    def pid(self) -> int:
        return self.proc.pid

    def wait(self, timeout: float) -> int:
        return self.proc.wait(timeout=timeout)

    def alive(self) -> bool:
        return self.proc.poll() is None

    @property
    def returncode(self) -> Optional[int]:
        """The exit code once it has exited (negative: killed by that signal), else None."""
        return self.proc.poll()

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        """End the process: the signal, then SIGTERM, then SIGKILL; returns its exit code."""
        for current in (sig, signal.SIGTERM, signal.SIGKILL):
            if self.proc.poll() is not None:
                break
            try:
                os.killpg(self.proc.pid, current)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                continue
        self._log.close()
        return self.proc.returncode


class ProcessGroup:
    """The processes of one test or run; ``stop_all`` ends every one of them. Each dies with
    the process that started it (``die_with_parent``). ``namespace``: every node is put
    under it (``qg_common.topics.namespace_remaps``, /clock included)."""

    def __init__(self, log_dir: Path, domain_id: Optional[int] = None,
                 force_localhost: bool = True, namespace: Optional[str] = None) -> None:
        self.namespace = namespace
        self._own_domain = domain_id is None       # claimed here: given back by stop_all
        self.domain_id = fresh_domain_id() if domain_id is None else domain_id
        self.env = ros_env(self.domain_id, force_localhost)
        # Its nodes need not look for a second graph: this domain is this group's (its flock,
        # or run_stack's own look at the domain before it starts anything).
        self.env[CLAIMED_DOMAIN_ENV] = str(self.domain_id)
        self.log_dir = Path(log_dir)
        self.processes: List[NodeProcess] = []

    def start(self, module: str, *args: str, name: Optional[str] = None) -> NodeProcess:
        process = NodeProcess(module, with_namespace(args, self.namespace), self.env,
                              self.log_dir, name)
        self.processes.append(process)
        return process

    def stop_all(self) -> None:
        for process in reversed(self.processes):
            process.stop()
        if self._own_domain:
            release_domain_id(self.domain_id)


def wait_until(predicate: Callable[[], object], timeout: float, interval: float = 0.05) -> bool:
    """Poll ``predicate`` every ``interval`` [s] until it is true or ``timeout`` [s] passed."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(interval)
    return predicate()


SERVICE_SLICE_S = 0.25     # a call looks at ``check`` this often while it waits [s]


# A request asked again after this long without an answer (call_service's resend_after_s).
RESEND_S = 2.0


def call_service(node, executor, srv_type, name: str, request, timeout_s: float = 10.0,
                 check: Optional[Callable[[], None]] = None,
                 resend_after_s: Optional[float] = RESEND_S):
    """The response of service ``name`` (relative: in ``node``'s namespace) to ``request``,
    called from ``node`` spun by ``executor``; None when it is not there or does not answer
    within ``timeout_s`` [s]. ``check()`` is called every SERVICE_SLICE_S while it waits and
    may raise (a node of the graph has exited: it will never answer). ``resend_after_s``: the
    request is sent again after that long without an answer (None: never): Fast DDS drops a
    response when the client's response reader is not yet matched 100 ms after the request
    (rmw_fastrtps #467), and the client then waits for ever. Every service the stack calls
    may get a request twice: a read or a parameter set is served again alike, a request that
    acts (start_episode, split_bag) carries a ``request_id`` whose repeat its server answers
    without acting again (``qg_common.repeats``)."""
    # One client per service, kept on the node: a new one must first be matched with the
    # server on DDS (discovery of its two endpoints), each time, and run_stack calls the same
    # few services in every episode.
    clients = node.__dict__.setdefault('_qg_service_clients', {})
    client = clients.get((srv_type, name))
    if client is None:
        client = clients[(srv_type, name)] = node.create_client(srv_type, name)
    deadline = time.monotonic() + timeout_s
    while not client.wait_for_service(timeout_sec=min(SERVICE_SLICE_S, timeout_s)):
        if check is not None:
            check()
        if time.monotonic() >= deadline:
            return None
    future = client.call_async(request)
    sent = time.monotonic()
    try:
        while not future.done():
            left = deadline - time.monotonic()
            if left <= 0.0:
                break
            executor.spin_until_future_complete(future, timeout_sec=min(SERVICE_SLICE_S, left))
            if not future.done() and check is not None:
                check()
            if not future.done() and resend_after_s is not None \
                    and time.monotonic() - sent >= resend_after_s:
                client.remove_pending_request(future)
                future = client.call_async(request)
                sent = time.monotonic()
    finally:
        if not future.done():
            client.remove_pending_request(future)     # a late answer is not the next call's
    return future.result() if future.done() else None


def get_node_parameters(node, executor, names, target: str = 'controller',
                        timeout_s: float = 10.0) -> Optional[dict]:
    """``names`` of the node ``target`` as Python values (as ``ros2 param get`` reads them),
    asked through its GetParameters service from ``node``; None when it does not answer.
    A relative ``target`` is in ``node``'s namespace (run_stack --namespace)."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    result = call_service(node, executor, GetParameters, f'{target}/get_parameters',
                          GetParameters.Request(names=list(names)), timeout_s)
    if result is None:
        return None
    return {n: parameter_value_to_python(v) for n, v in zip(names, result.values)}


def set_node_parameters(node, executor, values: dict, target: str = 'controller',
                        timeout_s: float = 10.0,
                        check: Optional[Callable[[], None]] = None) -> Optional[str]:
    """Set ``values`` (name -> Python value) on ``target`` all at once (its
    SetParametersAtomically service, as ``ros2 param set`` one by one): None when applied, else
    the node's reason (or that it did not answer). ``check``: as ``call_service``'s (raises
    at once when the node has exited). Sent again when its answer is lost: the same values
    set twice are the values set once."""
    from rcl_interfaces.srv import SetParametersAtomically
    from rclpy.parameter import Parameter
    request = SetParametersAtomically.Request(
        parameters=[Parameter(n, value=v).to_parameter_msg() for n, v in values.items()])
    result = call_service(node, executor, SetParametersAtomically,
                          f'{target}/set_parameters_atomically', request, timeout_s, check=check)
    if result is None:
        return f'{target} does not answer {target}/set_parameters_atomically'
    return None if result.result.successful else result.result.reason
