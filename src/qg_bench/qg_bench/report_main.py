"""The bench's printout of sections 6 and 7: the main job's phases, the sweep's speed-up."""

from __future__ import annotations

from .text import fmt, say

__all__ = ['print_main_job', 'print_circle_graph', 'print_sweep']


def print_main_job(res: dict) -> None:
    """Section 6: the wall time of run_stack and where it went."""
    say(f'\n6. The main job as a whole process, from a warm set-up: {res["command"]}')
    say(f'   {res["wall_s"]:.1f} s wall for {res["simulated_s"]:.0f} s simulated '
        f'({res["simulated_s"] / res["wall_s"]:.2f} simulated s per wall s over the whole job)')
    if 'process_starts' in res:
        say(f'   {res["process_starts"]} processes started (counted from outside): ' + ', '.join(
            f'{count} {cmd}' for cmd, count in sorted(res['processes'].items())))
    for name, seconds in res['phases']:
        say(f'   {seconds:7.1f} s  {name}')


def print_circle_graph(res: dict) -> None:
    """Section 6b: the circular test on the XY node graph as a whole process."""
    say(f'\n6b. The circular test on the XY node graph, from a warm set-up: {res["command"]}')
    say(f'   {res["wall_s"]:.1f} s wall for {res["simulated_s"]:.1f} s simulated of each axis '
        f'({res["simulated_s"] / res["wall_s"]:.2f} simulated s per wall s over the whole job); '
        f'{res["process_starts"]} processes started: ' + ', '.join(
            f'{count} {cmd}' for cmd, count in sorted(res['processes'].items())))


def print_sweep(res: dict) -> None:
    """Section 7: the quick sweep serially and on 1 and 2 workers."""
    say(f'\n7. The quick sweep, {res["cases"]} cases (qg_stack.sweep, every other value): '
        f'{res["per_case_s"]:.2f} s per case in process')
    say(f'   serial, in this process: {res["serial_s"]:.1f} s')
    for workers, w in res['workers'].items():
        say(f'   LocalCluster of {workers} worker(s): {w["wall_s"]:.1f} s, speed-up '
            f'{fmt(w["speedup"])}x; rows {"identical to" if w["rows_identical"] else "DIFFERENT from"} '
            'the serial run\'s')
