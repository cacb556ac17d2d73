"""The bench's printout of sections 4 and 6: the tuner on bags, every process's memory."""

from __future__ import annotations

from typing import List

from .text import fmt, mark, say

__all__ = ['print_tuner', 'print_memory', 'TARGET_TUNE_60S_S']

TARGET_TUNE_60S_S = 3.0


def print_tuner(res: dict) -> List[str]:
    """Section 4: per bag the CLI's wall time, reading and tuning apart; the verdict."""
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
    # The target is the 60 s bag's; a --quick run's longest bag is shorter (said as it is).
    say(f'   target: 60 s bag tuned in < {TARGET_TUNE_60S_S:g} s: the {keys[2]} s bag '
        f'{hi["cli_wall_s"]:.2f} s{mark(ok)}; cost linear in bag length{mark(linear)}')
    return [f'tuner on the {keys[2]} s bag {hi["cli_wall_s"]:.2f} s (< 3 s){mark(ok)}, '
            f'linear{mark(linear)}']


def print_memory(results: dict) -> None:
    """Section 6: the peak memory, CPU and life of every process of the bench."""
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
