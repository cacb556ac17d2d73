"""Per-sample control law of Fig. 4 and the injected step of Section IV."""

import math

import numpy as np
import pytest

from qg_controller.design import design_from_scenario
from qg_controller.feedback import parallel_pid, pid_filter
from qg_controller.friction_table import FrictionTable
from qg_controller.law import MODES, Controller, ControllerError, ControlOutput
from qg_controller.step_injection import (
    StepInjection,
    StepInjectionError,
    StepInjectionSet,
    validate_step_injection,
)

TS = 1e-3


def _run(controller, positions, start=0):
    return [controller.update(start + k, x) for k, x in enumerate(positions)]


# -- step injection ---------------------------------------------------------------------------

@pytest.mark.parametrize('tau, g, reason', [
    (0.009, 0.1379, None),
    (0.0, -9.99, None),
    (float('nan'), 0.1, 'tau_s'),
    (0.01, float('inf'), 'g_s'),
    (-0.001, 0.1, 'tau_s'),
    (0.01, 10.5, 'current limit'),
    (0.01, -10.5, 'current limit'),
    ('0.01', 0.1, 'number'),
])
def test_validate_step_injection(tau, g, reason):
    got = validate_step_injection(tau, g, 10.0)
    if reason is None:
        assert got is None
    else:
        assert reason in got and '\n' not in got


def test_step_injection_current_sign_and_timing():
    inj = StepInjection(0.009, 0.1379)
    assert inj.current_a(0.008, -1) == 0.0
    assert inj.current_a(9 * TS, -1) == 0.1379          # 9 * 1e-3 is not exactly 0.009
    assert inj.current_a(0.5, -1) == 0.1379
    assert inj.current_a(0.009, +1) == -0.1379
    with pytest.raises(StepInjectionError):
        StepInjection(float('nan'), 0.0)
    s = StepInjectionSet(to_negative=inj)
    assert s.current_a(0.02, +1) == 0.0 and s.current_a(0.02, -1) == 0.1379


# -- controller -------------------------------------------------------------------------------

def test_modes_and_bad_mode(scenario):
    assert MODES == ('none', 'conventional', 'proposed')
    with pytest.raises(ControllerError):
        Controller(scenario, 'bogus')


def test_components_at_tracking(scenario):
    """With x = r the PID sees no error; friction comp and step follow the reference."""
    inj = StepInjectionSet(StepInjection(0.004, 0.2), StepInjection(0.009, 0.1379))
    c = {m: Controller(scenario, m, step_injections=inj) for m in MODES}
    ref = c['none'].reference
    KT = scenario.nominal_model.torque_constant_nm_per_a
    Tc = scenario.friction_model.coulomb_torque_nm
    outs = {m: [c[m].update(k, ref.position_m(k * TS)) for k in range(1600)] for m in MODES}
    for m in MODES:
        for o in outs[m]:
            assert o.error_m == 0.0 and o.current_feedback_a == 0.0
    none, conv, prop = outs['none'], outs['conventional'], outs['proposed']
    assert all(o.current_friction_compensation_a == 0.0 and o.current_step_injection_a == 0.0 for o in none)
    # start anchor: reversal to + from rest, table starts at -Tc
    assert conv[0].current_friction_compensation_a == pytest.approx(-Tc / KT)
    assert conv[0].reversal_direction == +1
    assert conv[499].current_friction_compensation_a == pytest.approx(Tc / KT)     # rolling in +x
    # reversal at 0.5 s (k = 500): direction -1, mirror table from +Tc to -Tc
    assert conv[500].reversal_direction == -1 and conv[500].time_since_reversal_s == 0.0
    assert conv[500].current_friction_compensation_a == pytest.approx(Tc / KT)
    assert conv[600].current_friction_compensation_a == pytest.approx(-Tc / KT)
    r_rev = ref.position_m(0.5)
    d = abs(ref.position_m(0.503) - r_rev)
    expected = -FrictionTable(c['conventional'].friction_table.displacement_m,
                              c['conventional'].friction_table.values_nm).branch_nm(d) / KT
    assert conv[503].current_friction_compensation_a == pytest.approx(expected)
    # square waveform (default): at tau_s the level switches to -d g_s / 2 and holds through
    # the next reversal until its tau_s, so each switch is a step of (g+ + g-) / 2
    steps = [o.current_step_injection_a for o in prop]
    assert steps[3] == 0.0 and steps[4] == -0.1                               # at start too
    assert steps[508] == -0.1 and steps[509] == 0.1379 / 2 and steps[999] == 0.1379 / 2
    assert steps[1000] == 0.1379 / 2 and steps[1003] == 0.1379 / 2 and steps[1004] == -0.1
    assert steps[1509] == 0.1379 / 2
    # step waveform: Fig. 7 literally, -d g_s from tau_s on, released at the next reversal
    literal = Controller(scenario, 'proposed', step_injections=inj, step_waveform='step')
    steps = [literal.update(k, ref.position_m(k * TS)).current_step_injection_a for k in range(1600)]
    assert steps[508] == 0.0 and steps[509] == 0.1379 and steps[999] == 0.1379
    assert steps[1000] == 0.0 and steps[1003] == 0.0 and steps[1004] == -0.2
    assert steps[4] == -0.2 and steps[3] == 0.0
    assert steps[1509] == 0.1379
    for o in prop:
        assert o.current_total_a == pytest.approx(o.current_feedforward_a + o.current_feedback_a
                                          + o.current_friction_compensation_a + o.current_step_injection_a)
        assert not o.limited
    # no injection at start when asked
    c2 = Controller(scenario, 'proposed', step_injections=inj, inject_at_start=False)
    assert [c2.update(k, ref.position_m(k * TS)).current_step_injection_a for k in range(10)] == [0.0] * 10


def test_feedback_is_the_tustin_pid(scenario):
    c = Controller(scenario, 'none', anti_windup=False)   # the clip below must not hold it
    pid = pid_filter(design_from_scenario(scenario))         # the DF-II-T transfer function
    parallel = parallel_pid(design_from_scenario(scenario))  # what the law runs (anti-windup)
    rng = np.random.default_rng(3)
    for k in range(200):
        x = float(rng.normal(0.0, 1e-6))
        out = c.update(k, x)
        assert out.error_m == out.reference_m - x
        assert out.current_feedback_a == parallel.step(out.error_m)
        assert out.current_feedback_a == pytest.approx(pid.step(out.error_m), rel=1e-9, abs=1e-9)
        assert out.current_feedforward_a == c.feedforward.current_a(k)


def test_set_step_injection_validates_and_keeps_old(scenario):
    c = Controller(scenario, 'proposed')
    good = StepInjection(0.009, 0.1379)
    c.set_step_injection(-1, good)
    assert c.step_injections.to_negative == good
    limit = scenario.controller.current_limit_a
    for bad in (StepInjection(0.01, 1.1 * limit), StepInjection(0.01, -1.001 * limit)):
        with pytest.raises(ValueError, match='current limit'):
            c.set_step_injection(-1, bad)
        assert c.step_injections.to_negative == good
    with pytest.raises(ValueError):
        c.set_step_injection(0, good)
    with pytest.raises(ValueError):
        c.set_step_injection(1, (0.01, 0.1))
    c.set_step_injection(-1, None)
    assert c.step_injections.to_negative is None
    with pytest.raises(ValueError):
        Controller(scenario, 'proposed',
                   step_injections=StepInjectionSet(StepInjection(0.0, 2.0 * limit)))


def test_current_limit_always_holds(scenario):
    rng = np.random.default_rng(7)
    limit = scenario.controller.current_limit_a
    huge_table = FrictionTable([0.0, 1e-6], [-1e4, 1e5])
    for trial in range(6):
        c = Controller(scenario, ('none', 'conventional', 'proposed')[trial % 3],
                       friction_table=huge_table if trial % 2 else None)
        for k in range(3000):
            if k % 97 == 0:
                g = float(rng.uniform(-limit, limit))
                c.set_step_injection(int(rng.choice([-1, 1])),
                                     StepInjection(float(rng.uniform(0, 0.05)), g))
            x = float(rng.normal(0.0, 10.0 ** rng.uniform(-9, 3)))
            out = c.update(k, x)
            assert -limit <= out.current_total_a <= limit
            unclipped = (out.current_feedforward_a + out.current_feedback_a
                         + out.current_friction_compensation_a
                         + out.current_step_injection_a)
            assert out.limited == (abs(unclipped) > limit or unclipped != unclipped)


def test_non_finite_position_is_rejected_without_touching_the_pid(scenario):
    c = Controller(scenario, 'conventional')
    c.update(0, 1e-7)
    state = c.pid_state
    for bad in (float('nan'), float('inf'), -float('inf')):
        with pytest.raises(ControllerError):
            c.update(1, bad)
        assert c.pid_state == state
    assert math.isfinite(c.update(1, 2e-7).current_total_a)
    c.reset()
    assert c.pid_state == (0.0, 0.0, 0.0)


def test_output_is_a_namedtuple(scenario):
    out = Controller(scenario, 'none').update(0, 0.0)
    assert isinstance(out, ControlOutput)
    assert set(out._asdict()) >= {'reference_m', 'position_m', 'error_m', 'current_feedforward_a',
                                  'current_feedback_a', 'current_friction_compensation_a',
                                  'current_step_injection_a',
                                  'current_total_a', 'limited', 'time_since_reversal_s',
                                  'reversal_direction'}


def test_set_mode_live(scenario):
    inj = StepInjectionSet(to_positive=StepInjection(0.0, 0.3))
    c = Controller(scenario, 'none', step_injections=inj)
    assert c.update(0, 0.0).current_friction_compensation_a == 0.0
    c.set_mode('proposed')
    out = c.update(1, 0.0)
    assert c.mode == 'proposed' and out.current_friction_compensation_a != 0.0
    assert out.current_step_injection_a == -0.3
    with pytest.raises(ControllerError):
        c.set_mode('off')
    assert c.mode == 'proposed'
    c.set_mode('conventional')
    assert c.update(2, 0.0).current_step_injection_a == 0.0
