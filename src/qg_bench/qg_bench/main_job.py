"""Section 6 of the bench: the main job, ``python scripts/run_stack.py``, as one whole process.

Run as a user runs it, from a warm set-up (the venv and the workspace exist: ``qg_env``'s check
only), on a ROS domain of its own; every line it prints is stamped as it arrives, so the wall
time splits into its phases: the set-up and preflight before its first line, then each of its
cases (identification, (a) .. (e), the tuning runs between them) from the line that announces it
to the next, the report (table, figures) after the last case, and the exit after its last line.
The simulated seconds it ran are the plants' own counts (``stopping after N steps`` in every
plant's log of the run). The processes it started are counted from outside, as ``ps`` would:
every process descended from it seen while it runs (looked at every 0.1 s), by command.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Dict, List, Optional, Tuple

from .runner import BenchError, BenchRunner
from .text import progress

__all__ = ['main_job', 'circle_graph', 'phases', 'descendant_processes', 'ProcessCounter',
           'run_stamped']

TIMEOUT_S = 1800.0
_STOPPED = re.compile(r'stopping after (\d+) steps')
PROCESS_LOOK_S = 0.1


def descendant_processes(root_pid: int) -> Dict[int, str]:
    """The live processes descended from ``root_pid`` (not itself): pid -> the command
    (``python -m qg_plant_sim.node``: the module; else the program's name). Each node runs in
    a session of its own (so that a signal reaches its whole group), so the tree is followed
    by parent pid."""
    parents: Dict[int, int] = {}
    stats: Dict[int, str] = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / 'stat').read_text()
            parents[int(entry.name)] = int(stat.rsplit(')', 1)[1].split()[1])   # ppid, field 4
            stats[int(entry.name)] = stat
        except (OSError, IndexError, ValueError):
            continue
    found = {}
    for pid in parents:
        ancestor, seen = parents.get(pid), 0
        while ancestor not in (None, 0, 1, root_pid) and seen < 64:
            ancestor, seen = parents.get(ancestor), seen + 1
        if ancestor != root_pid:
            continue
        try:
            argv = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        words = [a.decode(errors='replace') for a in argv if a]
        module = words[words.index('-m') + 1] if '-m' in words[:-1] else None
        # No command line: a zombie, not yet reaped; its name then (stat's comm).
        stat = stats[pid]
        comm = stat[stat.find('(') + 1:stat.rfind(')')]
        found[pid] = module or (Path(words[0]).name if words else comm)
    return found


class ProcessCounter:
    """Every process descended from ``root_pid`` seen while it runs, looked at every
    ``PROCESS_LOOK_S``."""

    def __init__(self, root_pid: int) -> None:
        self.root_pid = root_pid
        self.seen: Dict[int, str] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            for pid, command in descendant_processes(self.root_pid).items():
                # A zombie keeps the name seen alive; a module's name wins over the program's
                # (a child seen between its fork and its exec still has its parent's command).
                if pid not in self.seen or ('.' in command and '.' not in self.seen[pid]):
                    self.seen[pid] = command
            self._stop.wait(PROCESS_LOOK_S)

    def stop(self) -> Dict[str, int]:
        """The processes started, by command."""
        self._stop.set()
        self._thread.join()
        return dict(Counter(self.seen.values()))


def phases(lines: List[Tuple[float, str]], end_s: float) -> List[Tuple[str, float]]:
    """(phase, wall seconds) from run_stack's stamped lines (seconds since its start)."""
    marks: List[Tuple[str, float]] = [('set-up and preflight (before the first line)', 0.0)]
    for t, line in lines:
        if line.startswith('qg: scenario'):
            marks.append(('start: monitor node, first line', t))
        elif line.startswith('(') or line.startswith('tuning (tau_s'):
            marks.append((line.split(':')[0].split(',')[0].strip(), t))
        elif line.startswith('Per reversal'):
            marks.append(('report: table, figures, tuned step', t))
        elif line.startswith('wall time'):
            marks.append(('exit: every node ended, the monitor shut down', t))
    return [(name, (marks[i + 1][1] if i + 1 < len(marks) else end_s) - t)
            for i, (name, t) in enumerate(marks)]


def simulated_seconds(log_dir: Path, ts: float) -> float:
    """Simulated seconds of every plant of the run [s] (plant_*.log, graph_*.log)."""
    steps = 0
    for log in list(log_dir.glob('plant*.log')) + list(log_dir.glob('graph*.log')):
        for line in log.read_text(errors='replace').splitlines():
            m = _STOPPED.search(line)
            if m:
                steps += int(m.group(1))
    return steps * ts


def run_stamped(name: str, cmd: List[str], env: Dict[str, str], log_path: Path
                ) -> Tuple[List[Tuple[float, str]], float, Dict[str, int]]:
    """``cmd`` as a whole process, each line it prints stamped (seconds since its start) into
    ``log_path``: (its lines, its wall time [s], the processes it started by command);
    BenchError when it exits non-zero."""
    progress(f'{name}: {" ".join(cmd[1:])}')
    t0 = time.monotonic()
    lines: List[Tuple[float, str]] = []
    with open(log_path, 'w') as log:
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                universal_newlines=True, start_new_session=True)
        counter = ProcessCounter(proc.pid)
        try:
            for line in proc.stdout:
                lines.append((time.monotonic() - t0, line.rstrip('\n')))
                log.write(f'{lines[-1][0]:8.3f} {line}')
            code = proc.wait(timeout=TIMEOUT_S)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, 9)
                proc.wait()
            started = counter.stop()
    if code != 0:
        raise BenchError(f'{name}: {Path(cmd[1]).name} exited with code {code}; log: {log_path}')
    return lines, time.monotonic() - t0, started


def main_job(runner: BenchRunner, repo: Optional[Path], composed: bool = False) -> dict:
    """run_stack (``--composed``) as a process: wall time, phases, simulated seconds.
    ``repo``: the checkout whose ``scripts/run_stack.py`` a user runs (None: the installed
    ``qg_stack.run_stack``, without the set-up check)."""
    name = 'main_job' + ('_composed' if composed else '')
    group = runner.new_group(name)
    out = runner.out_dir / name
    program = [str(repo / 'scripts' / 'run_stack.py')] if repo else ['-m', 'qg_stack.run_stack']
    cmd = [sys.executable, *program, '--out', str(out), '--json', str(out) + '.json']
    cmd += (['--composed'] if composed else []) + list(runner.sizes.main_job_args)
    lines, wall, started = run_stamped(name, cmd, dict(group.env), group.log_dir / f'{name}.log')
    return {'command': ' '.join(['python', 'scripts/run_stack.py' if repo else '-m qg_stack.run_stack']
                                + cmd[1 + len(program):]),
            'composed': composed, 'wall_s': wall,
            'simulated_s': simulated_seconds(out / 'logs', runner.ts),
            'process_starts': sum(started.values()), 'processes': started,
            'phases': phases(lines, wall)}


def circle_graph(runner: BenchRunner, repo: Path, processes: bool = False) -> dict:
    """``scripts/circle_test.py --graph --quick`` (``--processes``: five node processes) as a
    process: wall time, the simulated seconds of the X axis' plant (the Y axis runs the same
    steps), the processes it started."""
    name = 'circle_graph' + ('_processes' if processes else '')
    group = runner.new_group(name)
    out = runner.out_dir / name
    cmd = [sys.executable, str(repo / 'scripts' / 'circle_test.py'), '--graph', '--quick',
           '--quiet', '--out', str(out), '--json', str(out) + '.json']
    cmd += (['--processes'] if processes else []) + list(runner.sizes.circle_args)
    _, wall, started = run_stamped(name, cmd, dict(group.env), group.log_dir / f'{name}.log')
    steps = 0
    for log in (out / 'graph' / 'logs').glob('*.log'):
        for line in log.read_text(errors='replace').splitlines():
            m = _STOPPED.search(line)
            if m and '[x.plant]' in line:
                steps += int(m.group(1))
    return {'command': ' '.join(['python', 'scripts/circle_test.py'] + cmd[2:]),
            'processes_option': processes, 'wall_s': wall, 'simulated_s': steps * runner.ts,
            'process_starts': sum(started.values()), 'processes': started}
