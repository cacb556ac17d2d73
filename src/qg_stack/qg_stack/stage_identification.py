"""A two-inertia model of the stage, identified from the runs the learning already has (no rclpy).

Why. Where the ball screw's anti-resonance f_ar is near the loop (the sweep's f_ar 150 Hz:
the table is 2.4 % of the inertia and carries 70 % of the friction), the learning's rounds
on the rigid model's lifted response stall: measured there, round 1 leaves 6.25 um of the
17.6 um, and three rounds 5.09 um. The stage's own response, linearised about the run,
would do it: finite differences of the true simulator about each round's run leave 0.23 um
after three rounds (rho 1e-2). Neither the frictionless two-inertia loop (5.4 um: the
table's pre-rolling friction is part of the response) nor a two-inertia model at 200 Hz
(6.2 um) does. So the model must be the stage's, friction included, and identified.

The model: the controller's nominal stage (J_n, D_n, K_T, R and the friction table's model
``friction_model``) split at the table (J_t = M R^2 from the table's mass M, J_m = J_n - J_t,
the viscosity in proportion to the inertias), coupled by a screw of anti-resonance
f_ar = sqrt(k / J_t) / 2 pi and damping ratio zeta, with a fraction phi of the friction on
the motor side (qg_plant_sim's two-inertia stage, ref. [11]). Identified from the
conventional run (its mirrored windows ``IDENTIFICATION_S`` long, both directions), and
checked on the paper's step's run, which the fit does not see:

1. a scan of f_ar on a log grid (zeta 0.05, phi 0.5) on the conventional run, against the
   rigid nominal stage's residual: a resonance is evident where the scan's best leaves less
   than ``RESONANCE_EVIDENT`` of it (measured on the sweep: 0.07-0.14 on the f_ar rows,
   at least 0.63 on every other row); else no model is identified and the learning keeps the
   rigid one;
2. scipy's least_squares from the scan's best over (f_ar, zeta, phi), to a relative
   ``FIT_TOLERANCE`` (on the f_ar 150 Hz row: 150.0003 Hz, 0.0500, 0.3000 for the true
   150 Hz, 0.05, 0.30, in 47 model runs; the step's run predicted to 7e-9 of the rigid
   stage's squared residual).

The sweep's two-inertia plants are of this model's class, so the fit is exact there; what it
does on a stage of another structure (the MuJoCo stage, a real axis with several modes) is
not measured. The table's mass is the machine's datum (``sweep.TABLE_MASS_KG``), not fitted.

Its lifted response (``IdentifiedStage.response``): the change of the mirrored error at
sample k after a reversal from ``PROBE_A`` at sample j of the waveform, by finite differences
on the model run with the round's correction, about the last complete window's reversal
(``closed_loop.paused_loop``: each column runs that window alone, until the change has
settled). Measured on the sweep's rows (``python scripts/sweep.py --serial``): f_ar 150 Hz
0.229 um left after three rounds, 200 Hz 0.295 um, 300 Hz 0.031 um; about 1.3 s a round and
4 s for the fit, on 2 cores of an AMD EPYC. Units: s, A, m, Hz.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np

from qg_common.scenario import Scenario
from qg_common.scenario_types import TwoInertiaParams
from qg_controller.learned_correction import LearnedCorrection
from qg_controller.step_injection import StepInjectionSet
from qg_recording.axis_recording import AxisRecording
from qg_tuner.learning import mirrored_windows, padded_waveforms
from qg_tuner.tuning import split_reversals

from .closed_loop import error_after, paused_loop, simulate

__all__ = ['two_inertia_params', 'two_inertia_stage', 'TwoInertiaFit', 'identify_two_inertia',
           'IdentifiedStage', 'RESONANCE_EVIDENT']

RESONANCE_EVIDENT = 0.3           # of the rigid stage's squared residual
IDENTIFICATION_S = 0.2            # the windows compared [s]: the metrics' window
SCAN_HZ = tuple(float(f) for f in np.geomspace(60.0, 2000.0, 16))
SCAN_DAMPING_RATIO = 0.05
SCAN_MOTOR_SIDE_FRACTION = 0.5
PROBE_A = 0.05
# The model's encoder: fine enough that a probe's change is not a count (1 nm per 0.05 A is
# 20 nm/A, 4 % of the loop's pulse response's peak).
MODEL_RESOLUTION_M = 1e-12
# A column's run stops where the probe's change has stayed below this for QUIET_SAMPLES
# (0.1 % of the loop's pulse response's peak, about 480 nm/A at f_ar 150 Hz).
SETTLED_M_PER_A = 0.5e-9
QUIET_SAMPLES = 50
FIT_TOLERANCE = 1e-4            # least_squares' xtol and ftol
FIT_EVALUATIONS = 12            # least_squares' max_nfev (its Jacobian's not counted)


def two_inertia_params(total_inertia_kgm2: float, table_mass_kg: float, lead_m_per_rad: float,
                       anti_resonance_hz: float, damping_ratio: float,
                       motor_side_friction_fraction: float,
                       total_viscosity_nms_per_rad: float = 0.0) -> TwoInertiaParams:
    """A screw of anti-resonance f_ar [Hz] (k = J_t (2 pi f_ar)^2) and damping ratio zeta
    (c = 2 zeta sqrt(k J_m J_t / (J_m + J_t))) between the motor J_m = J - J_t and the table
    J_t = M R^2; the viscosity split in proportion to the inertias (as the scenario file's)."""
    j_t = table_mass_kg * lead_m_per_rad ** 2
    j_m = total_inertia_kgm2 - j_t
    if not j_m > 0.0:
        raise ValueError(f'the table ({j_t:.4g} kg m^2) must be lighter than the stage '
                         f'({total_inertia_kgm2:.4g} kg m^2)')
    k = j_t * (2.0 * math.pi * anti_resonance_hz) ** 2
    share = j_m / total_inertia_kgm2
    return TwoInertiaParams(
        motor_inertia_kgm2=j_m, table_inertia_kgm2=j_t, stiffness_nm_per_rad=k,
        damping_nms_per_rad=2.0 * damping_ratio * math.sqrt(k * j_m * j_t / (j_m + j_t)),
        motor_viscosity_nms_per_rad=total_viscosity_nms_per_rad * share,
        table_viscosity_nms_per_rad=total_viscosity_nms_per_rad * (1.0 - share),
        motor_side_friction_fraction=motor_side_friction_fraction)


def two_inertia_stage(scenario: Scenario, table_mass_kg: float,
                      parameters: Optional[Tuple[float, float, float]]) -> Scenario:
    """``scenario`` with the stage the controller believes in: its nominal model and the
    friction table's model, noise-free, without current lag; rigid (``parameters`` None) or
    two-inertia at (f_ar [Hz], zeta, phi)."""
    nominal = scenario.nominal_model
    two = None if parameters is None else two_inertia_params(
        nominal.inertia_kgm2, table_mass_kg, nominal.lead_m_per_rad, *parameters,
        total_viscosity_nms_per_rad=nominal.viscosity_nms_per_rad)
    plant = dataclasses.replace(
        scenario.plant, lead_m_per_rad=nominal.lead_m_per_rad,
        torque_constant_nm_per_a=nominal.torque_constant_nm_per_a,
        inertia_kgm2=nominal.inertia_kgm2, viscosity_nms_per_rad=nominal.viscosity_nms_per_rad,
        friction=scenario.friction_model, two_inertia=two, current_loop_time_constant_s=0.0,
        encoder_noise_std_m=0.0, encoder_resolution_m=MODEL_RESOLUTION_M)
    return dataclasses.replace(scenario, plant=plant)


@dataclass(frozen=True)
class TwoInertiaFit:
    """The identified screw: f_ar [Hz], zeta, phi (the motor side's share of the friction);
    residual_ratio: its squared residual on the conventional run over the rigid stage's;
    step_residual_ratio: the same on the step's run, which the fit did not see (how well it
    predicts); simulations: the model runs it asked for (the scan's models are simulated once
    per process and shared by the rows of a sweep, so fewer may have run)."""

    anti_resonance_hz: float
    damping_ratio: float
    motor_side_friction_fraction: float
    residual_ratio: float
    step_residual_ratio: float
    simulations: int

    @property
    def parameters(self) -> Tuple[float, float, float]:
        return self.anti_resonance_hz, self.damping_ratio, self.motor_side_friction_fraction

    def as_json(self) -> dict:
        return {'model': 'two-inertia', 'anti_resonance_hz': self.anti_resonance_hz,
                'damping_ratio': self.damping_ratio,
                'motor_side_friction_fraction': self.motor_side_friction_fraction,
                'residual_ratio': self.residual_ratio,
                'step_residual_ratio': self.step_residual_ratio, 'simulations': self.simulations}


def _windows(recording: AxisRecording, sample_period_s: float) -> np.ndarray:
    n = int(round(IDENTIFICATION_S / sample_period_s))
    windows = mirrored_windows(recording, sample_period_s, n)
    return np.concatenate([windows[d] for d in sorted(windows)])


@functools.lru_cache(maxsize=64)
def _model_windows(model: Scenario, mode: str,
                   step_injections: Optional[StepInjectionSet] = None) -> np.ndarray:
    """The model's mirrored windows [m] (cached: every row of a sweep scans the same models)."""
    return _windows(simulate(model, mode, step_injections=step_injections),
                    model.sample_period_s)


def identify_two_inertia(scenario: Scenario, table_mass_kg: float,
                         conventional: AxisRecording, step_run: AxisRecording,
                         step_injections: Optional[StepInjectionSet]) -> Optional[TwoInertiaFit]:
    """The fit of the module docstring, or None where no resonance is evident (the scan's
    best leaves at least ``RESONANCE_EVIDENT`` of the rigid stage's residual)."""
    from scipy.optimize import least_squares
    ts = scenario.sample_period_s
    measured = _windows(conventional, ts)
    # The model runs the fit asks for (a count that does not depend on what an earlier row of
    # this process left in the cache, so that a sweep's rows are the same in any process).
    simulations = 0

    def residual(parameters) -> np.ndarray:
        nonlocal simulations
        simulations += 1
        model = two_inertia_stage(scenario, table_mass_kg, parameters)
        return (_model_windows(model, 'conventional') - measured) * 1e6

    rigid = float(np.sum(residual(None) ** 2))
    scan = [float(np.sum(residual((f, SCAN_DAMPING_RATIO, SCAN_MOTOR_SIDE_FRACTION)) ** 2))
            for f in SCAN_HZ]
    best = int(np.argmin(scan))
    if not scan[best] < RESONANCE_EVIDENT * rigid:
        return None
    fit = least_squares(residual, x0=(SCAN_HZ[best], SCAN_DAMPING_RATIO,
                                      SCAN_MOTOR_SIDE_FRACTION),
                        bounds=([SCAN_HZ[0], 0.005, 0.0], [SCAN_HZ[-1], 0.5, 1.0]),
                        diff_step=1e-3, xtol=FIT_TOLERANCE, ftol=FIT_TOLERANCE,
                        max_nfev=FIT_EVALUATIONS)

    def step_residual(parameters) -> float:
        nonlocal simulations
        simulations += 1
        model = two_inertia_stage(scenario, table_mass_kg, parameters)
        return float(np.sum((_model_windows(model, 'proposed', step_injections)
                             - _windows(step_run, ts)) ** 2))

    return TwoInertiaFit(float(fit.x[0]), float(fit.x[1]), float(fit.x[2]),
                         float(np.sum(fit.fun ** 2)) / max(rigid, 1e-300),
                         step_residual(tuple(fit.x)) / max(step_residual(None), 1e-300),
                         simulations)


class IdentifiedStage:
    """The learning's stage model (``qg_tuner.learning.StageModel``): identified on its first
    ``response`` (after the learning has decided it is needed), None where no resonance is
    evident (the learning then keeps the rigid model)."""

    def __init__(self, scenario: Scenario, table_mass_kg: float, conventional: AxisRecording,
                 step_run: AxisRecording, step_injections: Optional[StepInjectionSet]):
        self._scenario, self._mass = scenario, table_mass_kg
        self._runs, self._step = (conventional, step_run), step_injections

    @functools.cached_property
    def fit(self) -> Optional[TwoInertiaFit]:
        return identify_two_inertia(self._scenario, self._mass, *self._runs, self._step)

    @property
    def name(self) -> str:
        fit = self.fit
        return 'rigid (no resonance evident)' if fit is None else (
            f'identified two-inertia model (f_ar {fit.anti_resonance_hz:.1f} Hz, zeta '
            f'{fit.damping_ratio:.3f}, motor side {fit.motor_side_friction_fraction:.2f})')

    def as_json(self) -> dict:
        fit = self.fit
        return {'model': 'rigid', 'why': 'no resonance evident'} if fit is None else fit.as_json()

    def response(self, correction: Optional[LearnedCorrection], n_learn: int,
                 n_observe: int) -> Optional[np.ndarray]:
        """(n_observe, n_learn) [m/A]: the model's mirrored error's change per ampere at each
        waveform sample, about the model's run with ``correction``; None without a model."""
        fit = self.fit
        if fit is None:
            return None
        model = two_inertia_stage(self._scenario, self._mass, fit.parameters)
        ts = model.sample_period_s
        run = simulate(model, 'proposed', step_injections=self._step,
                       learned_correction=correction)
        windows = split_reversals(run.time_since_reversal_s, run.reversal_direction, ts,
                                  t=run.t_s, window_s=n_observe * ts)
        # About the last complete window's reversal, of either direction: the lobe's path
        # learns one response for both, and averaging the two doubled the cost for a
        # difference of 17 % (f_ar 150 Hz).
        start, last = max((int(s), int(d)) for s, d in zip(windows.starts, windows.directions))
        waveforms = padded_waveforms(correction, n_learn)
        limit = model.controller.current_limit_a
        columns: List[np.ndarray] = []
        paused = paused_loop(model, 'proposed', start, self._step, correction)
        before = run.error_m[start:start + n_observe]
        for j in range(n_learn):
            probe = {d: w.copy() for d, w in waveforms.items()}
            h = -PROBE_A if max(abs(w[j]) for w in waveforms.values()) > limit - PROBE_A \
                else PROBE_A
            for w in probe.values():
                w[j] += h
            probed = LearnedCorrection.from_arrays(ts, probe)
            changed = error_after(paused, n_observe, probed, before, SETTLED_M_PER_A * abs(h),
                                  QUIET_SAMPLES, after=j + 1)
            columns.append(-last * (changed - before) / h)
        return np.array(columns).T
