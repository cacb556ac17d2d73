"""The identification motion (no rclpy): the reference a user runs in mode ``none`` to record a
friction identification, designed from the scenario (``identification_motion``): slow, over a
stroke of several pre-rolling widths, reversing from the rolling region in both directions,
several times, the inertia and viscosity torques a fraction of a percent of Tc. qg_stack runs
it; ``qg identify --print-motion`` prints it."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict

from qg_common.scenario import Scenario

from .errors import IdentificationError

__all__ = ['IdentificationMotion', 'motion_figures', 'identification_motion']


@dataclass(frozen=True)
class IdentificationMotion:
    """The reference of the identification run, r = A (1 - cos 2 pi f t) over ``cycles``.

    The figures of merit of the motion for the scenario's nominal model (at the reversal,
    where the friction is identified): the inertia torque J_n a / R (a = A (2 pi f)^2 the
    acceleration at the reversal), the viscous torque D_n v / R at the end of the pre-rolling
    region (v = sqrt(2 d_pr a)) and at the peak velocity A 2 pi f, the samples taken while the
    stage crosses the pre-rolling region, the run time, and the reversals per direction.
    """

    amplitude_m: float
    frequency_hz: float
    cycles: int
    # What it gives at the stage (motion_figures), NaN where not computed.
    inertia_torque_nm: float = math.nan
    viscous_torque_pre_rolling_nm: float = math.nan
    viscous_torque_peak_nm: float = math.nan
    samples_over_pre_rolling: float = math.nan
    coulomb_torque_nm: float = math.nan

    @property
    def duration_s(self) -> float:
        return self.cycles / self.frequency_hz

    @property
    def reversals_per_direction(self) -> Dict[int, int]:
        """Reversals of the cosine: m = 1 .. 2 cycles - 1, odd m to -x (cycles), even to +x."""
        return {1: self.cycles - 1, -1: self.cycles}

    def as_reference(self) -> Dict[str, object]:
        """The reference fields, for ``scenario.with_reference(**motion.as_reference())``."""
        return {'amplitude_m': self.amplitude_m, 'frequency_hz': self.frequency_hz,
                'cycles': self.cycles}

    def apply(self, scenario: Scenario) -> Scenario:
        """``scenario`` with this motion as its reference (any scenario: the plant is kept)."""
        return scenario.with_reference(**self.as_reference())

    def describe(self) -> str:
        text = (f'r = A (1 - cos 2 pi f t), A = {self.amplitude_m * 1e6:.4g} um, '
                f'f = {self.frequency_hz:.4g} Hz, {self.cycles} cycles ({self.duration_s:.4g} s, '
                f'reversals {self.reversals_per_direction[1]} to +x, '
                f'{self.reversals_per_direction[-1]} to -x)')
        if math.isfinite(self.inertia_torque_nm) and self.coulomb_torque_nm > 0.0:
            tc = self.coulomb_torque_nm
            text += (f'; at the reversal J_n a / R = {self.inertia_torque_nm / tc:.2%} of Tc, '
                     f'D_n v / R = {self.viscous_torque_pre_rolling_nm / tc:.2%} of Tc at the end '
                     f'of pre-rolling ({self.viscous_torque_peak_nm / tc:.2%} at peak velocity), '
                     f'{self.samples_over_pre_rolling:.0f} samples over pre-rolling')
        return text


def _round_down(value: float, digits: int = 2) -> float:
    """``value`` > 0 rounded down to ``digits`` significant digits (0.503 -> 0.5)."""
    exponent = math.floor(math.log10(value)) - digits + 1
    scale = 10.0 ** exponent
    return math.floor(value / scale + 1e-9) * scale


def motion_figures(scenario: Scenario, amplitude_m: float, frequency_hz: float,
                   cycles: int) -> IdentificationMotion:
    """The motion and its figures of merit for the scenario's nominal model."""
    nominal = scenario.nominal_model
    width = scenario.friction_model.pre_rolling_displacement_m
    omega = 2.0 * math.pi * frequency_hz
    accel = amplitude_m * omega ** 2
    v_pre_rolling = math.sqrt(2.0 * width * accel)
    return IdentificationMotion(
        amplitude_m=amplitude_m, frequency_hz=frequency_hz, cycles=int(cycles),
        inertia_torque_nm=nominal.inertia_kgm2 * accel / nominal.lead_m_per_rad,
        viscous_torque_pre_rolling_nm=(nominal.viscosity_nms_per_rad * v_pre_rolling
                                       / nominal.lead_m_per_rad),
        viscous_torque_peak_nm=(nominal.viscosity_nms_per_rad * amplitude_m * omega
                                / nominal.lead_m_per_rad),
        samples_over_pre_rolling=math.sqrt(2.0 * width / accel) / scenario.sample_period_s,
        coulomb_torque_nm=scenario.friction_model.coulomb_torque_nm)


def identification_motion(scenario: Scenario, *, samples_over_pre_rolling: float = 200.0,
                          stroke_widths: float = 10.0, repeats: int = 3) -> IdentificationMotion:
    """The motion for identifying the friction of ``scenario``'s axis (apply it with ``.apply``).

    * stroke 2A = ``stroke_widths`` x the nominal pre-rolling width (10 x 10 um = 100 um): the
      stage reverses from the rolling region, and the plateau is seen over several widths;
    * the acceleration at the reversal a = A (2 pi f)^2 such that the stage takes
      ``samples_over_pre_rolling`` samples to cross the pre-rolling region from the reversal
      (d = a t^2 / 2): a = 2 d_pr / (N Ts)^2; f is then rounded down to two significant digits
      (0.503 -> 0.5 Hz at Ts = 1 ms). With the paper's constants the inertia torque at the
      reversal is 0.1 % of Tc and the viscous torque 0.2 %: errors of 20 % in J_n or D_n
      cost less than 0.05 % of Tc (the paper's 5 mm, 1 Hz motion: 46 % and 60 %, 10 samples);
    * ``repeats`` reversals to +x (cycles = repeats + 1; one more to -x).
    """
    if not samples_over_pre_rolling > 0.0 or not stroke_widths > 2.0:
        raise IdentificationError('identification motion: samples_over_pre_rolling must be > 0 '
                                  'and stroke_widths > 2')
    if int(repeats) < 1:
        raise IdentificationError(f'identification motion: repeats must be >= 1, got {repeats!r}')
    width = scenario.friction_model.pre_rolling_displacement_m
    amplitude = 0.5 * stroke_widths * width
    accel = 2.0 * width / (samples_over_pre_rolling * scenario.sample_period_s) ** 2
    frequency = _round_down(math.sqrt(accel / amplitude) / (2.0 * math.pi))
    return motion_figures(scenario, amplitude, frequency, int(repeats) + 1)
