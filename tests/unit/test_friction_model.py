"""The friction-model interface, its registry, the exact ZOH and the plant's fast start."""

import copy
import subprocess
import sys

import numpy as np
import pytest
import yaml
from scipy.signal import cont2discrete

from qg_common.scenario import ScenarioError, scenario_directory, scenario_from_mapping
from qg_plant_sim.dynamics import RigidStageModel, TwoInertiaStageModel, zoh_matrices
from qg_plant_sim.factory import simulator_from_scenario
from qg_plant_sim.friction import DirectionalRollingFriction, RollingFriction
from qg_plant_sim.friction_model import (
    FRICTION_MODELS,
    FrictionModel,
    UnknownFrictionModelError,
    build_friction_model,
)
from qg_plant_sim.friction_table_writer import model_friction_table
from qg_plant_sim.plant_variants import linear_plant

BASE = yaml.safe_load((scenario_directory() / 'paper_n2.yaml').read_text())


def with_friction(**friction):
    data = copy.deepcopy(BASE)
    data['plant'].setdefault('friction', {}).update(friction)
    return scenario_from_mapping(data)


@pytest.mark.parametrize('model', [
    RigidStageModel(1.91e-3, 0.715, 0.015, 0.1),
    TwoInertiaStageModel(1.91e-3, 0.715, 0.01, 0.005, 2000.0, 0.3, 0.05, 0.05),
])
@pytest.mark.parametrize('period_s', [1e-3, 1e-5])
def test_zoh_is_bit_for_bit_scipy_signal_cont2discrete(model, period_s):
    A, B, C, D = model.state_space()
    phi, gamma, _, _, _ = cont2discrete((A, B, C, D), period_s, method='zoh')
    mine_phi, mine_gamma = zoh_matrices(A, B, period_s)
    assert np.array_equal(mine_phi, phi) and np.array_equal(mine_gamma, gamma)
    assert mine_phi.strides == phi.strides and mine_gamma.strides == gamma.strides
    for tau_s in (0.0, 2e-4):
        plant = linear_plant(model, tau_s)
        C = np.zeros((1, plant.order))
        expected = cont2discrete((plant.A, plant.B, C, np.zeros((1, 3))), period_s, method='zoh')
        assert all(np.array_equal(a, b) for a, b in zip(plant.zoh(period_s), expected[:2]))


def test_the_maxwell_slip_models_implement_the_protocol():
    for model in (RollingFriction(3.4, 10e-6, 2.0), DirectionalRollingFriction(2.9, 2.7, 10e-6, 2.5)):
        assert isinstance(model, FrictionModel)
        model.torque_at(3e-6)   # a reversal: it last moved in -x
        assert not model.is_rolling
        model.reset(1e-3, 1)
        assert model.is_rolling and model.direction == 1 and model.position_m == 1e-3
        # Directional: Tc_m + T_b, equal to Tc_pos up to rounding.
        assert model.torque_at(2e-3) == pytest.approx(model.rolling_torque_nm(1), abs=1e-12)


def test_registry_default_and_unknown_model():
    assert 'maxwell_slip' in FRICTION_MODELS
    scenario = with_friction()
    assert scenario.plant.friction.model == 'maxwell_slip'
    assert type(simulator_from_scenario(scenario).friction) is RollingFriction
    built = build_friction_model(scenario.plant.friction, share=0.5)
    assert built.rolling_torque_nm(1) == 0.5 * scenario.plant.friction.coulomb_torque_nm
    unknown = with_friction(model='lugre')
    with pytest.raises(UnknownFrictionModelError, match='unknown friction model "lugre" '
                       r'\(known: maxwell_slip\)') as error:
        simulator_from_scenario(unknown)
    assert isinstance(error.value, ScenarioError) and 'plant: friction' in str(error.value)
    with pytest.raises(UnknownFrictionModelError):
        model_friction_table(unknown.plant.friction, 1e-7)
    with pytest.raises(ScenarioError, match='"model" must be a friction model'):
        with_friction(model=3)


def test_plant_node_starts_without_scipy_signal_and_matplotlib():
    code = ('import sys, qg_plant_sim.node; '
            'print([m for m in sys.modules if m.startswith(("scipy.signal", "matplotlib"))])')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == '[]'
