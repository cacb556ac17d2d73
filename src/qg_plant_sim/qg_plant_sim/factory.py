"""Build the simulated stage of a scenario (the one place that maps scenario keys to the simulator)."""

from __future__ import annotations

from .dynamics import RigidStageModel
from .scenario import PlantParams, Scenario
from .simulator import BallScrewSimulator

__all__ = ['stage_model', 'simulator_from_scenario']


def stage_model(plant: PlantParams) -> RigidStageModel:
    """The linear part of the simulated plant (equal to P_n unless the scenario overrides it)."""
    return RigidStageModel(
        lead_m_per_rad=plant.lead_m_per_rad,
        torque_constant_nm_per_a=plant.torque_constant_nm_per_a,
        inertia_kgm2=plant.inertia_kgm2,
        viscosity_nms_per_rad=plant.viscosity_nms_per_rad,
    )


def simulator_from_scenario(scenario: Scenario, *, rolling_shortcut: bool = True) -> BallScrewSimulator:
    """A fresh simulator at rest, as the scenario's ``plant`` section describes it."""
    plant = scenario.plant
    return BallScrewSimulator(
        stage_model(plant),
        coulomb_torque_nm=plant.friction.coulomb_torque_nm,
        pre_rolling_displacement_m=plant.friction.pre_rolling_displacement_m,
        shape_exponent=plant.friction.shape_exponent,
        substeps_per_sample=plant.substeps_per_sample,
        sample_period_s=scenario.sample_period_s,
        encoder_resolution_m=plant.encoder_resolution_m,
        initial_position_m=plant.initial_position_m,
        initial_friction_direction=plant.initial_friction_direction,
        rolling_shortcut=rolling_shortcut,
    )
