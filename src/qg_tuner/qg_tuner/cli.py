"""qg tune: tune the injected step (tau_s, g_s) from a bag of the conventional compensation.

    python -m qg_tuner.cli BAG [--scenario FILE] [--output step_injection.yaml] [--dry-run]
    ros2 run qg_tuner tune BAG ...                       (where ros2 exists)

Reads /tracking_error from a rosbag2 bag (MCAP or sqlite3; from qg's recorder, from
``ros2 bag record`` or from rosbags' Writer), tunes each reversal direction by the procedure
of Fig. 8 (qg_tuner.tuning), prints a table, writes a ROS parameter file the controller loads
(``--ros-args --params-file FILE``) and publishes the result on /step_injection (transient
local), so a running controller applies it at once. ``--dry-run`` publishes nothing.

Exit codes: 0 done; 2 a bad bag, scenario or option (one line on stderr, nothing published);
4 ``--require-subscriber`` and fewer than ``--min-subscribers`` subscribed in time.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Dict, List, Optional, Sequence

from qg_controller.design import design_from_scenario
from qg_common.errors import QgError, one_line
from qg_common.scenario import Scenario, load_scenario

from .bag import BagError, TrackingErrorTrace, read_tracking_error
from .step_response import STEP_MODELS
from .tuning import RELAXATIONS, TuningError, TuningResult, fill_short_gaps, tune_trace

__all__ = ['tune_bag', 'parameter_file_text', 'result_table', 'results_as_dicts', 'main']

DIRECTION_NAMES = {1: 'to_positive', -1: 'to_negative'}
EXIT_BAD_INPUT = 2
EXIT_NO_SUBSCRIBER = 4


def tune_bag(bag: Path, scenario: Scenario, *, topic: str = '/tracking_error',
             step_model: str = 'continuous', relaxation: str = 'cutoff',
             glitch_tolerance: float = 0.05, noise_floor_m: Optional[float] = None,
             window_s: Optional[float] = None, max_gap_samples: int = 3,
             report=print) -> Dict[int, TuningResult]:
    """Read the bag's tracking error and tune every reversal direction it holds.

    noise_floor_m None: the scenario's encoder resolution (an error below one count is no
    inverse response). Gaps of up to max_gap_samples missing steps (a real-time recording)
    are filled by interpolation and reported. Raises BagError or TuningError (one line).
    """
    trace: TrackingErrorTrace = read_tracking_error(bag, topic)
    if trace.modes and set(trace.modes) != {'conventional'}:
        raise TuningError(f'{bag}: the tuner needs e_c of the conventional compensation, the bag '
                          f'holds mode(s) {", ".join(sorted(set(trace.modes)))}')
    floor = scenario.plant.encoder_resolution_m if noise_floor_m is None else noise_floor_m
    dense = fill_short_gaps(trace.step, trace.time_since_reversal_s, trace.error_m,
                            trace.reversal_direction, trace.t_s, scenario.sample_period_s,
                            max_gap_samples)
    if dense.n_filled or dense.n_gaps_left:
        report(f'{dense.n_filled} missing sample(s) filled by interpolation; '
               f'{dense.n_gaps_left} longer gap(s) left (their reversal windows are not used)')
    return tune_trace(dense.tau, dense.e, dense.direction,
                      design_from_scenario(scenario), scenario.nominal_model,
                      scenario.sample_period_s, t=dense.t, window_s=window_s,
                      step_model=step_model, relaxation=relaxation,
                      glitch_tolerance=glitch_tolerance, noise_floor_m=floor)


def results_as_dicts(results: Dict[int, TuningResult]) -> List[dict]:
    """Plain numbers per direction (for JSON and the parameter file's comments)."""
    rows = []
    for direction in sorted(results, reverse=True):
        r = results[direction]
        rows.append({
            'direction': direction, 'tau_q_s': r.tau_q_s, 'e_q_m': r.e_q_m, 'tau_i_s': r.tau_i_s,
            'tau_s': r.tau_s, 'g_s_a': r.g_s_a, 'relaxed': r.relaxed, 'relaxation': r.relaxation,
            'method': r.method, 'predicted_error_min_m': float(r.e_p_m.min()),
            'predicted_error_max_m': float(r.e_p_m.max()), 'n_reversals': r.n_reversals,
        })
    return rows


def result_table(results: Dict[int, TuningResult]) -> str:
    header = (f'{"reversal":<12}{"tau_q":>8}{"e_q":>10}{"tau_i":>8}{"tau_s":>8}{"g_s":>10}'
              f'{"e_p min":>10}{"e_p max":>10}  relaxed')
    units = f'{"":<12}{"[ms]":>8}{"[um]":>10}{"[ms]":>8}{"[ms]":>8}{"[A]":>10}{"[um]":>10}{"[um]":>10}'
    lines = [header, units]
    for row in results_as_dicts(results):
        name = ('+ to -' if row['direction'] < 0 else '- to +') + f' (x{row["n_reversals"]})'
        relaxed = row['relaxation'] if row['relaxed'] else 'no'
        lines.append(
            f'{name:<12}{row["tau_q_s"] * 1e3:>8.0f}'
            f'{row["e_q_m"] * 1e6:>10.4f}{row["tau_i_s"] * 1e3:>8.0f}{row["tau_s"] * 1e3:>8.0f}'
            f'{row["g_s_a"]:>10.5f}{row["predicted_error_min_m"] * 1e6:>10.4f}'
            f'{row["predicted_error_max_m"] * 1e6:>10.4f}  {relaxed}')
    return '\n'.join(lines)


def parameter_file_text(results: Dict[int, TuningResult], source: str) -> str:
    """A ROS 2 parameter file for the controller node (mode proposed + the tuned steps)."""
    lines = [f'# Step injection tuned by qg_tuner from {source}',
             '# load with: --ros-args --params-file THIS_FILE', 'controller:',
             '  ros__parameters:', '    mode: proposed', '    step_injection:']
    for direction, name in DIRECTION_NAMES.items():
        if direction not in results:
            continue
        r = results[direction]
        lines += [f'      {name}:  # {r.method}; relaxation: {r.relaxation}',
                  f'        tau_s: {r.tau_s!r}', f'        g_s_a: {r.g_s_a!r}']
    return '\n'.join(lines) + '\n'


def publish(results: Dict[int, TuningResult], source: str, wait_s: float,
            require_subscriber: bool, min_subscribers: int = 1) -> int:
    """Publish on /step_injection (transient local) and wait until it is acknowledged."""
    import rclpy
    from qg_msgs.msg import StepInjection, StepInjectionSet

    from qg_common.qos import latched_qos
    from qg_common.topics import STEP_INJECTION_TOPIC

    rclpy.init()
    node = rclpy.create_node('tuner')
    try:
        pub = node.create_publisher(StepInjectionSet, STEP_INJECTION_TOPIC, latched_qos())
        msg = StepInjectionSet()
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.source = source
        for direction, r in sorted(results.items()):
            msg.injections.append(StepInjection(
                reversal_direction=direction, tau_s=float(r.tau_s), g_s_a=float(r.g_s_a),
                relaxed=bool(r.relaxed), method=f'{r.method}; relaxation: {r.relaxation}',
                predicted_error_min_m=float(r.e_p_m.min()),
                predicted_error_max_m=float(r.e_p_m.max())))
        deadline = time.monotonic() + wait_s
        while pub.get_subscription_count() < min_subscribers and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        subscribers = pub.get_subscription_count()
        pub.publish(msg)
        if subscribers >= min_subscribers:
            pub.wait_for_all_acked(rclpy.duration.Duration(seconds=max(wait_s, 1.0)))
            print(f'published on {STEP_INJECTION_TOPIC} to {subscribers} subscriber(s)')
            return 0
        print(f'{subscribers} of {min_subscribers} subscriber(s) on {STEP_INJECTION_TOPIC} within '
              f'{wait_s:g} s: perhaps nothing applied live (load the parameter file instead)',
              file=sys.stderr)
        return EXIT_NO_SUBSCRIBER if require_subscriber else 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='qg-tune', description='Tune the injected step (tau_s, g_s) of Section IV from a '
        'bag of the conventional compensation, and hand it to the controller.')
    p.add_argument('bag', type=Path, help='rosbag2 folder (or its .mcap / .db3 file)')
    p.add_argument('--scenario', default='', help='scenario file (default: the default scenario)')
    p.add_argument('--topic', default='/tracking_error')
    p.add_argument('--output', type=Path, default=Path('step_injection.yaml'),
                   help='ROS parameter file to write for the controller')
    p.add_argument('--json', type=Path, help='also write the result as JSON')
    p.add_argument('--step-model', choices=STEP_MODELS, default='continuous',
                   help='e_us by eq. (9) (continuous) or by the sampled closed loop')
    p.add_argument('--relaxation', choices=RELAXATIONS, default='cutoff',
                   help='what to relax when (10)-(12) has no solution (Section V-B)')
    p.add_argument('--glitch-tolerance', type=float, default=0.05,
                   help="relative glitch growth allowed by --relaxation glitch")
    p.add_argument('--noise-floor-m', type=float, default=None,
                   help='error that counts as none (default: the encoder resolution)')
    p.add_argument('--window-s', type=float, default=None, help='window after each reversal')
    p.add_argument('--max-gap-samples', type=int, default=3,
                   help='fill gaps of up to this many missing samples by interpolation')
    p.add_argument('--dry-run', action='store_true', help='publish nothing')
    p.add_argument('--wait-s', type=float, default=5.0,
                   help='how long to wait for a controller to subscribe')
    p.add_argument('--require-subscriber', action='store_true',
                   help='exit 4 when fewer than --min-subscribers subscribed in time')
    p.add_argument('--min-subscribers', type=int, default=1,
                   help='subscribers to wait for (a controller, and a recorder if one runs)')
    return p


def main(argv: Optional[Sequence[str]] = None) -> None:
    args = _parser().parse_args(argv)
    for name in ('glitch_tolerance', 'noise_floor_m', 'window_s', 'wait_s'):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value >= 0.0):
            print(f'error: --{name.replace("_", "-")} must be a finite number >= 0', file=sys.stderr)
            sys.exit(EXIT_BAD_INPUT)
    try:
        scenario = load_scenario(args.scenario or None)
        results = tune_bag(args.bag, scenario, topic=args.topic, step_model=args.step_model,
                           relaxation=args.relaxation, glitch_tolerance=args.glitch_tolerance,
                           noise_floor_m=args.noise_floor_m, window_s=args.window_s,
                           max_gap_samples=max(0, args.max_gap_samples))
    except QgError as exc:   # a bad bag, scenario, design or tuning: the user's to fix
        print(f'error: {one_line(exc)}', file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    print(f'tuned from {args.bag} (scenario "{scenario.name}", e_us model {args.step_model})')
    print(result_table(results))
    source = str(args.bag)
    try:
        args.output.write_text(parameter_file_text(results, source))
        if args.json:
            args.json.write_text(json.dumps(results_as_dicts(results), indent=2) + '\n')
    except OSError as exc:
        print(f'error: cannot write the result: {exc}', file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    print(f'parameter file: {args.output}')
    if args.dry_run:
        print('dry run: nothing published')
        sys.exit(0)
    sys.exit(publish(results, source, args.wait_s, args.require_subscriber,
                     max(1, args.min_subscribers)))


if __name__ == '__main__':
    main()
