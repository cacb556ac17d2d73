"""Build the simulated stage of a scenario (the one place that maps scenario keys to the simulator).

The rigid plant of eq. (1) with symmetric friction, no current lag and no encoder noise (the
default scenario, and every scenario that only changes R, K_T, J, D or the friction's
parameters) is BallScrewSimulator, its linear part in plain floats. Any structural variant
(PlantParams.variants: two-inertia, direction-dependent Tc, current-loop lag, encoder noise)
is VariantStageSimulator (qg_plant_sim.plant_variants), which has the same interface. The
friction models come from the registry ``friction_model.FRICTION_MODELS`` by the scenario's
``plant: friction: model``.
"""

from __future__ import annotations

from typing import Union

from qg_common.scenario import PlantParams, Scenario

from .dynamics import RigidStageModel, TwoInertiaStageModel
from .friction_model import FrictionModel, build_friction_model
from .plant_variants import VariantStageSimulator
from .simulator import BallScrewSimulator

__all__ = ['stage_model', 'variant_stage_model', 'plant_friction_model', 'simulator_from_scenario']


def stage_model(plant: PlantParams) -> RigidStageModel:
    """The linear part of the simulated plant (equal to P_n unless the scenario overrides it).

    For a two-inertia plant this is its rigid-body view (J = J_m + J_t, D = D_m + D_t)."""
    return RigidStageModel(
        lead_m_per_rad=plant.lead_m_per_rad,
        torque_constant_nm_per_a=plant.torque_constant_nm_per_a,
        inertia_kgm2=plant.inertia_kgm2,
        viscosity_nms_per_rad=plant.viscosity_nms_per_rad,
    )


def variant_stage_model(plant: PlantParams) -> Union[RigidStageModel, TwoInertiaStageModel]:
    """The linear part as simulated: the two-inertia model when the scenario has one."""
    ti = plant.two_inertia
    if ti is None:
        return stage_model(plant)
    return TwoInertiaStageModel(
        lead_m_per_rad=plant.lead_m_per_rad,
        torque_constant_nm_per_a=plant.torque_constant_nm_per_a,
        motor_inertia_kgm2=ti.motor_inertia_kgm2,
        table_inertia_kgm2=ti.table_inertia_kgm2,
        stiffness_nm_per_rad=ti.stiffness_nm_per_rad,
        damping_nms_per_rad=ti.damping_nms_per_rad,
        motor_viscosity_nms_per_rad=ti.motor_viscosity_nms_per_rad,
        table_viscosity_nms_per_rad=ti.table_viscosity_nms_per_rad,
    )


def plant_friction_model(scenario: Scenario, share: float = 1.0) -> FrictionModel:
    """The model of ``share`` of the plant's friction, at rest at the plant's initial position."""
    plant = scenario.plant
    return build_friction_model(plant.friction, share=share,
                                initial_position_m=plant.initial_position_m,
                                initial_direction=plant.initial_friction_direction,
                                where=f'{scenario.source_path or scenario.name}: plant: friction')


def simulator_from_scenario(scenario: Scenario, *, rolling_shortcut: bool = True
                            ) -> Union[BallScrewSimulator, VariantStageSimulator]:
    """A fresh simulator at rest, as the scenario's ``plant`` section describes it."""
    plant = scenario.plant
    if not plant.variants:
        return BallScrewSimulator(
            stage_model(plant),
            friction=plant_friction_model(scenario),
            substeps_per_sample=plant.substeps_per_sample,
            sample_period_s=scenario.sample_period_s,
            encoder_resolution_m=plant.encoder_resolution_m,
            initial_position_m=plant.initial_position_m,
            initial_friction_direction=plant.initial_friction_direction,
            rolling_shortcut=rolling_shortcut,
        )
    ti = plant.two_inertia
    motor_share = ti.motor_side_friction_fraction if ti is not None else 0.0
    return VariantStageSimulator(
        variant_stage_model(plant),
        table_friction=plant_friction_model(scenario, 1.0 - motor_share),
        motor_friction=plant_friction_model(scenario, motor_share) if motor_share > 0.0 else None,
        current_loop_time_constant_s=plant.current_loop_time_constant_s,
        substeps_per_sample=plant.substeps_per_sample,
        sample_period_s=scenario.sample_period_s,
        encoder_resolution_m=plant.encoder_resolution_m,
        encoder_noise_std_m=plant.encoder_noise_std_m,
        encoder_noise_seed=plant.encoder_noise_seed,
        initial_position_m=plant.initial_position_m,
        initial_friction_direction=plant.initial_friction_direction,
        rolling_shortcut=rolling_shortcut,
    )
