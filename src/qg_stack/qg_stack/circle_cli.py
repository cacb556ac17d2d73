"""The command line of ``scripts/circle_test.py`` (the circular test, ISO 230-4): its parser
and its printout; the study itself is ``qg_stack.circle_study``.

The script stays an entry point (the set-up check, then ``main``), as run_stack's and
sweep's do: what a user types is parsed here, where the docs' reference reads it
(``qg_stack.circle_cli:parser``).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Optional, Sequence

__all__ = ['DESCRIPTION', 'parser', 'parse_args', 'print_summary']

DESCRIPTION = 'A circular test (ISO 230-4) of the friction compensations, both axes in process.'


def parser() -> argparse.ArgumentParser:
    """circle_test.py's command line."""
    from .circle_study import (
        DEFAULT_FEEDS_M_PER_MIN,
        DEFAULT_LEAD_ARC_DEG,
        DEFAULT_RADIUS_M,
        DIRECTIONS,
    )
    p = argparse.ArgumentParser(prog='circle_test.py', description=DESCRIPTION)
    p.add_argument('--feeds', type=float, nargs='+', metavar='MM_MIN',
                   default=[f * 1000.0 for f in DEFAULT_FEEDS_M_PER_MIN],
                   help='feeds to tune and test [mm/min] (default: %(default)s)')
    p.add_argument('--check-feeds', type=float, nargs='*', metavar='MM_MIN',
                   default=[2500.0, 3500.0],
                   help='feeds tested but not tuned: the table interpolates (default: %(default)s)')
    p.add_argument('--radius-mm', type=float, default=DEFAULT_RADIUS_M * 1e3,
                   help='circle radius [mm] (default: %(default)s)')
    p.add_argument('--directions', nargs='+', choices=DIRECTIONS, default=list(DIRECTIONS))
    p.add_argument('--turns', type=int, default=2,
                   help='whole turns, ramps included (default: %(default)s)')
    p.add_argument('--lead-arc-deg', type=float, default=DEFAULT_LEAD_ARC_DEG,
                   help='arc of the lead-in and lead-out ramps (default: %(default)s)')
    p.add_argument('--tuning-feed', type=float, metavar='MM_MIN', default=None,
                   help='feed whose step proposed uses (default: the middle --feeds)')
    p.add_argument('--out', type=Path, default=None,
                   help='folder for tables and figures (default: runs/circle/<time>)')
    p.add_argument('--json', type=Path, default=None, help='write the summary here')
    p.add_argument('--no-figures', action='store_true', help='no plots (faster)')
    p.add_argument('--quick', action='store_true',
                   help='ccw only, no check feeds, no figures, no learned case (a test run, '
                        '~15 s)')
    p.add_argument('--x-scenario', default=None, help='X axis scenario (default: circle_x.yaml)')
    p.add_argument('--y-scenario', default=None, help='Y axis scenario (default: circle_y.yaml)')
    p.add_argument('--quiet', action='store_true', help='no progress lines')
    p.add_argument('--graph', action='store_true',
                   help='run every case through the XY node graph (its nodes in one process, '
                        'one bag per run; seconds per run): e.g. --graph --feeds 3000 '
                        '--check-feeds --directions ccw')
    p.add_argument('--processes', action='store_true',
                   help='with --graph: each node its own process (five instead of one; the same '
                        'topics, bags and numbers)')
    return p


def parse_args(argv: Optional[Sequence[str]] = None) -> argparse.Namespace:
    """The options; --quick: ccw only, no check feeds, no figures, and no learned case (its
    eight repeats per tuned feed and axis would be most of a quick run)."""
    args = parser().parse_args(argv)
    args.learned = not args.quick
    if args.quick:
        args.directions, args.check_feeds, args.no_figures = ['ccw'], [], True
    return args


def print_summary(summary: dict) -> None:
    """The table, the tuned steps and offsets, the files written and the wall time."""
    from .circle_study import format_table
    print()
    print(format_table(summary))
    print()
    print(f'Tuned steps (tuning feed {summary["tuning_feed_mm_min"]:.0f} mm/min for '
          'proposed):')
    for row in summary['tuning_table']:
        print(f'  {row["axis"]} d={row["direction"]:+d} a={row["acceleration_m_s2"]:.4f} m/s^2: '
              f'tau_s = {row["tau_s"] * 1e3:.0f} ms, g_s = {row["g_s_a"]:.4f} A '
              f'(glitch {row["glitch_um"]:.3f} um, relaxation {row["relaxation"]})')
    print('Time offset (friction_table_time_offset_s) per axis: ' + ', '.join(
        f'{axis} {offset * 1e3:.4g} ms' for axis, offset in summary['time_offset_s'].items()))
    for axis, path in summary['table_files'].items():
        print(f'table {axis}: {path}')
    for path in summary['figures']:
        print(f'figure: {path}')
    limited = [(e['feed_mm_min'], e['direction'], c) for e in summary['feeds']
               for c, m in e['cases'].items()
               if any(m['axes'][a]['limited_samples'] for a in ('x', 'y'))]
    if limited:
        print(f'warning: the current limit cut the command in {len(limited)} run(s), e.g. '
              f'{limited[0]}: the feed is too high for the drive')
    print(f'wall time {summary["wall_time_s"]:.1f} s')
