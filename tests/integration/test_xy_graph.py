"""The XY stage as a node graph: two axes, each its own plant and controller under
/x and /y, one /clock, lockstep together, one recorder for one bag; and the controller's table of
the injected step over the reversal acceleration, a parameter set live.

The graph must give the numbers of the two axes run in one process (``simulate_circle``) bit
for bit, a table set live must act on the run, and a bad table must be refused with its reason
while the last good one stays.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip('rclpy')
pytestmark = pytest.mark.integration   # starts node processes over DDS

from graph_probe import GraphProbe  # noqa: E402

from qg_common.topics import CLOCK_TOPIC  # noqa: E402
from qg_controller.node import STEP_INJECTION_TABLE_FILE  # noqa: E402
from qg_controller.step_injection import (  # noqa: E402
    StepInjection,
    StepInjectionSet,
    StepInjectionTable,
    save_step_injection_table,
)
from qg_recording.bag import bag_topics, read_plant_diagnostics, read_tracking_error  # noqa: E402
from qg_stack.circle import load_circle_scenarios, simulate_circle  # noqa: E402
from qg_stack.xy_graph import CircleGraphRunner, recorded_topics  # noqa: E402

# Through X's reversal at 0 deg (t = 0.49 s) and Y's at 90 deg (1.28 s) of the bundled circle
# (R = 25 mm, 3 m/min ccw from 315 deg), and 200 ms past it.
STEPS = 1500
# Steps near the ones the tuner finds at 0.1 m/s^2, over an acceleration span the circle's
# 0.1 m/s^2 lies inside: the controller interpolates.
TABLE = StepInjectionTable(to_negative=[(0.05, 0.016, 0.10), (0.2, 0.011, 0.17)],
                           to_positive=[(0.05, 0.015, 0.09), (0.2, 0.012, 0.15)])
FIXED = StepInjectionSet(StepInjection(0.014, 0.18), StepInjection(0.014, 0.19))

# Every per-sample signal of an axis that the graph's bag holds (the true position from the
# plant's diagnostics).
RECORDED = ('reference_m', 'position_true_m', 'position_m', 'error_m', 'current_feedforward_a',
            'current_feedback_a', 'current_friction_compensation_a', 'current_step_injection_a',
            'current_total_a', 'time_since_reversal_s', 'current_limited', 'reversal_direction')


@pytest.mark.parametrize('composed', [False, True], ids=['processes', 'composed_axes'])
def test_the_xy_graph_equals_two_axes_in_process_bit_for_bit(ros_processes, tmp_path, composed):
    """Five processes (recorder, each axis' controller and plant), or composed one (every
    node, both plants' loops on one executor): the same numbers and bag."""
    circle = load_circle_scenarios()
    runner = CircleGraphRunner(tmp_path, group=ros_processes, timeout_s=180.0, composed=composed)
    try:
        # A circle of other parameters first, on the same nodes: episodes start afresh.
        first = runner(circle, 'conventional', steps=STEPS // 2)
        first_bag = runner.last_bag
        graph = runner(circle, 'proposed', step_injection_tables={'x': TABLE},
                       step_injections={'y': FIXED}, steps=STEPS)
        started = len(ros_processes.processes)
    finally:
        runner.close()
    assert started == (1 if composed else 5), [p.name for p in ros_processes.processes]
    conventional = simulate_circle(circle, 'conventional')
    for axis in ('x', 'y'):
        np.testing.assert_array_equal(first.axes[axis].error_m,
                                      conventional.axes[axis].error_m[:STEPS // 2])
    assert first_bag != runner.last_bag
    alone = simulate_circle(circle, 'proposed', step_injection_tables={'x': TABLE},
                            step_injections={'y': FIXED})
    for axis in ('x', 'y'):
        for name in RECORDED:
            np.testing.assert_array_equal(getattr(graph.axes[axis], name),
                                          getattr(alone.axes[axis], name)[:STEPS],
                                          err_msg=f'{axis} {name}')
        # the table (x) and the fixed step (y) did act, at both reversals of the run
        assert np.abs(graph.axes[axis].current_step_injection_a).max() > 0.05
    np.testing.assert_array_equal(graph.radial_deviation_m, alone.radial_deviation_m[:STEPS])

    # One bag by one recorder: both namespaces and the one /clock, nothing missing.
    bag = runner.last_bag
    topics = bag_topics(bag)
    assert sorted(topics) == sorted(recorded_topics())
    assert topics[CLOCK_TOPIC][1] >= STEPS
    assert all('0 missing' in line for line in runner.last_result.recorder_report
               if 'recorded' in line and 'step_injection' not in line), \
        runner.last_result.recorder_report
    # One simulated time: the axes' samples carry the same stamps.
    x, y = (read_tracking_error(bag, f'/{axis}/tracking_error') for axis in ('x', 'y'))
    np.testing.assert_array_equal(x.t_s, y.t_s)
    # The true position (the ballbar's path, above), not the friction at each substep.
    for axis in ('x', 'y'):
        diagnostics = read_plant_diagnostics(bag, f'/{axis}/plant/diagnostics')
        assert diagnostics.friction_substeps_a is None and len(diagnostics) == STEPS
    # Every node of each axis under its namespace, the clock published by the X plant only.
    logs = {p.name: p.log() for p in ros_processes.processes}
    if composed:
        assert '[x.plant]' in logs['graph'] and '[y.controller]' in logs['graph']
        assert 'x.plant=0' in logs['graph'] and 'y.plant=0' in logs['graph']
    else:
        assert '[x.plant]' in logs['plant_x'] and '[y.controller]' in logs['controller_y']


def test_the_table_parameter_is_applied_live_and_a_bad_one_refused(ros_processes, tmp_path):
    """One axis (the X scenario) as the single-axis graph: before the plant starts, a bad table
    and one above the current limit are refused with their reasons, the good one is set live
    (``ros2 param set /controller step_injection_table_file ...``) and the run is that of the
    in-process controller reading the table."""
    circle = load_circle_scenarios()
    scenario = circle.x
    good = save_step_injection_table(tmp_path / 'good.csv', TABLE)
    over = save_step_injection_table(tmp_path / 'over.csv', StepInjectionTable(
        to_negative=[(0.1, 0.01, 1.5 * scenario.controller.current_limit_a)]))
    broken = tmp_path / 'broken.csv'
    broken.write_text('direction,acceleration_m_s2,tau_s,g_s_a\n-1,fast,0.01,0.1\n')
    steps = 700                              # through X's reversal at 0.49 s
    probe = GraphProbe(ros_processes.domain_id)
    answers = {}

    def set_tables() -> None:
        for what, path in (('missing', tmp_path / 'none.csv'), ('broken', broken),
                           ('over the limit', over), ('good', good)):
            (answers[what],) = probe.set_parameters(**{STEP_INJECTION_TABLE_FILE: str(path)})
        answers['value'] = probe.controller_parameters([STEP_INJECTION_TABLE_FILE])

    try:
        probe.graph(ros_processes, steps=steps, mode='proposed',
                    scenario_file=scenario.source_path).run(
            timeout_s=120.0, before_plant=set_tables, check=('plant', 'controller'))
        assert probe.spin_until(lambda: len(probe.errors) >= steps, timeout=30.0)
        e = np.array([probe.errors[k].error_m for k in range(steps)])
        u = np.array([probe.errors[k].current_step_injection_a for k in range(steps)])
    finally:
        probe.close()
    for what, words in (('missing', 'cannot read step-injection table'),
                        ('broken', 'line 2: not a number'),
                        ('over the limit', 'exceeds the current limit')):
        result = answers[what]
        assert not result.successful, what
        assert STEP_INJECTION_TABLE_FILE in result.reason and words in result.reason, \
            (what, result.reason)
        assert '\n' not in result.reason
    assert answers['good'].successful, answers['good'].reason
    assert answers['value'] == {STEP_INJECTION_TABLE_FILE: str(good)}
    alone = simulate_circle(circle, 'proposed', step_injection_tables={'x': TABLE})
    np.testing.assert_array_equal(e, alone.axes['x'].error_m[:steps])
    np.testing.assert_array_equal(u, alone.axes['x'].current_step_injection_a[:steps])
    assert np.abs(u).max() > 0.05



def test_a_composed_xy_graph_refuses_paced_plants_in_one_line(ros_processes, tmp_path):
    """Both plants in one process run in lockstep at full speed: a paced one would hold the
    other axis in its sleeps, so the process refuses it with the reason, exit 2."""
    from qg_stack.circle import write_circle_scenarios
    from qg_stack.graph import GraphError
    from qg_stack.monitor import Monitor
    from qg_stack.xy_graph import XYGraph, XYGraphConfig
    monitor = Monitor(domain_id=ros_processes.domain_id, watch_clock=False)
    graph = XYGraph(ros_processes, monitor)
    files = write_circle_scenarios(load_circle_scenarios(), tmp_path / 'scenarios')
    config = XYGraphConfig(steps=100, scenario_files=files, bag=tmp_path / 'bag',
                           real_time_factor=1.0, composed=True)
    try:
        with pytest.raises(GraphError, match='lockstep at full speed') as raised:
            graph.run(config, 'paced', timeout_s=60.0)
    finally:
        graph.stop()
        monitor.close()
    assert '\n' not in str(raised.value)
    assert [p.returncode for p in ros_processes.processes] == [2]


def test_a_learned_correction_through_the_xy_graph_equals_in_process(ros_processes, tmp_path):
    """The learned case's runs on the graph: each axis' correction the controller's
    learned_correction_file, the numbers those of simulate_circle, bit for bit (the file holds
    every digit); an axis without one runs without."""
    from qg_controller.learned_correction import LearnedCorrection, load_learned_correction
    circle = load_circle_scenarios()
    ts = circle.x.sample_period_s
    tau = np.arange(60)
    made = LearnedCorrection.from_arrays(ts, {1: 0.05 * np.exp(-tau / 15.0),
                                              -1: 0.04 * np.exp(-tau / 20.0)})
    runner = CircleGraphRunner(tmp_path, group=ros_processes, timeout_s=180.0, composed=True)
    try:
        graph = runner(circle, 'proposed', learned_corrections={'x': made}, steps=STEPS)
    finally:
        runner.close()
    written = load_learned_correction(runner.last_bag.parent / 'learned_correction_x.csv')
    assert written == made
    alone = simulate_circle(circle, 'proposed', learned_corrections={'x': made})
    for axis in ('x', 'y'):
        for name in ('error_m', 'current_step_injection_a', 'current_total_a'):
            np.testing.assert_array_equal(getattr(graph.axes[axis], name),
                                          getattr(alone.axes[axis], name)[:STEPS],
                                          err_msg=f'{axis} {name}')
    assert np.abs(graph.axes['x'].current_step_injection_a).max() > 0.03   # it acted
    assert not graph.axes['y'].current_step_injection_a.any()              # none on y
