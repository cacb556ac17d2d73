"""The bench's printout of sections 1 and 2: the lockstep graph, its ceiling, the cores."""

from __future__ import annotations

from typing import List

from .text import exit_note, fmt, foreign_note, mark, say

__all__ = ['print_lockstep', 'print_core', 'print_costs', 'TARGET_LOCKSTEP_X', 'TARGET_CORE_X']

TARGET_LOCKSTEP_X = 4.0
TARGET_CORE_X = 30.0


LABELS = {'lockstep_recorder': 'with recorder, probe on /clock',
          'lockstep': 'without recorder, probe on /clock',
          'lockstep_recorder_noprobe': 'with recorder, no probe (rate: plant log)',
          'lockstep_noprobe': 'without recorder, no probe (plant log)',
          'lockstep_recorder_profiled': 'with recorder, py-spy on plant + ctrl',
          'composed_recorder': 'COMPOSED in one process, recorder, probe',
          'composed': 'COMPOSED in one process, no recorder',
          'composed_recorder_noprobe': 'COMPOSED, recorder, no probe (plant log)',
          'whatif_future_recorder': 'WHAT-IF future loop, recorder',
          'whatif_nice_recorder': 'WHAT-IF recorder at nice 19',
          'whatif_future_nice_recorder': 'WHAT-IF future loop + nice recorder',
          'whatif_future': 'WHAT-IF future loop, no recorder',
          'whatif_nodiag': 'WHAT-IF no diagnostics, no recorder',
          'whatif_future_nodiag': 'WHAT-IF future + no diag, no recorder'}
CEILINGS = {'once': 'spin_once(0.05) loop as the nodes', 'future': 'one spin_until_future_complete',
            'once_depth1': 'spin_once loop, QoS depth 1',
            'composed': 'both nodes in one process on one executor'}


def _run_row(name: str, r: dict) -> None:
    rate = r.get('probe_sim_per_wall', r.get('log_sim_per_wall'))
    st = r.get('step_interval_ms', {})
    cpu = r.get('stepping_cpu', {})

    def us(proc):
        return fmt(cpu[proc]['us_per_step'], '.0f') if proc in cpu else ''
    every = fmt(sum(c['us_per_step'] for c in cpu.values()), '.0f') if cpu else ''
    say(f'   {LABELS.get(name, name):<40}{fmt(rate, ".2f") + "x":>13}'
        f'{fmt(st.get("median_ms"), ".3f", ""):>10}{fmt(st.get("p99_ms"), ".3f", ""):>8}'
        f'{fmt(st.get("max_ms"), ".1f", ""):>7}'
        f'{"":>16}{us("plant"):>5}{us("controller"):>6}{us("recorder"):>6}{every:>6}')


def _profile_lines(r: dict) -> None:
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


def _ceiling_line(name: str, c: dict) -> None:
    say(f'   ceiling, bare round trip EncoderSample -> CurrentCommand '
        f'({CEILINGS.get(name, name)}): '
        f'{c["steps_per_s"] / 1000.0:.2f}x, p50 {c["median_ms"]:.3f} ms, p99 {c["p99_ms"]:.3f} ms, '
        + (f'CPU per step of the process {c["ping_cpu_us_per_round_trip"]:.0f} us'
           if name == 'composed' else
           f'CPU per step: ping {c["ping_cpu_us_per_round_trip"]:.0f} us, pong '
           f'{c.get("pong_cpu_us_per_message", float("nan")):.0f} us'))


def _notes(name: str, r: dict) -> None:
    if foreign_note(r):
        say(f'   {name}: {foreign_note(r)}')
    if exit_note(r):
        say(f'   {name}: {exit_note(r)}')
    for line in r.get('controller_errors', []):
        say(f'   controller error in {name}: {line}')


def _verdict(runs: dict) -> List[str]:
    r = runs.get('lockstep_recorder', {})
    best = r.get('probe_sim_per_wall')
    plain = runs.get('lockstep_recorder_noprobe', {}).get('log_sim_per_wall')
    ok = best is not None and best >= TARGET_LOCKSTEP_X
    say(f'   target: >= {TARGET_LOCKSTEP_X:g}x real time with the recorder (ceiling of a two-process '
        f'Python round trip ~5x): {fmt(best)}x with the probe, {fmt(plain)}x without{mark(ok)}')
    topics = r.get('recorder_topics', {})
    if topics:
        say('   recorder in that run: ' + '; '.join(v['line'] for v in topics.values()
                                                    if 'published_by_steps' in v))
    return [f'lockstep graph with recorder {fmt(best)}x (no probe: {fmt(plain)}x) '
            f'(>= {TARGET_LOCKSTEP_X:g}x){mark(ok)}']


def print_lockstep(res: dict) -> List[str]:
    """Section 1: a row per run, the probe's own figures, profiles, the ceiling; the verdict."""
    runs = res['runs']
    say(f'\n1. Lockstep node graph: plant + controller [+ recorder], separate processes over DDS, '
        f'default scenario, {res["seconds"]:g} simulated s = {res["steps"]} steps')
    say('   step = interval between consecutive /clock publications (DDS source stamps read by the '
        'probe,')
    say('   a 4th subscriber in the bench process); CPU = each process\'s CPU time per step while '
        'stepping (/proc)')
    say(f'   {"run":<40}{"sim s/wall s":>13}{"step p50":>10}{"p99":>8}{"max":>7}'
        f'   CPU us/step: plant  ctrl   rec   all')
    for name, r in runs.items():
        _run_row(name, r)
    if any(name.startswith('whatif') for name in runs):
        say('   WHAT-IF runs apply a proposed change at run time (qg_bench/whatif.py), nothing '
            'on disk: future loop =')
        say('   one spin_until_future_complete instead of spin_once(0.05) per event; nice 19 = the '
            'recorder niced; no diagnostics = publish_diagnostics:=false')
    for name, r in runs.items():
        if 'probe_sim_per_wall' in r:
            say(f'   ({LABELS.get(name, name)}: steady state without the first 100 steps '
                f'{fmt(r.get("probe_steady_sim_per_wall"))}x; rate from the plant log '
                f'{fmt(r.get("log_sim_per_wall"))}x; the probe took {r["probe_take_cpu_s"]:.2f} s)')
    for r in runs.values():
        _profile_lines(r)
    for name, c in res.get('ceiling', {}).items():
        _ceiling_line(name, c)
    for name, r in runs.items():
        _notes(name, r)
    return _verdict(runs)


def print_core(res: dict) -> List[str]:
    """Section 2: the closed loop through the cores; the verdict."""
    ok = res['sim_per_wall'] >= TARGET_CORE_X
    say(f'\n2. Same closed loop in one process through the cores (closed_loop.simulate, no ROS), '
        f'{res["steps"]} steps, best of {len(res["walls_s"])}')
    say(f'   {res["sim_per_wall"]:.1f} sim s / wall s ({res["per_step_us"]:.1f} us per step: '
        f'controller.update {res["controller_update_us"]:.1f} us, plant.step '
        f'{res["plant_step_us"]:.1f} us, the rest bookkeeping)')
    say(f'   target: >= {TARGET_CORE_X:g}x{mark(ok)}')
    return [f'core loop {res["sim_per_wall"]:.1f}x (>= {TARGET_CORE_X:g}x){mark(ok)}']


def print_costs(res: dict) -> None:
    """Build / serialize / publish [us] per message."""
    say('\n   Per-message costs in the bench process (rclpy 7.1.6, mean of 5000; publish with no '
        'subscriber):')
    say(f'   {"message":<18}{"build":>9}{"serialize":>11}{"publish":>10}  [us]')
    for name, c in res.items():
        say(f'   {name:<18}{c["build_us"]:>9.1f}{c["serialize_us"]:>11.1f}'
            f'{c["publish_no_subscriber_us"]:>10.1f}')
