"""The closed loop eq. (9) needs (no rclpy): the nominal plant P_n, the pole-placement PID at a
bandwidth, the loop's period and the encoder resolution; the scenario's, each overridable."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Tuple

from qg_common.scenario import NominalModel, Scenario
from qg_controller.design import DesignError, PidDesign, design_pid

from .checks import check_numbers
from .errors import TuningError

__all__ = ['LoopModel', 'loop_from_scenario']


@dataclass(frozen=True)
class LoopModel:
    """The closed loop eq. (9) needs: P_n (R, K_T, J_n, D_n), the quadruple pole at
    -2 pi bandwidth_hz, the controller's sample period, and the encoder resolution.
    overrides: which values differ from the scenario (for the report)."""

    nominal_model: NominalModel
    bandwidth_hz: float
    sample_period_s: float
    encoder_resolution_m: float
    scenario_name: str = ''
    overrides: Tuple[str, ...] = ()

    def design(self, sample_period_s: Optional[float] = None) -> PidDesign:
        """The controller's pole-placement PID (qg_controller.design.design_pid) at
        ``sample_period_s`` (default the loop's)."""
        try:
            return design_pid(self.nominal_model, 2.0 * math.pi * self.bandwidth_hz,
                              sample_period_s or self.sample_period_s)
        except DesignError as exc:
            raise TuningError(f'the closed loop of eq. (9): {exc}') from None

    def describe(self) -> str:
        m = self.nominal_model
        text = (f'R = {m.lead_m_per_rad * 1e3:.6g} mm/rad, K_T = {m.torque_constant_nm_per_a:.6g} '
                f'Nm/A, J_n = {m.inertia_kgm2:.6g} kgm^2, D_n = {m.viscosity_nms_per_rad:.6g} '
                f'Nms/rad, 4 poles at -2 pi {self.bandwidth_hz:.6g} Hz')
        if self.overrides:
            text += f' (scenario "{self.scenario_name}" with {", ".join(self.overrides)})'
        else:
            text += f' (scenario "{self.scenario_name}")'
        return text


def loop_from_scenario(scenario: Scenario, *, lead_m_per_rad: Optional[float] = None,
                       torque_constant_nm_per_a: Optional[float] = None,
                       inertia_kgm2: Optional[float] = None,
                       viscosity_nms_per_rad: Optional[float] = None,
                       bandwidth_hz: Optional[float] = None,
                       sample_period_s: Optional[float] = None,
                       encoder_resolution_m: Optional[float] = None) -> LoopModel:
    """The scenario's loop, with any value replaced (None: the scenario's)."""
    given = {'lead': lead_m_per_rad, 'torque constant': torque_constant_nm_per_a,
             'inertia': inertia_kgm2, 'viscosity': viscosity_nms_per_rad,
             'bandwidth': bandwidth_hz, 'loop period': sample_period_s,
             'encoder resolution': encoder_resolution_m}
    check_numbers(given, positive=[n for n in given if n not in ('viscosity', 'encoder resolution')],
                  refuse=lambda name, what, value: TuningError(f'the {name} {what}, got {value!r}'))
    m = scenario.nominal_model
    model = NominalModel(
        lead_m_per_rad=m.lead_m_per_rad if lead_m_per_rad is None else lead_m_per_rad,
        torque_constant_nm_per_a=(m.torque_constant_nm_per_a if torque_constant_nm_per_a is None
                                  else torque_constant_nm_per_a),
        inertia_kgm2=m.inertia_kgm2 if inertia_kgm2 is None else inertia_kgm2,
        viscosity_nms_per_rad=(m.viscosity_nms_per_rad if viscosity_nms_per_rad is None
                               else viscosity_nms_per_rad))
    overrides = tuple(f'{name} {value:g}' for name, value in given.items() if value is not None)
    return LoopModel(
        nominal_model=model,
        bandwidth_hz=(scenario.controller.closed_loop_bandwidth_hz if bandwidth_hz is None
                      else bandwidth_hz),
        sample_period_s=scenario.sample_period_s if sample_period_s is None else sample_period_s,
        encoder_resolution_m=(scenario.plant.encoder_resolution_m if encoder_resolution_m is None
                              else encoder_resolution_m),
        scenario_name=scenario.name, overrides=overrides)
