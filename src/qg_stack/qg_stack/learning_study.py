"""Why one step cannot cancel the lobe of a plant unlike its model, and what learning does (issue 26).

    python scripts/learning_study.py [--figure PNG] [--json PATH]

In process (qg_stack.closed_loop, the graph's cores), on the experiment stand-in with the
friction table identified on it, as run_stack's default flow does:

* the conventional case's error e_c at its reversals, mirrored and averaged, against
  e_p = e_c + g_s e_us(tau - tau_s) of eq. (4) for three single steps: the paper's (relaxation
  ``cutoff``: e_c after a cut-off ignored), the largest bound (11) allows (relaxation
  ``inverse``: the inverse response as small as a glitch no larger permits) and the best step
  of any size and time in least squares over the window (no bound); none has the lobe's shape;
* the rounds of the learned correction (qg_tuner.learning) from the paper's step, measured;
* the currents injected: the step alone and the step with the correction.

Prints the table of the single steps (predicted by eq. (4) and measured) and of the rounds;
``--figure`` draws the three panels, ``--json`` writes the numbers (the site's results page
renders them).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

__all__ = ['StepVariant', 'best_single_step', 'study', 'main']

EVALUATED_REVERSAL_S = 1.5


@dataclass(frozen=True)
class StepVariant:
    """One single step of the study: how it was chosen, (tau_s [s], g_s [A]), the predicted
    e_p of eq. (4) (mirrored, on the tuning's grid [m]) and the measured metrics at 1.5 s."""

    name: str
    how: str
    tau_s: float
    g_s_a: float
    predicted_m: Optional[np.ndarray]     # None: not predicted (a step of measured rounds)
    glitch_m: float = float('nan')
    inverse_m: float = float('nan')


def best_single_step(e_c_m: np.ndarray, e_us: np.ndarray, sample_period_s: float):
    """(tau_s [s], g_s [A], e_p [m]) of the single step that minimises sum e_p^2 over the window
    (closed form in g_s for each tau_s on the grid: g = -<e_c, s> / <s, s>, s the shifted e_us)."""
    best = None
    n = e_c_m.size
    for k in range(n - 1):
        shifted = np.zeros(n)
        shifted[k:] = e_us[:n - k]
        power = float(shifted @ shifted)
        if power <= 0.0:
            continue
        g = -float(e_c_m @ shifted) / power
        e_p = e_c_m + g * shifted
        cost = float(e_p @ e_p)
        if best is None or cost < best[0]:
            best = (cost, k * sample_period_s, g, e_p)
    return best[1], best[2], best[3]


def _metrics_at(recording, sample_period_s: float):
    from qg_tuner.evaluation import reversal_metrics
    return next(m for m in reversal_metrics(recording, sample_period_s)
                if abs(m.t_s - EVALUATED_REVERSAL_S) < 0.5 * sample_period_s)


def identified_friction_table(scenario):
    """The table identified on the scenario's own stage (run_stack's default flow, in
    process): its identification motion in mode none, then identify_friction."""
    from qg_controller.friction_table import FrictionTable
    from qg_tuner.friction_identification import (
        IdentificationModel,
        IdentificationOptions,
        identification_motion,
        identify_friction,
        recording_from_samples,
    )

    from .closed_loop import simulate
    run = simulate(identification_motion(scenario).apply(scenario), 'none')
    k = np.arange(run.t_s.size)
    result = identify_friction(
        recording_from_samples(k, run.position_m, k, run.current_total_a,
                               scenario.sample_period_s, source='identification run'),
        IdentificationModel.from_scenario(scenario), IdentificationOptions())
    return FrictionTable(result.displacement_m, result.torque_nm)


def study(scenario_path: Optional[Path] = None, say=lambda line: None) -> Dict[str, object]:
    """The study's numbers and recordings (module docstring)."""
    from qg_common.scenario import load_scenario, scenario_directory
    from qg_controller.design import design_from_scenario
    from qg_controller.step_injection import StepInjection, StepInjectionSet
    from qg_tuner.learning import learn_correction
    from qg_tuner.tune_recording import TuneOptions, loop_from_scenario, tune_recording

    from .closed_loop import simulate
    from .sweep import injections_of

    scenario = load_scenario(scenario_path or scenario_directory() / 'experiment.yaml')
    ts = scenario.sample_period_s
    say(f'{scenario.name}: identifying the friction table on the stage (in process)')
    table = identified_friction_table(scenario)
    conventional = simulate(scenario, 'conventional', friction_table=table)
    conv = _metrics_at(conventional, ts)

    def measured(step: StepInjectionSet, correction=None):
        return simulate(scenario, 'proposed', step_injections=step, friction_table=table,
                        learned_correction=correction)

    variants: List[StepVariant] = []
    reports = {}
    for relaxation, name, how in (
            ('cutoff', "paper's step", 'Fig. 8, e_c after a cut-off ignored (the paper, V-B)'),
            ('inverse', 'bound (11)', 'the smallest inverse response bound (11) allows')):
        reports[relaxation] = report = tune_recording(conventional, loop_from_scenario(scenario),
                                                      TuneOptions(relaxation=relaxation))
        r = report.results[-1]
        m = _metrics_at(measured(injections_of(report)), ts)
        variants.append(StepVariant(name, how, r.tau_s, r.g_s_a, r.e_p_mirrored_m,
                                    m.glitch_m, m.inverse_peak_m))
    paper_step = injections_of(reports['cutoff'])
    paper_run = measured(paper_step)
    cutoff = reports['cutoff'].results[-1]
    e_c = cutoff.e_c_mirrored_m
    tau_ls, g_ls, e_p_ls = best_single_step(e_c, cutoff.e_us_m_per_a, ts)
    ls_step = StepInjection(tau_ls, g_ls)
    m = _metrics_at(measured(StepInjectionSet(ls_step, ls_step)), ts)
    variants.append(StepVariant('least squares', 'the best single step of any size and time, '
                                'no bound', tau_ls, g_ls, e_p_ls, m.glitch_m, m.inverse_peak_m))

    say('the re-tuning loop from the paper\'s step (qg_tuner.retune, relaxation inverse, as '
        'the sweep)')
    from qg_tuner.retune import retune_loop
    loop = retune_loop(measured, conventional, reports['cutoff'].results,
                       design_from_scenario(scenario), scenario.nominal_model, ts,
                       relaxation='inverse', noise_floor_m=scenario.plant.encoder_resolution_m)
    best_step = loop.best.steps[-1].injection
    at = next(m for m in loop.best.metrics if abs(m.t_s - EVALUATED_REVERSAL_S) < 0.5 * ts)
    variants.append(StepVariant('re-tuned step', f're-tuned on the measured e_p, '
                                f'{loop.rounds_used} round(s) kept ({loop.stop_reason})',
                                best_step.tau_s, best_step.g_s_a,
                                None, at.glitch_m, at.inverse_peak_m))

    say('learning a correction over repeats from the paper\'s step (qg_tuner.learning)')
    result = learn_correction(lambda c: (measured(paper_step, c),) * 2, paper_run, paper_run,
                              conventional, design_from_scenario(scenario),
                              scenario.nominal_model, ts, scenario.controller.current_limit_a,
                              say=lambda line: say(f'  {line}'))
    say('the sweep\'s hardest rows (qg_stack.sweep.run_case), every method')
    rows = sweep_rows()
    return {'scenario': scenario, 'conventional': conventional, 'conv': conv, 'e_c': e_c,
            'sweep_rows': rows,
            'cutoff': cutoff, 'variants': variants, 'learning': result,
            'tau_grid_s': cutoff.tau_grid_s, 'cutoff_s': _cutoff_s(cutoff.relaxation)}


SWEEP_ROWS = (('J/J_n', '1.5'), ('J/J_n', '1.1'), ('f_ar [Hz]', '150'), ('f_ar [Hz]', '300'))


def sweep_rows(selected=SWEEP_ROWS):
    """The sweep's rows of ``selected`` (parameter, label), as ``scripts/sweep.py`` runs them
    (its default base scenario, re-tuning above 20 %, relaxation inverse)."""
    import yaml

    from qg_common.scenario import default_scenario_path

    from .sweep import mismatches, run_case
    base = yaml.safe_load(default_scenario_path().read_text())
    chosen = [m for key in selected for m in mismatches(base, quick=False)
              if (m.parameter, m.label) == key]
    return [run_case(base, m, retune_above=20.0, retune_relaxation='inverse') for m in chosen]


def _method(inverse_m: float, glitch_m: float, cut_pct: float, glitch_change_pct: float,
            runs) -> dict:
    return {'inverse_um': inverse_m * 1e6, 'glitch_um': glitch_m * 1e6, 'runs': runs,
            'inverse_cut_pct': cut_pct, 'glitch_change_pct': glitch_change_pct}


def _row_methods(r) -> dict:
    """One sweep row: each method's inverse, cut, glitch change and runs after the
    conventional run (NaN-free: a method not run is left out)."""
    methods = {"paper's step": _method(r.prop_inverse, r.prop_glitch, r.reduction,
                                       r.glitch_change, 1)}
    if r.rounds is not None:
        methods['re-tuned step'] = _method(r.final_inverse, r.final_glitch, r.final_reduction,
                                           r.final_glitch_change, 1 + r.rounds)
    if np.isfinite(r.offset_inverse):
        methods['time offset'] = _method(r.offset_inverse, r.offset_glitch,
                                         r.reduction_of(r.offset_inverse),
                                         r.glitch_change_of(r.offset_glitch), None)
    if r.learned_runs is not None:
        methods['learned correction'] = _method(r.learned_inverse, r.learned_glitch,
                                                r.learned_reduction, r.learned_glitch_change,
                                                1 + r.learned_runs)
    out = {'parameter': r.mismatch.parameter, 'value': r.mismatch.label,
           'conventional': {'glitch_um': r.conv_glitch * 1e6, 'inverse_um': r.conv_inverse * 1e6},
           'methods': methods}
    if r.learned_runs is None:
        out['learned_left_out'] = r.learned_note
    return out


def _cutoff_s(relaxation: str) -> Optional[float]:
    """The cut-off [s] of a relaxation 'cutoff 0.012 s', else None."""
    words = relaxation.split()
    return float(words[1]) if len(words) > 1 and words[0] == 'cutoff' else None


def summary(data: Dict[str, object]) -> Dict[str, object]:
    """The study's numbers as JSON (um, ms, A)."""
    conv, ts = data['conv'], data['scenario'].sample_period_s
    learning = data['learning']
    return {
        'scenario': data['scenario'].name, 'reversal_s': EVALUATED_REVERSAL_S,
        'conventional': {'glitch_um': conv.glitch_m * 1e6, 'inverse_um': conv.inverse_peak_m * 1e6},
        'cutoff_s': data['cutoff_s'],
        'single_steps': [{
            'name': v.name, 'how': v.how, 'tau_ms': v.tau_s * 1e3, 'g_s_a': v.g_s_a,
            'predicted_inverse_um': None if v.predicted_m is None else max(
                float(v.predicted_m[int(round(v.tau_s / ts)):].max()), 0.0) * 1e6,
            'glitch_um': v.glitch_m * 1e6, 'inverse_um': v.inverse_m * 1e6} for v in data['variants']],
        'sweep_rows': [_row_methods(r) for r in data['sweep_rows']],
        'learning': learning.as_json(),
    }


def figure(data: Dict[str, object], path: Path) -> Path:
    """The three panels of the module docstring."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from qg_tuner.cases import STYLES

    scenario = data['scenario']
    ts = scenario.sample_period_s
    tau_ms = data['tau_grid_s'] * 1e3
    end = tau_ms <= 80.0
    fig, axes = plt.subplots(3, 1, figsize=(9, 11), sharex=True)
    ax = axes[0]
    ax.plot(tau_ms[end], data['e_c'][end] * 1e6, drawstyle='steps-post',
            **dict(STYLES['conventional'], label='e_c: conventional (measured, mirrored mean)'))
    colours = ('tab:blue', 'tab:green', 'tab:purple')
    for v, colour in zip([v for v in data['variants'] if v.predicted_m is not None], colours):
        ax.plot(tau_ms[end], v.predicted_m[end] * 1e6, color=colour, drawstyle='steps-post',
                label=f'e_p, {v.name}: {v.g_s_a:.3f} A at {v.tau_s * 1e3:.0f} ms '
                      f'(measured inverse {v.inverse_m * 1e6:.2f} um)')
    cut = data['cutoff_s']
    if cut:
        ax.axvline(cut * 1e3, color='0.5', linestyle=':', linewidth=0.8)
        ax.annotate(' cut-off of the paper\'s relaxation', (cut * 1e3, ax.get_ylim()[1]),
                    fontsize=8, va='top')
    ax.axhline(-data['conv'].glitch_m * 1e6, color='0.6', linestyle=':', linewidth=0.8)
    ax.axhline(0.0, color='0.6', linewidth=0.8)
    ax.set_title('(a) One step has the shape of e_us; the lobe of this plant has not '
                 '(eq. (4), predicted)', fontsize=10)
    ax.set_ylabel('error, paper frame [um]')
    ax.legend(fontsize=7, loc='lower right')

    ax = axes[1]
    learning = data['learning']
    k0 = int(round(EVALUATED_REVERSAL_S / ts))
    n = int(end.sum())

    def mirrored(recording):
        d = int(recording.reversal_direction[k0])
        return -d * recording.error_m[k0:k0 + n] * 1e6
    ax.plot(tau_ms[end], mirrored(data['conventional']), drawstyle='steps-post',
            **STYLES['conventional'])
    shades = plt.cm.Oranges(np.linspace(0.4, 1.0, max(len(learning.rounds) - 1, 1)))
    for r in learning.rounds:
        style = (dict(STYLES['proposed']) if r.index == 0 else
                 dict(color=shades[r.index - 1], linewidth=1.2,
                      label=f'learned, round {r.index}'))
        ax.plot(tau_ms[end], mirrored(r.result), drawstyle='steps-post', **style)
    ax.axhline(0.0, color='0.6', linewidth=0.8)
    ax.set_title(f'(b) Measured at {EVALUATED_REVERSAL_S:g} s: the correction learned over '
                 'repeats (qg_tuner.learning)', fontsize=10)
    ax.set_ylabel('error, paper frame [um]')
    ax.legend(fontsize=7, loc='lower right')

    ax = axes[2]
    best = learning.best

    def injected(recording):
        d = int(recording.reversal_direction[k0])
        return -d * recording.current_step_injection_a[k0:k0 + n]
    ax.plot(tau_ms[end], injected(learning.rounds[0].result), drawstyle='steps-post',
            **STYLES['proposed'])
    ax.plot(tau_ms[end], injected(best.result), drawstyle='steps-post', color='tab:orange',
            label=f'step + learned correction (round {best.index})')
    ax.axhline(0.0, color='0.6', linewidth=0.8)
    ax.set_title('(c) The current injected after the reversal, paper sign', fontsize=10)
    ax.set_ylabel('current [A]')
    ax.set_xlabel('time after the reversal of the reference tau [ms]')
    ax.legend(fontsize=7)
    for a in axes:
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--scenario', type=Path, default=None,
                   help='scenario file (default: the experiment stand-in)')
    p.add_argument('--figure', type=Path, default=None, help='draw the three panels here (PNG)')
    p.add_argument('--json', type=Path, default=None, help='write the numbers here')
    args = p.parse_args(argv)
    import time

    from qg_common.errors import QgError, one_line
    started = time.monotonic()
    try:
        data = study(args.scenario, say=print)
    except QgError as exc:           # a scenario the step already serves: no learning
        print(f'error: {one_line(exc)}', file=sys.stderr)
        return 2
    out = summary(data)
    out['wall_time_s'] = time.monotonic() - started
    conv = out['conventional']
    print(f'\nreversal at {EVALUATED_REVERSAL_S:g} s: conventional glitch {conv["glitch_um"]:.4f} um, '
          f'inverse {conv["inverse_um"]:.4f} um')
    print(f'{"single step":<16}{"tau_s":>7}{"g_s":>8}{"e_p inverse":>12}{"glitch":>9}{"inverse":>9}'
          f'\n{"":<16}{"[ms]":>7}{"[A]":>8}{"pred. [um]":>12}{"[um]":>9}{"[um]":>9}')
    for v in out['single_steps']:
        predicted = v['predicted_inverse_um']
        print(f'{v["name"]:<16}{v["tau_ms"]:>7.0f}{v["g_s_a"]:>8.4f}'
              f'{"-" if predicted is None else f"{predicted:.4f}":>12}'
              f'{v["glitch_um"]:>9.4f}{v["inverse_um"]:>9.4f}')
    for r in out['learning']['rounds']:
        m = next(x for x in r['reversals'] if abs(x['t_s'] - EVALUATED_REVERSAL_S) < 1e-6)
        print(f'learned round {r["round"]}: glitch {m["glitch_um"]:.4f} um, inverse '
              f'{m["inverse_peak_um"]:.4f} um, RMS {r["rms_um"]:.4f} um, peak '
              f'{r["peak_current_a"]:.3f} A')
    print('\nthe sweep\'s hardest rows: inverse left [um] (cut %, glitch change %, runs after '
          'the conventional one)')
    for row in out['sweep_rows']:
        cells = '; '.join(f'{name} {m["inverse_um"]:.3f} ({m["inverse_cut_pct"]:.0f} %, '
                          f'{m["glitch_change_pct"]:+.1f} %, {m["runs"] or "-"})'
                          for name, m in row['methods'].items())
        print(f'  {row["parameter"]} = {row["value"]}: conventional '
              f'{row["conventional"]["inverse_um"]:.3f}; {cells}')
    if args.figure:
        print(f'figure: {figure(data, args.figure)}')
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + '\n')
        print(f'numbers: {args.json}')
    return 0
