"""The bench's headline figures, each from this run, beside its target and ceiling.

Keys of the JSON's top level: ``lockstep_recorder_x`` and ``lockstep_ceiling_x`` (separate
processes with the recorder, and the bare two-process round trip), ``composed_recorder_x`` and
``composed_ceiling_x`` (one process, and the bare round trip within one), ``core_x`` (the cores
without ROS), ``main_job_wall_s`` with ``main_job_simulated_s`` (run_stack as a whole process;
``main_job_process_starts`` the processes it started, counted from outside;
``main_job_composed_*`` the same with --composed), ``circle_graph_wall_s`` and
``circle_graph_processes_wall_s`` (``circle_test.py --graph --quick``, its nodes in one process
and with --processes in five), ``realtime_missed_fraction`` (deadline-paced
plant), ``sweep_speedup_1_worker`` and ``sweep_speedup_2_workers`` (against the serial sweep).
A figure whose section did not run is None. Rates are simulated seconds per wall second.
"""

from __future__ import annotations

from typing import Dict, List, Optional

from .text import fmt, mark, say

__all__ = ['headline', 'print_headline', 'TARGETS']

# (key, target, what): the speed goals (goals, not assertions); None: no target.
TARGETS = (
    ('lockstep_recorder_x', 4.0, 'separate processes + recorder, >= 4x and >= 0.85 of ceiling'),
    ('lockstep_ceiling_x', None, 'bare two-process round trip'),
    ('composed_recorder_x', 10.0, 'one process + recorder, >= 10x'),
    ('composed_ceiling_x', None, 'bare round trip within one process'),
    ('core_x', None, 'the cores in one process, no ROS'),
    ('main_job_wall_s', 20.0, 'run_stack as a whole process, <= 20 s'),
    ('main_job_composed_wall_s', 12.0, 'run_stack --composed, <= 12 s'),
    ('main_job_process_starts', 3, 'processes one default run starts (ps), <= 3'),
    ('circle_graph_wall_s', 60.0, 'circle_test.py --graph --quick (one process), <= 60 s'),
    ('circle_graph_processes_wall_s', None, 'the same with --processes (five)'),
    ('realtime_missed_fraction', 0.001, 'deadline-paced real time, <= 0.1 % missed'),
    ('sweep_speedup_1_worker', None, 'quick sweep on 1 worker vs serial'),
    ('sweep_speedup_2_workers', None, 'quick sweep on 2 workers vs serial'),
)
CEILING_SHARE = 0.85


def _rate(run: Optional[dict]) -> Optional[float]:
    if not run:
        return None
    return run.get('probe_sim_per_wall', run.get('log_sim_per_wall'))


def headline(results: dict, ts: float) -> Dict[str, Optional[float]]:
    """The headline keys from the sections' results (``ts``: the sample period [s])."""
    lock = results.get('lockstep') or {}
    runs, ceiling = lock.get('runs', {}), lock.get('ceiling', {})
    out: Dict[str, Optional[float]] = {
        'lockstep_recorder_x': _rate(runs.get('lockstep_recorder')),
        'lockstep_ceiling_x': (ceiling['once']['steps_per_s'] * ts if 'once' in ceiling
                               else None),
        'composed_recorder_x': _rate(runs.get('composed_recorder')),
        'composed_ceiling_x': (ceiling['composed']['steps_per_s'] * ts if 'composed' in ceiling
                               else None),
        'core_x': (results.get('core') or {}).get('sim_per_wall')}
    for key, job in (('main_job', results.get('main_job')),
                     ('main_job_composed', results.get('main_job_composed'))):
        out[f'{key}_wall_s'] = job['wall_s'] if job else None
        out[f'{key}_simulated_s'] = job['simulated_s'] if job else None
        out[f'{key}_process_starts'] = job.get('process_starts') if job else None
    for key in ('circle_graph', 'circle_graph_processes'):
        job = results.get(key)
        out[f'{key}_wall_s'] = job['wall_s'] if job else None
    rt = results.get('realtime') or {}
    out['realtime_missed_fraction'] = (rt['missed_deadlines_log'] / rt['plant_steps']
                                       if rt.get('plant_steps') else None)
    workers = (results.get('sweep') or {}).get('workers', {})
    out['sweep_speedup_1_worker'] = workers[1]['speedup'] if 1 in workers else None
    out['sweep_speedup_2_workers'] = workers[2]['speedup'] if 2 in workers else None
    return out


def _met(key: str, value: Optional[float], target: Optional[float],
         figures: Dict[str, Optional[float]]) -> Optional[bool]:
    if value is None or target is None:
        return None
    if key.endswith('_wall_s') or key.endswith('_fraction') or key.endswith('_starts'):
        return value <= target
    if key == 'lockstep_recorder_x':
        ceiling = figures.get('lockstep_ceiling_x')
        return value >= target and (ceiling is None or value >= CEILING_SHARE * ceiling)
    return value >= target


def _value(key: str, value: Optional[float], figures: Dict[str, Optional[float]]) -> str:
    if value is None:
        return 'not run'
    if key.endswith('_x') or key.startswith('sweep_speedup'):
        return fmt(value, '.2f') + 'x'
    if key.endswith('_fraction'):
        return fmt(None if value is None else value * 100.0, '.3f') + ' %'
    if key.endswith('_starts'):
        return f'{value:.0f}'
    simulated = figures.get(key.replace('_wall_s', '_simulated_s'))
    return fmt(value, '.1f') + ' s' + (f' ({simulated:.0f} s simulated)' if simulated else '')


def print_headline(figures: Dict[str, Optional[float]], load: dict) -> List[str]:
    """The table of the headline figures; one verdict per figure with a target."""
    say(f'\nHeadline, this run; load average at start {load["load_1min"]:.2f} on '
        f'{load["cores"]} cores:')
    verdicts = []
    for key, target, what in TARGETS:
        value = figures.get(key)
        ok = _met(key, value, target, figures)
        say(f'   {key:<28}{_value(key, value, figures):>28}   {what}{mark(ok)}')
        if target is not None and value is not None:
            verdicts.append(f'{key} {_value(key, value, figures)}: {what}{mark(ok)}')
    ceiling, got = figures.get('lockstep_ceiling_x'), figures.get('lockstep_recorder_x')
    if ceiling and got:
        say(f'   lockstep with recorder / its ceiling: {got / ceiling:.2f} (target >= '
            f'{CEILING_SHARE:g})')
    ceiling, got = figures.get('composed_ceiling_x'), figures.get('composed_recorder_x')
    if ceiling and got:
        say(f'   composed with recorder / its ceiling: {got / ceiling:.2f}')
    return verdicts
