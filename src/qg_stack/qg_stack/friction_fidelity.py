"""How close a friction table is to the simulated plant's own friction (simulated plants only).

The figure run_stack reports for the table its cases use (``friction_table`` in the JSON): the
largest |table - plant branch| over the displacement 0 .. 10 um from a reversal (or the plant's
pre-rolling width when it is wider), divided by the plant's Tc. The plant's branch is
``qg_plant_sim.friction.reversal_branch_torque_nm`` with the scenario's plant friction (for a
direction-dependent Tc, their mean: the symmetric part a table can hold).
"""

from __future__ import annotations

from pathlib import Path
from typing import Union

import numpy as np

from qg_common.scenario import Scenario
from qg_controller.friction_table import load_table
from qg_plant_sim.friction import reversal_branch_torque_nm

__all__ = ['table_error_fraction_of_tc', 'EVALUATED_WIDTH_M']

EVALUATED_WIDTH_M = 10.0e-6
POINTS = 2001


def table_error_fraction_of_tc(scenario: Scenario, table_path: Union[str, Path]) -> float:
    """max over d in [0, max(10 um, d_pr)] of |T_table(d) - T_plant(d)| / Tc."""
    friction = scenario.plant.friction
    tc = friction.coulomb_torque_nm
    width = max(EVALUATED_WIDTH_M, friction.pre_rolling_displacement_m)
    table = load_table(table_path)
    d = np.linspace(0.0, width, POINTS)
    plant = reversal_branch_torque_nm(d, tc, friction.pre_rolling_displacement_m,
                                      friction.shape_exponent)
    got = np.array([table.branch_nm(float(v)) for v in d])
    return float(np.max(np.abs(got - plant)) / tc)
