"""Stepping of the ball-screw stage with rolling friction."""

import math
from decimal import Decimal, localcontext

import control
import numpy as np
import pytest

from qg_plant_sim.dynamics import RigidStageModel
from qg_plant_sim.friction import reversal_branch_torque_nm
from qg_plant_sim.simulator import BallScrewSimulator

R, KT, J, D = 1.91e-3, 0.715, 0.015, 0.1
TC, D_PR, N_SHAPE = 3.4, 10e-6, 2.0
TS, N_SUB = 1e-3, 100
MODEL = RigidStageModel(R, KT, J, D)


def make(coulomb=TC, direction=-1, shortcut=True, x0=0.0, resolution=1e-9):
    return BallScrewSimulator(
        MODEL, coulomb_torque_nm=coulomb, pre_rolling_displacement_m=D_PR,
        shape_exponent=N_SHAPE, substeps_per_sample=N_SUB, sample_period_s=TS,
        encoder_resolution_m=resolution, initial_position_m=x0,
        initial_friction_direction=direction, rolling_shortcut=shortcut)


def feedforward_current(k, amplitude=5e-3, frequency=1.0):
    """Current [A] an inverse model would apply for r = A (1 - cos 2 pi f t), friction included."""
    w = 2.0 * math.pi * frequency
    t = k * TS
    r = amplitude * (1.0 - math.cos(w * t))
    dr = amplitude * w * math.sin(w * t)
    ddr = amplitude * w * w * math.cos(w * t)
    phase = (t * frequency) % 1.0
    if phase < 0.5:   # moving in +x since the reversal at r = 0
        friction = reversal_branch_torque_nm(r, TC, D_PR, N_SHAPE)
    else:             # moving in -x since the reversal at r = 2 A
        friction = -reversal_branch_torque_nm(2.0 * amplitude - r, TC, D_PR, N_SHAPE)
    return (J * ddr / R + D * dr / R + friction) / KT


def exact_zoh_positions(currents):
    """Samples of eq. (1) under ZOH current, in 40-digit decimal arithmetic (independent reference).

    x'' = (R/J) K_T i - a x', a = D/J: the exact ZOH step over Ts in closed form.
    """
    with localcontext() as ctx:
        ctx.prec = 40
        a = Decimal(D) / Decimal(J)
        b = Decimal(R) / Decimal(J) * Decimal(KT)
        ts = Decimal(TS)
        e = (-a * ts).exp()
        phi_xv, phi_vv = (1 - e) / a, e
        gamma_x, gamma_v = b * (ts - (1 - e) / a) / a, b * (1 - e) / a
        x = v = Decimal(0)
        positions = [0.0]
        for i in currents:
            i = Decimal(float(i))
            x, v = x + phi_xv * v + gamma_x * i, phi_vv * v + gamma_v * i
            positions.append(float(x))
    return np.array(positions)


def test_frictionless_equals_exact_zoh_discretisation_of_eq1():
    rng = np.random.default_rng(11)
    currents = rng.uniform(-3.0, 3.0, 400)
    sim = make(coulomb=0.0)
    positions = [sim.position_m]
    for i in currents:
        sim.step(float(i))
        positions.append(sim.position_m)
    positions = np.array(positions)
    assert sim.step_index == len(currents)
    assert sim.time_s == pytest.approx(len(currents) * TS, rel=1e-15)

    exact = exact_zoh_positions(currents)
    scale = np.max(np.abs(exact))
    assert scale > 1e-4
    assert np.max(np.abs(positions - exact)) < 1e-12 * scale

    # python-control's c2d of the same plant, current -> position.
    times = np.arange(len(currents) + 1) * TS
    u = np.append(currents, 0.0)   # the last input does not act on the last sample
    A, B, C, Dm = MODEL.state_space()
    plant_ss = control.c2d(control.ss(A, B * KT, C, Dm), TS, method='zoh')
    from_ss = np.asarray(control.forced_response(plant_ss, T=times, U=u).outputs).ravel()
    assert np.max(np.abs(positions - from_ss)) < 1e-12 * scale
    # The transfer-function form of eq. (1): its polynomial coefficients near the double
    # pole region z ~ 1 carry ~1e-9 relative rounding, hence the looser bound.
    plant_tf = control.c2d(MODEL.transfer_function(), TS, method='zoh')
    from_tf = np.asarray(control.forced_response(plant_tf, T=times, U=u).outputs).ravel()
    assert np.max(np.abs(positions - from_tf)) < 1e-8 * scale


@pytest.mark.parametrize('direction', [1, -1])
def test_constant_current_reaches_the_viscous_steady_velocity(direction):
    current = 6.0   # K_T i = 4.29 N m > Tc
    sim = make(direction=direction)
    velocities = []
    for _ in range(3000):
        sim.step(current)
        velocities.append(sim.velocity_mps)
    v_ss = (KT * current - TC) / D * R
    assert velocities[-1] == pytest.approx(v_ss, rel=1e-7)
    # After any pre-rolling transient the stage accelerates monotonically in +x.
    tail = np.array(velocities[50:])
    assert np.all(np.diff(tail) >= 0.0) and np.all(tail > 0.0)
    assert sim.friction.is_rolling and sim.friction_torque_nm == TC
    if direction == 1:   # already rolling in +x: no pre-rolling at all
        assert np.all(np.diff(velocities) > 0.0)


def test_encoder_quantisation():
    rng = np.random.default_rng(5)
    resolution = 1e-9
    sim = make(resolution=resolution, x0=1.234567891234e-3)
    for i in rng.uniform(-8.0, 8.0, 300):
        sim.step(float(i))
        counts = sim.encoder_counts
        assert isinstance(counts, int)
        assert sim.encoder_position_m == counts * resolution
        error = abs(sim.encoder_position_m - sim.position_m)
        assert error <= resolution / 2 + 4 * np.spacing(abs(sim.position_m))


def test_rolling_shortcut_is_exactly_equivalent_over_a_1hz_cosine_run():
    fast, slow = make(shortcut=True), make(shortcut=False)
    worst = 0.0
    substep_friction_differs = 0.0
    for k in range(1000):
        current = feedforward_current(k)
        fast.step(current)
        slow.step(current)
        worst = max(worst, abs(fast.position_m - slow.position_m))
        substep_friction_differs = max(substep_friction_differs, max(
            abs(a - b) for a, b in zip(fast.last_period_friction_nm, slow.last_period_friction_nm)))
    assert worst < 1e-12
    assert substep_friction_differs < 1e-6
    assert abs(fast.velocity_mps - slow.velocity_mps) < 1e-12
    # The run did reverse (twice) and the shortcut was both taken and declined.
    assert 900 < fast.rolling_shortcut_steps < 1000 and slow.rolling_shortcut_steps == 0
    assert abs(fast.position_m) < 1e-3


def test_last_period_friction_has_one_value_per_substep():
    sim = make(direction=1)
    sim.step(6.0)
    assert len(sim.last_period_friction_nm) == N_SUB   # from rest: no shortcut yet
    sim.step(6.0)
    assert sim.rolling_shortcut_steps == 1
    assert list(sim.last_period_friction_nm) == [TC] * N_SUB


def test_nested_reversal_through_the_simulator_shows_no_friction_jump():
    # Released at rest in the rolling region with no current, the elastic pre-rolling
    # friction pushes the stage back: a decaying oscillation, every reversal nested.
    sim = make(direction=1)
    torques, max_depth = [sim.friction_torque_nm], 0
    for _ in range(80):
        sim.step(0.0)
        torques.extend(sim.last_period_friction_nm)
        max_depth = max(max_depth, len(sim.friction.turning_points))
    torques = np.array(torques)
    assert max_depth >= 3                               # nested reversals happened
    assert torques.max() - torques.min() > TC          # a large swing of the friction...
    assert np.max(np.abs(np.diff(torques))) < 0.02 * TC  # ...without any jump
    assert not sim.friction.is_rolling                 # it stays in pre-rolling
