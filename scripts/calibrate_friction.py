#!/usr/bin/env python3
"""Search the pre-rolling curve (d_pr, n) so that the paper's procedure reproduces Section V-A.

    python scripts/calibrate_friction.py [--d-pr-um 6,8,10,12] [--n 1.5,2,3,4]

For each (d_pr, n): the default scenario with that branch T = -Tc + 2 Tc (1 - (1 - d/d_pr)^n)
as plant and table (no modelling error), one cycle in process (qg_stack.closed_loop.simulate,
mode conventional), then the tuner's defaults (qg_tuner.tune_recording: eq. (10) over the inverse
lobe, relaxation cutoff, noise floor one encoder count, the rounding interval) on e_c of the
0.5 s reversal. Prints tau_s - 0.5 s [ms] and g_s [A] beside the paper's 9 ms and 0.1379 A.
The default scenario's curve (d_pr = 10 um, n = 7.5) was chosen from this grid.
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import qg_env  # noqa: E402

if __name__ == '__main__':
    qg_env.ensure()

import argparse  # noqa: E402
import copy  # noqa: E402

import yaml  # noqa: E402

from qg_common.scenario import default_scenario_path, scenario_from_mapping  # noqa: E402
from qg_recording.axis_recording import AxisRecording  # noqa: E402
from qg_stack.closed_loop import simulate  # noqa: E402
from qg_tuner.tune_recording import loop_from_scenario, tune_recording  # noqa: E402


def scenario_with_curve(base: dict, d_pr_m: float, n: float, cycles: int = 1):
    """The scenario ``base`` with the branch (d_pr [m], n) as plant and table, ``cycles`` of
    the reference (one: the 0.5 s reversal only)."""
    data = copy.deepcopy(base)
    data['friction_model'].update(pre_rolling_displacement_m=d_pr_m, shape_exponent=n)
    data['plant'].pop('friction', None)
    data['controller'].pop('friction_table_file', None)   # the table made from friction_model
    data['reference']['cycles'] = cycles
    return scenario_from_mapping(data)


def tuned_pair(scenario):
    """The tuner's defaults (as ``python -m qg_tuner.cli``) on the in-process conventional run:
    the result for the reversal to -x (the 0.5 s one with one cycle)."""
    trace = simulate(scenario, 'conventional')
    axis = AxisRecording(t_s=trace.t_s, reference_m=trace.reference_m, error_m=trace.error_m,
                     position_m=trace.position_m)
    return tune_recording(axis, loop_from_scenario(scenario)).results[-1]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--d-pr-um', default='6,8,10,12,14')
    p.add_argument('--n', default='1.5,2,3,4,6')
    args = p.parse_args(argv)
    base = yaml.safe_load(default_scenario_path().read_text())
    print(f'{"d_pr [um]":>9} {"n":>5} {"tau_s [ms]":>10} {"g_s [A]":>8}  (paper 9 ms, 0.1379 A)')
    for d_um in [float(v) for v in args.d_pr_um.split(',')]:
        for n in [float(v) for v in args.n.split(',')]:
            try:
                r = tuned_pair(scenario_with_curve(base, d_um * 1e-6, n))
                print(f'{d_um:9.3g} {n:5.3g} {r.tau_s * 1e3:10.1f} {r.g_s_a:8.4f}'
                      f'{"  relaxed " + r.relaxation if r.relaxed else ""}', flush=True)
            except Exception as exc:  # noqa: BLE001 - a table of what each curve gives
                print(f'{d_um:9.3g} {n:5.3g}  failed: {exc}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
