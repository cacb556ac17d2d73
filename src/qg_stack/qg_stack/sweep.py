"""Robustness of the proposed compensation to a plant that differs from the design model.

For each mismatch (one parameter at a time, the rest as in the default scenario; the controller
and the tuner keep the nominal model P_n and the friction table of ``friction_model``):

  J / J_n, D / D_n, Tc / Tc_n, the pre-rolling shape exponent n / n_n, a direction-dependent Tc
  (Tc_pos / Tc_neg at the nominal mean), the two-inertia stage's anti-resonance frequency
  (100 kg table, damping ratio 0.05, 30 % of the friction on the motor side, as in
  scenarios/experiment.yaml), the current-loop lag tau_i, and the encoder noise sigma,

``run_case`` runs the cases of the case table (``qg_tuner.cases``) in process
(``InProcessCases``: qg_stack.closed_loop.simulate, the cores of the node graph):
  1. the conventional compensation;
  2. the tuning (the project's tuner, qg_tuner.tune_recording, with the CLI's defaults: the
     paper's relaxation 'cutoff', the encoder's count as noise floor and its rounding
     interval) and the proposed compensation with that step; where no cut-off gives a
     solution, the 'inverse' relaxation, named in the table;
  3. where the one-shot tuning leaves more than ``retune_above`` percent of the inverse
     response, the re-tuning loop of qg_tuner.retune (the measured e_p as the new e_c, the
     sizes added at the same tau_s, else the total re-tuned; until it no longer improves).
     Its rounds use the 'inverse' relaxation by default: the one-shot residual is mostly what
     (4) itself predicts for the 'cutoff' step (the glitch bound (11) caps g_s), so re-tuning
     with 'cutoff' again would give the same step;
  4. the friction-table time offset tuned from runs at trial offsets
     (qg_tuner.time_offset), and the paper's step tuned on the chosen offset's e_c and
     applied with it;
  5. the learned correction (qg_tuner.learning) from the step's run, its rounds on the
     response of a two-inertia model identified from the row's runs where they show a
     resonance (qg_stack.stage_identification; the rigid model's elsewhere);
and evaluates the reversal at 1.5 s (direction -1, after the first cycle, so the injected
square wave is at full height). The table, figure and JSON are ``qg_stack.sweep_report``'s.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import time
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from qg_common.scenario import Scenario, scenario_from_mapping
from qg_controller.design import design_from_scenario, discrete_feedback_tf
from qg_controller.step_injection import StepInjectionSet
from qg_plant_sim.factory import variant_stage_model
from qg_plant_sim.plant_variants import linear_plant
from qg_recording.axis_recording import AxisRecording
from qg_tuner.cases import CASES, run_cases
from qg_tuner.cases import Case as TableCase
from qg_tuner.errors import LearningError
from qg_tuner.evaluation import ReversalMetrics, reversal_metrics, window_metrics
from qg_tuner.learning import LearningOptions, LearningResult, learn_correction
from qg_tuner.retune import retune_loop
from qg_tuner.time_offset import tune_time_offset
from qg_tuner.tune_recording import TuneOptions, TuningReport, loop_from_scenario, tune_recording
from qg_tuner.tuning import TuningError

from .closed_loop import simulate
from .stage_identification import IdentifiedStage, two_inertia_params

__all__ = ['Mismatch', 'Row', 'mismatches', 'run_case', 'run_sweep', 'InProcessCases',
           'tune_step', 'noise_alone_inverse_m', 'EVALUATED_REVERSAL_S']

EVALUATED_REVERSAL_S = 1.5
WINDOW_SAMPLES = 200          # the metrics' window, qg_tuner.evaluation.DEFAULT_WINDOW_S / Ts
R = 1.91e-3
# Two-inertia sweep: the structure of scenarios/experiment.yaml, only the stiffness varies.
TABLE_MASS_KG = 100.0
TWO_INERTIA_DAMPING_RATIO = 0.05
MOTOR_SIDE_FRICTION_FRACTION = 0.3


def two_inertia_section(anti_resonance_hz: float, total_inertia_kgm2: float = 0.015) -> dict:
    """plant: two_inertia for a 100 kg table (J_t = M R^2) at anti-resonance f_ar [Hz]."""
    two = two_inertia_params(total_inertia_kgm2, TABLE_MASS_KG, R, anti_resonance_hz,
                             TWO_INERTIA_DAMPING_RATIO, MOTOR_SIDE_FRICTION_FRACTION)
    return {'motor_inertia_kgm2': two.motor_inertia_kgm2,
            'table_inertia_kgm2': two.table_inertia_kgm2,
            'stiffness_nm_per_rad': two.stiffness_nm_per_rad,
            'damping_nms_per_rad': two.damping_nms_per_rad,
            'motor_side_friction_fraction': two.motor_side_friction_fraction}


@dataclass
class Mismatch:
    parameter: str
    label: str
    value: float            # the x of the figure
    plant: dict             # changes to the plant section
    nominal: bool = False


def mismatches(base: dict, quick: bool) -> List[Mismatch]:
    j_n = base['nominal_model']['inertia_kgm2']
    d_n = base['nominal_model']['viscosity_nms_per_rad']
    tc_n = base['friction_model']['coulomb_torque_nm']
    n_n = base['friction_model']['shape_exponent']
    pick = (lambda values: values[::2]) if quick else (lambda values: values)
    out: List[Mismatch] = [Mismatch('nominal', 'P_n', 1.0, {}, nominal=True)]
    for ratio in pick([0.8, 0.9, 1.1, 1.2, 1.5]):
        out.append(Mismatch('J/J_n', f'{ratio:g}', ratio, {'inertia_kgm2': ratio * j_n}))
    for ratio in pick([0.5, 0.8, 1.25, 2.0]):
        out.append(Mismatch('D/D_n', f'{ratio:g}', ratio, {'viscosity_nms_per_rad': ratio * d_n}))
    for ratio in pick([0.8, 0.9, 1.1, 1.2]):
        out.append(Mismatch('Tc/Tc_n', f'{ratio:g}', ratio,
                        {'friction': {'coulomb_torque_nm': ratio * tc_n}}))
    for ratio in pick([0.5, 0.75, 1.25, 1.5, 2.0]):   # n = 1 .. 4 on paper_n2
        out.append(Mismatch('n/n_n', f'{ratio:g}', ratio,
                        {'friction': {'shape_exponent': ratio * n_n}}))
    for split in pick([0.1, 0.3]):
        out.append(Mismatch('Tc_pos/Tc_neg', f'{(1 + split) / (1 - split):.3g}',
                        (1 + split) / (1 - split),
                        {'friction': {'coulomb_torque_positive_nm': tc_n * (1 + split),
                                      'coulomb_torque_negative_nm': tc_n * (1 - split)}}))
    for f_ar in pick([150.0, 200.0, 300.0, 450.0, 700.0, 1000.0]):
        out.append(Mismatch('f_ar [Hz]', f'{f_ar:g}', f_ar, {'two_inertia': two_inertia_section(f_ar)}))
    for tau_ms in pick([0.05, 0.1, 0.2, 0.5, 1.0]):
        out.append(Mismatch('tau_i [ms]', f'{tau_ms:g}', tau_ms,
                        {'current_loop_time_constant_s': tau_ms * 1e-3}))
    for sigma_nm in pick([1.0, 3.0, 10.0]):
        out.append(Mismatch('noise [nm]', f'{sigma_nm:g}', sigma_nm,
                        {'encoder_noise_std_m': sigma_nm * 1e-9, 'encoder_noise_seed': 1}))
    return out


def scenario_for(base: dict, case: Mismatch) -> Scenario:
    data = copy.deepcopy(base)
    plant = data.setdefault('plant', {})
    for key, value in case.plant.items():
        if isinstance(value, dict):
            plant.setdefault(key, {}).update(value)
        else:
            plant[key] = value
    data['name'] = f'sweep {case.parameter} {case.label}'
    return scenario_from_mapping(data)


def frictionless(scenario: Scenario) -> Scenario:
    plant = scenario.plant
    friction = dataclasses.replace(plant.friction, coulomb_torque_nm=0.0,
                                   coulomb_torque_positive_nm=None,
                                   coulomb_torque_negative_nm=None)
    return dataclasses.replace(scenario, plant=dataclasses.replace(
        plant, friction=friction, encoder_noise_std_m=0.0))


def noise_alone_inverse_m(scenario: Scenario, conventional: AxisRecording) -> float:
    """The inverse response [m] the encoder's noise alone reads at the evaluated reversal: the
    metric (qg_tuner.evaluation.window_metrics) of e of the ``conventional`` run minus e of the
    same run without noise, that is the noise and the stage's motion under the loop's answer
    to it. A compensation that leaves nothing of the friction's, and cannot know the noise,
    reads about this much; 0 without noise."""
    if scenario.plant.encoder_noise_std_m <= 0.0:
        return 0.0
    ts = scenario.sample_period_s
    k0 = int(round(EVALUATED_REVERSAL_S / ts))
    quiet = dataclasses.replace(scenario, plant=dataclasses.replace(
        scenario.plant, encoder_noise_std_m=0.0))
    clean = simulate(quiet, 'conventional', steps=k0 + WINDOW_SAMPLES)
    window = slice(k0, k0 + WINDOW_SAMPLES)
    noise_part = np.asarray(conventional.error_m)[window] - np.asarray(clean.error_m)[window]
    direction = int(clean.reversal_direction[k0])
    return window_metrics(noise_part, direction, ts)[2]


def loop_spectral_radius(scenario: Scenario) -> float:
    """Largest |pole| of the sampled loop: Tustin PID with the ZOH plant (linear part and
    current lag, no friction), current -> encoder position. >= 1: unstable."""
    import control

    design = design_from_scenario(scenario)
    plant = linear_plant(variant_stage_model(scenario.plant),
                         scenario.plant.current_loop_time_constant_s)
    c = np.zeros((1, plant.order))
    c[0, plant.table_position] = 1.0
    sampled = control.c2d(control.ss(plant.A, plant.B[:, :1], c, np.zeros((1, 1))),
                          scenario.sample_period_s, 'zoh')
    loop = control.feedback(sampled * control.ss(discrete_feedback_tf(design)), 1)
    return float(np.max(np.abs(np.linalg.eigvals(loop.A))))


@dataclass
class Row:
    mismatch: Mismatch
    radius: float
    conv_glitch: float = math.nan
    conv_inverse: float = math.nan
    tau_s: float = math.nan
    g_s: float = math.nan
    relaxation: str = ''
    predicted_inverse: float = math.nan
    superposition_error: float = math.nan
    linear_error: float = math.nan
    noise_inverse: float = math.nan       # noise_alone_inverse_m: the noise's own reading
    prop_glitch: float = math.nan
    prop_inverse: float = math.nan
    rounds: Optional[int] = None
    final_tau_s: float = math.nan
    final_g_s: float = math.nan
    final_glitch: float = math.nan
    final_inverse: float = math.nan
    note: str = ''
    seconds: float = 0.0
    offset_s: float = math.nan            # the friction-table time offset tuned
    offset_glitch: float = math.nan
    offset_inverse: float = math.nan
    offset_step_tau_s: float = math.nan   # the step tuned on the offset's run
    offset_step_g_s: float = math.nan
    offset_step_glitch: float = math.nan
    offset_step_inverse: float = math.nan
    learned_runs: Optional[int] = None    # the learned correction's runs beyond the paper's case
    learned_glitch: float = math.nan
    learned_inverse: float = math.nan
    learned_note: str = ''
    learning: Optional[dict] = None       # what the learning used (LearningResult.as_json)

    @staticmethod
    def _reduction(before: float, after: float) -> float:
        # Below two encoder counts there is no inverse response to reduce.
        return (1.0 - after / before) * 100.0 if before > 2e-9 else math.nan

    @property
    def reduction(self) -> float:
        return self.reduction_of(self.prop_inverse)

    def reduction_of(self, inverse: float) -> float:
        """The cut [%] of the conventional inverse response that leaves ``inverse`` [m]."""
        return self._reduction(self.conv_inverse, inverse)

    def glitch_change_of(self, glitch: float) -> float:
        """The change [%] of the conventional glitch to ``glitch`` [m]."""
        return (glitch / self.conv_glitch - 1.0) * 100.0

    @property
    def glitch_change(self) -> float:
        return self.glitch_change_of(self.prop_glitch)

    @property
    def final_reduction(self) -> float:
        return self.reduction_of(self.final_inverse)

    @property
    def learned_reduction(self) -> float:
        return self.reduction_of(self.learned_inverse)

    @property
    def learned_glitch_change(self) -> float:
        return self.glitch_change_of(self.learned_glitch)

    @property
    def final_glitch_change(self) -> float:
        return self.glitch_change_of(self.final_glitch)


def at_reversal(scenario: Scenario, trace: AxisRecording, t_s: float):
    for m in reversal_metrics(trace, scenario.sample_period_s):
        if abs(m.t_s - t_s) < 0.5 * scenario.sample_period_s:
            return m
    raise RuntimeError(f'no reversal at {t_s} s')


def tune_step(scenario: Scenario, conventional: AxisRecording) -> TuningReport:
    """The project's tuner (the CLI's, with its defaults) on a simulated conventional run: the
    paper's relaxation 'cutoff' first, where it finds no solution the 'inverse' one. Raises
    TuningError with both reasons."""
    failures = []
    for relaxation in ('cutoff', 'inverse'):
        try:
            return tune_recording(conventional, loop_from_scenario(scenario),
                                  TuneOptions(relaxation=relaxation))
        except TuningError as exc:
            failures.append(f'{relaxation}: {exc}')
    raise TuningError('; '.join(failures))


def injections_of(report: TuningReport) -> StepInjectionSet:
    """The tuned step of each direction as the controller takes it."""
    results = report.results
    return StepInjectionSet(results[1].step_injection() if 1 in results else None,
                            results[-1].step_injection() if -1 in results else None)


class InProcessCases:
    """The case table's runner in process (qg_tuner.cases): each case a ``simulate`` run of the
    scenario; steps by the project's tuner (``tune_step``); the time offset from runs at trial
    offsets (the conventional run is the offset-0 one, the chosen trial the time_offset case).
    ``reports``: the tuning of each case with a step."""

    several_accelerations = False
    learns = True
    learns_without_step = True

    def __init__(self, scenario: Scenario,
                 learning_options: Optional[LearningOptions] = None) -> None:
        self.scenario = scenario
        self.reports: Dict[str, TuningReport] = {}
        self.offset_s = math.nan
        self.learning_options = learning_options or LearningOptions()
        self.learning: Dict[str, LearningResult] = {}

    def run(self, case: TableCase, step: Optional[StepInjectionSet],
            offset_s: Optional[float]) -> AxisRecording:
        return simulate(self.scenario, case.mode, step_injections=step,
                        friction_table_time_offset_s=offset_s or 0.0)

    def tune_step(self, case: TableCase, tuned_on: AxisRecording) -> StepInjectionSet:
        self.reports[case.name] = tune_step(self.scenario, tuned_on)
        return injections_of(self.reports[case.name])

    def learn(self, case: TableCase, step: Optional[StepInjectionSet], start: AxisRecording,
              conventional: AxisRecording) -> AxisRecording:
        """The learning rounds (qg_tuner.learning) from the run ``start`` with ``step``; the
        kept round's run. LearningError where the step leaves too little to learn."""
        ts = self.scenario.sample_period_s

        def run(correction):
            recording = simulate(self.scenario, case.mode, step_injections=step,
                                 learned_correction=correction)
            return recording, recording

        # The stage as the runs show it (a two-inertia model where a resonance is evident).
        stage = IdentifiedStage(self.scenario, TABLE_MASS_KG, conventional, start, step)
        result = learn_correction(run, start, start, conventional,
                                  design_from_scenario(self.scenario), self.scenario.nominal_model,
                                  ts, self.scenario.controller.current_limit_a,
                                  self.learning_options, floor_m=noise_floor_m(self.scenario),
                                  stage_model=stage)
        self.learning[case.name] = result
        return result.best.result

    def tune_time_offset(self, conventional: AxisRecording) -> Tuple[float, AxisRecording]:
        runs: Dict[float, AxisRecording] = {0.0: conventional}

        def run(offset_s: float) -> AxisRecording:
            runs[offset_s] = simulate(self.scenario, 'conventional',
                                      friction_table_time_offset_s=offset_s)
            return runs[offset_s]

        self.offset_s = tune_time_offset(run, self.scenario.sample_period_s,
                                         conventional=conventional).offset_s
        return self.offset_s, runs[self.offset_s]


def noise_floor_m(scenario: Scenario) -> float:
    """What the encoder cannot tell from nothing [m]: two counts, or three sigma of its noise."""
    plant = scenario.plant
    return max(2.0 * plant.encoder_resolution_m, 3.0 * plant.encoder_noise_std_m)


def sweep_cases(time_offset: bool, learning: bool = True) -> Tuple[TableCase, ...]:
    """The case table's cases the sweep evaluates (all with a compensation; ``learning``: the
    learned one too)."""
    return tuple(c for c in CASES if c.name != 'none' and (time_offset or not c.time_offset)
                 and (learning or c.learned_from is None))


def run_case(base: dict, mismatch: Mismatch, retune_above: float, retune_relaxation: str,
             time_offset: bool = True,
             learning_options: Optional[LearningOptions] = None, learning: bool = True) -> Row:
    """One mismatch: the case table in process, its metrics at the evaluated reversal; the
    re-tuning loop where the one-shot step leaves more than ``retune_above`` percent;
    ``learning_options`` the learned case's (None: the defaults; ``learning`` False: no
    learned case)."""
    start = time.perf_counter()
    scenario = scenario_for(base, mismatch)
    row = Row(mismatch, loop_spectral_radius(scenario))
    ts = scenario.sample_period_s
    floor = scenario.plant.encoder_resolution_m
    k0 = int(round(EVALUATED_REVERSAL_S / ts))
    # The part of e no friction compensation can act on: the same plant without friction and
    # without compensation (the feedforward's model mismatch; 0 for P_n).
    linear = simulate(frictionless(scenario), 'none', steps=k0 + WINDOW_SAMPLES)
    row.linear_error = float(np.max(np.abs(linear.error_m[k0:k0 + WINDOW_SAMPLES])))
    runner = InProcessCases(scenario, learning_options)
    done = run_cases(runner, sweep_cases(time_offset, learning),
                     leave_out_on=(TuningError, LearningError))
    runs = done.results

    def at(case: str) -> Optional[ReversalMetrics]:
        return at_reversal(scenario, runs[case], EVALUATED_REVERSAL_S) if case in runs else None

    conventional = runs['conventional']
    row.noise_inverse = noise_alone_inverse_m(scenario, conventional)
    conv = at('conventional')
    row.conv_glitch, row.conv_inverse = conv.glitch_m, conv.inverse_peak_m
    if 'proposed_learned' in runs:
        learned = at('proposed_learned')
        row.learned_runs = runner.learning['proposed_learned'].runs
        row.learned_glitch, row.learned_inverse = learned.glitch_m, learned.inverse_peak_m
        row.learning = runner.learning['proposed_learned'].as_json()
    else:
        row.learned_note = done.left_out.get('proposed_learned', '')
    if 'proposed' not in runs:
        row.note = f'no tuning ({done.left_out["proposed"]})'
        row.seconds = time.perf_counter() - start
        return row
    report = runner.reports['proposed']
    tuned = report.results
    result = tuned[-1]   # the evaluated reversal's direction
    row.tau_s, row.g_s = result.tau_s, result.g_s_a
    row.relaxation = result.relaxation if result.relaxed else 'none'
    row.predicted_inverse = max(result.e_p_max_m, 0.0)
    prop = at('proposed')
    row.prop_glitch, row.prop_inverse = prop.glitch_m, prop.inverse_peak_m
    measured = runs['proposed'].error_m[k0:k0 + result.e_p_m.size]
    row.superposition_error = float(np.max(np.abs(measured - result.e_p_m)))
    if 'time_offset' in runs:
        row.offset_s = runner.offset_s
        offset = at('time_offset')
        row.offset_glitch, row.offset_inverse = offset.glitch_m, offset.inverse_peak_m
    if 'time_offset_and_step' in runs:
        step = runner.reports['time_offset_and_step'].results[-1]
        row.offset_step_tau_s, row.offset_step_g_s = step.tau_s, step.g_s_a
        both = at('time_offset_and_step')
        row.offset_step_glitch, row.offset_step_inverse = both.glitch_m, both.inverse_peak_m
    if row.conv_inverse > 2.0 * floor \
            and row.prop_inverse > (retune_above / 100.0) * row.conv_inverse:
        loop = retune_loop(lambda injections: simulate(scenario, 'proposed',
                                                       step_injections=injections),
                           conventional, tuned, design_from_scenario(scenario),
                           scenario.nominal_model, ts, relaxation=retune_relaxation,
                           noise_floor_m=floor)
        best = loop.best
        row.rounds = loop.rounds_used
        step = best.steps[-1].injection
        row.final_tau_s, row.final_g_s = step.tau_s, step.g_s_a
        final = next(m for m in best.metrics if abs(m.t_s - EVALUATED_REVERSAL_S) < 0.5 * ts)
        row.final_glitch, row.final_inverse = final.glitch_m, final.inverse_peak_m
        row.note = loop.stop_reason
    row.seconds = time.perf_counter() - start
    return row


def run_sweep(base: dict, quick: bool = False, retune_above: float = 20.0,
              retune_relaxation: str = 'inverse',
              progress: Callable[[Mismatch, Row], object] = lambda case, row: None,
              time_offset: bool = True, parallel: bool = False, workers: Optional[int] = None,
              scheduler: Optional[str] = None,
              selected: Optional[Sequence[Mismatch]] = None, learning: bool = True) -> List[Row]:
    """Every case of ``mismatches(base, quick)`` (or ``selected``), ``progress(case, row)`` after
    each; ``time_offset``: the time-offset cases too; ``learning``: the learned case too.

    ``parallel``: on a Dask cluster (``qg_stack.cluster``: a LocalCluster of ``workers``
    processes, default one per core, or the running one at ``scheduler``); else one after the
    other in this process. Each case depends on nothing but its inputs (the encoder noise has
    its seed), so the rows are those of the serial run, in the same order (tested).
    """
    todo = list(mismatches(base, quick) if selected is None else selected)
    one = functools.partial(run_case, base, retune_above=retune_above,
                            retune_relaxation=retune_relaxation, time_offset=time_offset,
                            learning=learning)
    if parallel or scheduler is not None:
        from .cluster import map_on_cluster
        return map_on_cluster(one, todo, workers=workers, scheduler=scheduler, done=progress)
    rows = []
    for case in todo:
        row = one(case)
        progress(case, row)
        rows.append(row)
    return rows
