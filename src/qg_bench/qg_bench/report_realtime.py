"""The bench's printout of sections 3 and 5: real time at 1 kHz, and the recorder."""

from __future__ import annotations

import math
from typing import List, Tuple

from .stats import linear_slope
from .text import exit_note, fmt, foreign_note, mark, say

__all__ = ['print_realtime', 'print_realtime_tricks', 'print_recorder', 'TARGET_MISSED_FRACTION',
           'TARGET_DRIFT_MS']

TARGET_MISSED_FRACTION = 0.001
TARGET_DRIFT_MS = 1.0


def _run_notes(res: dict) -> None:
    for line in res.get('controller_errors', []):
        say(f'   controller error: {line}')
    if exit_note(res):
        say(f'   {exit_note(res)}')
    if foreign_note(res):
        say(f'   {foreign_note(res)}')


def _periods(res: dict) -> None:
    """Publication and arrival periods, delivery latency, answered samples, CPU, drops."""
    steps = res['steps']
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


def _recorder_memory(res: dict) -> Tuple[float, float]:
    """The recorder's RSS over its life, printed; (growth [MB], slope [MB/min]) over the
    second half of the plant's run (the bag has grown by then)."""
    series = res.get('recorder_rss_mb', [])
    marks = []
    if series:
        t_end = series[-1][0]
        for frac in (0.0, 0.1, 0.25, 0.5, 0.75, 1.0):
            target_t = frac * t_end
            marks.append(min(series, key=lambda p: abs(p[0] - target_t)))
    say('   recorder RSS over its life [s after the plant started: MB]: '
        + ', '.join(f'{t:.0f}: {mb:.1f}' for t, mb in marks))
    run_s = res.get('log_wall_s') or 0.0
    half = [p for p in series if run_s * 0.5 <= p[0] <= run_s]
    slope = linear_slope(half) * 60.0 if len(half) > 2 else float('nan')
    growth = (half[-1][1] - half[0][1]) if len(half) > 2 else float('nan')
    return growth, slope


def print_realtime(res: dict, seconds: float) -> List[str]:
    """Section 3: rate, periods, missed deadlines, drift; the verdict."""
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
    _periods(res)
    _run_notes(res)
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


def print_recorder(res: dict) -> List[str]:
    """Section 5: published vs recorded per topic, the recorder's memory; the verdict."""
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
    _run_notes(res)
    mem = res['processes'].get('recorder', {})
    growth, slope = _recorder_memory(res)
    flat = not math.isnan(growth) and growth < 2.0
    say(f'   recorder peak RSS {fmt(mem.get("peak_rss_mb"), ".1f")} MB (VmHWM); second '
        f'half of the run: {fmt(growth, "+.2f")} MB, slope {fmt(slope, "+.2f")} MB/min')
    ok_lost = lost_total == 0
    say(f'   target: no message lost{mark(ok_lost)}; recorder memory flat (< 2 MB growth over the '
        f'second half){mark(flat)}')
    res['recorder_memory'] = {'second_half_growth_mb': growth, 'slope_mb_per_min': slope}
    return [f'recorder: {lost_total} messages lost{mark(ok_lost)}, memory '
            f'{fmt(growth, "+.2f")} MB over the second half{mark(flat)}']


def print_realtime_tricks(res: dict, seconds: float) -> None:
    """Section 3b: missed deadlines, period p99 and max per trick."""
    say(f'\n3b. Real-time tricks (qg_bench.whatif on the plant and the controller), {seconds:g} s '
        'at 1 kHz each')
    say(f'   {"trick":<38}{"missed":>10}{"period p99":>12}{"max":>9}   refused')
    for name, r in res.items():
        missed = r['missed_fraction']
        say(f'   {name:<38}{fmt(None if missed is None else missed * 100, ".3f") + " %":>10}'
            f'{fmt(r["period_p99_ms"], ".3f") + " ms":>12}{fmt(r["period_max_ms"], ".1f") + " ms":>9}'
            f'   {"; ".join(r["refused"] + ([r["failed"]] if r.get("failed") else [])) or "-"}')
