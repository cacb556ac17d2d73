"""Fixtures shared by the unit tests: the default scenario and what is designed from it."""

import pytest

from qg_common.scenario import load_scenario
from qg_controller.design import design_from_scenario


@pytest.fixture(scope='module')
def scenario():
    return load_scenario()


@pytest.fixture(scope='module')
def model(scenario):
    """The nominal model P_n of eq. (1)."""
    return scenario.nominal_model


@pytest.fixture(scope='module')
def design(scenario):
    """The pole-placement PID the controller and the tuner use."""
    return design_from_scenario(scenario)
