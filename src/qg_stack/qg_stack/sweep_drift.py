"""Drift between learning and use: a correction learned on one plant, applied on another (issue 33).

Friction changes with temperature, lubrication and wear (T_c by +-20 % is ordinary), the
viscosity with the oil's temperature, the inertia with the workpiece. For each case of
``DRIFT_CASES`` (sweep rows where the learned correction does the work) the case table runs
in process on the row's plant as the sweep does (``qg_stack.sweep.run_case``'s runner): the
paper's step and the correction learned over repeats (``qg_tuner.learning``). Then, for each
change of ``DRIFT_CHANGES``, on the changed plant (the controller and its friction table as
they were):

* the conventional compensation (what the cut is measured against);
* the step and the correction as learned, unchanged (``relearned`` false);
* with automatic re-learning: where that run leaves more than the learning's own bound
  (``qg_tuner.learning.needs_learning``: 10 % of the conventional inverse response and the
  noise floor, or a larger glitch), one learning round from it over the half-period (the
  change acts all along the motion: ``qg_tuner.basis_learning``, the feedforward's inertia,
  viscosity and friction level and the lobe; ``relearned`` true), kept only where its peak
  error about the reversals (``peak_error_m``: the glitch or the inverse response, whichever
  is larger) is smaller than the correction's as learned (``relearning_kept``; else the
  row is the correction's as learned). Not the learning's own guard (a
  glitch no larger than the conventional one's): with T_c -20 % the table over-compensates
  and the conventional glitch is nearly nothing (0.13 um under a lobe of 6.6 um at J/J_n
  1.1), so that any round which takes the over-compensation away, and shows the friction's
  dip again, would be refused however much smaller its error.

``drift_rows`` returns the rows of drift.json (``python scripts/sweep.py --drift --out DIR``),
inverse responses at the sweep's evaluated reversal (1.5 s) [um].
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Callable, Dict, List, Sequence, Tuple

from qg_tuner.errors import LearningError
from qg_tuner.evaluation import reversal_metrics
from qg_tuner.learning import LearningRound, learn_correction, needs_learning
from qg_tuner.tuning import TuningError

__all__ = ['DRIFT_CASES', 'DRIFT_CHANGES', 'changed_mismatch', 'peak_error_m', 'drift_rows']

DRIFT_CASES: Tuple[Tuple[str, str], ...] = (('f_ar [Hz]', '300'), ('J/J_n', '1.1'),
                                            ('D/D_n', '0.8'))
# (name, what it scales: 'coulomb', 'viscosity' or 'inertia', the factor)
DRIFT_CHANGES: Tuple[Tuple[str, str, float], ...] = (
    ('T_c -20 %', 'coulomb', 0.8), ('T_c +20 %', 'coulomb', 1.2),
    ('D -50 %', 'viscosity', 0.5), ('D +50 %', 'viscosity', 1.5),
    ('J +20 %', 'inertia', 1.2))


def changed_mismatch(base: dict, mismatch, quantity: str, factor: float):
    """``mismatch`` (qg_stack.sweep.Mismatch) with one more change of its plant: Coulomb
    torque, viscosity or inertia (of both inertias of a two-inertia stage) times ``factor``."""
    plant = copy.deepcopy(mismatch.plant)
    nominal, friction = base['nominal_model'], base['friction_model']
    if quantity == 'coulomb':
        section = plant.setdefault('friction', {})
        tc = section.get('coulomb_torque_nm', friction['coulomb_torque_nm'])
        section['coulomb_torque_nm'] = factor * tc
        for key in ('coulomb_torque_positive_nm', 'coulomb_torque_negative_nm'):
            if key in section:
                section[key] *= factor
    elif quantity == 'viscosity':
        plant['viscosity_nms_per_rad'] = factor * plant.get('viscosity_nms_per_rad',
                                                            nominal['viscosity_nms_per_rad'])
    elif quantity == 'inertia':
        if 'two_inertia' in plant:
            for key in ('motor_inertia_kgm2', 'table_inertia_kgm2'):
                plant['two_inertia'][key] *= factor
        else:
            plant['inertia_kgm2'] = factor * plant.get('inertia_kgm2', nominal['inertia_kgm2'])
    else:
        raise ValueError(f'no drift quantity {quantity!r}')
    return dataclasses.replace(mismatch, plant=plant,
                               label=f'{mismatch.label}, {quantity} x{factor:g}')


def peak_error_m(round_: LearningRound) -> float:
    """The largest error a round makes about its reversals [m]: its glitch or its inverse
    response, whichever is larger, at the worst reversal (what the machine's path shows)."""
    return max((max(m.glitch_m, m.inverse_peak_m) for m in round_.metrics), default=0.0)


def drift_rows(base: dict, cases: Sequence[Tuple[str, str]] = DRIFT_CASES,
               changes: Sequence[Tuple[str, str, float]] = DRIFT_CHANGES,
               progress: Callable[[str], object] = lambda line: None) -> List[Dict[str, object]]:
    """The rows of drift.json (module docstring), two per case and change: without and with
    the automatic re-learning round."""
    from qg_controller.design import design_from_scenario
    from qg_tuner.cases import run_cases

    from .closed_loop import simulate
    from .sweep import (
        EVALUATED_REVERSAL_S,
        InProcessCases,
        at_reversal,
        injections_of,
        mismatches,
        noise_floor_m,
        scenario_for,
        sweep_cases,
    )

    rows: List[Dict[str, object]] = []
    chosen = [m for key in cases for m in mismatches(base, quick=False)
              if (m.parameter, m.label) == key]
    for mismatch in chosen:
        case = f'{mismatch.parameter} {mismatch.label}'
        scenario = scenario_for(base, mismatch)
        runner = InProcessCases(scenario)
        done = run_cases(runner, sweep_cases(time_offset=False),
                         leave_out_on=(TuningError, LearningError))
        if 'proposed_learned' not in runner.learning:
            progress(f'{case}: no learned correction ({done.left_out.get("proposed_learned")})')
            continue
        learned = runner.learning['proposed_learned']
        correction = learned.best.correction
        step = runner.reports.get('proposed')
        injections = injections_of(step) if step is not None else None
        before = at_reversal(scenario, done.results['conventional'], EVALUATED_REVERSAL_S)
        on_base = at_reversal(scenario, done.results['proposed_learned'], EVALUATED_REVERSAL_S)
        for name, quantity, factor in changes:
            plant = scenario_for(base, changed_mismatch(base, mismatch, quantity, factor))
            ts = plant.sample_period_s
            conventional = simulate(plant, 'conventional')
            applied = simulate(plant, 'proposed', step_injections=injections,
                               learned_correction=correction)
            conv = at_reversal(plant, conventional, EVALUATED_REVERSAL_S)
            left = at_reversal(plant, applied, EVALUATED_REVERSAL_S)
            common = {'case': case, 'change': name,
                      'inverse_um_conventional': conv.inverse_peak_m * 1e6,
                      'inverse_um_learned_before': on_base.inverse_peak_m * 1e6,
                      'inverse_um_conventional_before': before.inverse_peak_m * 1e6}
            rows.append({**common, 'inverse_um_left': left.inverse_peak_m * 1e6,
                         'glitch_um_left': left.glitch_m * 1e6,
                         'glitch_um_conventional': conv.glitch_m * 1e6,
                         'relearning': 'off', 'relearned': False, 'relearning_kept': False})
            options = runner.learning_options
            floor = noise_floor_m(plant)
            reason = needs_learning(reversal_metrics(applied, ts),
                                    reversal_metrics(conventional, ts), options.needed_above,
                                    floor, options.glitch_tolerance, options.glitch_slack_m)
            after, relearned, round_kept = left, False, False
            if reason is None:
                def run(c, plant=plant, injections=injections):
                    recording = simulate(plant, 'proposed', step_injections=injections,
                                         learned_correction=c)
                    return recording, recording
                # Over the half-period from the correction as learned: the change acts all
                # along the motion (qg_tuner.basis_learning), on the nominal response (the
                # one identified when it was learned is of the lobe alone).
                result = learn_correction(
                    run, applied, applied, conventional, design_from_scenario(plant),
                    plant.nominal_model, ts, plant.controller.current_limit_a,
                    dataclasses.replace(options, rounds=1, feedforward_basis=True),
                    floor_m=floor, initial=correction)
                kept = min(result.rounds, key=peak_error_m)
                relearned, round_kept = True, kept.index > 0
                after = at_reversal(plant, kept.result, EVALUATED_REVERSAL_S)
            rows.append({**common, 'inverse_um_left': after.inverse_peak_m * 1e6,
                         'glitch_um_left': after.glitch_m * 1e6,
                         'glitch_um_conventional': conv.glitch_m * 1e6,
                         'relearning': 'auto', 'relearned': relearned,
                         'relearning_kept': round_kept})
            progress(f'{case}, {name}: conventional {conv.inverse_peak_m * 1e9:.1f} nm, left '
                     f'{left.inverse_peak_m * 1e9:.1f} nm'
                     + (f', re-learned {after.inverse_peak_m * 1e9:.1f} nm' if round_kept else
                        ', the re-learned round not kept' if relearned else ''))
    for row in rows:
        row['cut_pct'] = (1.0 - row['inverse_um_left'] / row['inverse_um_conventional']) * 100.0 \
            if row['inverse_um_conventional'] > 0.0 else None
    return rows
