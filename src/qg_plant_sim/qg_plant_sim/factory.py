"""Build the simulated stage of a scenario (the one place that maps scenario keys to the simulator).

The rigid plant of eq. (1) with symmetric friction, no current lag and no encoder noise (the
default scenario, and every scenario that only changes R, K_T, J, D or the friction's Tc,
width and shape) is BallScrewSimulator, exactly as before. Any structural variant
(PlantParams.variants: two-inertia, direction-dependent Tc, current-loop lag, encoder noise)
is VariantStageSimulator (qg_plant_sim.plant_variants), which has the same interface.
"""

from __future__ import annotations

from typing import Union

from qg_common.scenario import PlantParams, Scenario

from .dynamics import RigidStageModel, TwoInertiaStageModel
from .plant_variants import VariantStageSimulator
from .simulator import BallScrewSimulator

__all__ = ['stage_model', 'variant_stage_model', 'simulator_from_scenario']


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


def simulator_from_scenario(scenario: Scenario, *, rolling_shortcut: bool = True
                            ) -> Union[BallScrewSimulator, VariantStageSimulator]:
    """A fresh simulator at rest, as the scenario's ``plant`` section describes it."""
    plant = scenario.plant
    if not plant.variants:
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
    ti = plant.two_inertia
    return VariantStageSimulator(
        variant_stage_model(plant),
        coulomb_torque_positive_nm=plant.friction.tc_positive_nm,
        coulomb_torque_negative_nm=plant.friction.tc_negative_nm,
        pre_rolling_displacement_m=plant.friction.pre_rolling_displacement_m,
        shape_exponent=plant.friction.shape_exponent,
        motor_side_friction_fraction=ti.motor_side_friction_fraction if ti is not None else 0.0,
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
