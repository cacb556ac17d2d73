"""The pieces of the XY node graph that need no ROS: the axes' scenario files, what each axis'
nodes are told (one clock, the barrier, the subscribers to wait for), the one recorder's topics."""

import dataclasses

import numpy as np
import pytest
from circle_support import frictionless_circle

from qg_common.errors import ScenarioError
from qg_common.scenario import load_scenario
from qg_common.topics import namespace_remaps
from qg_recording.bag_recorder import parse_topics
from qg_stack.circle import load_circle_scenarios, simulate_circle, write_circle_scenarios
from qg_stack.circle_study import circle_at
from qg_stack.graph import recorder_args
from qg_stack.monitor import OBSERVED
from qg_stack.xy_graph import XYGraphConfig, recorded_topics


def args_dict(args):
    """``--ros-args -p a:=1 -p b:=x`` as {'a': '1', 'b': 'x'}."""
    return dict(a.split(':=', 1) for a in args if ':=' in a)


def test_the_axes_scenario_files_hold_the_circle_as_in_memory(tmp_path):
    circle = circle_at(load_circle_scenarios(), 20e-3, 2.5, 'cw', 1, 22.5)
    files = write_circle_scenarios(circle, tmp_path)
    assert sorted(files) == ['x', 'y']
    for axis, path in files.items():
        loaded = load_scenario(path)
        assert dataclasses.replace(loaded, source_path='') == \
            dataclasses.replace(circle.axis(axis), source_path='')
    # a scenario built in memory has no source file for the nodes to start from
    with pytest.raises(ScenarioError, match='not read from a file'):
        write_circle_scenarios(frictionless_circle(), tmp_path / 'mem')


def test_the_files_run_the_same_circle_bit_for_bit(tmp_path):
    circle = circle_at(load_circle_scenarios(), 25e-3, 4.0, 'ccw', 1, 22.5)
    files = write_circle_scenarios(circle, tmp_path)
    again = load_circle_scenarios(files['x'], files['y'])
    a, b = simulate_circle(circle, 'conventional'), simulate_circle(again, 'conventional')
    for axis in ('x', 'y'):
        for name in ('error_m', 'current_total_a', 'position_true_m'):
            np.testing.assert_array_equal(getattr(a.axes[axis], name), getattr(b.axes[axis], name))


def test_each_axis_waits_for_the_recorder_and_the_other_plant_and_one_plant_has_the_clock():
    config = XYGraphConfig(steps=100, scenario_files={'x': 'x.yaml', 'y': 'y.yaml'}, bag='b',
                           mode='proposed', observers=OBSERVED,
                           controller_params={'y': {'step_injection_table_file': 't.csv'}})
    x, y = (config.axis_config(axis) for axis in ('x', 'y'))
    px, py = args_dict(x.plant_args()), args_dict(y.plant_args())
    assert (px['publish_clock'], py['publish_clock']) == ('true', 'false')
    assert (px['other_axis_encoder_topic'], py['other_axis_encoder_topic']) == \
        ('/y/encoder', '/x/encoder')
    # encoder: controller, recorder, the other plant; /clock: recorder and the caller's monitor
    assert (px['min_encoder_subscribers'], px['min_clock_subscribers']) == ('3', '2')
    assert (py['min_encoder_subscribers'], py['min_clock_subscribers']) == ('3', '0')
    assert px['min_diagnostics_subscribers'] == py['min_diagnostics_subscribers'] == '1'
    cx, cy = args_dict(x.controller_args()), args_dict(y.controller_args())
    assert (cx['min_command_subscribers'], cx['min_error_subscribers']) == ('2', '1')
    assert cy['step_injection_table_file'] == 't.csv' and 'step_injection_table_file' not in cx
    assert cx['stop_after_steps'] == '99' and px['stop_after_steps'] == '100'
    assert x.bag is None and y.bag is None           # one recorder for both, not one each


def test_one_recorder_records_both_namespaces_and_the_one_clock():
    topics = recorded_topics()
    assert topics[-1] == '/clock' and topics.count('/clock') == 1
    specs = {s.name: s for s in parse_topics(topics)}
    assert specs['/x/tracking_error'].msgtype == specs['/y/tracking_error'].msgtype == \
        'qg_msgs/msg/TrackingError'
    assert specs['/y/plant/diagnostics'].msgtype == 'qg_msgs/msg/PlantDiagnostics'
    assert specs['/x/step_injection'].transient_local and not specs['/x/encoder'].transient_local
    assert len(specs) == 11
    args = args_dict(recorder_args('bag', topics=topics))
    assert args['topics'] == '[' + ','.join(topics) + ']' and args['output'] == 'bag'
    # the axes are namespaced, /clock stays the graph's one clock
    assert namespace_remaps('x', own_clock=False) == ['-r', '__ns:=/x']
