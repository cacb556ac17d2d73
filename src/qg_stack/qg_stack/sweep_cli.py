"""Robustness of the proposed compensation to a plant that differs from the design model.

    python scripts/sweep.py [--out DIR] [--retune-above PCT] [--retune-relaxation R] [--quick]
                            [--no-learning] [--workers N | --serial] [--scheduler ADDRESS]
    python scripts/sweep.py --drift [--out DIR]

Every mismatch of ``qg_stack.sweep`` (no ROS), the table of ``qg_stack.sweep_report`` printed,
sweep.png and sweep.json saved in --out. The cases run in parallel on a Dask LocalCluster of
--workers processes (default: one per core); --scheduler ADDRESS runs them on that running
Dask cluster instead (``dask scheduler`` and ``dask worker ADDRESS``, in the qg environment on
every machine); --serial one after the other in this process. The rows are the same however
they ran. --drift runs the drift study instead (``qg_stack.sweep_drift``: a correction learned
on one plant and applied on a changed one, with and without one automatic re-learning round)
and writes drift.json in --out.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Optional, Sequence

import yaml

from qg_common.scenario import default_scenario_path

from .cluster import default_workers
from .sweep import run_sweep
from .sweep_report import figure, methods_table, offset_table, summary, table

__all__ = ['parse_args', 'main']


def parse_args(argv: Optional[Sequence[str]], default_out: Path) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--out', type=Path, default=default_out)
    parser.add_argument('--retune-above', type=float, default=20.0, metavar='PCT',
                        help='re-tune where the one-shot tuning leaves more than PCT %% of the '
                             'conventional inverse response (default 20)')
    parser.add_argument('--retune-relaxation', default='inverse',
                        choices=('cutoff', 'inverse', 'glitch'),
                        help="relaxation of the re-tuning rounds (default 'inverse': with "
                             "'cutoff' a round reproduces the one-shot step, see qg_stack.sweep)")
    parser.add_argument('--quick', action='store_true', help='every other value only')
    parser.add_argument('--no-learning', action='store_true',
                        help='no learned case (proposed_learned): the paper\'s step, its '
                             're-tuning and the time offset only; the learning\'s rounds are '
                             'most of the sweep\'s time')
    parser.add_argument('--drift', action='store_true',
                        help='the drift study instead: learn on a sweep row\'s plant, apply on '
                             'a changed one (T_c +-20 %%, D +-50 %%, J +20 %%), with and without '
                             'one automatic re-learning round; writes drift.json in --out '
                             '(qg_stack.sweep_drift)')
    where = parser.add_mutually_exclusive_group()
    where.add_argument('--workers', type=int, default=None, metavar='N',
                       help='processes of the local Dask cluster (default: one per core)')
    where.add_argument('--scheduler', default=None, metavar='ADDRESS',
                       help='a running Dask scheduler, e.g. tcp://host:8786')
    where.add_argument('--serial', action='store_true',
                       help='one case after the other in this process')
    args = parser.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        parser.error('--workers must be >= 1')
    return args


def drift(base: dict, out: Path, start: float) -> int:
    """The drift study (qg_stack.sweep_drift): its table printed, drift.json in ``out``."""
    from .sweep_drift import drift_rows
    rows = drift_rows(base, progress=lambda line: print(f'  {line}', file=sys.stderr,
                                                         flush=True))
    print(f'{"case":<16}{"change":<11}{"re-learning":<13}{"conventional":>13}{"left":>10}'
          f'{"cut":>8}{"glitch conv.":>14}{"left":>8}\n{"":<40}{"[um]":>13}{"[um]":>10}'
          f'{"[%]":>8}{"[um]":>14}{"[um]":>8}')
    for r in rows:
        cut = '-' if r['cut_pct'] is None else f'{r["cut_pct"]:.1f}'
        how = r['relearning'] + (' (kept)' if r['relearning_kept'] else
                                 ' (ran)' if r['relearned'] else '')
        print(f'{r["case"]:<16}{r["change"]:<11}{how:<13}{r["inverse_um_conventional"]:>13.4f}'
              f'{r["inverse_um_left"]:>10.4f}{cut:>8}{r["glitch_um_conventional"]:>14.4f}'
              f'{r["glitch_um_left"]:>8.4f}')
    out.mkdir(parents=True, exist_ok=True)
    (out / 'drift.json').write_text(json.dumps(rows, indent=1) + '\n')
    print(f'\n{len(rows)} rows in {time.perf_counter() - start:.0f} s; data {out / "drift.json"}')
    return 0


def main(argv: Optional[Sequence[str]] = None, runs_dir: Optional[Path] = None) -> int:
    """The sweep; results in --out, else ``runs_dir`` (default ./runs) / sweep."""
    args = parse_args(argv, (runs_dir or Path.cwd() / 'runs') / 'sweep')
    base = yaml.safe_load(default_scenario_path().read_text())
    start = time.perf_counter()
    if args.drift:
        return drift(base, args.out, start)
    rows = run_sweep(base, args.quick, args.retune_above, args.retune_relaxation,
                     progress=lambda case, row: print(
                         f'  {case.parameter} = {case.label}: {row.seconds:.1f} s',
                         file=sys.stderr, flush=True),
                     parallel=not args.serial, workers=args.workers, scheduler=args.scheduler,
                     learning=not args.no_learning)
    print(table(rows))
    print('\nGlitch / inverse response [um]: conventional, step, time offset, offset + step:\n'
          + offset_table(rows))
    print('\nThe methods side by side (inverse response left, its cut, the glitch\'s change, runs '
          'after the conventional one):\n' + methods_table(rows))
    args.out.mkdir(parents=True, exist_ok=True)
    figure(rows, args.out / 'sweep.png')
    (args.out / 'sweep.json').write_text(json.dumps(summary(rows), indent=1, default=float,
                                                    allow_nan=True) + '\n')
    where = ('serially' if args.serial else f'on {args.scheduler}' if args.scheduler
             else f'on {args.workers or default_workers()} local workers')
    print(f'\n{len(rows)} cases {where} in {time.perf_counter() - start:.0f} s '
          f'({sum(r.seconds for r in rows):.0f} s of case time); figure '
          f'{args.out / "sweep.png"}, data {args.out / "sweep.json"}')
    return 0
