"""Section 4 of the bench: the tuner on bags of 1 s, 10 s and 60 s of conventional data.

The bags are ``qg_stack.closed_loop.simulate`` written with rosbags' Writer
(``qg_recording.bag_writing``); the tuner runs as the command a user types (a watched process:
wall time, peak memory, CPU), and in process the bag reading and the tuning are timed apart.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Dict

from .runner import BenchError, BenchRunner
from .text import progress

__all__ = ['tuner']


def write_bags(runner: BenchRunner, run: dict, ts: float) -> Dict[int, dict]:
    """A bag of the first N seconds of ``run`` for each N of the runner's sizes: path, write
    time [s], size [B]."""
    from qg_recording.bag_writing import write_tracking_error_bag
    bag_dir = runner.out_dir / 'bags' / 'tuner'
    bag_dir.mkdir(parents=True, exist_ok=True)
    bags = {}
    for seconds in runner.sizes.tuner_bag_seconds:
        path = bag_dir / f'conventional_{seconds}s'
        t0 = time.perf_counter()
        write_tracking_error_bag(path, run, 'conventional', ts, steps=int(round(seconds / ts)))
        bags[seconds] = {'path': path, 'write_s': time.perf_counter() - t0,
                         'bytes': sum(p.stat().st_size for p in path.rglob('*') if p.is_file())}
    return bags


def cli_run(runner: BenchRunner, group, seconds: int, bag: Path, scenario_path: Path) -> dict:
    """The tuner command on ``bag`` (dry run): wall time [s], memory, CPU, its result."""
    out_yaml = runner.out_dir / f'tuner_{seconds}s.yaml'
    out_json = runner.out_dir / f'tuner_{seconds}s.json'
    t0 = time.monotonic()
    w = runner.start_watched(group, 'tuner', 'qg_tuner.cli', str(bag), '--dry-run',
                             '--scenario', str(scenario_path), '--output', str(out_yaml),
                             '--json', str(out_json), name=f'tuner_{seconds}s')
    if not runner.watcher.wait(w, 600.0):
        raise BenchError(f'the tuner did not finish on {bag}; log: {w.log_path}')
    cli_wall = time.monotonic() - t0
    if w.returncode != 0:
        raise BenchError(f'the tuner failed on {bag} (exit {w.returncode}); log: {w.log_path}')
    return {'cli_wall_s': cli_wall, 'cli_peak_rss_mb': (w.peak_kb or 0) / 1024.0,
            'cli_cpu_s': w.cpu_s, 'tuned': json.loads(out_json.read_text())}


def in_process(bag: Path, scenario, design) -> dict:
    """Reading the bag and tuning its trace, timed apart [s]."""
    from qg_recording.bag import read_tracking_error
    from qg_tuner.tune_recording import loop_from_scenario, tune_recording
    t0 = time.perf_counter()
    trace = read_tracking_error(bag)
    t_read = time.perf_counter() - t0
    t0 = time.perf_counter()
    tune_recording(trace, loop_from_scenario(scenario))
    return {'messages': len(trace), 'read_s': t_read, 'tune_s': time.perf_counter() - t0}


def tuner(runner: BenchRunner) -> dict:
    """Section 4: the bags, the CLI's fixed cost, then each bag by the CLI and in process."""
    from qg_common.scenario import load_scenario
    from qg_controller.design import design_from_scenario
    from qg_stack.closed_loop import simulate
    from qg_tuner.cli import tune_bag

    longest = max(runner.sizes.tuner_bag_seconds)
    scenario_path = runner.scenario(longest)
    scenario = load_scenario(scenario_path)
    steps = int(round(longest / runner.ts))
    progress(f'tuner: simulating {longest} s of the conventional compensation')
    t0 = time.perf_counter()
    run = simulate(scenario, 'conventional', steps=steps)
    t_sim = time.perf_counter() - t0
    bags = write_bags(runner, run, runner.ts)
    group = runner.new_group('tuner')
    # Fixed cost of the CLI: interpreter, the venv's re-exec, the imports (--help).
    t0 = time.monotonic()
    w = runner.start_watched(group, 'tuner', 'qg_tuner.cli', '--help', name='tuner_help')
    runner.watcher.wait(w, 60.0)
    startup = {'wall_s': time.monotonic() - t0, 'peak_rss_mb': (w.peak_kb or 0) / 1024.0}
    # Warm up the in-process imports and caches on the smallest bag (not timed).
    tune_bag(bags[min(bags)]['path'], scenario)
    design = design_from_scenario(scenario)
    rows = {}
    for seconds, bag in bags.items():
        progress(f'tuner: {seconds} s bag')
        cli = cli_run(runner, group, seconds, bag['path'], scenario_path)
        measured = in_process(bag['path'], scenario, design)
        rows[seconds] = {'bag': str(bag['path']), 'messages': measured['messages'],
                         'write_s': bag['write_s'], 'bytes': bag['bytes'],
                         'cli_wall_s': cli['cli_wall_s'], 'read_s': measured['read_s'],
                         'tune_s': measured['tune_s'], 'cli_peak_rss_mb': cli['cli_peak_rss_mb'],
                         'cli_cpu_s': cli['cli_cpu_s'],
                         'tuned': [{'direction': r['direction'], 'tau_s': r['tau_s'],
                                    'g_s_a': r['g_s_a'], 'n_reversals': r['n_reversals']}
                                   for r in cli['tuned']]}
    return {'simulate_s': t_sim, 'simulated_steps': steps, 'cli_startup': startup,
            'bags': rows}
