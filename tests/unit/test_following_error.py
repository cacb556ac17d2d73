"""The drive's protections in the ROS-free control law: the current limit and the following-error
limit (qg_controller.law, qg_controller.following_error)."""

import math

import numpy as np
import pytest
import yaml

from qg_common.scenario import default_scenario_path, load_scenario, scenario_from_mapping
from qg_controller.following_error import (
    DEFAULT_FOLLOWING_ERROR_LIMIT_M,
    FollowingErrorAlarm,
    validate_following_error_limit,
)
from qg_controller.friction_table import FrictionTable
from qg_controller.law import MODES, Controller, ControllerError
from qg_controller.step_injection import StepInjection, StepInjectionError, StepInjectionSet
from qg_plant_sim.factory import simulator_from_scenario
from qg_stack.closed_loop import simulate

TS = 1e-3


@pytest.fixture(scope='module')
def scenario():
    return load_scenario()


def scenario_with(**changes):
    """The default scenario with some sections changed (section -> {key: value})."""
    data = yaml.safe_load(default_scenario_path().read_text())
    for section, values in changes.items():
        data[section] = {**(data.get(section) or {}), **values}
    return scenario_from_mapping(data)


def closed_loop(scenario, controller, steps):
    """Controller core and plant core in one process (as closed_loop.simulate), all outputs."""
    plant = simulator_from_scenario(scenario)
    outs = []
    for k in range(steps):
        out = controller.update(k, plant.encoder_position_m)
        plant.step(out.current_total_a)
        outs.append(out)
    return outs


# -- the following-error limit ------------------------------------------------------------------

def test_default_limit_never_trips_on_the_papers_runs(scenario):
    """1 mm is far above every error of the paper's runs (~30 um at most, without compensation):
    with the limit on, every run gives exactly the numbers of the run without it."""
    assert DEFAULT_FOLLOWING_ERROR_LIMIT_M == 1e-3
    injections = StepInjectionSet(StepInjection(0.004, 0.2), StepInjection(0.009, 0.1379))
    for mode in MODES:
        outs = closed_loop(scenario, Controller(scenario, mode, step_injections=injections,
                                                following_error_limit_m=1e-3), 2000)
        reference = simulate(scenario, mode, steps=2000, step_injections=injections)
        assert not any(o.stopped for o in outs)
        np.testing.assert_array_equal([o.current_total_a for o in outs], reference.current_total_a)
        assert np.abs(reference.error_m).max() < 0.05 * DEFAULT_FOLLOWING_ERROR_LIMIT_M


def test_trips_at_the_first_sample_over_the_limit_and_latches(scenario):
    limit = 1e-6
    c = Controller(scenario, 'conventional', following_error_limit_m=limit)
    r = c.reference.position_m
    for k in range(50):
        assert not c.update(k, r(k * TS)).stopped
    # |e| equal to the limit is not over it
    at_limit = c.update(50, r(50 * TS) - limit)
    assert not at_limit.stopped and at_limit.error_m == pytest.approx(limit)
    state = c.pid_state
    out = c.update(51, r(51 * TS) - 3e-6)          # e = +3 um > 1 um
    assert out.stopped and out.limited
    assert out.current_total_a == 0.0
    assert (out.current_feedforward_a, out.current_feedback_a, out.current_friction_compensation_a,
            out.current_step_injection_a) == (0.0, 0.0, 0.0, 0.0)
    assert out.error_m == pytest.approx(3e-6) and out.reference_m == r(51 * TS)
    alarm = c.following_error_alarm
    assert alarm == FollowingErrorAlarm(51, 51 * TS, out.error_m, limit)
    text = alarm.describe()
    assert 'step 51' in text and '0.001 mm' in text and '0 A' in text and 'latched' in text
    assert '\n' not in text
    # latched: back on track, still 0 A; the PID is no longer stepped (no wind-up)
    for k in range(52, 300):
        later = c.update(k, r(k * TS))
        assert later.stopped and later.current_total_a == 0.0 and later.limited
    assert c.pid_state == state and c.stopped
    assert c.following_error_alarm.step == 51           # the first one is kept
    # a new run clears it
    c.reset()
    assert not c.stopped and c.following_error_alarm is None
    assert not c.update(0, r(0.0)).stopped


def test_negative_error_trips_too(scenario):
    c = Controller(scenario, 'none', following_error_limit_m=1e-3)
    assert c.update(0, 0.0).error_m == 0.0
    out = c.update(1, c.reference.position_m(TS) + 1.5e-3)   # the stage 1.5 mm ahead: e < 0
    assert out.stopped and out.error_m < -1e-3 and out.current_total_a == 0.0


def test_zero_disables(scenario):
    c = Controller(scenario, 'conventional', following_error_limit_m=0.0)
    for k in range(100):
        out = c.update(k, 0.5 * (-1) ** k)            # errors of half a metre
        assert not out.stopped
    assert c.following_error_alarm is None
    assert Controller(scenario, 'none').following_error_limit_m == 0.0   # off by default


@pytest.mark.parametrize('bad', [float('nan'), float('inf'), -1e-3, '1e-3', True, None])
def test_invalid_limits_are_refused(scenario, bad):
    assert validate_following_error_limit(bad) is not None
    with pytest.raises(ControllerError, match='following_error_limit_m'):
        Controller(scenario, 'none', following_error_limit_m=bad)


def test_jammed_axis_trips_where_the_error_first_exceeds_the_limit():
    """Plant friction 10 x the controller's table (34 N m: more than the 20 A limit can drive,
    14.3 N m): the stage cannot move, the error grows with the reference and trips at 1 mm."""
    jammed = scenario_with(plant={'friction': {'coulomb_torque_nm': 34.0}})
    free = closed_loop(jammed, Controller(jammed, 'conventional'), 400)
    first_over = next(k for k, o in enumerate(free) if abs(o.error_m) > 1e-3)
    outs = closed_loop(jammed, Controller(jammed, 'conventional', following_error_limit_m=1e-3),
                       400)
    stopped = [o.stopped for o in outs]
    assert stopped == [False] * first_over + [True] * (400 - first_over)
    assert [o.current_total_a for o in outs[:first_over]] == [o.current_total_a for o in free[:first_over]]
    assert all(o.current_total_a == 0.0 for o in outs[first_over:])
    # the 20 A limit was reached before the alarm: the drive could not hold the axis
    assert any(o.limited and abs(o.current_total_a) == 20.0 for o in outs[:first_over])


# -- the current limit --------------------------------------------------------------------------

def _random_scenario(rng):
    """Random gains (bandwidth 1 Hz .. 400 Hz, below Nyquist) and a random current limit (1 mA .. 1 MA)."""
    return scenario_with(controller={
        'closed_loop_bandwidth_hz': float(10.0 ** rng.uniform(0.0, math.log10(400.0))),
        'current_limit_a': float(10.0 ** rng.uniform(-3.0, 6.0))})


def test_commanded_current_never_exceeds_the_limit(scenario):
    """Random gains, current limits, huge friction tables, injections at and above the limit,
    positions up to the largest accepted (1e6 m), samples out of order, live mode switches:
    |u| <= limit and finite, every time."""
    rng = np.random.default_rng(20240611)
    huge_tables = [None, FrictionTable([0.0, 1e-6], [-1e9, 1e12]),
                   FrictionTable([0.0, 1e-9, 2e-9], [1e300, -1e300, 1e300])]
    scenarios = [scenario] + [_random_scenario(rng) for _ in range(5)]
    for trial, sc in enumerate(scenarios):
        limit = sc.controller.current_limit_a
        for table in huge_tables:
            c = Controller(sc, MODES[trial % 3], friction_table=table,
                           following_error_limit_m=float(rng.choice([0.0, 1e-3, 10.0])))
            k = 0
            for i in range(800):
                if i % 37 == 0:
                    g = float(rng.choice([-1.0, 1.0])) * limit * float(rng.choice([1.0, 0.5]))
                    c.set_step_injection(int(rng.choice([-1, 1])),
                                         StepInjection(float(rng.uniform(0.0, 0.05)), g))
                    with pytest.raises(StepInjectionError):
                        c.set_step_injection(1, StepInjection(0.0, limit * 1.0001 + 1e-9))
                if i % 101 == 0:
                    c.set_mode(str(rng.choice(MODES)))
                k = k + 1 if rng.random() < 0.9 else int(rng.integers(0, 10**6))
                x = float(rng.choice([-1.0, 1.0])) * 10.0 ** rng.uniform(-9.0, 5.99)
                out = c.update(k, x)
                assert math.isfinite(out.current_total_a)
                assert -limit <= out.current_total_a <= limit, (trial, i, out)
                if out.stopped:
                    assert out.current_total_a == 0.0 and out.limited
                else:
                    parts = (out.current_feedforward_a + out.current_feedback_a
                             + out.current_friction_compensation_a
                             + out.current_step_injection_a)
                    assert out.limited == (abs(parts) > limit or parts != parts)
                    if not out.limited:
                        assert out.current_total_a == parts


def test_the_maximum_injection_is_accepted_and_stays_within_the_limit(scenario):
    """|g_s| equal to the limit is allowed (the tuner may ask for it); the sum is still clipped."""
    limit = scenario.controller.current_limit_a
    injections = StepInjectionSet(StepInjection(0.0, limit), StepInjection(0.0, limit))
    run = simulate(scenario, 'proposed', steps=2000, step_injections=injections,
                   step_waveform='step')
    assert np.abs(run.current_total_a).max() == limit and run.current_limited.any()
    assert np.all(np.abs(run.current_total_a) <= limit)
    assert np.abs(run.error_m).max() < DEFAULT_FOLLOWING_ERROR_LIMIT_M   # no alarm at the maximum
