#!/usr/bin/env python3
"""Benchmark of the qg node graph: lockstep and real-time loops, the cores, the tuner, the recorder.

    python scripts/bench.py [--seconds S] [--rt-seconds S] [--recorder-seconds S]
                            [--skip-realtime] [--json PATH] [--out DIR] [--keep-bags]
                            [--what-if] [--profile]

Prints, with the machine's core count and load at start and end:
  1. the lockstep node graph (plant + controller [+ recorder] as separate processes over DDS,
     default scenario, --seconds simulated, default 10): simulated s per wall s, the median /
     p99 wall time of one control step (interval between consecutive /clock publications),
     each process's CPU per step, and as the ceiling the bare two-process round trip of the
     same two messages with the same QoS and executor (bench_pingpong.py);
  2. the same closed loop in one process through the cores (closed_loop.simulate, no ROS),
     and what one step's messages cost to build, serialize and publish in this process;
  3. real-time mode (plant mode:=realtime, --rt-seconds at 1 kHz, default 60, with the
     controller): achieved rate, period jitter, missed deadlines, drift;
  4. the tuner on bags of 1 s, 10 s and 60 s (closed_loop.simulate written with rosbags'
     Writer): the CLI as a subprocess, and in-process the bag reading vs the tuning;
  5. the recorder at 1 kHz for --recorder-seconds (default 60; real time, lockstep with
     --skip-realtime): published vs recorded per topic, its peak memory, memory over time;
  6. every process's peak resident memory (VmHWM of /proc/PID/status, sampled until it exits).
Each figure is printed next to its target (goals, not assertions). Nothing is asserted.
--what-if adds lockstep runs with proposed changes applied at run time (bench_whatif.py);
--profile adds a lockstep run with py-spy on the plant and the controller (py-spy must be
installed in the venv: .venv/bin/pip install py-spy).

Per-step times come from a probe in this process: a raw, reliable subscriber to /clock that
reads the DDS source time stamp of each message (the wall time at which the plant wrote it),
taking messages in batches without an executor. It is one more subscriber the plant publishes
to, so the graph is also run without it, its rate then read from the plant's log time stamps.
Published counts come from the publication sequence number of each topic's last message
(a depth-1 reader per topic). Every process gets a ROS_DOMAIN_ID of its own, on which no other
node was seen, and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; every process started is ended
(on Ctrl-C and SIGTERM too). Logs (and with --keep-bags the bags) stay in --out.
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import qg_env  # noqa: E402

if __name__ == '__main__':
    qg_env.ensure()

import argparse  # noqa: E402
import datetime  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402
import signal  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Dict, List, Optional, Sequence  # noqa: E402

import yaml  # noqa: E402

from bench_support import (ProcessWatcher, TopicProbe, first_event, interval_stats_ms,  # noqa: E402
                           intruders, linear_slope, log_events, percentile,
                           pick_quiet_domain, recorder_summary, summarize_pyspy)
from qg_stack.processes import ProcessGroup, ros_params  # noqa: E402

PROFILE_RATE_HZ = 500
RECORDER_IDLE_S = 1.5          # as run_stack: the recorder ends once the graph went quiet
TUNER_BAG_SECONDS = (1, 10, 60)
RECORDER_SECONDS = 60
EXIT_FAILED = 1
EXIT_INTERRUPTED = 130

TARGET_LOCKSTEP_X = 4.0
TARGET_CORE_X = 30.0
TARGET_MISSED_FRACTION = 0.001
TARGET_DRIFT_MS = 1.0
TARGET_TUNE_60S_S = 3.0


class BenchError(RuntimeError):
    """A run failed; the message says which and where its log is."""


def say(text: str = '') -> None:
    print(text, flush=True)


def progress(text: str) -> None:
    sys.stderr.write(f'[bench] {text}\n')
    sys.stderr.flush()


def mark(ok: Optional[bool]) -> str:
    return '' if ok is None else ('  [met]' if ok else '  [NOT met]')


def fmt(value, spec: str = '.2f', none: str = 'n/a') -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return none
    return format(value, spec)


def load_line() -> dict:
    one, five, fifteen = os.getloadavg()
    return {'cores': os.cpu_count(), 'load_1min': one, 'load_5min': five, 'load_15min': fifteen}


def describe_load(load: dict) -> str:
    return (f'{load["cores"]} cores, load average {load["load_1min"]:.2f} / '
            f'{load["load_5min"]:.2f} / {load["load_15min"]:.2f} (1 / 5 / 15 min)')


# -- scenario of a run --------------------------------------------------------------------
def write_scenario(out_dir: Path, seconds: float) -> Path:
    """The default scenario with enough cycles of the reference for ``seconds``."""
    from qg_common.scenario import default_scenario_path, load_scenario
    source = default_scenario_path()
    base = load_scenario(source)
    cycles = max(1, int(math.ceil(seconds * base.reference.frequency_hz - 1e-9)))
    data = yaml.safe_load(source.read_text())
    data.setdefault('reference', {})['cycles'] = cycles
    table = (data.get('controller') or {}).get('friction_table_file')
    if table and not os.path.isabs(table):
        data['controller']['friction_table_file'] = str((source.parent / table).resolve())
    path = out_dir / f'scenario_{cycles}cycles.yaml'
    path.write_text(f'# bench scenario, from {source}\n' + yaml.safe_dump(data, sort_keys=False))
    load_scenario(path)
    return path


# -- the bench ------------------------------------------------------------------------------
class Bench:
    def __init__(self, args: argparse.Namespace, out_dir: Path) -> None:
        from qg_common.scenario import load_scenario
        self.args = args
        self.out_dir = out_dir
        self.watcher = ProcessWatcher(interval_s=0.2)
        self.groups: List[ProcessGroup] = []
        self.probes: List[TopicProbe] = []
        self.ts = load_scenario().sample_period_s
        self.results: Dict[str, object] = {}
        self.used_domains: List[int] = []
        self.helpers: List[subprocess.Popen] = []      # py-spy recorders

    # -- processes -----------------------------------------------------------------------
    def new_group(self, run: str) -> ProcessGroup:
        """A process group on a ROS domain of its own (none of this run's, nobody else seen on
        it), with LOCALHOST discovery."""
        log_dir = self.out_dir / 'logs' / run
        log_dir.mkdir(parents=True, exist_ok=True)
        domain = pick_quiet_domain(used=self.used_domains)
        self.used_domains.append(domain)
        group = ProcessGroup(log_dir, domain_id=domain)
        self.groups.append(group)
        return group

    def start(self, group: ProcessGroup, run: str, module: str, *args: str, name: str,
              whatif: Sequence[str] = ()):
        if whatif:     # the node with a proposed change applied at run time (bench_whatif)
            args = (*whatif, module, *args)
            module = 'bench_whatif'
        node = group.start(module, *args, name=name)
        return self.watcher.add(node, run)

    @staticmethod
    def scripts_on_path(group: ProcessGroup) -> None:
        """Let the group's processes import this folder's bench_* helpers."""
        group.env['PYTHONPATH'] = os.pathsep.join(
            [str(Path(__file__).resolve().parent)] + [p for p in group.env.get(
                'PYTHONPATH', '').split(os.pathsep) if p])

    def new_probe(self, group: ProcessGroup, timed=(), counted=()) -> TopicProbe:
        probe = TopicProbe(group.domain_id, timed=timed, counted=counted)
        self.probes.append(probe)
        return probe

    def _check_alive(self, *watched) -> None:
        for w in watched:
            if w is not None and self.watcher.poll(w) and w.returncode != 0:
                raise BenchError(f'{w.name} exited with code {w.returncode}; log: '
                                 f'{w.node.log_path}')

    def close(self) -> None:
        for proc in self.helpers:
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        self.watcher.close()
        for group in reversed(self.groups):
            group.stop_all()
        for probe in self.probes:
            probe.close()

    # -- one run of the graph ----------------------------------------------------------------
    def run_graph(self, run: str, scenario_path: Path, steps: int, *, mode: str = 'lockstep',
                  recorder: bool = False, timed=('/clock',), counted=(),
                  profile: bool = False, whatif: Sequence[str] = (),
                  recorder_whatif: Optional[Sequence[str]] = None,
                  plant_params: Optional[dict] = None) -> dict:
        """Plant + controller (+ recorder) as processes; ``steps`` control steps.

        timed: topics whose every message's DDS stamps the probe keeps; counted: topics of
        which it reads only the publication sequence number of the last message.
        """
        probe_topics = (*timed, *counted)
        progress(f'{run}: {steps} steps, {mode}, recorder {"on" if recorder else "off"}, '
                 f'probe {"on " + ", ".join(probe_topics) if probe_topics else "off"}')
        group = self.new_group(run)
        recorder_whatif = whatif if recorder_whatif is None else recorder_whatif
        if whatif or recorder_whatif:
            self.scripts_on_path(group)
        probe = self.new_probe(group, timed, counted)
        scenario = str(scenario_path)
        bag = self.out_dir / 'bags' / run

        def subscribers(topic: str, others: int) -> int:
            """What a publisher must see matched: the graph's own, the recorder, the probe."""
            return others + (1 if recorder else 0) + (1 if topic in probe_topics else 0)

        rec = None
        if recorder:
            bag.parent.mkdir(parents=True, exist_ok=True)
            rec = self.start(group, run, 'qg_tuner.recorder', *ros_params(
                output=str(bag), idle_timeout_s=RECORDER_IDLE_S), name='recorder',
                whatif=recorder_whatif)
        ctrl = self.start(group, run, 'qg_controller.node', *ros_params(
            scenario_file=scenario, mode='conventional', stop_after_steps=steps - 1,
            min_command_subscribers=subscribers('/current_command', 1),
            min_error_subscribers=subscribers('/tracking_error', 0)), name='controller',
            whatif=whatif)
        deadline = time.monotonic() + 60.0
        while not (probe.count('/tracking_error', publishers=True) >= 1
                   and probe.count('/tracking_error', publishers=False)
                   >= subscribers('/tracking_error', 0)):
            self._check_alive(rec, ctrl)
            if time.monotonic() > deadline:
                raise BenchError(f'{run}: the controller/recorder did not come up; logs in '
                                 f'{ctrl.node.log_path.parent}')
            time.sleep(0.05)
        plant = self.start(group, run, 'qg_plant_sim.node', *ros_params(
            scenario_file=scenario, stop_after_steps=steps, mode=mode,
            min_encoder_subscribers=subscribers('/encoder', 1),
            min_clock_subscribers=subscribers('/clock', 0),
            min_diagnostics_subscribers=subscribers('/plant/diagnostics', 0),
            **(plant_params or {})), name='plant', whatif=whatif)
        profiles = self._start_profilers(run, plant, ctrl, steps) if profile else []
        sim_s = steps * self.ts
        limit = 120.0 + (1.2 * sim_s if mode == 'realtime' else 3.0 * sim_s)
        # A controller or recorder that exits early (e.g. the controller's following-error
        # alarm, exit 4) is a result, not a failure of the bench: it is reported. Without a
        # controller a lockstep plant waits for ever: it is stopped 10 s later.
        gone_since = []
        ours = ('plant', 'controller', 'recorder')
        our_publishers = {'/encoder': 1, '/clock': 1, '/plant/diagnostics': 1,
                          '/current_command': 1, '/tracking_error': 1, '/step_injection': 0}
        seen: Dict[str, None] = {}
        last_check = [time.monotonic()]

        def idle() -> None:
            probe.drain()
            if time.monotonic() - last_check[0] > 1.0:     # another graph on our domain?
                last_check[0] = time.monotonic()
                for what in intruders(probe.node, ours, our_publishers):
                    seen.setdefault(what)
            others = [w for w in (rec, ctrl) if w is not None]
            if not gone_since and any(self.watcher.poll(w) and w.returncode != 0 for w in others):
                gone_since.append(time.monotonic())
            if gone_since and time.monotonic() - gone_since[0] > 10.0:
                progress(f'{run}: the controller or recorder ended early; stopping the plant')
                plant.node.stop(signal.SIGINT, timeout=10)
            time.sleep(0.02)
        if not self.watcher.wait(plant, limit, idle=idle):
            raise BenchError(f'{run}: the plant did not finish in {limit:.0f} s; log: '
                             f'{plant.node.log_path}')
        if plant.returncode != 0 and not gone_since:
            raise BenchError(f'{run}: the plant exited with code {plant.returncode}; log: '
                             f'{plant.node.log_path}')
        if not self.watcher.wait(ctrl, 30.0, idle=lambda: (probe.drain(), time.sleep(0.02))):
            raise BenchError(f'{run}: the controller did not finish; log: {ctrl.node.log_path}')
        if rec is not None and not self.watcher.wait(rec, 60.0, idle=lambda: time.sleep(0.05)):
            rec.node.stop(signal.SIGINT, timeout=30)
            self.watcher.poll(rec)
        time.sleep(0.1)
        probe.drain()
        for what in intruders(probe.node, ours, {}):
            seen.setdefault(what)
        self._foreign = list(seen)
        for proc in profiles:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        try:
            return self._graph_result(run, mode, steps, plant, ctrl, rec, probe, bag, profile,
                                      group.domain_id)
        finally:
            probe.close()       # nothing of this run stays on its domain

    def _graph_result(self, run, mode, steps, plant, ctrl, rec, probe, bag, profile,
                      domain_id) -> dict:
        events = log_events(plant.node.log())
        start = first_event(events, 'subscribers matched')
        stop = first_event(events, 'real time:') or first_event(events, 'stopping after')
        result = {'run': run, 'mode': mode, 'steps': steps, 'domain_id': domain_id,
                  'recorder': rec is not None, 'probe_timed': list(probe.timed),
                  'probe_counted': list(probe.counted),
                  'foreign_nodes': getattr(self, '_foreign', [])}
        if result['foreign_nodes']:
            progress(f'{run}: WARNING another graph on domain {domain_id}: '
                     + ', '.join(result['foreign_nodes']) + ' (figures of this run suspect)')
        wall_minus_mono = time.time() - time.monotonic()
        if start and stop:
            wall = stop[0] - start[0]
            result['log_wall_s'] = wall
            result['log_sim_per_wall'] = steps * self.ts / wall if wall > 0 else None
        m = re.search(r'real time: (\d+) steps, (\d+) missed deadlines', stop[1] if stop else '')
        if m is None:
            m = re.search(r'stopping after (\d+) steps \(missed deadlines: (\d+)',
                          stop[1] if stop else '')
        if m:
            result['plant_steps'] = int(m.group(1))
            result['missed_deadlines_log'] = int(m.group(2))
        stopping = first_event(events, 'stopping after')
        m = re.search(r'dropped commands: (\d+)', stopping[1] if stopping else '')
        if m:
            result['dropped_commands'] = int(m.group(1))
        # What the controller complained about (its messages change with its code: kept raw).
        ctrl_events = log_events(ctrl.node.log())
        result['exit_codes'] = {w.name: w.returncode for w in (plant, ctrl, rec) if w is not None}
        result['controller_warnings'] = sum(1 for e in ctrl_events if e[1] == 'WARN')
        result['controller_errors'] = [e[2] for e in ctrl_events if e[1] in ('ERROR', 'FATAL')][:3]
        if start and stop:
            # CPU of each process while the plant was stepping (from /proc samples).
            t_from, t_to = start[0] - wall_minus_mono, stop[0] - wall_minus_mono
            cpu = {}
            for w in (plant, ctrl, rec):
                if w is None:
                    continue
                got = w.cpu_between(t_from, t_to)
                if got and got[1] > 0:
                    cpu[w.name] = {'cores': got[0] / got[1],
                                   'us_per_step': got[0] / (steps * got[1] / wall) * 1e6}
            result['stepping_cpu'] = cpu
        if '/clock' in probe.timed and len(probe.clock_ns) > 1:
            src, clk, rcv = probe.source_ns['/clock'], probe.clock_ns, probe.received_ns['/clock']
            result['probe_messages'] = len(clk)
            result['probe_first_step'] = int(round(clk[0] * 1e-9 / self.ts))
            result['probe_last_step'] = int(round(clk[-1] * 1e-9 / self.ts))
            result['probe_wall_s'] = (src[-1] - src[0]) * 1e-9
            result['probe_sim_per_wall'] = (clk[-1] - clk[0]) / max(src[-1] - src[0], 1)
            # Steady state: without the first 100 steps (discovery, first-sample re-sends).
            if len(src) > 200:
                result['probe_steady_sim_per_wall'] = ((clk[-1] - clk[100])
                                                       / max(src[-1] - src[100], 1))
            result['step_interval_ms'] = interval_stats_ms(list(src))
            result['arrival_interval_ms'] = interval_stats_ms(list(rcv))
            lat = [(b - a) * 1e-6 for a, b in zip(src, rcv)]
            result['delivery_latency_ms'] = {'median_ms': statistics.median(lat),
                                             'p99_ms': percentile(lat, 99.0), 'max_ms': max(lat)}
            lags = [((s - src[0]) - (c - clk[0])) * 1e-6 for s, c in zip(src, clk)]
            result['lag_end_ms'] = lags[-1]
            result['lag_max_ms'] = max(lags)
            # Drift: the trend of the lag, robust to a stall at either end (median lag of the
            # last tenth of the run minus that of the first tenth).
            tenth = max(1, len(lags) // 10)
            result['drift_ms'] = statistics.median(lags[-tenth:]) - statistics.median(lags[:tenth])
            result['lag_median_ms'] = statistics.median(lags)
            result['probe_take_cpu_s'] = probe.take_s
        result['published'] = dict(probe.last_sequence)
        if '/plant/diagnostics' in probe.subs:
            diag = probe.last_message('/plant/diagnostics')
            if diag is not None:
                result['missed_deadlines_diagnostics'] = int(diag.missed_deadlines)
                result['diagnostics_last_step'] = int(diag.step)
        result['processes'] = {w.name: self._memory(w) for w in (plant, ctrl, rec) if w}
        if rec is not None:
            result['recorder_topics'] = recorder_summary(rec.node.log())
            result['bag'] = str(bag)
            result['bag_bytes'] = sum(p.stat().st_size for p in bag.rglob('*') if p.is_file()) \
                if bag.exists() else None
            # Time axis: seconds since the plant started stepping (its log line, system clock).
            t_zero = (start[0] - wall_minus_mono) if start else plant.t0
            result['recorder_rss_mb'] = [(round(t - t_zero, 2), rss / 1024.0)
                                         for t, rss, _hwm, _cpu in rec.samples]
        if profile:
            result['profiles'] = {}
            for w in (plant, ctrl):
                path = self.out_dir / 'profiles' / f'{run}_{w.name}.txt'
                summary = summarize_pyspy(str(path))
                if summary is not None:
                    summary['path'] = str(path)
                    summary['duration_s'] = getattr(self, '_profile_duration_s', None)
                    summary['rate_hz'] = PROFILE_RATE_HZ
                result['profiles'][w.name] = summary
        return result

    @staticmethod
    def _memory(w) -> dict:
        return {'peak_rss_mb': w.peak_kb / 1024.0 if w.peak_kb else None,
                'ru_maxrss_mb_wait4_includes_parent': w.maxrss_kb / 1024.0 if w.maxrss_kb else None,
                'cpu_s': w.cpu_s, 'returncode': w.returncode,
                'lifetime_s': (w.ended_at - w.t0) if w.ended_at else None}

    # -- py-spy -------------------------------------------------------------------------------
    def _start_profilers(self, run, plant, ctrl, steps) -> list:
        py_spy = shutil.which('py-spy') or str(Path(sys.executable).parent / 'py-spy')
        if not os.path.exists(py_spy):
            progress('py-spy not found (pip install py-spy into the venv): no profile')
            return []
        prof_dir = self.out_dir / 'profiles'
        prof_dir.mkdir(parents=True, exist_ok=True)
        # Sample the steady loop only: wait until the plant has started stepping.
        deadline = time.monotonic() + 60.0
        while 'subscribers matched' not in plant.node.log() and time.monotonic() < deadline:
            time.sleep(0.05)
        duration = max(2, int(steps * self.ts * 0.4))      # ends before the plant at <= 2.5x
        self._profile_duration_s = duration
        procs = []
        for w in (plant, ctrl):
            out = prof_dir / f'{run}_{w.name}.txt'
            procs.append(subprocess.Popen(
                [py_spy, 'record', '--pid', str(w.pid), '--rate', str(PROFILE_RATE_HZ), '--duration',
                 str(duration), '--format', 'raw', '--nonblocking', '--output', str(out)],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        self.helpers.extend(procs)
        return procs

    # -- the ceiling: a bare two-process round trip ---------------------------------------------
    def pingpong(self, spin: str = 'once', depth: Optional[int] = None, count: int = 5000) -> dict:
        run = f'pingpong_{spin}' + (f'_depth{depth}' if depth else '')
        progress(f'{run}: {count} round trips')
        group = self.new_group(run)
        self.scripts_on_path(group)
        extra = ['--count', str(count), '--spin', spin] + (['--depth', str(depth)] if depth else [])
        pong = self.start(group, run, 'bench_pingpong', 'pong', *extra, name='pong')
        ping = self.start(group, run, 'bench_pingpong', 'ping', *extra, name='ping')
        for w in (ping, pong):
            if not self.watcher.wait(w, 120.0) or w.returncode != 0:
                raise BenchError(f'{run}: {w.name} failed; log: {w.node.log_path}')
        out = {}
        for w in (ping, pong):
            for line in w.node.log().splitlines():
                if line.startswith('{'):
                    out.update(json.loads(line))
        out['processes'] = {w.name: self._memory(w) for w in (ping, pong)}
        return out

    # -- 1. lockstep graph ----------------------------------------------------------------------
    def lockstep(self) -> dict:
        steps = int(round(self.args.seconds / self.ts))
        scenario = write_scenario(self.out_dir, self.args.seconds)
        runs = {}
        ceiling = {'once': self.pingpong('once')}
        if self.args.what_if:
            ceiling['future'] = self.pingpong('future')
            ceiling['once_depth1'] = self.pingpong('once', depth=1)
        for name, recorder, timed in (('lockstep_recorder', True, ('/clock',)),
                                      ('lockstep', False, ('/clock',)),
                                      ('lockstep_recorder_noprobe', True, ()),
                                      ('lockstep_noprobe', False, ())):
            runs[name] = self.run_graph(name, scenario, steps, recorder=recorder, timed=timed)
        if self.args.what_if:
            future = ('--loop', 'future')
            for name, recorder, whatif, rec_whatif, params in (
                    ('whatif_future_recorder', True, future, None, None),
                    ('whatif_nice_recorder', True, (), ('--loop', 'as-is', '--nice', '19'), None),
                    ('whatif_future_nice_recorder', True, future, future + ('--nice', '19'),
                     None),
                    ('whatif_future', False, future, None, None),
                    ('whatif_nodiag', False, (), None, {'publish_diagnostics': False}),
                    ('whatif_future_nodiag', False, future, None,
                     {'publish_diagnostics': False})):
                runs[name] = self.run_graph(name, scenario, steps, recorder=recorder,
                                            timed=('/clock',), whatif=whatif,
                                            recorder_whatif=rec_whatif, plant_params=params)
        if self.args.profile:
            runs['lockstep_recorder_profiled'] = self.run_graph(
                'lockstep_recorder_profiled', scenario, steps, recorder=True, timed=(),
                profile=True)
        return {'steps': steps, 'seconds': self.args.seconds, 'runs': runs, 'ceiling': ceiling}

    # -- 2. the cores in one process -------------------------------------------------------------
    def core(self) -> dict:
        from qg_stack.closed_loop import simulate
        from qg_controller.law import Controller
        from qg_plant_sim.factory import simulator_from_scenario
        from qg_common.scenario import load_scenario
        scenario = load_scenario(write_scenario(self.out_dir, self.args.seconds))
        steps = int(round(self.args.seconds / self.ts))
        walls, run = [], None
        for _ in range(3):
            t0 = time.perf_counter()
            run = simulate(scenario, 'conventional', steps=steps)
            walls.append(time.perf_counter() - t0)
        # The two cores alone, on the inputs of that run.
        controller = Controller(scenario, 'conventional')
        update = controller.update
        x = run['x_encoder'].tolist()
        t0 = time.perf_counter()
        for k in range(steps):
            update(k, x[k])
        t_ctrl = time.perf_counter() - t0
        sim = simulator_from_scenario(scenario)
        step = sim.step
        currents = run['current_total_a'].tolist()
        t0 = time.perf_counter()
        for u in currents:
            step(u)
        t_plant = time.perf_counter() - t0
        best = min(walls)
        return {'steps': steps, 'walls_s': walls, 'best_wall_s': best,
                'sim_per_wall': steps * self.ts / best,
                'per_step_us': best / steps * 1e6,
                'controller_update_us': t_ctrl / steps * 1e6,
                'plant_step_us': t_plant / steps * 1e6}

    # -- per-message costs in this process ---------------------------------------------------------
    def message_costs(self) -> dict:
        """What one step's messages cost to build, serialize and publish (no subscriber)."""
        import rclpy
        from rclpy.serialization import serialize_message
        from rosgraph_msgs.msg import Clock

        from qg_msgs.msg import CurrentCommand, EncoderSample, PlantDiagnostics, TrackingError
        from qg_common.qos import loop_qos
        from qg_common.stamps import step_stamp
        n = 5000
        friction = [0.1 * i for i in range(100)]

        def encoder(k):
            msg = EncoderSample()
            msg.header.stamp = step_stamp(k, 1e-3)
            msg.header.frame_id = 'x_axis'
            msg.step = k
            msg.position_counts = k
            msg.position_m = k * 1e-9
            msg.resolution_m = 1e-9
            return msg

        def clock(k):
            msg = Clock()
            msg.clock = step_stamp(k, 1e-3)
            return msg

        def diagnostics(k):
            msg = PlantDiagnostics()
            msg.header.stamp = step_stamp(k, 1e-3)
            msg.header.frame_id = 'x_axis'
            msg.step = k
            msg.substep_period_s = 1e-5
            msg.current_a = 1.0
            msg.friction_torque_nm = friction
            msg.position_m = 1e-3
            msg.velocity_mps = 1e-3
            msg.torque_constant_nm_per_a = 0.715
            msg.missed_deadlines = 0
            return msg

        def command(k):
            msg = CurrentCommand()
            msg.header.stamp = step_stamp(k, 1e-3)
            msg.step = k
            msg.current_a = 1.0
            return msg

        def tracking(k):
            msg = TrackingError()
            msg.header.stamp = step_stamp(k, 1e-3)
            msg.header.frame_id = 'x_axis'
            msg.step = k
            msg.reference_m = msg.position_m = msg.error_m = 1e-3
            msg.current_feedforward_a = msg.current_feedback_a = 1.0
            msg.current_friction_compensation_a = msg.current_step_injection_a = 1.0
            msg.current_total_a = 1.0
            msg.current_limited = False
            msg.time_since_reversal_s = 0.1
            msg.reversal_direction = 1
            msg.mode = 'conventional'
            return msg

        builders = {'EncoderSample': (EncoderSample, encoder), 'Clock': (Clock, clock),
                    'PlantDiagnostics': (PlantDiagnostics, diagnostics),
                    'CurrentCommand': (CurrentCommand, command),
                    'TrackingError': (TrackingError, tracking)}
        group_domain = self.new_group('message_costs').domain_id
        context = rclpy.context.Context()
        rclpy.init(context=context, domain_id=group_domain)
        node = rclpy.create_node('bench_costs', context=context)
        out = {}
        try:
            for name, (cls, build) in builders.items():
                t0 = time.perf_counter()
                msgs = [build(k) for k in range(n)]
                t_build = time.perf_counter() - t0
                t0 = time.perf_counter()
                for msg in msgs:
                    serialize_message(msg)
                t_ser = time.perf_counter() - t0
                pub = node.create_publisher(cls, f'/bench_{name.lower()}', loop_qos())
                t0 = time.perf_counter()
                for msg in msgs:
                    pub.publish(msg)
                t_pub = time.perf_counter() - t0
                out[name] = {'build_us': t_build / n * 1e6, 'serialize_us': t_ser / n * 1e6,
                             'publish_no_subscriber_us': t_pub / n * 1e6}
        finally:
            node.destroy_node()
            rclpy.try_shutdown(context=context)
        return out

    # -- 3. real time -------------------------------------------------------------------------
    def realtime(self) -> dict:
        seconds = self.args.rt_seconds
        steps = int(round(seconds / self.ts))
        scenario = write_scenario(self.out_dir, seconds)
        return self.run_graph('realtime', scenario, steps, mode='realtime', timed=('/clock',),
                              counted=('/plant/diagnostics', '/current_command'))

    # -- 4. the tuner -------------------------------------------------------------------------
    def tuner(self) -> dict:
        from bench_bags import write_tracking_error_bag
        from qg_stack.closed_loop import simulate
        from qg_controller.design import design_from_scenario
        from qg_common.scenario import load_scenario
        from qg_tuner.bag import read_tracking_error
        from qg_tuner.cli import tune_bag
        from qg_tuner.tuning import tune_trace

        longest = max(TUNER_BAG_SECONDS)
        scenario_path = write_scenario(self.out_dir, longest)
        scenario = load_scenario(scenario_path)
        steps = int(round(longest / self.ts))
        progress(f'tuner: simulating {longest} s of the conventional compensation')
        t0 = time.perf_counter()
        run = simulate(scenario, 'conventional', steps=steps)
        t_sim = time.perf_counter() - t0
        bag_dir = self.out_dir / 'bags' / 'tuner'
        bag_dir.mkdir(parents=True, exist_ok=True)
        bags, writes = {}, {}
        for seconds in TUNER_BAG_SECONDS:
            path = bag_dir / f'conventional_{seconds}s'
            t0 = time.perf_counter()
            size = write_tracking_error_bag(path, run, int(round(seconds / self.ts)),
                                            'conventional', self.ts)
            writes[seconds] = {'write_s': time.perf_counter() - t0, 'bytes': size}
            bags[seconds] = path
        group = self.new_group('tuner')
        # Fixed cost of the CLI: interpreter, the venv's re-exec, the imports (--help).
        t0 = time.monotonic()
        w = self.start(group, 'tuner', 'qg_tuner.cli', '--help', name='tuner_help')
        self.watcher.wait(w, 60.0)
        startup = {'wall_s': time.monotonic() - t0, 'peak_rss_mb': (w.peak_kb or 0) / 1024.0}
        # Warm up the in-process imports and caches on the smallest bag (not timed).
        tune_bag(bags[min(bags)], scenario)
        design = design_from_scenario(scenario)
        rows = {}
        for seconds, path in bags.items():
            progress(f'tuner: {seconds} s bag')
            out_yaml = self.out_dir / f'tuner_{seconds}s.yaml'
            out_json = self.out_dir / f'tuner_{seconds}s.json'
            t0 = time.monotonic()
            w = self.start(group, 'tuner', 'qg_tuner.cli', str(path), '--dry-run',
                           '--scenario', str(scenario_path), '--output', str(out_yaml),
                           '--json', str(out_json), name=f'tuner_{seconds}s')
            if not self.watcher.wait(w, 600.0):
                raise BenchError(f'the tuner did not finish on {path}; log: {w.node.log_path}')
            cli_wall = time.monotonic() - t0
            if w.returncode != 0:
                raise BenchError(f'the tuner failed on {path} (exit {w.returncode}); log: '
                                 f'{w.node.log_path}')
            tuned = json.loads(out_json.read_text())
            t0 = time.perf_counter()
            trace = read_tracking_error(path)
            t_read = time.perf_counter() - t0
            t0 = time.perf_counter()
            tune_trace(trace.time_since_reversal_s, trace.error_m, trace.reversal_direction,
                       design, scenario.nominal_model, scenario.sample_period_s, t=trace.t_s,
                       noise_floor_m=scenario.plant.encoder_resolution_m)
            t_tune = time.perf_counter() - t0
            rows[seconds] = {'bag': str(path), 'messages': len(trace), **writes[seconds],
                             'cli_wall_s': cli_wall, 'read_s': t_read, 'tune_s': t_tune,
                             'cli_peak_rss_mb': (w.peak_kb or 0) / 1024.0,
                             'cli_cpu_s': w.cpu_s,
                             'tuned': [{'direction': r['direction'], 'tau_s': r['tau_s'],
                                        'g_s_a': r['g_s_a'], 'n_reversals': r['n_reversals']}
                                       for r in tuned]}
        return {'simulate_s': t_sim, 'simulated_steps': steps, 'cli_startup': startup,
                'bags': rows}

    # -- 5. the recorder ------------------------------------------------------------------------
    def recorder(self) -> dict:
        seconds = self.args.recorder_seconds
        steps = int(round(seconds / self.ts))
        scenario = write_scenario(self.out_dir, seconds)
        mode = 'lockstep' if self.args.skip_realtime else 'realtime'
        # The probe reads, per topic, the publication sequence number of the last message: the
        # number of messages its publisher wrote (the recorder cannot know what it never got).
        counted = ('/encoder', '/clock', '/plant/diagnostics', '/current_command',
                   '/tracking_error')
        result = self.run_graph('recorder_' + mode, scenario, steps, mode=mode, recorder=True,
                                timed=(), counted=counted)
        topics = result.get('recorder_topics', {})
        published = result.get('published', {})
        per_topic = {}
        for topic in (*counted, '/step_injection'):
            rec = topics.get(topic)
            sent = published.get(topic, 0 if topic == '/step_injection' else None)
            got = rec['recorded'] if rec else None
            per_topic[topic] = {'published': sent, 'recorded': got,
                                'repeated': rec.get('repeated', 0) if rec else None,
                                'missing_steps': rec.get('missing') if rec else None,
                                'lost': (sent - got) if sent is not None and got is not None
                                else None,
                                'line': rec['line'] if rec else None}
        result['published_vs_recorded'] = per_topic
        return result


# -- printing -------------------------------------------------------------------------------
def foreign_note(res: dict) -> str:
    seen = res.get('foreign_nodes') or []
    return (f'WARNING: another graph shared ROS domain {res.get("domain_id")} during this run ('
            + ', '.join(seen) + '): its figures are polluted') if seen else ''


def exit_note(res: dict) -> str:
    bad = {k: v for k, v in res.get('exit_codes', {}).items() if v != 0}
    return ('exit codes ' + ', '.join(f'{k} {v}' for k, v in bad.items())) if bad else ''


def print_lockstep(res: dict) -> List[str]:
    say(f'\n1. Lockstep node graph: plant + controller [+ recorder], separate processes over DDS, '
        f'default scenario, {res["seconds"]:g} simulated s = {res["steps"]} steps')
    say('   step = interval between consecutive /clock publications (DDS source stamps read by the '
        'probe,')
    say('   a 4th subscriber in the bench process); CPU = each process\'s CPU time per step while '
        'stepping (/proc)')
    say(f'   {"run":<40}{"sim s/wall s":>13}{"step p50":>10}{"p99":>8}{"max":>7}'
        f'   CPU us/step: plant  ctrl   rec')
    labels = {'lockstep_recorder': 'with recorder, probe on /clock',
              'lockstep': 'without recorder, probe on /clock',
              'lockstep_recorder_noprobe': 'with recorder, no probe (rate: plant log)',
              'lockstep_noprobe': 'without recorder, no probe (plant log)',
              'lockstep_recorder_profiled': 'with recorder, py-spy on plant + ctrl',
              'whatif_future_recorder': 'WHAT-IF future loop, recorder',
              'whatif_nice_recorder': 'WHAT-IF recorder at nice 19',
              'whatif_future_nice_recorder': 'WHAT-IF future loop + nice recorder',
              'whatif_future': 'WHAT-IF future loop, no recorder',
              'whatif_nodiag': 'WHAT-IF no diagnostics, no recorder',
              'whatif_future_nodiag': 'WHAT-IF future + no diag, no recorder'}
    for name, r in res['runs'].items():
        rate = r.get('probe_sim_per_wall', r.get('log_sim_per_wall'))
        st = r.get('step_interval_ms', {})
        cpu = r.get('stepping_cpu', {})

        def us(proc):
            return fmt(cpu[proc]['us_per_step'], '.0f') if proc in cpu else ''
        say(f'   {labels.get(name, name):<40}{fmt(rate, ".2f") + "x":>13}'
            f'{fmt(st.get("median_ms"), ".3f", ""):>10}{fmt(st.get("p99_ms"), ".3f", ""):>8}'
            f'{fmt(st.get("max_ms"), ".1f", ""):>7}'
            f'{"":>16}{us("plant"):>5}{us("controller"):>6}{us("recorder"):>6}')
    if any(name.startswith('whatif') for name in res['runs']):
        say('   WHAT-IF runs apply a proposed change at run time (scripts/bench_whatif.py), nothing '
            'on disk: future loop =')
        say('   one spin_until_future_complete instead of spin_once(0.05) per event; nice 19 = the '
            'recorder niced; no diagnostics = publish_diagnostics:=false')
    for name, r in res['runs'].items():
        if 'probe_sim_per_wall' in r:
            say(f'   ({labels.get(name, name)}: steady state without the first 100 steps '
                f'{fmt(r.get("probe_steady_sim_per_wall"))}x; rate from the plant log '
                f'{fmt(r.get("log_sim_per_wall"))}x; the probe took {r["probe_take_cpu_s"]:.2f} s)')
    for name, r in res['runs'].items():
        for proc, prof in (r.get('profiles') or {}).items():
            if not prof:
                say(f'   py-spy: no profile of the {proc}')
                continue
            rate = r.get('log_sim_per_wall') or float('nan')
            steps_in = (prof['duration_s'] or float('nan')) * rate * 1000.0
            us = prof['samples'] / prof['rate_hz'] / steps_in * 1e6
            say(f'   py-spy of the {proc} ({prof["samples"]} samples of its Python thread at '
                f'{prof["rate_hz"]} Hz over {prof["duration_s"]} s = {us:.0f} us of that thread '
                f'per step):')
            for cat, share in prof['categories'].items():
                say(f'     {share * 100:5.1f} %  {share * us:5.0f} us/step  {cat}')
            say('     top lines: ' + '; '.join(f'{f} {v * 100:.0f} %' for f, v in
                                               prof['top_leaves'][:4]))
    for name, c in res.get('ceiling', {}).items():
        what = {'once': 'spin_once(0.05) loop as the nodes', 'future': 'one spin_until_future_complete',
                'once_depth1': 'spin_once loop, QoS depth 1'}.get(name, name)
        say(f'   ceiling, bare two-process round trip EncoderSample -> CurrentCommand ({what}): '
            f'{c["steps_per_s"] / 1000.0:.2f}x, p50 {c["median_ms"]:.3f} ms, p99 {c["p99_ms"]:.3f} ms, '
            f'CPU per step: ping {c["ping_cpu_us_per_round_trip"]:.0f} us, pong '
            f'{c.get("pong_cpu_us_per_message", float("nan")):.0f} us')
    for name, r in res['runs'].items():
        if foreign_note(r):
            say(f'   {name}: {foreign_note(r)}')
        if exit_note(r):
            say(f'   {name}: {exit_note(r)}')
        for line in r.get('controller_errors', []):
            say(f'   controller error in {name}: {line}')
    r = res['runs'].get('lockstep_recorder', {})
    best = r.get('probe_sim_per_wall')
    plain = res['runs'].get('lockstep_recorder_noprobe', {}).get('log_sim_per_wall')
    ok = best is not None and best >= TARGET_LOCKSTEP_X
    say(f'   target: >= {TARGET_LOCKSTEP_X:g}x real time with the recorder (ceiling of a two-process '
        f'Python round trip ~5x): {fmt(best)}x with the probe, {fmt(plain)}x without{mark(ok)}')
    topics = r.get('recorder_topics', {})
    if topics:
        say('   recorder in that run: ' + '; '.join(v['line'] for v in topics.values()
                                                    if 'published_by_steps' in v))
    return [f'lockstep graph with recorder {fmt(best)}x (no probe: {fmt(plain)}x) '
            f'(>= {TARGET_LOCKSTEP_X:g}x){mark(ok)}']


def print_core(res: dict) -> List[str]:
    ok = res['sim_per_wall'] >= TARGET_CORE_X
    say(f'\n2. Same closed loop in one process through the cores (closed_loop.simulate, no ROS), '
        f'{res["steps"]} steps, best of {len(res["walls_s"])}')
    say(f'   {res["sim_per_wall"]:.1f} sim s / wall s ({res["per_step_us"]:.1f} us per step: '
        f'controller.update {res["controller_update_us"]:.1f} us, plant.step '
        f'{res["plant_step_us"]:.1f} us, the rest bookkeeping)')
    say(f'   target: >= {TARGET_CORE_X:g}x{mark(ok)}')
    return [f'core loop {res["sim_per_wall"]:.1f}x (>= {TARGET_CORE_X:g}x){mark(ok)}']


def print_costs(res: dict) -> None:
    say('\n   Per-message costs in the bench process (rclpy 7.1.6, mean of 5000; publish with no '
        'subscriber):')
    say(f'   {"message":<18}{"build":>9}{"serialize":>11}{"publish":>10}  [us]')
    for name, c in res.items():
        say(f'   {name:<18}{c["build_us"]:>9.1f}{c["serialize_us"]:>11.1f}'
            f'{c["publish_no_subscriber_us"]:>10.1f}')


def print_realtime(res: dict, seconds: float) -> List[str]:
    steps = res['steps']
    say(f'\n3. Real time: plant mode:=realtime + controller, {seconds:g} s at 1 kHz '
        f'({steps} steps); probe: every /clock message, the last of '
        + ', '.join(res.get('probe_counted', [])))
    done = res.get('plant_steps')
    missed = res.get('missed_deadlines_log')
    wall = res.get('log_wall_s')
    rate = done / wall if done and wall else None
    say(f'   achieved: {done} steps in {fmt(wall, ".3f")} s wall (plant log) = '
        f'{fmt(rate, ".2f")} steps/s; probe: {res.get("probe_messages")} /clock messages, '
        f'rate {fmt(res.get("probe_sim_per_wall", float("nan")) * 1000.0, ".2f")} steps/s')
    for key, what in (('step_interval_ms', 'publication period (DDS source stamps)'),
                      ('arrival_interval_ms', 'arrival period at the bench subscriber')):
        st = res.get(key, {})
        if st.get('n'):
            say(f'   {what}: median {st["median_ms"]:.3f} ms, p99 {st["p99_ms"]:.3f} ms, p99.9 '
                f'{st["p999_ms"]:.3f} ms, max {st["max_ms"]:.2f} ms; {st["over_2ms"]} intervals '
                f'> 2 ms, {st["over_5ms"]} > 5 ms')
    lat = res.get('delivery_latency_ms')
    if lat:
        say(f'   plant -> bench delivery latency: median {lat["median_ms"]:.3f} ms, p99 '
            f'{lat["p99_ms"]:.3f} ms, max {lat["max_ms"]:.2f} ms')
    commands = res.get('published', {}).get('/current_command')
    if commands is not None:
        say(f'   the controller published {commands} commands for {steps} samples '
            f'({steps - commands} samples never answered)')
    cpu = res.get('stepping_cpu', {})
    if cpu:
        say('   CPU while stepping: ' + ', '.join(f'{k} {v["cores"] * 100:.0f} % of a core '
                                                  f'({v["us_per_step"]:.0f} us/step)'
                                                  for k, v in cpu.items()))
    if res.get('dropped_commands') is not None:
        say(f'   the plant dropped {res["dropped_commands"]} late commands (answers to stale '
            f'samples); the controller logged {res.get("controller_warnings", 0)} warnings')
    for line in res.get('controller_errors', []):
        say(f'   controller error: {line}')
    if exit_note(res):
        say(f'   {exit_note(res)}')
    if foreign_note(res):
        say(f'   {foreign_note(res)}')
    fraction = missed / done if missed is not None and done else None
    say(f'   missed deadlines: {missed} ({fmt(None if fraction is None else fraction * 100, ".3f")} %)'
        f' from the plant log; /plant/diagnostics says {res.get("missed_deadlines_diagnostics")} '
        f'at step {res.get("diagnostics_last_step")}')
    drift = res.get('drift_ms')
    say(f'   drift: {done} steps in {fmt(wall, ".4f")} s wall (expected {steps * 1e-3:.4f} s); '
        f'lag of each sample behind the 1 ms grid from sample 0: median '
        f'{fmt(res.get("lag_median_ms"), ".3f")} ms, last {fmt(res.get("lag_end_ms"), ".3f")} ms, '
        f'max {fmt(res.get("lag_max_ms"), ".2f")} ms')
    say(f'   drift (median lag of the last tenth minus the first tenth): {fmt(drift, "+.3f")} ms '
        f'over {seconds:g} s')
    ok_missed = fraction is not None and fraction <= TARGET_MISSED_FRACTION
    ok_drift = drift is not None and abs(drift) <= TARGET_DRIFT_MS and done == steps
    say(f'   target: <= {TARGET_MISSED_FRACTION * 100:g} % missed{mark(ok_missed)}; no drift '
        f'({steps} steps in {steps * 1e-3:g} s){mark(ok_drift)}')
    return [f'real time missed {fmt(None if fraction is None else fraction * 100, ".3f")} % '
            f'(<= 0.1 %){mark(ok_missed)}, drift {fmt(drift, ".2f")} ms{mark(ok_drift)}']


def print_tuner(res: dict) -> List[str]:
    say(f'\n4. Tuner on bags of conventional data (closed_loop.simulate of {res["simulated_steps"]} '
        f'steps in {res["simulate_s"]:.2f} s, written with rosbags\' Writer, MCAP)')
    st = res['cli_startup']
    say(f'   CLI fixed cost (python -m qg_tuner.cli --help: interpreter, venv re-exec, imports): '
        f'{st["wall_s"]:.2f} s')
    say(f'   {"bag":>5}{"msgs":>8}{"MB":>7}{"CLI wall":>10}{"read":>8}{"tune":>8}{"CLI RSS":>9}'
        f'  tuned (tau_s ms, g_s A per direction)')
    bags = res['bags']
    for seconds, r in bags.items():
        tuned = ', '.join(f'{"+-"[r_["direction"] < 0]}:{r_["tau_s"] * 1e3:.0f}/{r_["g_s_a"]:.4f}'
                          f'(x{r_["n_reversals"]})' for r_ in r['tuned'])
        say(f'   {str(seconds) + " s":>5}{r["messages"]:>8}{r["bytes"] / 1e6:>7.2f}'
            f'{r["cli_wall_s"]:>9.2f}s{r["read_s"]:>7.3f}s{r["tune_s"]:>7.3f}s'
            f'{r["cli_peak_rss_mb"]:>7.0f}MB  {tuned}')
    keys = sorted(bags)
    lo, mid, hi = (bags[k] for k in keys[:3])
    per_s_read_a = (mid['read_s'] - lo['read_s']) / (keys[1] - keys[0])
    per_s_read_b = (hi['read_s'] - mid['read_s']) / (keys[2] - keys[1])
    per_s_cli = (hi['cli_wall_s'] - lo['cli_wall_s']) / (keys[2] - keys[0])
    say(f'   growth: reading {per_s_read_a * 1e3:.1f} ms per bag second from {keys[0]} to '
        f'{keys[1]} s, {per_s_read_b * 1e3:.1f} ms from {keys[1]} to {keys[2]} s; tuning '
        f'{lo["tune_s"] * 1e3:.1f} / {mid["tune_s"] * 1e3:.1f} / {hi["tune_s"] * 1e3:.1f} ms; '
        f'CLI {per_s_cli * 1e3:.1f} ms per bag second on top of {st["wall_s"]:.2f} s')
    linear = per_s_read_a > 0 and 0.67 <= per_s_read_b / per_s_read_a <= 1.5
    ok = hi['cli_wall_s'] < TARGET_TUNE_60S_S
    say(f'   target: 60 s bag tuned in < {TARGET_TUNE_60S_S:g} s: {hi["cli_wall_s"]:.2f} s{mark(ok)};'
        f' cost linear in bag length{mark(linear)}')
    return [f'tuner on the 60 s bag {hi["cli_wall_s"]:.2f} s (< 3 s){mark(ok)}, linear{mark(linear)}']


def print_recorder(res: dict) -> List[str]:
    mode = res['mode']
    say(f'\n5. Recorder at 1 kHz for {res["steps"] * 1e-3:g} s ({mode}; plant + controller + '
        f'recorder), bag {fmt((res.get("bag_bytes") or 0) / 1e6, ".1f")} MB')
    say('   published = publication sequence number of the last message (probe: one depth-1 '
        'reader per topic)')
    say(f'   {"topic":<22}{"published":>10}{"recorded":>10}{"lost":>6}')
    lost_total = 0
    for topic, r in res['published_vs_recorded'].items():
        lost_total += r['lost'] or 0
        extra = ''
        if r.get('missing_steps'):
            never = r['missing_steps'] - (r['lost'] or 0)
            extra = f'  {r["missing_steps"]} steps absent from the bag, {never} never published'
        if r.get('repeated'):
            extra += f'  ({r["repeated"]} repeated)'
        say(f'   {topic:<22}{fmt(r["published"], "d"):>10}{fmt(r["recorded"], "d"):>10}'
            f'{fmt(r["lost"], "d"):>6}' + extra)
    if mode == 'realtime':
        done, missed = res.get('plant_steps'), res.get('missed_deadlines_log')
        say(f'   (the plant in this run: {done} steps, {missed} missed deadlines = '
            f'{fmt(missed / done * 100 if done else None, ".3f")} % with the recorder running)')
    else:
        say(f'   (lockstep at {fmt(res.get("log_sim_per_wall"))}x real time)')
    for line in res.get('controller_errors', []):
        say(f'   controller error: {line}')
    if exit_note(res):
        say(f'   {exit_note(res)}')
    if foreign_note(res):
        say(f'   {foreign_note(res)}')
    mem = res['processes'].get('recorder', {})
    series = res.get('recorder_rss_mb', [])
    marks = []
    if series:
        t_end = series[-1][0]
        for frac in (0.0, 0.1, 0.25, 0.5, 0.75, 1.0):
            target_t = frac * t_end
            point = min(series, key=lambda p: abs(p[0] - target_t))
            marks.append(point)
    say('   recorder RSS over its life [s after the plant started: MB]: '
        + ', '.join(f'{t:.0f}: {mb:.1f}' for t, mb in marks))
    # Flat: the slope over the second half of the plant's run (the bag has grown by then).
    run_s = res.get('log_wall_s') or 0.0
    half = [p for p in series if run_s * 0.5 <= p[0] <= run_s]
    slope = linear_slope(half) * 60.0 if len(half) > 2 else float('nan')
    growth = (half[-1][1] - half[0][1]) if len(half) > 2 else float('nan')
    flat = not math.isnan(growth) and growth < 2.0
    say(f'   recorder peak RSS {fmt(mem.get("peak_rss_mb"), ".1f")} MB (VmHWM); second '
        f'half of the run: {fmt(growth, "+.2f")} MB, slope {fmt(slope, "+.2f")} MB/min')
    ok_lost = lost_total == 0
    say(f'   target: no message lost{mark(ok_lost)}; recorder memory flat (< 2 MB growth over the '
        f'second half){mark(flat)}')
    res['recorder_memory'] = {'second_half_growth_mb': growth, 'slope_mb_per_min': slope}
    return [f'recorder: {lost_total} messages lost{mark(ok_lost)}, memory '
            f'{fmt(growth, "+.2f")} MB over the second half{mark(flat)}']


def print_memory(results: dict) -> None:
    say('\n6. Peak resident memory of each process: VmHWM of /proc/PID/status, last sample before '
        'it exited')
    say('   (sampled every 0.2 s; CPU s = user + system over its whole life, from wait4)')
    say(f'   {"run":<28}{"process":<14}{"VmHWM MB":>9}{"CPU s":>8}{"life s":>8}')
    rows = []
    for section in ('lockstep', 'realtime', 'recorder'):
        res = results.get(section)
        if not res:
            continue
        runs = res['runs'] if section == 'lockstep' else {res['run']: res}
        for run, r in runs.items():
            for name, m in r['processes'].items():
                rows.append((run, name, m))
    tuner = results.get('tuner')
    if tuner:
        for seconds, r in tuner['bags'].items():
            rows.append(('tuner', f'cli {seconds} s', {'peak_rss_mb': r['cli_peak_rss_mb'],
                                                        'cpu_s': r['cli_cpu_s'],
                                                        'lifetime_s': r['cli_wall_s']}))
    for run, name, m in rows:
        say(f'   {run:<28}{name:<14}{fmt(m.get("peak_rss_mb"), ".1f"):>9}'
            f'{fmt(m.get("cpu_s"), ".1f"):>8}{fmt(m.get("lifetime_s"), ".1f"):>8}')


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--seconds', type=float, default=10.0,
                   help='simulated seconds of the lockstep runs and the core loop (default 10)')
    p.add_argument('--rt-seconds', type=float, default=60.0,
                   help='wall seconds of the real-time run (default 60)')
    p.add_argument('--recorder-seconds', type=float, default=float(RECORDER_SECONDS),
                   help='seconds at 1 kHz of the recorder run (default 60)')
    p.add_argument('--skip-realtime', action='store_true',
                   help='no real-time run; the recorder run in lockstep')
    p.add_argument('--profile', action='store_true',
                   help='also a lockstep run with py-spy record on the plant and the controller '
                        '(py-spy must be installed in the venv)')
    p.add_argument('--what-if', action='store_true',
                   help='also lockstep runs with proposed changes applied at run time '
                        '(bench_whatif.py: spin_until_future_complete loop; no diagnostics) and '
                        'the bare round trip with those variants')
    p.add_argument('--json', type=Path, default=None, help='write every figure as JSON here')
    p.add_argument('--out', type=Path, default=None,
                   help='folder for logs, bags and profiles (default: runs/bench-<timestamp>)')
    p.add_argument('--keep-bags', action='store_true', help='keep the bags (deleted by default)')
    args = p.parse_args(argv)
    if not (args.seconds > 0 and args.rt_seconds > 0 and args.recorder_seconds > 0):
        p.error('--seconds, --rt-seconds and --recorder-seconds must be > 0')
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
    out_dir = (args.out or Path(qg_env.REPO) / 'runs' / f'bench-{stamp}').resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

    def terminate(signum, frame):
        raise KeyboardInterrupt   # SIGTERM ends the bench like Ctrl-C: every process is stopped

    signal.signal(signal.SIGTERM, terminate)
    # Ctrl-C raises KeyboardInterrupt even when started from a shell that ignores SIGINT in
    # background jobs, so that every process started is ended.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    load_start = load_line()
    wall0 = time.monotonic()
    say(f'qg bench, {datetime.datetime.now().isoformat(timespec="seconds")}: Python '
        f'{platform.python_version()}, {platform.machine()}, RMW '
        f'{os.environ.get("RMW_IMPLEMENTATION", "?")}, logs in {out_dir}')
    say(f'at start: {describe_load(load_start)}')
    bench = Bench(args, out_dir)
    results: Dict[str, object] = {'load_start': load_start, 'args': {
        k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}}
    verdicts: List[str] = []
    code = 0
    try:
        progress('core loop')
        results['core'] = bench.core()
        progress('per-message costs')
        results['message_costs'] = bench.message_costs()
        results['lockstep'] = bench.lockstep()
        verdicts += print_lockstep(results['lockstep'])
        verdicts += print_core(results['core'])
        print_costs(results['message_costs'])
        if not args.skip_realtime:
            results['realtime'] = bench.realtime()
            verdicts += print_realtime(results['realtime'], args.rt_seconds)
        else:
            say('\n3. Real time: skipped (--skip-realtime)')
        results['tuner'] = bench.tuner()
        verdicts += print_tuner(results['tuner'])
        results['recorder'] = bench.recorder()
        verdicts += print_recorder(results['recorder'])
        print_memory(results)
    except KeyboardInterrupt:
        say('\ninterrupted: stopping every process')
        code = EXIT_INTERRUPTED
    except BenchError as exc:
        print(f'error: {exc}', file=sys.stderr)
        code = EXIT_FAILED
    finally:
        bench.close()
    load_end = load_line()
    results['load_end'] = load_end
    results['wall_time_s'] = time.monotonic() - wall0
    if verdicts:
        say('\nTargets (goals, not assertions):')
        for line in verdicts:
            say(f'  - {line}')
    say(f'\nat end: {describe_load(load_end)}; bench wall time {results["wall_time_s"]:.0f} s')
    if not args.keep_bags and (out_dir / 'bags').exists():
        shutil.rmtree(out_dir / 'bags', ignore_errors=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2, default=str) + '\n')
        say(f'JSON: {args.json}')
    return code


if __name__ == '__main__':
    sys.exit(main())
