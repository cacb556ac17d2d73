"""Helpers of scripts/bench.py: memory of child processes, a low-cost topic probe, log parsing.

Nothing here touches the nodes: the probe is one more (raw, reliable) subscriber in the
bench process, and it reads the DDS *source* time stamp of each message (the wall time at
which the publisher wrote it, set by Fast DDS in C++), so the per-step times do not depend
on when the bench process gets round to taking them. It takes in batches (no executor,
no callback per message), which keeps its own CPU cost to a few microseconds per message.
"""

from __future__ import annotations

import os
import re
import statistics
import struct
import threading
import time
from array import array
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple



# -- memory of the processes started ------------------------------------------------------
def proc_status_kb(pid: int) -> Tuple[Optional[int], Optional[int]]:
    """(VmRSS, VmHWM) of a live process [kB]; (None, None) once it is gone or a zombie."""
    rss = hwm = None
    try:
        with open(f'/proc/{pid}/status') as handle:
            for line in handle:
                if line.startswith('VmRSS:'):
                    rss = int(line.split()[1])
                elif line.startswith('VmHWM:'):
                    hwm = int(line.split()[1])
    except OSError:
        pass
    return rss, hwm


_CLK_TCK = os.sysconf('SC_CLK_TCK')


def proc_cpu_s(pid: int) -> Optional[float]:
    """User + system CPU time of a live process [s] (clock-tick resolution)."""
    try:
        with open(f'/proc/{pid}/stat') as handle:
            fields = handle.read().rsplit(')', 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / _CLK_TCK


@dataclass
class Watched:
    """One started process: samples of its memory, and how it ended."""

    name: str
    run: str
    node: object                              # qg_processes.NodeProcess
    t0: float = field(default_factory=time.monotonic)
    # (monotonic time [s], VmRSS [kB], VmHWM [kB], CPU time [s]) every interval while alive
    samples: List[Tuple[float, int, int, float]] = field(default_factory=list)
    last_hwm_kb: Optional[int] = None         # VmHWM of the last sample: the peak of the process
    maxrss_kb: Optional[int] = None           # ru_maxrss of wait4(): NOT the node's own peak, see
    #                                           ProcessWatcher
    cpu_s: Optional[float] = None             # user + system CPU time, from wait4()
    returncode: Optional[int] = None
    ended_at: Optional[float] = None

    @property
    def pid(self) -> int:
        return self.node.proc.pid

    @property
    def peak_kb(self) -> Optional[int]:
        return self.last_hwm_kb

    def cpu_between(self, t_from: float, t_to: float) -> Optional[Tuple[float, float]]:
        """(CPU seconds, wall seconds) between the samples nearest to two monotonic times."""
        inside = [s for s in self.samples if t_from <= s[0] <= t_to]
        if len(inside) < 2:
            return None
        return inside[-1][3] - inside[0][3], inside[-1][0] - inside[0][0]

    @property
    def exited(self) -> bool:
        return self.returncode is not None


class ProcessWatcher:
    """Samples /proc/PID/status and /stat of every watched process and reaps it with wait4().

    The peak is the VmHWM of the last sample before the process exited (VmHWM is the high-water
    mark of the process image, so the last sample is the peak up to ``interval_s`` before the
    end). wait4()'s ru_maxrss is kept but is not the node's peak: Linux folds into it the RSS
    of the image replaced by exec, i.e. of this (forked) bench process. wait4() gives the exact
    CPU time. The caller must not wait for watched processes itself (use ``wait``).
    """

    def __init__(self, interval_s: float = 0.2) -> None:
        self.interval_s = interval_s
        self.watched: List[Watched] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name='bench-watcher', daemon=True)
        self._thread.start()

    def add(self, node, run: str) -> Watched:
        w = Watched(node.name, run, node)
        with self._lock:
            self.watched.append(w)
        self._sample(w)
        return w

    def _sample(self, w: Watched) -> None:
        if w.exited:
            return
        try:
            pid, status, usage = os.wait4(w.pid, os.WNOHANG)
        except ChildProcessError:            # reaped by someone else (Popen.poll at stop)
            w.returncode = w.node.proc.returncode if w.node.proc.returncode is not None else -1
            w.ended_at = time.monotonic()
            return
        if pid == w.pid:
            w.maxrss_kb = int(usage.ru_maxrss)
            w.cpu_s = usage.ru_utime + usage.ru_stime
            w.returncode = os.waitstatus_to_exitcode(status)
            w.node.proc.returncode = w.returncode       # so Popen does not wait again
            w.ended_at = time.monotonic()
            return
        rss, hwm = proc_status_kb(w.pid)
        cpu = proc_cpu_s(w.pid)
        if rss is not None and hwm is not None and cpu is not None:
            w.samples.append((time.monotonic(), rss, hwm, cpu))
            w.last_hwm_kb = hwm

    def _loop(self) -> None:
        while not self._stop.wait(self.interval_s):
            with self._lock:
                for w in self.watched:
                    self._sample(w)

    def poll(self, w: Watched) -> bool:
        """True once ``w`` has exited (samples it now)."""
        with self._lock:
            self._sample(w)
        return w.exited

    def wait(self, w: Watched, timeout_s: float, idle=None) -> bool:
        """Wait until ``w`` exits; ``idle()`` is called between checks. False on timeout."""
        deadline = time.monotonic() + timeout_s
        while not self.poll(w):
            if time.monotonic() > deadline:
                return False
            if idle is not None:
                idle()
            else:
                time.sleep(0.02)
        return True

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        with self._lock:
            for w in self.watched:
                self._sample(w)


# -- the probe ------------------------------------------------------------------------
_CLOCK = struct.Struct('<iI')


class TopicProbe:
    """Raw reliable subscriptions in the bench process on its own rclpy Context.

    ``timed`` topics (KEEP_LAST 10000): per message the DDS source and receive time stamps
    [ns, system clock] and, for /clock, the simulated stamp [ns] read from the CDR bytes.
    ``counted`` topics (KEEP_LAST 1): only the last message and its publication sequence
    number, which is the number of messages its publisher wrote (one writer per topic here).
    ``drain()`` takes what is waiting, without an executor.
    """

    def __init__(self, domain_id: int, timed: Sequence[str] = (),
                 counted: Sequence[str] = (), depth: int = 10000) -> None:
        import rclpy
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        from qg_msgs.msg import CurrentCommand, EncoderSample, PlantDiagnostics, TrackingError
        from rosgraph_msgs.msg import Clock
        types = {'/clock': Clock, '/encoder': EncoderSample, '/plant/diagnostics': PlantDiagnostics,
                 '/current_command': CurrentCommand, '/tracking_error': TrackingError}
        self.rclpy = rclpy
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(f'bench_probe_{domain_id}', context=self.context)

        def qos(d):
            return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=d,
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)
        self.types = {t: types[t] for t in (*timed, *counted)}
        self.timed = tuple(timed)
        self.counted = tuple(counted)
        self.subs = {t: self.node.create_subscription(
            self.types[t], t, lambda _m: None, qos(depth if t in self.timed else 1), raw=True)
            for t in self.types}
        self.source_ns = {t: array('q') for t in timed}
        self.received_ns = {t: array('q') for t in timed}
        self.clock_ns = array('q')
        self.last_raw: Dict[str, bytes] = {}
        self.last_sequence: Dict[str, int] = {}
        self.take_s = 0.0          # the probe's own cost: time spent in drain()
        self._closed = False

    def drain(self) -> int:
        t0 = time.perf_counter()
        taken = 0
        for topic, sub in self.subs.items():
            timed = topic in self.source_ns
            if timed:
                src, rcv = self.source_ns[topic], self.received_ns[topic]
            is_clock = topic == '/clock'
            with sub.handle:
                take = sub.handle.take_message
                msg_type = sub.msg_type
                while True:
                    result = take(msg_type, True)
                    if result is None:
                        break
                    raw, info = result
                    taken += 1
                    if timed:
                        src.append(info['source_timestamp'])
                        rcv.append(info['received_timestamp'])
                        if is_clock:
                            sec, nanosec = _CLOCK.unpack_from(raw, 4)
                            self.clock_ns.append(sec * 1_000_000_000 + nanosec)
                            continue
                    self.last_raw[topic] = raw
                    sequence = info.get('publication_sequence_number')
                    if sequence is not None:
                        self.last_sequence[topic] = int(sequence)
        self.take_s += time.perf_counter() - t0
        return taken

    def count(self, topic: str, publishers: bool) -> int:
        return (self.node.count_publishers(topic) if publishers
                else self.node.count_subscribers(topic))

    def last_message(self, topic: str):
        raw = self.last_raw.get(topic)
        if raw is None:
            return None
        from rclpy.serialization import deserialize_message
        return deserialize_message(raw, self.types[topic])

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self.node.destroy_node()
        finally:
            self.rclpy.try_shutdown(context=self.context)


# -- statistics -------------------------------------------------------------------------
def percentile(values: Sequence[float], q: float) -> float:
    """The q-th percentile (0..100), linear between closest ranks; NaN when empty."""
    if not values:
        return float('nan')
    data = sorted(values)
    if len(data) == 1:
        return float(data[0])
    pos = (len(data) - 1) * q / 100.0
    lo = int(pos)
    hi = min(lo + 1, len(data) - 1)
    return float(data[lo] + (data[hi] - data[lo]) * (pos - lo))


def interval_stats_ms(stamps_ns: Sequence[int]) -> dict:
    """Median, p99, max, mean of the intervals between consecutive stamps [ms]."""
    intervals = [(b - a) * 1e-6 for a, b in zip(stamps_ns, stamps_ns[1:])]
    if not intervals:
        return {'n': 0}
    return {'n': len(intervals), 'median_ms': statistics.median(intervals),
            'p99_ms': percentile(intervals, 99.0), 'p999_ms': percentile(intervals, 99.9),
            'max_ms': max(intervals), 'mean_ms': statistics.fmean(intervals),
            'over_2ms': sum(1 for x in intervals if x > 2.0),
            'over_5ms': sum(1 for x in intervals if x > 5.0)}


def linear_slope(points: Sequence[Tuple[float, float]]) -> float:
    """Least-squares slope dy/dx of (x, y) points; NaN with fewer than two."""
    if len(points) < 2:
        return float('nan')
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    mx, my = statistics.fmean(xs), statistics.fmean(ys)
    sxx = sum((x - mx) ** 2 for x in xs)
    if sxx == 0.0:
        return float('nan')
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx


# -- the nodes' logs ----------------------------------------------------------------------
_LOG_LINE = re.compile(r'^\[(\w+)\] \[(\d+\.\d+)\] \[([^\]]+)\]: (.*)$')


def log_events(text: str) -> List[Tuple[float, str, str]]:
    """(wall time [s, system clock], level, message) of each rclpy log line."""
    events = []
    for line in text.splitlines():
        m = _LOG_LINE.match(line.strip())
        if m:
            events.append((float(m.group(2)), m.group(1), m.group(4)))
    return events


def first_event(events, needle: str) -> Optional[Tuple[float, str]]:
    for t, _level, message in events:
        if needle in message:
            return t, message
    return None


_RECORDED_STEPS = re.compile(
    r'^(?P<topic>/\S+): recorded (?P<count>\d+) of (?P<published>\d+) published '
    r'\(steps (?P<first>\d+)\.\.(?P<last>\d+), (?P<missing>\d+) missing'
    r'(?:, (?P<repeated>\d+) repeated)?')
_RECORDED_PLAIN = re.compile(r'^(?P<topic>/\S+): recorded (?P<count>\d+) messages?$')


def recorder_summary(text: str) -> Dict[str, dict]:
    """The recorder's per-topic summary lines, parsed."""
    topics: Dict[str, dict] = {}
    for _t, _level, message in log_events(text):
        m = _RECORDED_STEPS.match(message)
        if m:
            topics[m.group('topic')] = {
                'recorded': int(m.group('count')), 'published_by_steps': int(m.group('published')),
                'first_step': int(m.group('first')), 'last_step': int(m.group('last')),
                'missing': int(m.group('missing')), 'repeated': int(m.group('repeated') or 0),
                'line': message}
            continue
        m = _RECORDED_PLAIN.match(message)
        if m:
            topics[m.group('topic')] = {'recorded': int(m.group('count')), 'line': message}
    return topics


# -- py-spy profiles ----------------------------------------------------------------------------
PROFILE_CATEGORIES = (
    'core update (Controller.update / BallScrewSimulator.step)',
    'rclpy publish (C++: convert, serialize, DDS write)',
    'message construction (rosidl Python classes, stamps)',
    'executor spin_once (C++: wait, take, convert, dispatch)',
    'other Python (callbacks, checks, rclpy.ok, logging)',
)


def _category(frames: List[str]) -> str:
    leaf = frames[-1]
    if any(f.startswith(('Controller.update (', 'BallScrewSimulator.step (')) for f in frames):
        return PROFILE_CATEGORIES[0]
    if leaf.startswith('Publisher.publish ('):
        return PROFILE_CATEGORIES[1]
    if '/msg/_' in leaf or leaf.startswith(('step_stamp (', 'sim_stamp (')):
        return PROFILE_CATEGORIES[2]
    if leaf.startswith(('spin_until_done (', 'spin_until_done_future (', 'PlantNode._run_realtime (')):
        return PROFILE_CATEGORIES[3]
    return PROFILE_CATEGORIES[4]


def summarize_pyspy(path: str, top: int = 6) -> Optional[dict]:
    """Shares of the samples of a ``py-spy record --format raw`` file: by category, top leaves."""
    try:
        lines = open(path).read().splitlines()
    except OSError:
        return None
    total = 0
    categories: Dict[str, int] = {c: 0 for c in PROFILE_CATEGORIES}
    leaves: Dict[str, int] = {}
    for line in lines:
        stack, _, count = line.rstrip().rpartition(' ')
        if not stack or not count.isdigit():
            continue
        n = int(count)
        frames = stack.split(';')
        total += n
        categories[_category(frames)] += n
        leaves[frames[-1]] = leaves.get(frames[-1], 0) + n
    if not total:
        return None
    return {'samples': total,
            'categories': {c: n / total for c, n in categories.items()},
            'top_leaves': [(f, n / total) for f, n in
                           sorted(leaves.items(), key=lambda kv: -kv[1])[:top]]}


# -- a quiet ROS domain -----------------------------------------------------------------------
# Domains 215..232 are valid for Fast DDS (ports up to 65535) and lie above Linux's ephemeral
# port range, like 0..101; the project's tests take 1..100 (qg_processes.fresh_domain_id).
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
    1..101 (the tests' range) only when all of those are busy."""
    import random

    import rclpy
    order = {d: i for i, d in enumerate(used)}
    last = used[-1] if used else None
    high = [d for d in QUIET_DOMAIN_CANDIDATES if d >= 215 and d != last]
    random.shuffle(high)
    high.sort(key=lambda d: order.get(d, -1))        # never used first, then oldest use
    low = [d for d in QUIET_DOMAIN_CANDIDATES if d < 215 and d != last]
    random.shuffle(low)
    for domain in high + low:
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
    raise RuntimeError('no quiet ROS domain found')


def intruders(node, ours: Sequence[str], publishers: Dict[str, int]) -> List[str]:
    """What on the domain is not ours: other nodes, or more publishers on a topic than ours."""
    found = [f'node {name}' for name in foreign_nodes(node, ours)]
    for topic, count in publishers.items():
        seen = node.count_publishers(topic)
        if seen > count:
            found.append(f'{seen} publishers on {topic}')
    return found
