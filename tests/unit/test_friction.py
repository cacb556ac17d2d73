"""Rolling friction (Masing / Iwan form of the generalized Maxwell-slip model)."""

import numpy as np
import pytest
from scipy.integrate import quad

from qg_plant_sim.friction import (
    RollingFriction,
    reversal_branch_torque_nm,
    shape_function,
    virgin_curve_torque_nm,
)

TC = 3.4          # N m
D_PR = 10e-6      # m
N_SHAPE = 2.0
PARAMS = (TC, D_PR, N_SHAPE)


def make(direction=-1, x0=0.0, params=PARAMS):
    return RollingFriction(*params, initial_position_m=x0, initial_direction=direction)


def run(friction, path):
    return np.array([friction.torque_at(float(x)) for x in path])


class MaxwellSlipOracle:
    """Independent discrete Maxwell-slip model: M elasto-slip (Jenkins) elements in parallel.

    Element i: stiffness k_i, slip displacement delta_i in (0, d_pr / 2]. Its
    deflection z_i = clip(z_i + dx, -delta_i, delta_i); the torque is sum k_i z_i.
    The stiffnesses make sum min(k_i delta, k_i delta_i) interpolate F0 linearly
    between the slip displacements (F0 concave, so every k_i >= 0).
    """

    def __init__(self, tc, d_pr, n, direction, m=2000):
        self.delta = d_pr / 2.0 * np.arange(1, m + 1) / m
        f0 = tc * (1.0 - (1.0 - 2.0 * np.concatenate(([0.0], self.delta)) / d_pr) ** n)
        active_stiffness = np.diff(f0) / (d_pr / 2.0 / m)   # sum of k_j with delta_j >= delta_i
        self.k = active_stiffness - np.append(active_stiffness[1:], 0.0)
        assert np.all(self.k >= -1e-9 * active_stiffness.max())
        self.z = direction * self.delta.copy()   # saturated: rolling region
        self.x = 0.0

    def reset_position(self, x):
        self.x = x

    def torque_at(self, x):
        self.z = np.clip(self.z + (x - self.x), -self.delta, self.delta)
        self.x = x
        return float(self.k @ self.z)


def test_shape_and_branch_functions():
    assert shape_function(0.0, 2.0) == 0.0
    assert shape_function(1.0, 2.0) == 1.0
    assert shape_function(3.0, 2.0) == 1.0
    assert shape_function(0.5, 2.0) == pytest.approx(0.75)
    d = np.linspace(0.0, 2 * D_PR, 201)
    branch = reversal_branch_torque_nm(d, *PARAMS)
    assert isinstance(branch, np.ndarray) and branch.shape == d.shape
    assert branch[0] == -TC
    assert np.all(branch[d >= D_PR] == TC)
    assert np.all(np.diff(branch) >= 0.0)
    # Float and array give the same values; Masing: branch = -Tc + 2 F0(d / 2).
    assert reversal_branch_torque_nm(float(d[37]), *PARAMS) == pytest.approx(branch[37], abs=1e-15)
    assert np.allclose(branch, -TC + 2.0 * virgin_curve_torque_nm(d / 2.0, *PARAMS), atol=1e-14)
    with pytest.raises(ValueError):
        reversal_branch_torque_nm(0.0, TC, 0.0, N_SHAPE)


def test_reaches_exactly_tc_at_pre_rolling_width_and_stays():
    f = make(direction=-1)
    assert f.is_rolling and f.torque_nm == -TC
    path = np.linspace(0.0, D_PR, 1001)[1:]
    torques = run(f, path)
    assert not np.any(np.diff(torques) < 0.0)
    assert torques[-1] == TC
    assert f.is_rolling and f.direction == 1
    assert np.all(run(f, np.linspace(D_PR, 5 * D_PR, 100)) == TC)
    # The branch equals the function the controller tabulates.
    g = make(direction=-1)
    d = np.linspace(0.0, 1.5 * D_PR, 377)[1:]
    assert np.allclose(run(g, d), reversal_branch_torque_nm(d, *PARAMS), atol=1e-13)


def test_odd_symmetry():
    rng = np.random.default_rng(1)
    path = np.cumsum(rng.normal(0.0, 0.6e-6, 3000))
    for direction in (1, -1):
        t_pos = run(make(direction=direction), path)
        t_neg = run(make(direction=-direction), -path)
        assert np.array_equal(t_neg, -t_pos)


@pytest.mark.parametrize('amplitude', [0.3 * D_PR, 0.8 * D_PR, 1.7 * D_PR])
def test_energy_dissipated_over_a_closed_loop_equals_area_between_branches(amplitude):
    f = make(direction=-1)
    up = np.linspace(0.0, amplitude, 20001)
    down = up[::-1]
    t_up = run(f, up)
    t_down = run(f, down)
    assert f.is_rolling and f.torque_nm == -TC            # the loop has closed at its start
    work = np.trapezoid(t_up, up) + np.trapezoid(t_down, down)   # closed-loop integral of T dx [N m m]
    assert work > 0.0

    t_turn = reversal_branch_torque_nm(amplitude, *PARAMS)

    def upper(x):
        return reversal_branch_torque_nm(x, *PARAMS)

    def lower(x):  # branch from the turning point back to -x (Masing, mirrored)
        return t_turn - 2.0 * TC * shape_function((amplitude - x) / D_PR, N_SHAPE)

    area, _ = quad(lambda x: upper(x) - lower(x), 0.0, amplitude, limit=200,
                   points=[max(amplitude - D_PR, 0.0), min(D_PR, amplitude)])
    assert work == pytest.approx(area, rel=1e-6)


def test_nested_reversal_closes_its_loop_and_continues_on_the_outer_branch():
    f = make(direction=-1)
    run(f, np.linspace(0.0, 6e-6, 61)[1:])
    t_turn = f.torque_nm
    assert t_turn == pytest.approx(reversal_branch_torque_nm(6e-6, *PARAMS), abs=1e-14)
    run(f, np.linspace(6e-6, 3e-6, 31)[1:])                     # nested reversal
    assert len(f.turning_points) == 2
    t_back = run(f, np.linspace(3e-6, 6e-6, 31)[1:])            # back to the turning point
    assert t_back[-1] == pytest.approx(t_turn, abs=1e-12)
    assert len(f.turning_points) == 1                            # inner loop wiped out
    further = np.linspace(6e-6, 12e-6, 61)[1:]
    assert np.allclose(run(f, further), reversal_branch_torque_nm(further, *PARAMS), atol=1e-12)
    assert f.is_rolling


def test_overshooting_a_turning_point_in_one_step_wipes_the_inner_loop():
    f = make(direction=-1)
    for x in (5e-6, 2e-6, 4e-6, 3e-6):  # two nested loops
        f.torque_at(x)
    assert len(f.turning_points) == 4   # 0 (from rolling), 5, 2, 4 um
    g = make(direction=-1)
    g.torque_at(7e-6)
    assert f.torque_at(7e-6) == pytest.approx(g.torque_nm, abs=1e-12)
    assert f.snapshot()[3] == g.snapshot()[3]


@pytest.mark.parametrize('start', [0.0, 2e-6, 6e-6, 15e-6])
def test_no_jump_at_reversals(start):
    lipschitz = 2.0 * TC * N_SHAPE / D_PR          # steepest slope of any branch [N m / m]
    reference = make(direction=-1)
    run(reference, np.linspace(0.0, start, 50)[1:] if start else [])
    previous = None
    for eps in (1e-7, 1e-9, 1e-11, 1e-13):
        f = reference.copy()
        t0 = f.torque_nm
        t1 = f.torque_at(start - f.direction * eps)   # reversal: against the last motion
        assert f.direction != reference.direction
        jump = abs(t1 - t0)
        assert jump <= lipschitz * eps * (1 + 1e-6) + 1e-15
        if previous is not None:
            assert jump < previous
        previous = jump
    assert reference.snapshot()[1] == start        # copies are independent


def test_matches_discrete_maxwell_slip_oracle_on_a_random_path_with_nested_reversals():
    rng = np.random.default_rng(7)
    # Random walk with reversals of all sizes: many nested loops inside pre-rolling,
    # some excursions into the rolling region.
    steps = rng.normal(0.0, 0.25e-6, 6000) + 0.04e-6 * np.sign(np.sin(np.arange(6000) / 400.0))
    path = np.cumsum(steps)
    for direction in (-1, 1):
        masing = make(direction=direction)
        oracle = MaxwellSlipOracle(TC, D_PR, N_SHAPE, direction)
        t_masing = run(masing, path)
        t_oracle = np.array([oracle.torque_at(float(x)) for x in path])
        # Brief: within ~1e-3 Tc; measured ~3e-7 Tc (the oracle's piecewise-linear F0).
        assert np.max(np.abs(t_masing - t_oracle)) < 1e-5 * TC
    # The path really exercised memory: deep stacks and the rolling region.
    depths, rolling = [], 0
    f = make()
    for x in path:
        f.torque_at(float(x))
        depths.append(len(f.turning_points))
        rolling += f.is_rolling
    assert max(depths) >= 4 and rolling > 100


def test_zero_increment_changes_nothing_and_copy_snapshot():
    f = make(direction=1)
    f.torque_at(-2e-6)
    snap = f.snapshot()
    assert f.torque_at(-2e-6) == snap[2]
    assert f.snapshot() == snap
    g = f.copy()
    g.torque_at(0.0)
    assert f.snapshot() == snap and g.snapshot() != snap


def test_coulomb_zero_is_frictionless():
    f = RollingFriction(0.0, D_PR, N_SHAPE)
    assert np.all(run(f, np.cumsum(np.random.default_rng(3).normal(0, 1e-6, 500))) == 0.0)
