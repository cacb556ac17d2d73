"""The figures of one bench run of the graph, from the nodes' logs, /proc samples and the probe.

Rates come from the plant's log (its 'subscribers matched' and 'stopping after' / 'real
time:' lines, system clock) and, where the probe timed /clock, from the DDS source stamps;
CPU per step from the /proc samples while the plant was stepping; published counts from the
probe's publication sequence numbers; memory from the last VmHWM sample of each process.
"""

from __future__ import annotations

import re
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Tuple

from .logs import first_event, log_events, recorder_summary
from .probe import TopicProbe
from .pyspy import summarize_pyspy
from .stats import interval_stats_ms, percentile
from .watcher import Watched

__all__ = ['GraphRun', 'graph_result', 'memory']

Event = Tuple[float, str]


@dataclass
class GraphRun:
    """What one run of the graph left behind (its processes have exited)."""

    run: str
    mode: str
    steps: int
    domain_id: int
    plant: Watched
    controller: Watched
    recorder: Optional[Watched]
    probe: TopicProbe
    bag: Path
    foreign_nodes: List[str] = field(default_factory=list)
    profiles: Optional[Dict[str, Path]] = None      # py-spy output per process name
    profile_duration_s: Optional[int] = None
    profile_rate_hz: Optional[int] = None

    def watched(self) -> List[Watched]:
        """The run's processes, each once (a composed graph's three roles are one)."""
        found: Dict[int, Watched] = {}
        for w in (self.plant, self.controller, self.recorder):
            if w is not None:
                found.setdefault(w.pid, getattr(w, 'process', w))
        return list(found.values())


def memory(w: Watched) -> dict:
    """Peak memory [MB], CPU [s], exit code and life [s] of one process."""
    return {'peak_rss_mb': w.peak_kb / 1024.0 if w.peak_kb else None,
            'ru_maxrss_mb_wait4_includes_parent': w.maxrss_kb / 1024.0 if w.maxrss_kb else None,
            'cpu_s': w.cpu_s, 'returncode': w.returncode,
            'lifetime_s': (w.ended_at - w.t0) if w.ended_at else None}


def _plant_log(r: GraphRun, ts: float, start: Optional[Event], stop: Optional[Event],
               events) -> dict:
    out: dict = {}
    if start and stop:
        wall = stop[0] - start[0]
        out['log_wall_s'] = wall
        out['log_sim_per_wall'] = r.steps * ts / wall if wall > 0 else None
    m = re.search(r'real time: (\d+) steps, (\d+) missed deadlines', stop[1] if stop else '')
    if m is None:
        m = re.search(r'stopping after (\d+) steps \(missed deadlines: (\d+)',
                      stop[1] if stop else '')
    if m:
        out['plant_steps'] = int(m.group(1))
        out['missed_deadlines_log'] = int(m.group(2))
    stopping = first_event(events, 'stopping after')
    m = re.search(r'dropped commands: (\d+)', stopping[1] if stopping else '')
    if m:
        out['dropped_commands'] = int(m.group(1))
    return out


def _controller_log(r: GraphRun) -> dict:
    # What the controller complained about (its messages change with its code: kept raw).
    events = log_events(r.controller.log())
    return {'exit_codes': {w.name: w.returncode for w in r.watched()},
            'controller_warnings': sum(1 for e in events if e[1] == 'WARN'),
            'controller_errors': [e[2] for e in events if e[1] in ('ERROR', 'FATAL')][:3]}


def _stepping_cpu(r: GraphRun, t_from: float, t_to: float, wall: float) -> dict:
    """CPU of each process while the plant was stepping (from /proc samples)."""
    cpu = {}
    for w in r.watched():
        got = w.cpu_between(t_from, t_to)
        if got and got[1] > 0:
            cpu[w.name] = {'cores': got[0] / got[1],
                           'us_per_step': got[0] / (r.steps * got[1] / wall) * 1e6}
    return cpu


def _probe_clock(probe: TopicProbe, ts: float) -> dict:
    """Rate, step intervals, delivery latency and drift from the probe's /clock stamps."""
    src, clk, rcv = probe.source_ns['/clock'], probe.clock_ns, probe.received_ns['/clock']
    out = {'probe_messages': len(clk),
           'probe_first_step': int(round(clk[0] * 1e-9 / ts)),
           'probe_last_step': int(round(clk[-1] * 1e-9 / ts)),
           'probe_wall_s': (src[-1] - src[0]) * 1e-9,
           'probe_sim_per_wall': (clk[-1] - clk[0]) / max(src[-1] - src[0], 1)}
    # Steady state: without the first 100 steps (discovery, first-sample re-sends).
    if len(src) > 200:
        out['probe_steady_sim_per_wall'] = (clk[-1] - clk[100]) / max(src[-1] - src[100], 1)
    out['step_interval_ms'] = interval_stats_ms(list(src))
    out['arrival_interval_ms'] = interval_stats_ms(list(rcv))
    lat = [(b - a) * 1e-6 for a, b in zip(src, rcv)]
    out['delivery_latency_ms'] = {'median_ms': statistics.median(lat),
                                  'p99_ms': percentile(lat, 99.0), 'max_ms': max(lat)}
    lags = [((s - src[0]) - (c - clk[0])) * 1e-6 for s, c in zip(src, clk)]
    out['lag_end_ms'] = lags[-1]
    out['lag_max_ms'] = max(lags)
    # Drift: the trend of the lag, robust to a stall at either end (median lag of the last
    # tenth of the run minus that of the first tenth).
    tenth = max(1, len(lags) // 10)
    out['drift_ms'] = statistics.median(lags[-tenth:]) - statistics.median(lags[:tenth])
    out['lag_median_ms'] = statistics.median(lags)
    out['probe_take_cpu_s'] = probe.take_s
    return out


def _recorder(r: GraphRun, t_zero: float) -> dict:
    rec, bag = r.recorder, r.bag
    return {'recorder_topics': recorder_summary(rec.log()), 'bag': str(bag),
            'bag_bytes': sum(p.stat().st_size for p in bag.rglob('*') if p.is_file())
            if bag.exists() else None,
            # Time axis: seconds since the plant started stepping.
            'recorder_rss_mb': [(round(t - t_zero, 2), rss / 1024.0)
                                for t, rss, _hwm, _cpu in rec.samples]}


def _profiles(r: GraphRun) -> dict:
    out = {}
    for name, path in (r.profiles or {}).items():
        summary = summarize_pyspy(str(path))
        if summary is not None:
            summary.update(path=str(path), duration_s=r.profile_duration_s,
                           rate_hz=r.profile_rate_hz)
        out[name] = summary
    return out


def graph_result(r: GraphRun, ts: float) -> dict:
    """Every figure of the run ``r`` (samples of Ts = ``ts`` [s]) as plain values."""
    events = log_events(r.plant.log())
    start = first_event(events, 'subscribers matched')
    stop = first_event(events, 'real time:') or first_event(events, 'stopping after')
    probe = r.probe
    result = {'run': r.run, 'mode': r.mode, 'steps': r.steps, 'domain_id': r.domain_id,
              'recorder': r.recorder is not None, 'probe_timed': list(probe.timed),
              'probe_counted': list(probe.counted), 'foreign_nodes': list(r.foreign_nodes)}
    result.update(_plant_log(r, ts, start, stop, events))
    result.update(_controller_log(r))
    wall_minus_mono = time.time() - time.monotonic()     # log stamps are on the system clock
    if start and stop:
        result['stepping_cpu'] = _stepping_cpu(r, start[0] - wall_minus_mono,
                                               stop[0] - wall_minus_mono, result['log_wall_s'])
    if '/clock' in probe.timed and len(probe.clock_ns) > 1:
        result.update(_probe_clock(probe, ts))
    result['published'] = dict(probe.last_sequence)
    if '/plant/diagnostics' in probe.subs:
        diag = probe.last_message('/plant/diagnostics')
        if diag is not None:
            result['missed_deadlines_diagnostics'] = int(diag.missed_deadlines)
            result['diagnostics_last_step'] = int(diag.step)
    result['processes'] = {w.name: memory(w) for w in r.watched()}
    if r.recorder is not None:
        result.update(_recorder(r, (start[0] - wall_minus_mono) if start else r.plant.t0))
    if r.profiles is not None:
        result['profiles'] = _profiles(r)
    return result
