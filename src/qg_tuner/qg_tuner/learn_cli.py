"""qg learn: the next round of a learned correction from a recorded run (qg_tuner.learning).

    python -m qg_tuner.learn_cli BAG --out NEXT.csv [--correction CURRENT.csv] [options]
    ros2 run qg_tuner learn BAG ...                      (where ros2 exists)

On a machine, a round of the learning is: run the motion with the controller in mode proposed
(the paper's step, and the correction of the last round if there is one), record
/tracking_error (qg's recorder or ``ros2 bag record``), then

    python -m qg_tuner.learn_cli BAG --correction CURRENT.csv --out NEXT.csv
    ros2 param set /controller learned_correction_file NEXT.csv

and run the motion again. BAG must be the run with CURRENT.csv applied (the update adds to it;
without --correction, the run with the step alone). The tool prints the run's glitch and
inverse response per reversal (with --conventional BAG, against the conventional run's) and
the RMS of the error it minimises; the loop is the scenario's (--scenario, default the
project's), as for the tuner. --half-period: the round over the whole half-period
(``qg_tuner.basis_learning``), for an error that lasts the window (the feedforward's inertia,
viscosity or friction level unlike the stage's); each call's update is on the nominal loop.
Stop when a round no longer lowers the RMS, or its glitch grows (``run_stack.py`` does these
rounds on the simulated stage: the case ``proposed_learned``).

Exit codes: 0 done; 2 a bad bag, correction file, scenario or option (one line ``error: ...``
on stderr, nothing written).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Callable, Optional, Sequence

from qg_common.errors import QgError, one_line
from qg_common.topics import TRACKING_ERROR_TOPIC, absolute_topic

from .basis_learning import half_period_update
from .errors import LearningError
from .learning import LearningOptions, error_response_matrix, learning_update, mirrored_windows

__all__ = ['main', 'run', 'parse_args']

EXIT_BAD_INPUT = 2
_DEFAULTS = LearningOptions()


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='python -m qg_tuner.learn_cli',
                                description=__doc__.split('\n\n')[0])
    p.add_argument('bag', type=Path, help='a recorded run in mode proposed (its /tracking_error)')
    p.add_argument('--out', type=Path, required=True, help='the next correction file (CSV)')
    p.add_argument('--correction', type=Path, default=None,
                   help='the correction file the recorded run used (default: none)')
    p.add_argument('--conventional', type=Path, default=None,
                   help='a recorded conventional run, to compare the glitch and inverse response')
    p.add_argument('--scenario', type=Path, default=None,
                   help='the scenario of the loop (default: the project\'s default)')
    p.add_argument('--namespace', default=None, help='the graph\'s namespace in the bag')
    p.add_argument('--regularization', type=float, default=_DEFAULTS.regularization,
                   help='rho over sigma_max(P)^2 (default %(default)g)')
    p.add_argument('--gain', type=float, default=_DEFAULTS.gain,
                   help='of the update, in (0, 1] (default %(default)g)')
    p.add_argument('--learn-window-s', type=float, default=_DEFAULTS.learn_window_s,
                   help='the waveform\'s length after a reversal [s] (default %(default)g)')
    p.add_argument('--observe-window-s', type=float, default=_DEFAULTS.observe_window_s,
                   help='the error minimised after a reversal [s] (default %(default)g)')
    p.add_argument('--half-period', action='store_true',
                   help='the round over the whole half-period (qg_tuner.basis_learning: the '
                        'feedforward\'s inertia, viscosity and friction level and the lobe; '
                        'what run_stack\'s learning does where the error lasts the window): '
                        'needs evenly spaced reversals and the reference recorded')
    p.add_argument('--json', type=Path, default=None, help='write what was measured here')
    return p


def parse_args(argv: Optional[Sequence[str]] = None) -> argparse.Namespace:
    return _parser().parse_args(argv)


def run(args: argparse.Namespace, say: Callable[[str], object] = print) -> int:
    """The round (module docstring); QgError (one line) for a bad input."""
    import numpy as np

    from qg_common.scenario import load_scenario
    from qg_controller.design import design_from_scenario
    from qg_controller.learned_correction import load_learned_correction, save_learned_correction
    from qg_recording.bag import read_tracking_error

    from .evaluation import reversal_metrics

    options = dataclasses.replace(_DEFAULTS, regularization=args.regularization, gain=args.gain,
                                  learn_window_s=args.learn_window_s,
                                  observe_window_s=args.observe_window_s)
    options.check()
    scenario = load_scenario(args.scenario)
    ts = scenario.sample_period_s
    topic = absolute_topic(TRACKING_ERROR_TOPIC, args.namespace)
    recording = read_tracking_error(args.bag, topic)
    modes = set(recording.modes or ())
    if modes and modes != {'proposed'}:
        raise QgError(f'{args.bag}: the controller ran in mode {", ".join(sorted(modes))}; a '
                      'correction is learned from a run in mode proposed')
    correction = load_learned_correction(args.correction) if args.correction else None
    if correction is not None:
        reason = correction.check(scenario.controller.current_limit_a, ts)
        if reason is not None:
            raise QgError(f'{args.correction}: {reason}')
    n_learn = max(int(round(options.learn_window_s / ts)), 1)
    n_observe = max(int(round(options.observe_window_s / ts)), 1)
    windows = mirrored_windows(recording, ts, n_observe)
    rms_m = float(np.sqrt(np.mean(np.concatenate(list(windows.values())) ** 2)))
    metrics = reversal_metrics(recording, ts)
    conventional = ({round(m.t_s, 6): m for m in reversal_metrics(
        read_tracking_error(args.conventional, topic), ts)} if args.conventional else {})
    say(f'{args.bag}: {len(metrics)} reversal(s); RMS of e over {n_observe} samples after '
        f'each: {rms_m * 1e9:.1f} nm')
    for m in metrics:
        line = (f'  {m.t_s:.3f} s ({m.direction:+d}): glitch {m.glitch_m * 1e9:.1f} nm, inverse '
                f'{m.inverse_peak_m * 1e9:.1f} nm')
        c = conventional.get(round(m.t_s, 6))
        if c is not None:
            line += (f' (conventional {c.glitch_m * 1e9:.1f} / {c.inverse_peak_m * 1e9:.1f} nm)')
        say(line)
    design = design_from_scenario(scenario)
    if args.half_period:
        try:
            learned = half_period_update(correction, recording, design, scenario.nominal_model,
                                         ts, scenario.controller.current_limit_a, options)
        except LearningError as exc:
            raise QgError(f'{args.bag}: {exc}') from None
    else:
        response = error_response_matrix(design, scenario.nominal_model, ts, n_learn, n_observe,
                                         options.step_model)
        learned = learning_update(correction, recording, response, ts,
                                  scenario.controller.current_limit_a, options)
    source = f'from {args.bag}' + (f' run with {args.correction}' if args.correction else '') \
        + (' over the half-period' if args.half_period else '')
    save_learned_correction(args.out, learned, comments=[
        f'learned by qg_tuner.learn_cli {source}', f'options: {dataclasses.asdict(options)}'])
    say(f'next correction: {args.out} (peak {learned.peak_a():.4g} A); apply it with: ros2 param '
        f'set /controller learned_correction_file {args.out.resolve()}')
    if args.json:
        args.json.write_text(json.dumps({
            'bag': str(args.bag), 'correction': str(args.correction) if args.correction else None,
            'out': str(args.out), 'rms_um': rms_m * 1e6, 'peak_current_a': learned.peak_a(),
            'half_period': args.half_period,
            'options': dataclasses.asdict(options),
            'reversals': [m.as_json() for m in metrics]}, indent=2) + '\n')
    return 0


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = parse_args(argv)
    try:
        return run(args)
    except (QgError, OSError) as exc:
        sys.stderr.write(f'error: {one_line(exc)}\n')
        return EXIT_BAD_INPUT


if __name__ == '__main__':
    sys.exit(main())
