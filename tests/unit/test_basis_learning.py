"""qg_tuner.basis_learning: the feedforward's own error and the lobe, over the half-period."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import yaml

from qg_common.scenario import default_scenario_path
from qg_stack import sweep
from qg_tuner.basis_learning import feedforward_basis, parameter_update, period_response
from qg_tuner.errors import LearningError
from qg_tuner.learning import LearningOptions


def test_the_period_response_is_the_pulse_response_of_the_periodic_input():
    """Two half-periods of n samples, the waveforms w_-1 then w_+1 applied with the signs of
    their reversals, repeated: the error of the last window of each direction, mirrored, is
    what the lifted model says (a direct convolution over the whole history)."""
    rng = np.random.default_rng(3)
    n = 12
    # A loop that settles within the half-period (its pulse response 0 from n samples on).
    pulse = np.where(np.arange(2 * n) < n, np.exp(-np.arange(2 * n) / 5.0)
                     * np.sin(np.arange(2 * n) / 2.0), 0.0)
    w = {-1: rng.normal(size=n), 1: rng.normal(size=n)}
    directions = [-1, 1, -1, 1, -1, 1]
    # The current applied is -d w_d (the learned correction's sign), window after window.
    current = np.concatenate([-d * w[d] for d in directions])
    error = np.convolve(current, pulse)[:current.size]       # e[k] = sum_j pulse[k-j] u[j]
    model = period_response(pulse, n) @ np.concatenate([w[-1], w[1]])
    for block, d in enumerate((-1, 1)):
        last = max(i for i, dd in enumerate(directions) if dd == d)
        measured = -d * error[last * n:(last + 1) * n]
        assert np.allclose(model[block * n:(block + 1) * n], measured, atol=1e-12)


@pytest.fixture(scope='module')
def base():
    return yaml.safe_load(default_scenario_path().read_text())


def row(base, parameter, label, **options):
    mismatch = next(m for m in sweep.mismatches(base, quick=False)
                    if (m.parameter, m.label) == (parameter, label))
    return sweep.run_case(base, mismatch, 20.0, 'inverse',
                          learning_options=dataclasses.replace(LearningOptions(), **options))


def test_the_feedforwards_inertia_error_is_learned_where_the_lobe_alone_fell_short(base):
    """J/J_n = 1.2: the frictionless plant's own error (the feedforward's inertia) lasts the
    half-period; the lobe alone (feedforward_basis off) leaves 57.7 nm, over the bound of 10 %
    (41.5 nm), the basis and the lobe (the default) less than it in three rounds, no glitch
    larger."""
    now = row(base, 'J/J_n', '1.2')
    lobe_only = row(base, 'J/J_n', '1.2', feedforward_basis=False)
    bound = 0.1 * now.conv_inverse
    assert lobe_only.learned_inverse > bound
    assert now.learned_inverse < 0.7 * bound and now.learned_runs == 3
    assert now.learned_glitch <= now.conv_glitch + 1e-9
    assert all('feedforward basis and lobe' in r for r in now.learning['responses'])
    assert 'feedforward basis and lobe' not in ' '.join(lobe_only.learning['responses'])
    assert now.learning['learn_window_s'] == pytest.approx(0.5)      # the half-period


def test_a_lobe_that_ends_in_the_window_keeps_the_lobe_alone(base):
    """tau_i = 1 ms: the error ends in the window: the basis is not used, the numbers are
    the lobe's (the same with the option off)."""
    now = row(base, 'tau_i [ms]', '1')
    lobe_only = row(base, 'tau_i [ms]', '1', feedforward_basis=False)
    assert 'feedforward basis and lobe' not in ' '.join(now.learning['responses'])
    assert now.learned_inverse == lobe_only.learned_inverse
    assert now.learning['learn_window_s'] < 0.3


@pytest.mark.parametrize('name, value', [('glitch_weight', 0.0), ('glitch_window_s', -0.01),
                                         ('feedforward_basis', 1)])
def test_the_half_period_options_are_checked(name, value):
    with pytest.raises(LearningError, match=name):
        dataclasses.replace(LearningOptions(), **{name: value}).check()


def test_each_parameter_is_regularized_against_its_own_curvature():
    """Two parameters whose columns differ in size by 1000: with rho = r ||R_i||^2 each is
    moved by the same fraction 1 / (1 + r) of its least-squares step (orthogonal columns);
    a single rho over sigma_max^2 would leave the small one nearly where it was."""
    response = np.zeros((4, 2))
    response[0, 0], response[1, 1] = 1000.0, 1.0
    error = np.array([-2000.0, -3.0, 0.0, 0.0])
    step = parameter_update(response, error, np.ones(4), regularization=0.25)
    assert step == pytest.approx([2.0 / 1.25, 3.0 / 1.25])


def test_the_friction_level_is_a_basis_function_where_the_table_current_is_recorded(base):
    """The reference's acceleration and velocity and the table's current, each of peak 1, the
    table's the sign of the motion after the pre-rolling (mirrored: the same for both
    directions); without the table's current, the two of the feedforward's inertia and
    viscosity."""
    from qg_stack.closed_loop import simulate
    from qg_tuner.basis_learning import reversal_spacing
    scenario = sweep.scenario_for(base, next(m for m in sweep.mismatches(base, quick=False)
                                             if (m.parameter, m.label) == ('J/J_n', '1.2')))
    recording = simulate(scenario, 'conventional')
    ts = scenario.sample_period_s
    n = reversal_spacing(recording, ts)
    basis = feedforward_basis(recording, ts, n)
    assert basis.shape == (2 * n, 3)
    assert np.max(np.abs(basis), axis=0) == pytest.approx([1.0, 1.0, 1.0])
    friction = basis[:, 2]
    assert friction[n // 2] == pytest.approx(friction[n + n // 2])      # mirrored alike
    assert np.all(np.abs(friction[n // 4:n // 2]) > 0.99)        # past the pre-rolling: +-T_c
    without = dataclasses.replace(recording, current_friction_compensation_a=None)
    assert feedforward_basis(without, ts, n).shape == (2 * n, 2)
