"""Sections 1, 3 and 5 of the bench: the node graph in lockstep, in real time, recorded.

1. lockstep: plant + controller [+ recorder], default scenario, with and without the probe,
   as separate processes and composed in one (qg_stack.composed), and the bare round trip
   between two processes and within one as their ceilings (with --what-if and --profile: the
   graph with proposed changes applied at run time, and under py-spy);
3. real time: plant mode:=realtime at 1 kHz with the controller;
5. the recorder at 1 kHz: published (probe) vs recorded (its summary) per topic.
"""

from __future__ import annotations

import argparse
from typing import Dict

from qg_common.realtime import REALTIME_PRIORITY

from .runner import BenchError, BenchRunner

__all__ = ['lockstep', 'realtime', 'realtime_tricks', 'recorder', 'RECORDED_TOPICS', 'RT_TRICKS']

FUTURE = ('--loop', 'future')
# (name, recorder, node what-if, recorder what-if (None: the nodes'), plant parameters)
WHATIF_RUNS = (
    ('whatif_future_recorder', True, FUTURE, None, None),
    ('whatif_nice_recorder', True, (), ('--loop', 'as-is', '--nice', '19'), None),
    ('whatif_future_nice_recorder', True, FUTURE, FUTURE + ('--nice', '19'), None),
    ('whatif_future', False, FUTURE, None, None),
    ('whatif_nodiag', False, (), None, {'publish_diagnostics': False}),
    ('whatif_future_nodiag', False, FUTURE, None, {'publish_diagnostics': False}),
)
# The probe reads, per topic, the publication sequence number of the last message: the
# number of messages its publisher wrote (the recorder cannot know what it never got).
RECORDED_TOPICS = ('/encoder', '/clock', '/plant/diagnostics', '/current_command',
                   '/tracking_error')


def lockstep(runner: BenchRunner, args: argparse.Namespace) -> dict:
    """Section 1: ``args.seconds`` simulated per run."""
    steps = int(round(args.seconds / runner.ts))
    scenario = runner.scenario(args.seconds)
    runs = {}
    ceiling = {'once': runner.pingpong('once'),
               'composed': runner.pingpong('once', composed=True)}
    if args.what_if:
        ceiling['future'] = runner.pingpong('future')
        ceiling['once_depth1'] = runner.pingpong('once', depth=1)
    for name, with_recorder, timed in (('lockstep_recorder', True, ('/clock',)),
                                       ('lockstep', False, ('/clock',)),
                                       ('lockstep_recorder_noprobe', True, ()),
                                       ('lockstep_noprobe', False, ())):
        runs[name] = runner.run_graph(name, scenario, steps, recorder=with_recorder, timed=timed)
    for name, with_recorder, timed in (('composed_recorder', True, ('/clock',)),
                                       ('composed', False, ('/clock',)),
                                       ('composed_recorder_noprobe', True, ())):
        # With the probe, /clock also leaves the process (a reader in the bench's).
        runs[name] = runner.run_graph(name, scenario, steps, recorder=with_recorder,
                                      timed=timed, composed=True)
    if args.what_if:
        for name, with_recorder, whatif, rec_whatif, params in WHATIF_RUNS:
            runs[name] = runner.run_graph(name, scenario, steps, recorder=with_recorder,
                                          timed=('/clock',), whatif=whatif,
                                          recorder_whatif=rec_whatif, plant_params=params)
    if args.profile:
        runs['lockstep_recorder_profiled'] = runner.run_graph(
            'lockstep_recorder_profiled', scenario, steps, recorder=True, timed=(), profile=True)
    return {'steps': steps, 'seconds': args.seconds, 'runs': runs, 'ceiling': ceiling}


# (name, qg_bench.whatif options of the plant and the controller, their parameters): the
# real-time tricks (qg_common.realtime).
FIFO = {'realtime_priority': REALTIME_PRIORITY}
RT_TRICKS = (
    ('as is (the default)', (), {}),
    (f'realtime_priority {REALTIME_PRIORITY}: FIFO, a CPU each', (), FIFO),
    ('the same + gc frozen and off', ('--gc-off', '1'), FIFO),
    ('the same + mlockall', ('--mlockall', '1'), FIFO),
)


def realtime_tricks(runner: BenchRunner, args: argparse.Namespace) -> Dict[str, dict]:
    """Section 3b: the real-time graph with each trick of RT_TRICKS, ``args.rt_tricks_seconds``
    each: missed deadlines, period p99 and max (probe), what was refused; a run whose plant
    never finished (SCHED_FIFO threads of one priority on one CPU do not yield to one another:
    seen on the loaded machine) is said in ``failed``, and the next trick runs."""
    steps = int(round(args.rt_tricks_seconds / runner.ts))
    scenario = runner.scenario(args.rt_tricks_seconds)
    out = {}
    for name, options, params in RT_TRICKS:
        run = 'rt_' + ''.join(c if c.isalnum() else '_' for c in name)
        try:
            r = runner.run_graph(run, scenario, steps, mode='realtime', timed=('/clock',),
                                 whatif=('--loop', 'as-is', *options) if options else (),
                                 plant_params=params, controller_params=params)
            failed = None
        except BenchError as exc:
            r, failed = {}, str(exc)
        period = r.get('step_interval_ms', {})
        refused = sorted({f'{log.stem}: {line.split(marker, 1)[1]}'
                          for log in (runner.out_dir / 'logs' / run).glob('*.log')
                          for line in log.read_text(errors='replace').splitlines()
                          for marker in ('whatif: ', 'real-time scheduling not applied: ')
                          if marker in line})
        out[name] = {'missed_fraction': (r['missed_deadlines_log'] / r['plant_steps']
                                         if r.get('plant_steps') else None),
                     'period_p99_ms': period.get('p99_ms'), 'period_max_ms': period.get('max_ms'),
                     'refused': refused, 'exit_codes': r.get('exit_codes'), 'failed': failed}
    return out


def realtime(runner: BenchRunner, args: argparse.Namespace) -> dict:
    """Section 3: ``args.rt_seconds`` at 1 kHz."""
    steps = int(round(args.rt_seconds / runner.ts))
    return runner.run_graph('realtime', runner.scenario(args.rt_seconds), steps,
                            mode='realtime', timed=('/clock',),
                            counted=('/plant/diagnostics', '/current_command'))


def published_vs_recorded(result: dict) -> Dict[str, dict]:
    """Per topic: published (probe), recorded (the recorder's summary), lost, missing steps."""
    topics = result.get('recorder_topics', {})
    published = result.get('published', {})
    per_topic = {}
    for topic in (*RECORDED_TOPICS, '/step_injection'):
        rec = topics.get(topic)
        sent = published.get(topic, 0 if topic == '/step_injection' else None)
        got = rec['recorded'] if rec else None
        per_topic[topic] = {'published': sent, 'recorded': got,
                            'repeated': rec.get('repeated', 0) if rec else None,
                            'missing_steps': rec.get('missing') if rec else None,
                            'lost': (sent - got) if sent is not None and got is not None
                            else None,
                            'line': rec['line'] if rec else None}
    return per_topic


def recorder(runner: BenchRunner, args: argparse.Namespace) -> dict:
    """Section 5: ``args.recorder_seconds`` at 1 kHz, real time (lockstep with
    --skip-realtime)."""
    seconds = args.recorder_seconds
    steps = int(round(seconds / runner.ts))
    mode = 'lockstep' if args.skip_realtime else 'realtime'
    result = runner.run_graph('recorder_' + mode, runner.scenario(seconds), steps, mode=mode,
                              recorder=True, timed=(), counted=RECORDED_TOPICS)
    result['published_vs_recorded'] = published_vs_recorded(result)
    return result
