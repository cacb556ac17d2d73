"""e_us: the tracking error caused by a unit step of current injected at tau = 0 (eqs. 7-9).

Sign convention (the README's): e = r - x [m]. A positive current step pushes the stage to +x, so
e_us <= 0, in metres per ampere of step. Two models of it, both built from the controller's own
design (qg_controller.design, one source of truth):

* 'continuous' -- eq. (9), the paper's closed form for the continuous loop with the quadruple
  pole at -wc:

      e_us(tau) = -(R K_T / J_n) e^(-wc tau) [tau^2 / 2 + (a1 - wc) tau^3 / 6]   (tau >= 0)

  and 0 before; i.e. -L^-1{S_n P_n / s} with S_n P_n of eq. (8).
* 'sampled' -- the loop the controller really closes: the nominal plant P_n behind a ZOH,
  P_d = c2d(P_n, Ts, 'zoh'), with the Tustin PID C_d, so e_us[k] is the step response of
  -P_d / (1 + C_d P_d) at t = k Ts (the step enters with the current of sample 0).

Both are evaluated on the sample grid tau = k Ts, k = 0 .. n-1; e_us[0] = 0 in both.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # python-control is imported where its transfer functions are built
    import control

from qg_common.scenario import NominalModel
from qg_controller.design import PidDesign, discrete_feedback_tf, nominal_plant_tf, sensitivity_times_plant_tf

from .errors import StepResponseError

__all__ = ['StepResponseError', 'STEP_MODELS', 'continuous_unit_step_error',
           'sampled_unit_step_error', 'unit_step_error', 'continuous_model_tf']

STEP_MODELS = ('continuous', 'sampled')


def continuous_unit_step_error(design: PidDesign, nominal_model: NominalModel,
                               tau_s: np.ndarray) -> np.ndarray:
    """Eq. (9) at the times tau_s [s] (any shape): e_us [m/A], 0 for tau < 0."""
    tau = np.asarray(tau_s, dtype=float)
    gain = (nominal_model.lead_m_per_rad * nominal_model.torque_constant_nm_per_a
            / nominal_model.inertia_kgm2)
    wc = design.wc_rad_s
    after = np.maximum(tau, 0.0)    # evaluate only where it counts (no overflow for tau < 0)
    value = -gain * np.exp(-wc * after) * (after ** 2 / 2.0 + (design.a1 - wc) * after ** 3 / 6.0)
    return np.where(tau >= 0.0, value, 0.0)


def sampled_unit_step_error(design: PidDesign, nominal_model: NominalModel,
                            n_samples: int) -> np.ndarray:
    """Step response of -P_d/(1 + C_d P_d) at k Ts, k = 0..n-1 [m/A] (Ts of the design)."""
    import control  # here: importing python-control costs the tuner's start-up about 1 s
    period = design.sample_period_s
    plant = control.c2d(nominal_plant_tf(nominal_model), period, 'zoh')
    loop = -control.feedback(plant, discrete_feedback_tf(design))   # -P_d / (1 + C_d P_d)
    response = control.step_response(loop, T=np.arange(n_samples) * period)
    return np.asarray(response.outputs, dtype=float).reshape(-1)[:n_samples]


def unit_step_error(design: PidDesign, nominal_model: NominalModel, sample_period_s: float,
                    n_samples: int, model: str = 'continuous') -> np.ndarray:
    """e_us [m/A] at tau = k Ts, k = 0..n_samples-1, for a unit current step at tau = 0.

    model: 'continuous' (eq. 9) or 'sampled' (ZOH plant + Tustin PID). sample_period_s must be
    the design's (the controller runs at one period only).
    """
    if model not in STEP_MODELS:
        raise StepResponseError(f'step model must be one of {", ".join(STEP_MODELS)}, '
                                f'got {model!r}')
    if isinstance(n_samples, bool) or int(n_samples) != n_samples or n_samples < 1:
        raise StepResponseError(f'n_samples must be an integer >= 1, got {n_samples!r}')
    if not (math.isfinite(sample_period_s) and sample_period_s > 0.0):
        raise StepResponseError(f'sample_period_s must be finite and > 0, got {sample_period_s!r}')
    if not math.isclose(sample_period_s, design.sample_period_s, rel_tol=1e-9):
        raise StepResponseError(f'sample_period_s={sample_period_s!r} differs from the design\'s '
                                f'{design.sample_period_s!r}')
    n = int(n_samples)
    if model == 'continuous':
        return continuous_unit_step_error(design, nominal_model, np.arange(n) * sample_period_s)
    return sampled_unit_step_error(design, nominal_model, n)


def continuous_model_tf(design: PidDesign, nominal_model: NominalModel) -> 'control.TransferFunction':
    """-S_n P_n of eq. (8): injected current [A] to error [m]; its step response is eq. (9)."""
    return -sensitivity_times_plant_tf(nominal_model, design)
