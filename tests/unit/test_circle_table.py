"""The step-injection table over the reversal acceleration: interpolation, its file, the
controller's API (validated, last good kept), and the two axes run in process."""

import math

import numpy as np
import pytest

from qg_common.scenario import load_scenario
from qg_controller.law import Controller
from qg_controller.step_injection import (
    StepInjection,
    StepInjectionError,
    StepInjectionSet,
    StepInjectionTable,
    load_step_injection_table,
    save_step_injection_table,
)
from qg_stack.circle import load_circle_scenarios, simulate_circle
from qg_stack.closed_loop import default_simulator, simulate

NEG = [(0.1, 0.013, 0.10), (0.04, 0.020, 0.07), (0.2, 0.012, 0.13)]     # any order
POS = [(0.05, 0.018, 0.08)]


@pytest.fixture()
def table():
    return StepInjectionTable(to_positive=POS, to_negative=NEG)


def test_interpolates_linearly_in_a_and_holds_at_the_ends(table):
    assert [p[0] for p in table.points(-1)] == [0.04, 0.1, 0.2]
    mid = table.injection(-1, 0.07)                 # halfway between 0.04 and 0.1
    assert mid.tau_s == pytest.approx(0.0165) and mid.g_s_a == pytest.approx(0.085)
    quarter = table.injection(-1, 0.125)
    assert quarter.tau_s == pytest.approx(0.01275) and quarter.g_s_a == pytest.approx(0.1075)
    for a, point in ((0.04, NEG[1]), (0.1, NEG[0]), (0.2, NEG[2])):   # exactly at the points
        assert table.injection(-1, a) == StepInjection(point[1], point[2])
    assert table.injection(-1, 1e-6) == StepInjection(0.020, 0.07)     # held below
    assert table.injection(-1, 5.0) == StepInjection(0.012, 0.13)      # held above
    assert table.injection(-1, -0.1) == table.injection(-1, 0.1)       # |a|
    assert table.injection(+1, 0.001) == table.injection(+1, 9.0) == StepInjection(0.018, 0.08)
    both = table.injections_at(0.1)
    assert both == StepInjectionSet(StepInjection(0.018, 0.08), StepInjection(0.013, 0.10))
    assert StepInjectionTable(to_negative=NEG).injection(+1, 0.1) is None


@pytest.mark.parametrize('kwargs,words', [
    (dict(), 'at least one point'),
    (dict(to_negative=[(0.0, 0.01, 0.1)]), 'acceleration must be finite and > 0'),
    (dict(to_negative=[(math.nan, 0.01, 0.1)]), 'acceleration must be finite'),
    (dict(to_negative=[(0.1, -0.01, 0.1)]), 'tau_s must be >= 0'),
    (dict(to_negative=[(0.1, 0.01, math.inf)]), 'g_s must be finite'),
    (dict(to_negative=[(0.1, 0.01, 0.1), (0.1, 0.02, 0.2)]), 'two points at 0.1'),
    (dict(to_negative=[(0.1, 0.01)]), 'a point is (acceleration_m_s2, tau_s, g_s_a)'),
    (dict(to_positive=[(0.1, 0.01, 30.0)], current_limit_a=20.0), 'exceeds the current limit'),
])
def test_bad_tables_are_refused(kwargs, words):
    with pytest.raises(StepInjectionError) as info:
        StepInjectionTable(**kwargs)
    assert words in str(info.value)


def test_the_file_round_trips_and_bad_files_give_one_line(table, tmp_path):
    path = save_step_injection_table(tmp_path / 't.csv', table, comments=['tuned by a test'])
    text = path.read_text()
    assert text.startswith('# tuned by a test\ndirection,acceleration_m_s2,tau_s,g_s_a\n-1,0.04,')
    assert load_step_injection_table(path) == table
    cases = {
        'missing.csv': None,
        'header.csv': 'direction,a,tau,g\n-1,0.1,0.01,0.1\n',
        'columns.csv': 'direction,acceleration_m_s2,tau_s,g_s_a\n-1,0.1,0.01\n',
        'number.csv': 'direction,acceleration_m_s2,tau_s,g_s_a\n-1,fast,0.01,0.1\n',
        'direction.csv': 'direction,acceleration_m_s2,tau_s,g_s_a\n2,0.1,0.01,0.1\n',
        'empty.csv': '# nothing\n',
        'values.csv': 'direction,acceleration_m_s2,tau_s,g_s_a\n+1,0.1,-0.01,0.1\n',
    }
    for name, content in cases.items():
        target = tmp_path / name
        if content is not None:
            target.write_text(content)
        with pytest.raises(StepInjectionError) as info:
            load_step_injection_table(target)
        assert name in str(info.value) and '\n' not in str(info.value)


def test_controller_api_validates_and_keeps_the_last_good_table(table):
    scenario = load_scenario()
    controller = Controller(scenario, 'proposed')
    assert controller.step_injection_table is None
    controller.set_step_injection_table(table)
    assert controller.step_injection_table is table
    too_big = StepInjectionTable(to_positive=[(0.1, 0.01, 25.0)])   # above the 20 A limit
    with pytest.raises(StepInjectionError, match='current limit'):
        controller.set_step_injection_table(too_big)
    with pytest.raises(StepInjectionError, match='expected a StepInjectionTable'):
        controller.set_step_injection_table({'to_negative': NEG})
    assert controller.step_injection_table is table
    controller.set_step_injection_table(None)
    assert controller.step_injection_table is None


def test_a_table_at_the_references_acceleration_is_the_fixed_step_bit_for_bit():
    """The paper's cosine: its reversals are at A (2 pi f)^2; a table whose points straddle it
    gives the interpolated step, one holding it gives exactly the fixed step."""
    scenario = load_scenario()
    fixed = StepInjectionSet(StepInjection(0.012, 0.1395), StepInjection(0.012, 0.1369))
    a = 5e-3 * (2 * math.pi) ** 2
    held = StepInjectionTable(to_positive=[(a / 2, 0.012, 0.1395)],
                              to_negative=[(a * 3, 0.012, 0.1369)])
    ref = simulate(scenario, 'proposed', step_injections=fixed)
    controller_table = Controller(scenario, 'proposed', step_injection_table=held,
                                  friction_table=None)
    plant = default_simulator(scenario)
    for k in range(ref.error_m.size):
        out = controller_table.update(k, plant.encoder_position_m)
        plant.step(out.current_total_a)
        assert out.current_total_a == ref.current_total_a[k]
    # interpolated: halfway between two sizes at the reference's acceleration
    straddle = StepInjectionTable(to_positive=[(a / 2, 0.012, 0.1), (a * 1.5, 0.012, 0.2)],
                                  to_negative=[(a, 0.012, 0.1369)])
    c = Controller(scenario, 'proposed', step_injection_table=straddle)
    out = [c.update(k, c.reference.position_m(k * 1e-3)) for k in range(700)]
    assert out[600].current_step_injection_a == pytest.approx(0.5 * 0.1369)      # d = -1
    assert out[400].current_step_injection_a == pytest.approx(-0.5 * 0.15)       # after start


def test_two_axes_in_process_equal_each_axis_alone_and_the_table_follows_the_feed():
    pair = load_circle_scenarios().with_circle(turns=1)
    run = simulate_circle(pair, 'conventional')
    for axis in ('x', 'y'):
        alone = simulate(pair.axis(axis), 'conventional')
        n = alone.error_m.size
        for key in ('error_m', 'position_true_m', 'current_total_a', 'time_since_reversal_s',
                    'reversal_direction'):
            assert np.array_equal(getattr(alone, key), getattr(run.axes[axis], key)[:n])
    # a one-point table is the fixed step; a table read at another feed takes that feed's point
    step = StepInjectionSet(StepInjection(0.013, 0.1), StepInjection(0.013, 0.1))
    one = StepInjectionTable(to_positive=[(0.1, 0.013, 0.1)], to_negative=[(0.1, 0.013, 0.1)])
    a = simulate_circle(pair, 'proposed', step_injections={'x': step, 'y': step})
    b = simulate_circle(pair, 'proposed', step_injection_tables={'x': one, 'y': one})
    for axis in ('x', 'y'):
        assert np.array_equal(a.axes[axis].current_total_a, b.axes[axis].current_total_a)
    two = StepInjectionTable(to_positive=[(0.1, 0.013, 0.1), (0.0444, 0.020, 0.07)],
                             to_negative=[(0.1, 0.013, 0.1), (0.0444, 0.020, 0.07)])
    slow = pair.with_circle(feed_m_per_min=2.0, lead_in_s=0.3, lead_out_s=0.3)
    run = simulate_circle(slow, 'proposed', step_injection_tables={'x': two})
    u = run.axes['x'].current_step_injection_a
    assert np.max(np.abs(u)) == pytest.approx(0.5 * 0.07, rel=0.01)   # the square wave's level
    assert np.all(run.axes['y'].current_step_injection_a == 0.0)    # y has no table
