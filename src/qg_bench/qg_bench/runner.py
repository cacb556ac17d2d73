"""The processes of one bench: ROS domains of their own, probes, graph runs, the ceiling.

Every run gets a ROS_DOMAIN_ID on which no other node was seen, with LOCALHOST discovery;
every process is watched (memory, CPU) and ended by ``close`` whatever happened.
"""

from __future__ import annotations

import json
import math
import subprocess
import time
from pathlib import Path
from typing import Dict, List, Mapping, Optional, Sequence

from qg_common.errors import QgError
from qg_common.scenario import load_scenario
from qg_stack.graph import Graph, GraphConfig, GraphError
from qg_stack.processes import ProcessGroup
from qg_stack.run_scenario import cycles_for_seconds, write_run_scenario

from .domains import DomainWatch, pick_quiet_domain
from .graph_metrics import GraphRun, graph_result, memory
from .probe import TopicProbe
from .pyspy import PROFILE_RATE_HZ, start_profilers
from .sizes import FULL, BenchSizes
from .text import progress
from .watcher import ProcessWatcher, Watched, WatchedLauncher

__all__ = ['BenchError', 'BenchRunner']

EARLY_EXIT_NOTE = 'the controller or recorder ended early; stopping the plant'


class BenchError(QgError, RuntimeError):
    """A run failed; the message says which and where its log is."""


class BenchRunner:
    """Groups, probes and watched processes of one bench; ``out_dir`` keeps their logs."""

    def __init__(self, out_dir: Path, sizes: BenchSizes = FULL) -> None:
        self.out_dir = out_dir
        self.sizes = sizes
        out_dir.mkdir(parents=True, exist_ok=True)
        self.watcher = ProcessWatcher(interval_s=0.2)
        self.groups: List[ProcessGroup] = []
        self.probes: List[TopicProbe] = []
        self.ts = load_scenario().sample_period_s
        self.used_domains: List[int] = []
        self.helpers: List[subprocess.Popen] = []      # py-spy recorders

    def new_group(self, run: str) -> ProcessGroup:
        """A process group on a ROS domain of its own (none of this run's, nobody else seen on
        it), with LOCALHOST discovery."""
        log_dir = self.out_dir / 'logs' / run
        log_dir.mkdir(parents=True, exist_ok=True)
        domain = pick_quiet_domain(used=self.used_domains, listen_s=self.sizes.quiet_listen_s)
        self.used_domains.append(domain)
        group = ProcessGroup(log_dir, domain_id=domain)
        self.groups.append(group)
        return group

    def scenario(self, seconds: float) -> Path:
        """The default scenario with enough cycles of the reference for ``seconds`` [s]."""
        cycles = cycles_for_seconds(load_scenario(), seconds)
        return write_run_scenario(self.out_dir / f'scenario_{cycles}cycles.yaml', cycles=cycles,
                                  comment='bench scenario')

    def new_probe(self, group: ProcessGroup, timed=(), counted=()) -> TopicProbe:
        probe = TopicProbe(group.domain_id, timed=timed, counted=counted)
        self.probes.append(probe)
        return probe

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
                  recorder: bool = False, timed: Sequence[str] = ('/clock',),
                  counted: Sequence[str] = (), profile: bool = False,
                  whatif: Sequence[str] = (), recorder_whatif: Optional[Sequence[str]] = None,
                  plant_params: Optional[Mapping[str, object]] = None,
                  controller_params: Optional[Mapping[str, object]] = None,
                  composed: bool = False) -> dict:
        """Plant + controller (+ recorder) as processes (``qg_stack.graph``; ``composed``: in
        one process, ``qg_stack.composed``); ``steps`` control steps of the conventional
        compensation.

        timed: topics whose every message's DDS stamps the probe keeps; counted: topics of
        which it reads only the publication sequence number of the last message. A controller
        or recorder that exits early (e.g. the following-error alarm, exit 4) is a result,
        reported, not a failure of the bench.
        """
        probe_topics = (*timed, *counted)
        progress(f'{run}: {steps} steps, {mode}{", composed" if composed else ""}, '
                 f'recorder {"on" if recorder else "off"}, '
                 f'probe {"on " + ", ".join(probe_topics) if probe_topics else "off"}')
        group = self.new_group(run)
        probe = self.new_probe(group, timed, counted)
        bag = self.out_dir / 'bags' / run
        launcher = WatchedLauncher(group, self.watcher, run, {
            'qg_controller.node': whatif, 'qg_plant_sim.node': whatif,
            'qg_recording.node': whatif if recorder_whatif is None else recorder_whatif})
        graph = Graph(GraphConfig(
            steps=steps, scenario_file=scenario_path, plant_mode=mode,
            bag=bag if recorder else None, observers={t: 1 for t in probe_topics},
            plant_params=plant_params or {}, controller_params=controller_params or {},
            composed=composed), launcher, probe)
        graph.start()
        result = GraphRun(run, mode, steps, group.domain_id, graph.plant, graph.controller,
                          graph.recorder, probe, bag)
        sim_s = steps * self.ts
        limit = 120.0 + (1.2 * sim_s if mode == 'realtime' else 3.0 * sim_s)
        profilers = self._profile(result, limit) if profile else []
        domain = DomainWatch(probe.node)
        try:
            graph.wait_plant(limit, idle=lambda: (probe.drain(), domain.check(),
                                                  time.sleep(0.02)), others_may_fail=True)
        except GraphError as exc:      # a plant that never finishes: this run's processes end
            for process in graph.processes().values():
                process.stop()
            probe.close()
            raise BenchError(f'{run}: {exc}') from None
        if graph.plant_stopped_early:
            progress(f'{run}: {EARLY_EXIT_NOTE}')
        others_failed = any(w.returncode not in (0, None) for w in graph.processes().values()
                            if w is not graph.plant)
        if graph.plant.returncode != 0 and not (graph.plant_stopped_early or others_failed):
            raise BenchError(f'{run}: the plant exited with code {graph.plant.returncode}; log: '
                             f'{graph.plant.log_path}')
        graph.finish(idle=lambda: (probe.drain(), time.sleep(0.02)))
        time.sleep(0.1)
        probe.drain()
        result.foreign_nodes = domain.final()
        for proc in profilers:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        try:
            return self._result(result)
        finally:
            probe.close()       # nothing of this run stays on its domain

    def _result(self, run: GraphRun) -> dict:
        if run.foreign_nodes:
            progress(f'{run.run}: WARNING another graph on domain {run.domain_id}: '
                     + ', '.join(run.foreign_nodes) + ' (figures of this run suspect)')
        return graph_result(run, self.ts)

    def _profile(self, run: GraphRun, limit_s: float) -> List[subprocess.Popen]:
        """py-spy on the plant, the controller (and the recorder), each from its first log line
        (its interpreter is up) to its exit, at most ``limit_s``. Not from the loop's start:
        the quick bench's loop lasts 0.3 s, less than py-spy's attach took there (a profile of
        0 samples). py-spy leaves idle threads out, so the discovery before the loop adds
        few samples."""
        profiled = [w for w in (run.plant, run.controller, run.recorder) if w is not None]
        deadline = time.monotonic() + 60.0
        while not all(w.log() for w in profiled) and time.monotonic() < deadline:
            time.sleep(0.02)
        run.profile_duration_s = int(math.ceil(limit_s))
        run.profile_rate_hz = PROFILE_RATE_HZ
        run.profiles = {w.name: self.out_dir / 'profiles' / f'{run.run}_{w.name}.txt'
                        for w in profiled}
        procs = start_profilers({w.pid: run.profiles[w.name] for w in profiled},
                                run.profile_duration_s)
        self.helpers.extend(procs)
        return procs

    # -- the ceiling: a bare two-process round trip ---------------------------------------------
    def pingpong(self, spin: str = 'once', depth: Optional[int] = None,
                 count: Optional[int] = None, composed: bool = False) -> dict:
        """``qg_bench.pingpong`` between two processes (``composed``: two nodes in one process
        on one executor): round trip, steps/s, CPU per step."""
        count = count or self.sizes.round_trips
        run = (f'pingpong_{spin}' + (f'_depth{depth}' if depth else '')
               + ('_composed' if composed else ''))
        progress(f'{run}: {count} round trips')
        launcher = WatchedLauncher(self.new_group(run), self.watcher, run)
        extra = ['--count', str(count), '--spin', spin] + (['--depth', str(depth)] if depth else [])
        if composed:
            roles = [launcher.start('qg_bench.pingpong', 'both', *extra, name='ping_pong')]
        else:
            roles = [launcher.start('qg_bench.pingpong', 'pong', *extra, name='pong'),
                     launcher.start('qg_bench.pingpong', 'ping', *extra, name='ping')]
        for w in roles:
            if not self.watcher.wait(w, 120.0) or w.returncode != 0:
                raise BenchError(f'{run}: {w.name} failed; log: {w.log_path}')
        out: Dict[str, object] = {}
        for w in roles:
            for line in w.log().splitlines():
                if line.startswith('{'):
                    out.update(json.loads(line))
        out['processes'] = {w.name: memory(w) for w in roles}
        return out

    def start_watched(self, group: ProcessGroup, run: str, module: str, *args: str,
                      name: str) -> Watched:
        """One more process of ``run`` in ``group``, watched (the tuner CLI runs)."""
        return WatchedLauncher(group, self.watcher, run).start(module, *args, name=name)
