"""Two hosts on one machine for tests: two network namespaces joined by a veth pair.

Host A is 10.200.0.1, host B 10.200.0.2 (a /30 of their own, with a multicast route for DDS
discovery); nothing else is reachable from them. :class:`HostPair` starts commands in either,
cuts and restores the link, and on ``close`` ends every process it started (and any other
still in its namespaces) and removes both namespaces, the veth pair with them. Needs root and
``ip netns``; :func:`host_pair_or_skip` skips the calling test with the reason where they are
refused.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from typing import Dict, List, Optional, Sequence

import pytest

ADDRESSES = {'a': '10.200.0.1', 'b': '10.200.0.2'}


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(['ip', *args], capture_output=True, text=True, timeout=30, check=check)


class HostPair:
    """Namespaces ``<tag>a`` and ``<tag>b``; ``link['a']`` / ``link['b']`` their veth ends."""

    def __init__(self, tag: str) -> None:
        self.ns = {h: f'{tag}{h}' for h in 'ab'}
        self.link = {h: f'{tag}v{h}' for h in 'ab'}
        self.processes: List[subprocess.Popen] = []

    def create(self) -> None:
        a, b = self.ns['a'], self.ns['b']
        _ip('netns', 'add', a)
        _ip('netns', 'add', b)
        _ip('link', 'add', self.link['a'], 'type', 'veth', 'peer', 'name', self.link['b'])
        for h in 'ab':
            _ip('link', 'set', self.link[h], 'netns', self.ns[h])
            _ip('-n', self.ns[h], 'addr', 'add', f'{ADDRESSES[h]}/30', 'dev', self.link[h])
            _ip('-n', self.ns[h], 'link', 'set', 'lo', 'up')
            _ip('-n', self.ns[h], 'link', 'set', self.link[h], 'up')
            _ip('-n', self.ns[h], 'route', 'add', '224.0.0.0/4', 'dev', self.link[h])

    def command(self, host: str, cmd: Sequence[str]) -> List[str]:
        return ['ip', 'netns', 'exec', self.ns[host], *cmd]

    def start(self, host: str, cmd: Sequence[str], env: Dict[str, str], log_path,
              cwd=None) -> subprocess.Popen:
        """``cmd`` on ``host`` in a process group of its own, output to ``log_path``; ended by
        ``close`` at the latest."""
        log = open(log_path, 'w')
        proc = subprocess.Popen(self.command(host, cmd), env=env, cwd=cwd, stdout=log,
                                stderr=subprocess.STDOUT, start_new_session=True,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        log.close()
        self.processes.append(proc)
        return proc

    def run(self, host: str, cmd: Sequence[str], env: Dict[str, str], timeout: float,
            cwd=None) -> subprocess.CompletedProcess:
        """``cmd`` on ``host`` to its end; its output as text."""
        proc = subprocess.Popen(self.command(host, cmd), env=env, cwd=cwd, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                start_new_session=True)
        self.processes.append(proc)
        out, _ = proc.communicate(timeout=timeout)
        return subprocess.CompletedProcess(cmd, proc.returncode, out, None)

    def set_link(self, up: bool) -> None:
        """The link down or up at host A's end (as a cable pulled and put back). The kernel
        removes the multicast route of a link that goes down; a host's network configuration
        puts it back with the link, and so does this (DDS discovery needs it)."""
        _ip('-n', self.ns['a'], 'link', 'set', self.link['a'], 'up' if up else 'down')
        if up:
            _ip('-n', self.ns['a'], 'route', 'replace', '224.0.0.0/4', 'dev', self.link['a'])

    def cut(self, seconds: float) -> None:
        self.set_link(False)
        try:
            time.sleep(seconds)
        finally:
            self.set_link(True)

    def _pids_inside(self) -> List[int]:
        pids: List[int] = []
        for ns in self.ns.values():
            out = _ip('netns', 'pids', ns, check=False).stdout
            pids += [int(p) for p in out.split() if p.isdigit()]
        return pids

    def close(self) -> None:
        """Every process started here ended (SIGINT, SIGTERM, SIGKILL), any other left in the
        namespaces killed, both namespaces removed."""
        self.end_processes()
        for ns in self.ns.values():
            _ip('netns', 'del', ns, check=False)

    def end_processes(self) -> None:
        """Every process started here ended (SIGINT, SIGTERM, SIGKILL), any other left in the
        namespaces killed; the link up again (a test that failed during a cut)."""
        for proc in self.processes:
            for sig, wait_s in ((signal.SIGINT, 10), (signal.SIGTERM, 5), (signal.SIGKILL, 5)):
                if proc.poll() is not None:
                    break
                try:
                    os.killpg(proc.pid, sig)
                except ProcessLookupError:
                    break
                try:
                    proc.wait(timeout=wait_s)
                except subprocess.TimeoutExpired:
                    continue
        for pid in self._pids_inside():
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        try:
            self.set_link(True)
        except subprocess.CalledProcessError:
            pass


def host_pair_or_skip(tag: Optional[str] = None) -> HostPair:
    """A created HostPair, or the calling test skipped with the reason (not root, no ip netns)."""
    pair = HostPair(tag or f'qg{os.getpid() % 100000}')
    if os.geteuid() != 0:
        pytest.skip('two hosts need network namespaces: not root here')
    try:
        pair.create()
    except FileNotFoundError:
        pytest.skip('two hosts need network namespaces: no ip command here')
    except subprocess.CalledProcessError as exc:
        pair.close()
        pytest.skip(f'two hosts need network namespaces: {" ".join(exc.cmd)}: '
                    f'{(exc.stderr or "").strip()}')
    return pair


def assert_cleaned(pair: HostPair) -> None:
    """Neither namespace is left, and no process started in them runs."""
    listed = _ip('netns', 'list', check=False).stdout
    assert not any(ns in listed.split() for ns in pair.ns.values()), listed
    assert all(proc.poll() is not None for proc in pair.processes)
