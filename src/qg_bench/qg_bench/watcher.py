"""The bench's child processes: memory and CPU sampled from /proc, exit and rusage from wait4.

Nothing here touches the nodes. A ``Watched`` process is a ``qg_stack.graph.GraphProcess``
(alive, wait, stop, log), so a graph run can be made of them; ``WatchedLauncher`` starts
them in a process group, optionally through ``qg_bench.whatif``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

from qg_stack.processes import NodeProcess, ProcessGroup

__all__ = ['proc_status_kb', 'proc_cpu_s', 'Watched', 'ProcessWatcher', 'WatchedLauncher']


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
    """One started process: samples of its memory, and how it ended.

    As a ``qg_stack.graph.GraphProcess`` it is waited for through its watcher (wait4), never
    by Popen, which would reap it first and lose its rusage.
    """

    name: str
    run: str
    node: NodeProcess
    watcher: 'ProcessWatcher'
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

    @property
    def log_path(self) -> Path:
        return self.node.log_path

    def log(self) -> str:
        return self.node.log()

    def alive(self) -> bool:
        return not self.watcher.poll(self)

    def wait(self, timeout: float) -> int:
        if not self.watcher.wait(self, timeout):
            raise subprocess.TimeoutExpired(self.name, timeout)
        return self.returncode

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        self.node.stop(sig, timeout=timeout)
        self.watcher.poll(self)
        return self.returncode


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
        w = Watched(node.name, run, node, self)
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


class WatchedLauncher:
    """A ``qg_stack.graph.Launcher``: nodes of ``group``, watched as part of ``run``.

    whatif: per module, the options of ``qg_bench.whatif`` to start it with (a proposed
    change applied at run time).
    """

    def __init__(self, group: ProcessGroup, watcher: ProcessWatcher, run: str,
                 whatif: Optional[Dict[str, Sequence[str]]] = None) -> None:
        self.group, self.watcher, self.run = group, watcher, run
        self.whatif = {module: tuple(opts) for module, opts in (whatif or {}).items() if opts}

    def start(self, module: str, *args: str, name: Optional[str] = None) -> Watched:
        if module in self.whatif:
            args = (*self.whatif[module], module, *args)
            module = 'qg_bench.whatif'
        return self.watcher.add(self.group.start(module, *args, name=name), self.run)
