"""Controller core + plant core in one process (closed_loop.simulate)."""

import dataclasses
import math

import numpy as np
import pytest

from qg_controller.friction_table import FrictionTable
from qg_controller.step_injection import StepInjection, StepInjectionSet
from qg_stack.closed_loop import simulate


class ExactZohPlant:
    """Frictionless P_n of eq. (1) with the current held over Ts, stepped exactly (test stand-in)."""

    def __init__(self, scenario, resolution_m=None):
        m = scenario.plant
        a = m.viscosity_nms_per_rad / m.inertia_kgm2
        b = m.lead_m_per_rad * m.torque_constant_nm_per_a / m.inertia_kgm2
        T = scenario.sample_period_s
        q = math.exp(-a * T)
        self._phi_xv = (1 - q) / a
        self._phi_vv = q
        self._gx = b * (T - (1 - q) / a) / a
        self._gv = b * (1 - q) / a
        self._x = m.initial_position_m
        self._v = 0.0
        self._res = resolution_m

    def step(self, current_a):
        x, v = self._x, self._v
        self._x = x + self._phi_xv * v + self._gx * current_a
        self._v = self._phi_vv * v + self._gv * current_a

    @property
    def position_m(self):
        return self._x

    @property
    def encoder_position_m(self):
        if self._res is None:
            return self._x
        return round(self._x / self._res) * self._res


def test_perfect_tracking_without_quantization(scenario):
    res = simulate(scenario, 'none', simulator_factory=ExactZohPlant)
    assert len(res.t_s) == 2000
    worst = float(np.max(np.abs(res.error_m)))
    worst_even = float(np.max(np.abs(res.error_m[::2])))
    print(f'\nperfect tracking, no quantization: max |e| = {worst:.3g} m '
          f'(frame boundaries {worst_even:.3g} m)')
    assert worst < 1e-9
    assert np.all(np.isnan(res.friction_nm))


def test_perfect_tracking_with_1nm_encoder(scenario):
    res = simulate(scenario, 'none', simulator_factory=lambda s: ExactZohPlant(s, 1e-9))
    measured = float(np.max(np.abs(res.error_m)))
    true = float(np.max(np.abs(res.error_true_m)))
    print(f'\nperfect tracking, 1 nm encoder: max |e| = {measured:.3g} m measured, '
          f'{true:.3g} m true')
    assert measured < 2e-9 and true < 3e-9


def test_step_injection_response_is_eq_9(scenario):
    """On the frictionless plant the proposed mode's extra error is g_s e_us(tau - tau_s)."""
    inj = StepInjectionSet(to_negative=StepInjection(0.009, 0.5))
    base = simulate(scenario, 'proposed', steps=600, simulator_factory=ExactZohPlant,
                    friction_table=FrictionTable([0.0, 1.0], [0.0, 0.0]))
    prop = simulate(scenario, 'proposed', steps=600, step_injections=inj,
                    simulator_factory=ExactZohPlant,
                    friction_table=FrictionTable([0.0, 1.0], [0.0, 0.0]))
    diff = prop.error_m - base.error_m
    assert np.all(diff[:509] == 0.0)
    # sampled e_us from the continuous formula (the sampled-data response is close, not equal)
    m = scenario.nominal_model
    from qg_controller.design import design_from_scenario
    d = design_from_scenario(scenario)
    tau = np.arange(600 - 509) * 1e-3
    eus = -(m.lead_m_per_rad * m.torque_constant_nm_per_a / m.inertia_kgm2) * np.exp(-d.wc * tau) \
        * (tau ** 2 / 2 + (d.a1 - d.wc) * tau ** 3 / 6)
    assert np.all(diff[509:] <= 1e-12)                    # a positive step gives e <= 0
    assert np.max(np.abs(diff[509:] - 0.5 * eus)) < 0.1 * np.max(np.abs(0.5 * eus))


# -- with the plant core of qg_plant_sim ---------------------------------------------------------



def _frictionless(scenario):
    plant = dataclasses.replace(
        scenario.plant, friction=dataclasses.replace(scenario.plant.friction, coulomb_torque_nm=0.0))
    return dataclasses.replace(scenario, plant=plant)


def test_real_simulator_without_friction_tracks_perfectly(scenario):
    res = simulate(_frictionless(scenario), 'none')
    measured = float(np.max(np.abs(res.error_m)))
    print(f'\nBallScrewSimulator, Tc = 0, 1 nm encoder: max |e| = {measured:.3g} m')
    assert measured < 2e-9
    assert np.all(res.friction_nm == 0.0)


@pytest.fixture(scope='module')
def runs(scenario):
    inj = StepInjectionSet(StepInjection(0.009, 0.05), StepInjection(0.009, 0.05))
    return {mode: simulate(scenario, mode, step_injections=inj)
            for mode in ('none', 'conventional', 'proposed')}


def test_glitch_signs_and_inverse_response(runs):
    """Paper, Fig. 6: negative glitch at the 0.5 s reversal, compensation shrinks it and causes
    a positive inverse response; signs flip at the 1.0 s reversal."""
    t = runs['none'].t_s
    for t_rev, sign in ((0.5, -1.0), (1.0, +1.0)):
        window = (t >= t_rev) & (t < t_rev + 0.1)
        e_none = sign * runs['none'].error_m[window]          # sign: glitch made positive
        e_conv = sign * runs['conventional'].error_m[window]
        glitch_none = e_none.max()
        glitch_conv = e_conv.max()
        assert glitch_none > 10e-6                          # tens of micrometres
        assert glitch_conv < 0.1 * glitch_none
        k_q = int(np.argmax(e_conv))
        assert e_conv[k_q:].min() < -0.1 * glitch_conv       # the inverse response
        print(f'\nreversal {t_rev} s: glitch none {glitch_none * 1e6:.3g} um, '
              f'conventional {glitch_conv * 1e6:.3g} um, inverse {-e_conv[k_q:].min() * 1e6:.3g} um')


def test_runs_are_deterministic_and_limited(scenario, runs):
    again = simulate(scenario, 'conventional')
    for key in ('error_m', 'current_total_a', 'position_true_m', 'friction_nm'):
        assert np.array_equal(getattr(again, key), getattr(runs['conventional'], key))
    limit = scenario.controller.current_limit_a
    for res in runs.values():
        assert np.all(np.abs(res.current_total_a) <= limit)
    # equivalent input disturbance of Fig. 6(e): friction minus compensation
    conv = runs['conventional']
    np.testing.assert_allclose(conv.disturbance_a,
                               conv.friction_a - conv.current_friction_compensation_a)


def test_limit_holds_with_an_absurd_table(scenario):
    res = simulate(scenario, 'conventional', steps=700,
                   friction_table=FrictionTable([0.0, 1e-6], [-1e4, 1e4]))
    assert np.all(np.abs(res.current_total_a) <= scenario.controller.current_limit_a)
    assert res.current_limited.any()


def test_record_substeps(scenario):
    res = simulate(scenario, 'conventional', steps=10, record_substeps=True)
    sub = res.friction_substeps_a
    assert sub.shape == (10, scenario.plant.substeps_per_sample)
    np.testing.assert_allclose(sub.mean(axis=1), res.friction_a)
