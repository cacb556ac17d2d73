"""Plant variants: each against an independent expectation, the rigid plant
unchanged bit for bit, and the experiment scenario end to end in process.

The variants are made from paper_n2.yaml (the rigid stage with the n = 2 pre-rolling curve, the
default scenario until its curve was calibrated): its constants are the ones below, and the
experiment stand-in is built on it."""

import copy
import hashlib
import math
import os

import numpy as np
import pytest
import yaml
from scipy.optimize import minimize_scalar

from qg_common.scenario import (
    ScenarioError,
    load_scenario,
    scenario_directory,
    scenario_from_mapping,
)
from qg_plant_sim.dynamics import RigidStageModel, TwoInertiaStageModel
from qg_plant_sim.factory import simulator_from_scenario, variant_stage_model
from qg_plant_sim.friction import (
    DirectionalRollingFriction,
    RollingFriction,
    directional_branch_torque_nm,
    reversal_branch_torque_nm,
)
from qg_plant_sim.plant_variants import INPUT_CURRENT, EncoderNoise, VariantStageSimulator, linear_plant
from qg_plant_sim.simulator import BallScrewSimulator

R, KT, J, D = 1.91e-3, 0.715, 0.015, 0.1
TC, D_PR, N_SHAPE = 3.4, 10e-6, 2.0
TS, N_SUB = 1e-3, 100
PAPER_N2 = scenario_directory() / 'paper_n2.yaml'
BASE = yaml.safe_load(PAPER_N2.read_text())


def scenario_with(**plant):
    """paper_n2 with the plant section updated (nested dicts merged)."""
    data = copy.deepcopy(BASE)
    for key, value in plant.items():
        if isinstance(value, dict) and isinstance(data['plant'].get(key), dict):
            data['plant'][key].update(value)
        else:
            data['plant'][key] = value
    return scenario_from_mapping(data)


def variant(model=None, tc_pos=TC, tc_neg=TC, **kw):
    options = dict(pre_rolling_displacement_m=D_PR, shape_exponent=N_SHAPE,
                   substeps_per_sample=N_SUB, sample_period_s=TS)
    options.update(kw)
    return VariantStageSimulator(model or RigidStageModel(R, KT, J, D),
                                 coulomb_torque_positive_nm=tc_pos,
                                 coulomb_torque_negative_nm=tc_neg, **options)


def cosine_feedforward(k, tc=TC, amplitude=5e-3, frequency=1.0):
    """Current [A] an inverse of eq. (1) with the friction branch applies for r = A(1 - cos)."""
    w = 2.0 * math.pi * frequency
    t = k * TS
    r = amplitude * (1.0 - math.cos(w * t))
    dr = amplitude * w * math.sin(w * t)
    ddr = amplitude * w * w * math.cos(w * t)
    if (t * frequency) % 1.0 < 0.5:
        friction = reversal_branch_torque_nm(r, tc, D_PR, N_SHAPE)
    else:
        friction = -reversal_branch_torque_nm(2.0 * amplitude - r, tc, D_PR, N_SHAPE)
    return (J * ddr / R + D * dr / R + friction) / KT


# -- the rigid plant: unchanged --------------------------------------------------------------

def baseline_currents(n=2000):
    """The fixed current sequence the saved positions below were computed with."""
    out = []
    for k in range(n):
        t = k * 1e-3
        w = 2 * math.pi
        r = 5e-3 * (1 - math.cos(w * t))
        dr = 5e-3 * w * math.sin(w * t)
        ddr = 5e-3 * w * w * math.cos(w * t)
        if t % 1.0 < 0.5:
            f = reversal_branch_torque_nm(r, TC, 10e-6, 2.0)
        else:
            f = -reversal_branch_torque_nm(1e-2 - r, TC, 10e-6, 2.0)
        out.append((J * ddr / R + D * dr / R + f) / KT
                   + 0.3 * math.sin(0.37 * k) * math.sin(0.011 * k))
    return out


# Computed with the code before the plant variants were added (simulator_from_scenario of
# paper_n2.yaml, 2000 periods of baseline_currents): sha256 of the positions after each period
# (float64 bytes), of the per-period friction sums, the shortcut count, and samples. With
# OpenBLAS's Haswell kernel (scripts/qg_env.py pins it): the ZOH matrices' products round
# differently with another kernel.
BASELINE = {
    True: dict(
        positions='926689240ee98bd8a4fd30ac036af04afc3c00fef56506dbff1d27bddc22ae60',
        friction='8438dbf221ab17d919797ad4bdd03d9cce991f0849014e7e251f3c16e96b0321',
        shortcut_steps=1956,
        samples=['0x1.a105258297f86p-24', '0x1.985f1d7750edbp-22', '0x1.ecd7e28c7d803p-11',
                 '0x1.47476f8bff522p-7', '0x1.4747023b7b56fp-7', '0x1.4744ef9649836p-7',
                 '0x1.0eddd292d029ap-8', '-0x1.c67ebd3f7ba59p-18', '0x1.471a817aabc8cp-7',
                 '-0x1.da00aacfc34a3p-18'],
        velocity='-0x1.8a02a5b30b5e6p-14'),
    False: dict(
        positions='8b57409c4f0bd8f4274a75d303cc7c1c03e98011b5d14895ea0cfd53dc27ab49',
        friction='6181643aea6e440d7740277efceada3cb17e43c2db21614a9a32b461016c0d46',
        shortcut_steps=0,
        samples=['0x1.a105258297f86p-24', '0x1.985f1d7750edbp-22', '0x1.ecd7e28c7d2a1p-11',
                 '0x1.47476f8bfe655p-7', '0x1.4747023b7a697p-7', '0x1.4744ef9648959p-7',
                 '0x1.0eddd292cf1b2p-8', '-0x1.c67ebd3f2be49p-18', '0x1.471a817aaadbdp-7',
                 '-0x1.da00aace522cap-18'],
        velocity='-0x1.8a02a5b211ad1p-14'),
}
BASELINE_COUNTS = [97, 5005559, 9987713, 4976530, -6773, 4999919, 9982378, 4975431]
SAMPLE_INDICES = (0, 1, 99, 499, 500, 501, 777, 1000, 1499, 1999)


def rigid_baseline_run(shortcut: bool):
    """(positions [m] after each period, encoder counts, friction sums, the simulator)."""
    scenario = load_scenario(PAPER_N2)
    assert scenario.plant.variants == ()
    sim = simulator_from_scenario(scenario, rolling_shortcut=shortcut)
    assert type(sim) is BallScrewSimulator
    positions, counts, friction = [], [], []
    for current in baseline_currents():
        sim.step(current)
        positions.append(sim.position_m)
        counts.append(sim.encoder_counts)
        friction.append(sum(sim.last_period_friction_nm))
    return np.array(positions), counts, friction, sim


@pytest.mark.parametrize('shortcut', [True, False])
def test_rigid_scenario_simulator_holds_its_numbers_on_any_blas(shortcut):
    # To 0.1 nm, a tenth of the encoder's 1 nm: another kernel rounds the ZOH matrices'
    # products otherwise (~1e-16 relative), which the digests below see.
    positions, counts, _, sim = rigid_baseline_run(shortcut)
    expected = BASELINE[shortcut]
    np.testing.assert_allclose(positions[list(SAMPLE_INDICES)],
                               [float.fromhex(s) for s in expected['samples']], rtol=0.0,
                               atol=1e-10)
    assert np.max(np.abs(np.array(counts[::250]) - BASELINE_COUNTS)) <= 1
    assert abs(sim.velocity_mps - float.fromhex(expected['velocity'])) < 1e-9


@pytest.mark.skipif(os.environ.get('OPENBLAS_CORETYPE') != 'Haswell',
                    reason="the bits are those of OpenBLAS's Haswell kernel (scripts/qg_env.py "
                           'sets it on x86_64 with AVX2); the test above holds on any')
@pytest.mark.parametrize('shortcut', [True, False])
def test_rigid_scenario_simulator_is_bit_identical_to_before(shortcut):
    positions, counts, friction, sim = rigid_baseline_run(shortcut)
    expected = BASELINE[shortcut]
    assert [positions[k].hex() for k in SAMPLE_INDICES] == expected['samples']
    assert hashlib.sha256(positions.tobytes()).hexdigest() == expected['positions']
    assert hashlib.sha256(np.array(friction).tobytes()).hexdigest() == expected['friction']
    assert counts[::250] == BASELINE_COUNTS
    assert sim.velocity_mps.hex() == expected['velocity']
    assert sim.rolling_shortcut_steps == expected['shortcut_steps']


def test_rigid_plant_parameters_and_new_defaults():
    plant = load_scenario(PAPER_N2).plant
    assert plant.two_inertia is None and plant.current_loop_time_constant_s == 0.0
    assert plant.encoder_noise_std_m == 0.0 and plant.encoder_noise_seed == 0
    assert not plant.friction.is_direction_dependent
    assert plant.friction.tc_positive_nm == plant.friction.tc_negative_nm == TC


@pytest.mark.parametrize('shortcut', [True, False])
def test_variant_simulator_with_the_rigid_plant_equals_ball_screw_simulator(shortcut):
    """The general stepping (any linear part) reproduces the rigid simulator to rounding."""
    reference = simulator_from_scenario(load_scenario(PAPER_N2), rolling_shortcut=False)
    sim = variant(rolling_shortcut=shortcut)
    worst = worst_friction = 0.0
    for current in baseline_currents(1500):
        reference.step(current)
        sim.step(current)
        worst = max(worst, abs(reference.position_m - sim.position_m))
        worst_friction = max(worst_friction, max(abs(a - b) for a, b in zip(
            reference.last_period_friction_nm, sim.last_period_friction_nm)))
    assert worst < 1e-13                  # positions up to 1e-2 m: 1e-11 relative, rounding
    assert worst_friction < 1e-6
    assert (sim.rolling_shortcut_steps > 1400) == shortcut


# -- inertia, viscosity, Tc and shape of the plant (overrides of the rigid plant) ----------------

def test_plant_overrides_reach_the_simulator_and_leave_the_controller_model():
    scenario = scenario_with(inertia_kgm2=0.018, viscosity_nms_per_rad=0.13,
                             friction={'coulomb_torque_nm': 3.0, 'shape_exponent': 3.0})
    assert scenario.plant.variants == ()            # parameters only: the rigid simulator
    assert scenario.nominal_model.inertia_kgm2 == J and scenario.friction_model.coulomb_torque_nm == TC
    sim = simulator_from_scenario(scenario)
    assert type(sim) is BallScrewSimulator
    assert sim.model.inertia_kgm2 == 0.018 and sim.model.viscosity_nms_per_rad == 0.13
    assert sim.friction.coulomb_torque_nm == 3.0 and sim.friction.shape_exponent == 3.0
    # Independent expectations: the initial acceleration under a constant current from rest in
    # the rolling region in +x, and the viscous steady velocity (K_T i - Tc) R / D.
    data = copy.deepcopy(BASE)
    data['plant'].update(inertia_kgm2=0.018, viscosity_nms_per_rad=0.13,
                         initial_friction_direction=1,
                         friction={'coulomb_torque_nm': 3.0, 'shape_exponent': 3.0})
    sim = simulator_from_scenario(scenario_from_mapping(data))
    current = 6.0
    sim.step(current)
    a, b = 0.13 / 0.018, R / 0.018
    torque = KT * current - 3.0
    x_exact = b * torque * (TS - (1.0 - math.exp(-a * TS)) / a) / a
    assert sim.position_m == pytest.approx(x_exact, rel=1e-10)
    for _ in range(4000):
        sim.step(current)
    assert sim.velocity_mps == pytest.approx(torque / 0.13 * R, rel=1e-9)
    # The shape: the branch after a reversal is that of n = 3.
    f = sim.friction.copy()
    d = np.linspace(0.0, D_PR, 41)[1:]
    x0 = f.position_m
    torques = [f.torque_at(x0 - float(di)) for di in d]
    assert np.allclose(torques, -reversal_branch_torque_nm(d, 3.0, D_PR, 3.0), atol=1e-12)


# -- two-inertia stage ---------------------------------------------------------------------------

TWO = dict(lead_m_per_rad=R, torque_constant_nm_per_a=KT, motor_inertia_kgm2=0.01,
           table_inertia_kgm2=0.005, stiffness_nm_per_rad=2000.0)


def discrete_response(plant, phi, gamma, output, w, h):
    """C (e^{jwh} I - Phi)^-1 Gamma_i: the discrete model's response, current -> output [m/A]."""
    z = np.exp(1j * w * h)
    c = np.zeros(plant.order)
    c[output] = 1.0
    return complex(c @ np.linalg.solve(z * np.eye(plant.order) - phi, gamma[:, INPUT_CURRENT]))


def test_two_inertia_resonance_and_anti_resonance_from_the_discrete_frequency_response():
    zeta = 1e-3   # light damping: the extrema sit within ~zeta^2 of the undamped closed forms
    k, jm, jt = TWO['stiffness_nm_per_rad'], TWO['motor_inertia_kgm2'], TWO['table_inertia_kgm2']
    w_ar = math.sqrt(k / jt)                        # motor torque -> motor angle: zero pair
    w_r = math.sqrt(k * (jm + jt) / (jm * jt))      # pole pair
    c = 2.0 * zeta * math.sqrt(k * jm * jt / (jm + jt))
    model = TwoInertiaStageModel(**TWO, damping_nms_per_rad=c)
    assert model.anti_resonance_rad_s == pytest.approx(w_ar, rel=1e-15)
    assert model.resonance_rad_s == pytest.approx(w_r, rel=1e-15)
    plant = linear_plant(model)
    h = TS / N_SUB
    phi, gamma = plant.zoh(h)
    middle = math.sqrt(w_ar * w_r)

    def log_motor(w):   # the motor side (R theta_m): minimum at the anti-resonance
        return math.log(abs(discrete_response(plant, phi, gamma, plant.motor_position, w, h)))

    def minus_log_table(w):   # the linear encoder (table): maximum at the resonance
        return -math.log(abs(discrete_response(plant, phi, gamma, plant.table_position, w, h)))

    found_ar = minimize_scalar(log_motor, bounds=(0.8 * w_ar, middle), method='bounded',
                               options={'xatol': 1e-8 * w_ar}).x
    found_r = minimize_scalar(minus_log_table, bounds=(middle, 1.2 * w_r), method='bounded',
                              options={'xatol': 1e-8 * w_r}).x
    print(f'\nw_ar: closed form {w_ar:.6f}, discrete FR {found_ar:.6f} rad/s; '
          f'w_r: closed form {w_r:.6f}, discrete FR {found_r:.6f} rad/s')
    assert found_ar == pytest.approx(w_ar, rel=1e-5)
    assert found_r == pytest.approx(w_r, rel=1e-5)
    # The table (full-closed) response has no anti-resonance: it falls monotonically between
    # the rigid-body region and the resonance.
    grid = np.linspace(0.2 * w_ar, 0.95 * w_r, 200)
    table = [abs(discrete_response(plant, phi, gamma, plant.table_position, w, h)) * w * w
             for w in grid]
    assert np.all(np.diff(table) > 0.0)
    # The ZOH keeps the poles exactly: e^{p h} with p = -zeta w_r +- j w_r sqrt(1 - zeta^2)
    # (c couples only the relative mode, and D = 0 here), also over a whole period Ts.
    for period in (h, TS):
        phi_p, _ = plant.zoh(period)
        poles = np.linalg.eigvals(phi_p)
        oscillatory = poles[np.abs(poles.imag) > 1e-9]
        p = np.log(oscillatory[oscillatory.imag > 0][0]) / period
        assert -p.real == pytest.approx(zeta * w_r, rel=1e-7)
        assert p.imag == pytest.approx(w_r * math.sqrt(1.0 - zeta ** 2), rel=1e-9)


def test_two_inertia_transfer_function_equals_the_closed_form():
    model = TwoInertiaStageModel(**TWO, damping_nms_per_rad=0.3, motor_viscosity_nms_per_rad=0.07,
                                 table_viscosity_nms_per_rad=0.03)
    jm, jt, k, c, dm, dt = 0.01, 0.005, 2000.0, 0.3, 0.07, 0.03
    table, motor = model.transfer_function('table'), model.transfer_function('motor')
    for w in np.logspace(0, 4, 30):
        s = 1j * w
        delta = (jm * s * s + (dm + c) * s + k) * (jt * s * s + (dt + c) * s + k) - (c * s + k) ** 2
        assert complex(table(s)) == pytest.approx(R * KT * (c * s + k) / delta, rel=1e-8)
        assert complex(motor(s)) == pytest.approx(
            R * KT * (jt * s * s + (dt + c) * s + k) / delta, rel=1e-8)
    assert model.inertia_kgm2 == jm + jt and model.viscosity_nms_per_rad == dm + dt


def test_two_inertia_simulator_step_response_equals_the_modal_closed_form():
    """Undamped, frictionless: rigid mode q'' = T / J, relative mode delta'' = T / J_m -
    w_r^2 delta, so x_t = R [T t^2 / (2 J) - T (1 - cos w_r t) / (J w_r^2)] and
    x_m = R [T t^2 / (2 J) + T J_t (1 - cos w_r t) / (J J_m w_r^2)]."""
    model = TwoInertiaStageModel(**TWO)
    sim = variant(model, tc_pos=0.0, tc_neg=0.0)
    current = 1.5
    torque = KT * current
    jm, jt = TWO['motor_inertia_kgm2'], TWO['table_inertia_kgm2']
    jtot, w_r = jm + jt, model.resonance_rad_s
    worst_t = worst_m = 0.0
    for k in range(1, 301):
        sim.step(current)
        t = k * TS
        rigid = torque * t * t / (2.0 * jtot)
        relative = torque * (1.0 - math.cos(w_r * t)) / (jtot * w_r ** 2)
        worst_t = max(worst_t, abs(sim.position_m - R * (rigid - relative)))
        worst_m = max(worst_m, abs(sim.motor_position_m - R * (rigid + relative * jt / jm)))
    scale = R * torque * (300 * TS) ** 2 / (2.0 * jtot)
    assert worst_t < 1e-11 * scale and worst_m < 1e-11 * scale


def test_two_inertia_friction_acts_where_the_scenario_puts_it():
    """All on the table by default; with a motor-side fraction the table's share saturates on
    the table position and the rest on the motor position."""
    model = TwoInertiaStageModel(**TWO, damping_nms_per_rad=0.5, motor_viscosity_nms_per_rad=0.08,
                                 table_viscosity_nms_per_rad=0.02)
    assert variant(model).motor_friction is None          # default: all on the table
    sim = variant(model, motor_side_friction_fraction=0.25, initial_friction_direction=-1)
    assert sim.table_friction.coulomb_torque_positive_nm == pytest.approx(0.75 * TC)
    assert sim.motor_friction.coulomb_torque_positive_nm == pytest.approx(0.25 * TC)
    sim.step(6.0)
    # Each part follows its own side: the motor, driven directly, has moved further.
    assert sim.motor_position_m > sim.position_m > 0.0
    assert sim.motor_friction.position_m == sim.motor_position_m
    assert sim.table_friction.position_m == sim.position_m
    for _ in range(4000):
        sim.step(6.0)
    assert sim.friction_torque_nm == pytest.approx(TC, rel=1e-12)
    # Steady state: both sides at the same velocity (K_T i - Tc) R / (D_m + D_t), the screw
    # wound up by the table's share of the load: k (x_m - x_t) / R = 0.75 Tc + D_t v / R.
    v = (KT * 6.0 - TC) * R / D
    assert sim.velocity_mps == pytest.approx(v, rel=1e-9)
    windup = (0.75 * TC + 0.02 * v / R) * R / TWO['stiffness_nm_per_rad']
    assert sim.motor_position_m - sim.position_m == pytest.approx(windup, rel=1e-6)
    with pytest.raises(ValueError):
        variant(RigidStageModel(R, KT, J, D), motor_side_friction_fraction=0.2)


def test_two_inertia_scenario_keys_and_totals():
    scenario = scenario_with(two_inertia={'motor_inertia_kgm2': 0.012, 'table_inertia_kgm2': 0.003,
                                          'stiffness_nm_per_rad': 3000.0,
                                          'damping_nms_per_rad': 0.1})
    ti = scenario.plant.two_inertia
    assert scenario.plant.variants == ('two_inertia',)
    assert scenario.plant.inertia_kgm2 == pytest.approx(0.015)
    # Viscosity split in proportion to the inertias, adding to D.
    assert ti.motor_viscosity_nms_per_rad == pytest.approx(0.08)
    assert ti.table_viscosity_nms_per_rad == pytest.approx(0.02)
    model = variant_stage_model(scenario.plant)
    assert model.anti_resonance_rad_s == pytest.approx(1000.0)
    assert isinstance(model, TwoInertiaStageModel) and model.stiffness_nm_per_rad == 3000.0
    assert isinstance(simulator_from_scenario(scenario), VariantStageSimulator)


# -- current-loop lag --------------------------------------------------------------------------

def test_current_loop_lag_step_response_is_exactly_first_order():
    tau = 3e-4
    sim = variant(tc_pos=0.0, tc_neg=0.0, current_loop_time_constant_s=tau)
    assert sim.plant.state_names[-1] == 'i_motor_a'
    i0 = 2.0
    a, b, lam = D / J, R * KT / J, 1.0 / tau
    for k in range(1, 201):
        sim.step(i0)
        t = k * TS
        assert sim.motor_current_a == pytest.approx(i0 * (1.0 - math.exp(-t / tau)),
                                                    rel=1e-13, abs=1e-15)
        # v' = b i_a - a v with i_a = i0 (1 - e^{-t/tau}), from rest, integrated twice.
        x = b * i0 * (t / a - (1.0 - math.exp(-a * t)) / a ** 2
                      - ((1.0 - math.exp(-lam * t)) / lam - (1.0 - math.exp(-a * t)) / a)
                      / (a - lam))
        assert sim.position_m == pytest.approx(x, rel=1e-9, abs=1e-18)
    # Within a period too: the substep grid sees the lagged current, not the command.
    sim = variant(tc_pos=0.0, tc_neg=0.0, current_loop_time_constant_s=tau)
    phi, gamma = sim.plant.zoh(TS / N_SUB)
    state = np.zeros(3)
    for j in range(1, N_SUB + 1):
        state = phi @ state + gamma[:, INPUT_CURRENT] * i0
        assert state[2] == pytest.approx(i0 * (1.0 - math.exp(-j * TS / N_SUB / tau)), rel=1e-12)


def test_current_loop_lag_of_zero_is_the_plain_plant_and_lag_scenario_key():
    plain, lagged = linear_plant(RigidStageModel(R, KT, J, D)), linear_plant(
        RigidStageModel(R, KT, J, D), 0.0)
    assert np.array_equal(plain.A, lagged.A) and lagged.lagged_current is None
    scenario = scenario_with(current_loop_time_constant_s=2e-4)
    assert scenario.plant.variants == ('current_loop_lag',)
    sim = simulator_from_scenario(scenario)
    assert sim.plant.order == 3 and sim.current_loop_time_constant_s == 2e-4


# -- direction-dependent Tc ------------------------------------------------------------------------

TC_POS, TC_NEG = 3.9, 2.9


class AsymmetricMaxwellSlipOracle:
    """Independent discrete Maxwell-slip model with slip windows [-beta delta_i, alpha delta_i]
    (alpha = Tc_pos / Tc_m, beta = Tc_neg / Tc_m): element deflection
    z_i = clip(z_i + dx, -beta delta_i, alpha delta_i), torque sum k_i z_i."""

    def __init__(self, tc_pos, tc_neg, d_pr, n, direction, m=2000):
        tc = 0.5 * (tc_pos + tc_neg)
        self.delta = d_pr / 2.0 * np.arange(1, m + 1) / m
        f0 = tc * (1.0 - (1.0 - 2.0 * np.concatenate(([0.0], self.delta)) / d_pr) ** n)
        active = np.diff(f0) / (d_pr / 2.0 / m)
        self.k = active - np.append(active[1:], 0.0)
        self.hi = tc_pos / tc * self.delta
        self.lo = -tc_neg / tc * self.delta
        self.z = (self.hi if direction > 0 else self.lo).copy()
        self.x = 0.0

    def torque_at(self, x):
        self.z = np.clip(self.z + (x - self.x), self.lo, self.hi)
        self.x = x
        return float(self.k @ self.z)


def test_direction_dependent_tc_reaches_tc_pos_and_tc_neg_along_masing_branches():
    f = DirectionalRollingFriction(TC_POS, TC_NEG, D_PR, N_SHAPE, initial_direction=-1)
    assert f.is_rolling and f.torque_nm == -TC_NEG
    d = np.linspace(0.0, D_PR, 1001)[1:]
    up = np.array([f.torque_at(float(x)) for x in d])
    assert up[-1] == pytest.approx(TC_POS, abs=1e-14) and f.is_rolling
    assert np.allclose(up, directional_branch_torque_nm(d, 1, TC_POS, TC_NEG, D_PR, N_SHAPE),
                       atol=1e-13)
    assert np.all(np.diff(up) >= 0.0)
    # Back: from +Tc_pos to -Tc_neg over d_pr.
    down = np.array([f.torque_at(float(D_PR - x)) for x in d])
    assert down[-1] == pytest.approx(-TC_NEG, abs=1e-14) and f.is_rolling
    assert np.allclose(down, directional_branch_torque_nm(d, -1, TC_POS, TC_NEG, D_PR, N_SHAPE),
                       atol=1e-13)
    # In the rolling region it stays there.
    assert f.torque_at(-5 * D_PR) == pytest.approx(-TC_NEG, abs=1e-14)
    assert f.rolling_torque_nm(1) == TC_POS and f.rolling_torque_nm(-1) == -TC_NEG


def test_direction_dependent_tc_nested_reversals_close_without_jumps_and_match_the_oracle():
    rng = np.random.default_rng(3)
    steps = rng.normal(0.0, 0.25e-6, 5000) + 0.04e-6 * np.sign(np.sin(np.arange(5000) / 350.0))
    path = np.cumsum(steps)
    for direction in (-1, 1):
        f = DirectionalRollingFriction(TC_POS, TC_NEG, D_PR, N_SHAPE, initial_direction=direction)
        oracle = AsymmetricMaxwellSlipOracle(TC_POS, TC_NEG, D_PR, N_SHAPE, direction)
        ours = np.array([f.torque_at(float(x)) for x in path])
        theirs = np.array([oracle.torque_at(float(x)) for x in path])
        assert np.max(np.abs(ours - theirs)) < 1e-5 * TC_POS
        # No jump: the torque changes by at most the steepest branch slope times the step.
        slope = N_SHAPE * (TC_POS + TC_NEG) / D_PR
        assert np.all(np.abs(np.diff(ours)) <= slope * np.abs(np.diff(path)) * (1 + 1e-9) + 1e-12)
        assert ours.max() <= TC_POS + 1e-12 and ours.min() >= -TC_NEG - 1e-12
    # A nested reversal inside pre-rolling closes its loop: back at the turning point, the
    # torque is the one there, and the outer branch continues.
    f = DirectionalRollingFriction(TC_POS, TC_NEG, D_PR, N_SHAPE, initial_direction=-1)
    outer = float(directional_branch_torque_nm(6e-6, 1, TC_POS, TC_NEG, D_PR, N_SHAPE))
    for x in np.linspace(0.0, 4e-6, 50)[1:]:
        f.torque_at(float(x))
    turning = f.torque_nm
    for x in np.linspace(4e-6, 2.5e-6, 30)[1:]:
        f.torque_at(float(x))
    assert [x for x, _ in f.turning_points] == [0.0, 4e-6]   # the reversal from rolling, and 4 um
    for x in np.linspace(2.5e-6, 4e-6, 30)[1:]:
        f.torque_at(float(x))
    assert f.torque_nm == pytest.approx(turning, abs=1e-12)
    f.torque_at(4.1e-6)
    assert len(f.turning_points) == 1                        # the inner loop was wiped out
    assert f.torque_at(6e-6) == pytest.approx(outer, abs=1e-12)
    # Symmetric Tc: exactly RollingFriction.
    a, b = DirectionalRollingFriction(TC, TC, D_PR, N_SHAPE), RollingFriction(TC, D_PR, N_SHAPE)
    assert all(a.torque_at(float(x)) == b.torque_at(float(x)) for x in path[:2000])


@pytest.mark.parametrize('current, expected_friction', [(6.0, TC_POS), (-6.0, -TC_NEG)])
def test_direction_dependent_tc_through_the_simulator(current, expected_friction):
    scenario = scenario_with(friction={'coulomb_torque_positive_nm': TC_POS,
                                       'coulomb_torque_negative_nm': TC_NEG})
    assert scenario.plant.variants == ('direction_dependent_tc',)
    assert scenario.plant.friction.coulomb_torque_nm == pytest.approx(0.5 * (TC_POS + TC_NEG))
    assert scenario.friction_model.coulomb_torque_nm == TC   # the controller's table unchanged
    sim = simulator_from_scenario(scenario)
    for _ in range(4000):
        sim.step(current)
    assert sim.friction_torque_nm == pytest.approx(expected_friction, abs=1e-12)
    assert sim.velocity_mps == pytest.approx((KT * current - expected_friction) * R / D, rel=1e-7)
    assert sim.rolling_shortcut_steps > 3900


# -- encoder noise -----------------------------------------------------------------------------

def test_encoder_noise_statistics_quantisation_and_determinism():
    sigma, res, n = 5e-9, 1e-9, 20000
    sim = variant(tc_pos=0.0, tc_neg=0.0, encoder_noise_std_m=sigma, encoder_noise_seed=11,
                  encoder_resolution_m=res)
    noise, reading = [], []
    for _ in range(n):
        noise.append(sim.encoder_noise_m)
        reading.append(sim.encoder_position_m)
        # Added before the quantisation, and not to the plant.
        assert sim.encoder_counts == round((sim.position_m + sim.encoder_noise_m) / res)
        sim.step(0.0)
    assert sim.position_m == 0.0
    noise, reading = np.array(noise), np.array(reading)
    assert abs(noise.mean()) < 4.0 * sigma / math.sqrt(n)
    assert noise.std() == pytest.approx(sigma, rel=0.02)
    # The reading: Gaussian plus rounding to 1 nm, variance sigma^2 + res^2 / 12 (Sheppard).
    assert abs(reading.mean()) < 4.0 * sigma / math.sqrt(n)
    assert reading.std() == pytest.approx(math.sqrt(sigma ** 2 + res ** 2 / 12.0), rel=0.03)
    # The sequence is numpy's PCG64 stream of that seed, scaled by sigma.
    stream = sigma * np.random.Generator(np.random.PCG64(11)).standard_normal(n)
    assert np.array_equal(noise, stream)
    # Same seed, same run; another seed, another run.
    again = EncoderNoise(sigma, 11)
    assert [again.draw() for _ in range(3000)] == list(noise[:3000])
    other = EncoderNoise(sigma, 12)
    assert [other.draw() for _ in range(100)] != list(noise[:100])


def test_encoder_noise_scenario_keys_and_closed_loop_determinism():
    from qg_stack.closed_loop import simulate
    scenario = scenario_with(encoder_noise_std_m=2e-9, encoder_noise_seed=5)
    assert scenario.plant.variants == ('encoder_noise',)
    one = simulate(scenario, 'conventional', steps=600)
    two = simulate(scenario, 'conventional', steps=600)
    assert np.array_equal(one.error_m, two.error_m)
    other = simulate(scenario_with(encoder_noise_std_m=2e-9, encoder_noise_seed=6),
                     'conventional', steps=600)
    assert not np.array_equal(one.error_m, other.error_m)
    measured = one.position_m - one.position_true_m
    assert 1e-9 < measured.std() < 3e-9


# -- the rolling shortcut stays exact with every variant -----------------------------------------

def test_rolling_shortcut_is_exact_for_two_inertia_lag_and_directional_friction():
    model = TwoInertiaStageModel(R, KT, 0.0135, 0.0015, 1.5e4, 0.4, 0.09, 0.01)
    options = dict(tc_pos=3.6, tc_neg=3.2, motor_side_friction_fraction=0.3,
                   current_loop_time_constant_s=2e-4)
    fast, slow = variant(model, **options), variant(model, rolling_shortcut=False, **options)
    worst = worst_friction = 0.0
    for k in range(1200):
        current = cosine_feedforward(k)
        fast.step(current)
        slow.step(current)
        worst = max(worst, abs(fast.position_m - slow.position_m),
                    abs(fast.motor_position_m - slow.motor_position_m))
        worst_friction = max(worst_friction, max(abs(a - b) for a, b in zip(
            fast.last_period_friction_nm, slow.last_period_friction_nm)))
    assert worst < 1e-12 and worst_friction < 1e-6
    assert np.allclose(fast.state, slow.state, rtol=1e-9, atol=1e-12)
    # Taken in the rolling region, declined around the reversals at 0.5 s and 1.0 s.
    assert 900 < fast.rolling_shortcut_steps < 1190 and slow.rolling_shortcut_steps == 0


# -- scenario validation ---------------------------------------------------------------------------

@pytest.mark.parametrize('plant, message', [
    ({'current_loop_time_constant': 1e-4}, 'unknown key "current_loop_time_constant"'),
    ({'current_loop_time_constant_s': -1e-4}, 'must be >= 0'),
    ({'encoder_noise_std_m': -1e-9}, 'must be >= 0'),
    ({'encoder_noise_seed': -1}, 'integer >= 0'),
    ({'encoder_noise_seed': 1.5}, 'integer >= 0'),
    ({'friction': {'coulomb_torque_positive_nm': 3.0}}, 'give both'),
    ({'friction': {'coulomb_torque_positive_nm': 3.0, 'coulomb_torque_negative_nm': 3.0,
                   'coulomb_torque_nm': 3.0}}, 'give either'),
    ({'friction': {'coulomb_torque_positive_nm': -3.0, 'coulomb_torque_negative_nm': 3.0}},
     'must be >= 0'),
    ({'friction': {'shape_exponent': 0.5}}, 'must be >= 1'),
    ({'friction': {'coulomb_torque': 3.0}}, 'unknown key'),
    ({'two_inertia': 5}, 'must be a mapping'),
    ({'two_inertia': {'motor_inertia_kgm2': 0.01, 'table_inertia_kgm2': 0.005}},
     'missing "stiffness_nm_per_rad"'),
    ({'two_inertia': {'motor_inertia_kgm2': 0.01, 'table_inertia_kgm2': 0.005,
                      'stiffness_nm_per_rad': 0.0}}, 'must be > 0'),
    ({'inertia_kgm2': 0.02, 'two_inertia': {'motor_inertia_kgm2': 0.01, 'table_inertia_kgm2': 0.005,
                                            'stiffness_nm_per_rad': 1e3}}, 'must equal motor + table'),
    ({'two_inertia': {'motor_inertia_kgm2': 0.01, 'table_inertia_kgm2': 0.005,
                      'stiffness_nm_per_rad': 1e3, 'motor_viscosity_nms_per_rad': 0.1}},
     'give both'),
    ({'two_inertia': {'motor_inertia_kgm2': 0.01, 'table_inertia_kgm2': 0.005,
                      'stiffness_nm_per_rad': 1e3, 'motor_side_friction_fraction': 1.5}},
     'in [0, 1]'),
    ({'two_inertia': {'motor_inertia_kgm2': 0.01, 'table_inertia_kgm2': 0.005,
                      'stiffness_nm_per_rad': 1e3, 'stiffnes': 1.0}}, 'unknown key "stiffnes"'),
])
def test_invalid_plant_variants_give_one_line_scenario_errors(plant, message):
    data = copy.deepcopy(BASE)
    data['plant'].update(plant)
    with pytest.raises(ScenarioError) as info:
        scenario_from_mapping(data)
    text = str(info.value)
    assert message in text and '\n' not in text


def test_direction_dependent_tc_is_refused_in_the_controllers_friction_model():
    data = copy.deepcopy(BASE)
    data['friction_model'] = {'coulomb_torque_positive_nm': 3.0, 'coulomb_torque_negative_nm': 3.0,
                              'pre_rolling_displacement_m': 1e-5, 'shape_exponent': 2.0}
    with pytest.raises(ScenarioError, match='plant variant only'):
        scenario_from_mapping(data)


def test_two_inertia_explicit_viscosities_and_null_section():
    scenario = scenario_with(two_inertia={'motor_inertia_kgm2': 0.012, 'table_inertia_kgm2': 0.003,
                                          'stiffness_nm_per_rad': 3000.0,
                                          'motor_viscosity_nms_per_rad': 0.05,
                                          'table_viscosity_nms_per_rad': 0.07})
    assert scenario.plant.viscosity_nms_per_rad == pytest.approx(0.12)
    assert scenario_with(two_inertia=None).plant.variants == ()


# -- the experiment scenario, end to end in process ----------------------------------------------

@pytest.fixture(scope='module')
def experiment():
    from qg_controller.design import design_from_scenario
    from qg_stack.closed_loop import simulate
    scenario = load_scenario(scenario_directory() / 'experiment.yaml')
    conventional = simulate(scenario, 'conventional')
    return scenario, design_from_scenario(scenario), conventional


def _metrics(scenario, trace):
    from qg_tuner.evaluation import reversal_metrics
    return {round(m.t_s, 3): m for m in reversal_metrics(trace, scenario.sample_period_s)}


def test_experiment_scenario_is_the_variant_stage(experiment):
    scenario, _, _ = experiment
    assert set(scenario.plant.variants) == {'two_inertia', 'direction_dependent_tc',
                                            'current_loop_lag', 'encoder_noise'}
    assert scenario.nominal_model == load_scenario(PAPER_N2).nominal_model
    assert variant_stage_model(scenario.plant).anti_resonance_rad_s / (2 * math.pi) == \
        pytest.approx(450.2, abs=0.1)
    assert scenario.plant.inertia_kgm2 == pytest.approx(J, rel=1e-9)
    assert isinstance(simulator_from_scenario(scenario), VariantStageSimulator)


def test_experiment_scenario_unrelaxed_tuning_finds_no_solution(experiment):
    from qg_tuner.tuning import TuningError, tune_trace
    scenario, design, conventional = experiment
    metrics = _metrics(scenario, conventional)
    model_inverse = 0.341e-6   # docs/guides/time-offset.md: paper_n2, the plant equal to its model and table
    for t in (1.0, 1.5):
        assert metrics[t].inverse_peak_m > 10.0 * model_inverse   # a clear inverse response
    for floor in (scenario.plant.encoder_resolution_m, 0.0):
        for step_model in ('continuous', 'sampled'):
            with pytest.raises(TuningError, match='meets \\(11\\)'):
                tune_trace(conventional.time_since_reversal_s, conventional.error_m,
                           conventional.reversal_direction,
                           design, scenario.nominal_model, scenario.sample_period_s,
                           t=conventional.t_s, relaxation='none', noise_floor_m=floor,
                           step_model=step_model)


def test_experiment_scenario_relaxed_tuning_halves_the_inverse_response(experiment):
    """Threshold of the brief: at the reversals after the first cycle (1.0 s and 1.5 s) the
    inverse-response peak falls by at least 50 % and the glitch grows by at most 10 %.
    Measured: 6.67 um -> 0.09 um (-99 %), glitch 1.516 um unchanged."""
    from qg_controller.step_injection import StepInjectionSet
    from qg_stack.closed_loop import simulate
    from qg_tuner.tuning import tune_trace
    scenario, design, conventional = experiment
    tuned = tune_trace(conventional.time_since_reversal_s, conventional.error_m,
                       conventional.reversal_direction, design,
                       scenario.nominal_model, scenario.sample_period_s, t=conventional.t_s,
                       relaxation='cutoff', noise_floor_m=scenario.plant.encoder_resolution_m)
    for result in tuned.values():
        assert result.relaxed and result.relaxation.startswith('cutoff')
        assert result.tau_q_s <= result.tau_s <= result.tau_i_s
        assert 1.0 < result.g_s_a < 3.0      # a big step, as the paper's 1.73 A
    proposed = simulate(scenario, 'proposed',
                        step_injections=StepInjectionSet(tuned[1].step_injection(),
                                                         tuned[-1].step_injection()))
    before, after = _metrics(scenario, conventional), _metrics(scenario, proposed)
    for t in (1.0, 1.5):
        print(f'\nexperiment, reversal at {t} s: tau_s = {tuned[before[t].direction].tau_s * 1e3:.0f}'
              f' ms, g_s = {tuned[before[t].direction].g_s_a:.3f} A '
              f'({tuned[before[t].direction].relaxation}); glitch {before[t].glitch_m * 1e6:.3f} -> '
              f'{after[t].glitch_m * 1e6:.3f} um, inverse {before[t].inverse_peak_m * 1e6:.3f} -> '
              f'{after[t].inverse_peak_m * 1e6:.3f} um')
        assert after[t].inverse_peak_m <= 0.5 * before[t].inverse_peak_m
        assert after[t].glitch_m <= 1.1 * before[t].glitch_m
