#!/usr/bin/env python3
"""A circular test (ISO 230-4) of the friction compensations, both axes in process.

    python scripts/circle_test.py [--feeds MM_MIN ...] [--check-feeds MM_MIN ...]
                                  [--radius-mm R] [--directions ccw cw] [--turns N]
                                  [--tuning-feed MM_MIN] [--out DIR] [--json PATH]
                                  [--no-figures] [--quick] [--x-scenario FILE] [--y-scenario FILE]
                                  [--graph [--processes]]

Per feed and direction, the X and Y axes (scenarios circle_x.yaml, circle_y.yaml: each its own
stage, friction and controller) run a circle with the cases none, conventional,
proposed (the paper's step, tuned at the middle feed) and proposed_table (the step read
at each reversal from a table over the reversal acceleration v^2 / R, which the tuner fills
from the conventional runs of every --feeds feed; the --check-feeds feeds are not tuned, the
table interpolates there), time_offset (the conventional compensation with its table read at
the reference of t + delta, delta tuned per axis at the tuning feed) and time_offset_and_step
(that offset with a step table tuned on top of its error). Prints a table (circular deviation
G about the least-squares centre, largest glitch, inverse response of each axis), writes the
tuned tables (CSV, the controller's format) and per feed a polar plot of the radial deviation
and the error around the reversals in --out (default runs/circle/<time>), and with --json a summary. Core:
qg_stack.circle_study (qg_stack.circle, qg_tuner.acceleration_table, qg_tuner.circular_test).

With --graph every run goes through the XY node graph instead (qg_stack.xy_graph: /x/plant,
/x/controller, /y/plant, /y/controller and the recorder on one /clock, lockstep, recorded to one
bag per run in --out/graph/NNN_F<feed>_<direction>_<mode>/bag), on this shell's
ROS_DOMAIN_ID; the numbers are those of the in-process run, bit for bit. The graph's nodes are
one process (qg_stack.composed, as a CNC runs every axis' servo loop in one task: the two
plants meet at every step); --processes: each node its own process (five), the same topics,
bags and numbers, slower (the axes meet across processes at each step).
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import qg_env  # noqa: E402

if __name__ == '__main__':
    qg_env.ensure()

import datetime  # noqa: E402
import json  # noqa: E402
from pathlib import Path  # noqa: E402


def main(argv=None) -> int:
    from qg_common.errors import EXIT_USER_ERROR, QgError, one_line
    from qg_stack.circle import load_circle_scenarios
    from qg_stack.circle_cli import parse_args, print_summary
    from qg_stack.circle_study import StudyOptions, run_study

    args = parse_args(argv)
    out = args.out or Path(qg_env.REPO) / 'runs' / 'circle' / datetime.datetime.now().strftime(
        '%Y%m%d-%H%M%S')
    say = (lambda _: None) if args.quiet else (lambda line: print(line, flush=True))
    runner = None
    try:
        # The options checked before any node starts: a mistake is said at once.
        options = StudyOptions(
            radius_m=args.radius_mm * 1e-3, feeds_m_per_min=[f / 1000.0 for f in args.feeds],
            check_feeds_m_per_min=[f / 1000.0 for f in args.check_feeds or []],
            directions=args.directions, turns=args.turns, lead_arc_deg=args.lead_arc_deg,
            tuning_feed_m_per_min=None if args.tuning_feed is None else args.tuning_feed / 1000.0,
            out_dir=out, figures=not args.no_figures, x_scenario=args.x_scenario,
            y_scenario=args.y_scenario, learned=args.learned)
        base = load_circle_scenarios(args.x_scenario, args.y_scenario)
        if args.graph:
            from qg_stack.xy_graph import CircleGraphRunner
            runner = options.runner = CircleGraphRunner(out / 'graph',
                                                        composed=not args.processes)
            say(f'through the XY node graph on ROS_DOMAIN_ID={runner.group.domain_id}: bags '
                f'and logs in {out / "graph"}')
        say(f'qg circle test: R = {args.radius_mm:g} mm, feeds {args.feeds} mm/min '
            f'(check {args.check_feeds or []}), {" and ".join(args.directions)}, '
            f'{args.turns} turn(s); output in {out}')
        summary = run_study(options, base=base, log=say)
    except QgError as exc:
        sys.stderr.write(f'error: {one_line(exc)}\n')
        return EXIT_USER_ERROR
    finally:
        if runner is not None:
            runner.close()
    print_summary(summary)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=1) + '\n')
        print(f'summary: {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
