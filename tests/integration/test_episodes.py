"""Episodes on one graph: plant, controller and recorder started once, each run an episode.

Each episode must give exactly the numbers of a separate run, which are the in-process core's
(tests/integration/test_controller_graph.py), whatever ran before it on the same nodes; its
bag must be complete; the services refuse what they cannot do in one line, and the graph runs
on after a refusal.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')
pytestmark = pytest.mark.integration   # starts node processes over DDS

from qg_common.scenario import load_scenario  # noqa: E402
from qg_controller.learned_correction import LearnedCorrection, save_learned_correction  # noqa: E402
from qg_controller.step_injection import StepInjection, StepInjectionSet  # noqa: E402
from qg_recording.bag import read_tracking_error  # noqa: E402
from qg_stack.closed_loop import simulate  # noqa: E402
from qg_stack.episodes import EpisodeGraph, last_steps  # noqa: E402
from qg_stack.graph import GraphConfig, GraphError  # noqa: E402
from qg_stack.monitor import OBSERVED, Monitor  # noqa: E402

STEPS = 700            # through the reversal at 0.5 s and 200 ms past it
OFFSET_S = 0.0005      # a friction-table time offset, set through the parameters


def test_last_steps_of_an_episode():
    assert last_steps(700, 700) == {'encoder': 700, '/clock': 700, 'plant/diagnostics': 699,
                                    'current_command': 699, 'tracking_error': 699}


def test_episodes_equal_the_core_run_after_run_on_one_set_of_processes(ros_processes, tmp_path):
    scenario = load_scenario()
    bags = tmp_path / 'bags'
    monitor = Monitor(domain_id=ros_processes.domain_id)
    try:
        graph = EpisodeGraph(GraphConfig(steps=STEPS, bag=bags / 'a', observers=OBSERVED),
                             ros_processes, monitor)
        # A learned correction (qg_controller.learned_correction) on the paper's step, then the
        # step alone: the episode's correction file must not leak into the next one.
        ts = scenario.sample_period_s
        correction = LearnedCorrection(ts, to_positive=tuple(0.3 * np.sin(np.arange(60) / 9)),
                                       to_negative=tuple(0.2 * np.cos(np.arange(80) / 7)))
        correction_file = save_learned_correction(tmp_path / 'learned.csv', correction)
        step = StepInjectionSet(StepInjection(0.009, 0.1379), StepInjection(0.009, 0.1379))
        step_params = {'step_injection.to_positive.tau_s': 0.009,
                       'step_injection.to_positive.g_s_a': 0.1379,
                       'step_injection.to_negative.tau_s': 0.009,
                       'step_injection.to_negative.g_s_a': 0.1379}
        # (name, mode, controller parameters, the core's arguments): a case after another of
        # other parameters, and again.
        plan = [('a', 'conventional', {}, {}),
                ('b', 'none', {}, {}),
                ('c', 'conventional', {'friction_table_time_offset_s': OFFSET_S},
                 {'friction_table_time_offset_s': OFFSET_S}),
                ('d', 'conventional', {}, {}),
                ('l', 'proposed', {**step_params, 'learned_correction_file': str(correction_file)},
                 {'step_injections': step, 'learned_correction': correction}),
                ('s', 'proposed', step_params, {'step_injections': step})]
        for name, mode, params, _ in plan:
            result = graph.run_episode(
                name, Path(scenario.source_path), STEPS, mode=mode, bag=bags / name,
                controller_params=params)
            assert result.statuses['plant'].steps == STEPS
            assert result.statuses['controller'].steps == STEPS
            # Nothing lost; a sample the plant re-sent while a loaded controller was slow to
            # answer step 0 is recorded again (', 2 repeated'), and the numbers stay the core's.
            assert ', 0 missing' in result.recorder_report[-1], result.recorder_report
        # One process per node for all of them.
        assert sorted(graph.processes()) == ['controller', 'plant', 'recorder']
        assert len(ros_processes.processes) == 3

        for name, mode, _, core_args in plan:
            recorded = read_tracking_error(bags / name)
            core = simulate(scenario, mode, steps=STEPS, **core_args)
            # Same cores from the same initial state: bit-identical, not merely close.
            np.testing.assert_array_equal(recorded.error_m, core.error_m, err_msg=name)
            np.testing.assert_array_equal(recorded.current_total_a, core.current_total_a,
                                          err_msg=name)
            assert set(recorded.modes) == {mode}
        learned = read_tracking_error(bags / 'l').current_step_injection_a
        assert not np.array_equal(learned, read_tracking_error(bags / 's').current_step_injection_a)

        # Refusals are one line; the graph runs on.
        with pytest.raises(GraphError, match='exists already'):
            graph.split(bags / 'a')
        graph.split(None)
        with pytest.raises(GraphError, match=r'controller/start_episode: .*missing\.yaml'):
            graph.run_episode('bad', tmp_path / 'missing.yaml', STEPS, mode='none', bag=bags / 'e')
        result = graph.run_episode('f', Path(scenario.source_path), STEPS, mode='none',
                                   bag=bags / 'f')
        np.testing.assert_array_equal(read_tracking_error(bags / 'f').error_m,
                                      simulate(scenario, 'none', steps=STEPS).error_m)
        assert graph.stop() == {'plant': 0, 'controller': 0, 'recorder': 0}
    finally:
        monitor.close()


def test_episodes_by_hand_with_the_ros2_command_line(ros_processes, tmp_path):
    """As a ROS user runs an episode: ros2 service call on each node, ros2 topic echo."""
    from ros2cli import ros2, ros2_executable
    ros2_executable()
    env = ros_processes.env
    scenario = load_scenario()
    monitor = Monitor(domain_id=ros_processes.domain_id)
    try:
        graph = EpisodeGraph(GraphConfig(steps=STEPS, bag=tmp_path / 'a', observers=OBSERVED),
                             ros_processes, monitor)
        graph.start()
        request = f'{{episode: 7, name: by_hand, steps: {STEPS}}}'
        started = ros2(env, 'service', 'call', '/controller/start_episode',
                       'qg_msgs/srv/StartEpisode', request, check=True)
        assert 'success=True' in started.stdout, started.stdout
        busy = ros2(env, 'service', 'call', '/controller/start_episode',
                    'qg_msgs/srv/StartEpisode', '{episode: 8, steps: 10}', check=True)
        assert 'success=False' in busy.stdout and 'still running' in busy.stdout, busy.stdout
        ros2(env, 'service', 'call', '/plant/start_episode', 'qg_msgs/srv/StartEpisode', request,
             check=True)

        def ended() -> bool:
            monitor.spin(0.1)
            return all(getattr(monitor.episode_status.get(node), 'episode', None) == 7
                       for node in ('/plant', '/controller'))
        deadline = time.monotonic() + 60
        while not ended():
            assert time.monotonic() < deadline, monitor.episode_status
        echoed = ros2(env, 'topic', 'echo', '/episode_status', 'qg_msgs/msg/EpisodeStatus',
                      '--once', '--qos-durability', 'transient_local', '--qos-reliability',
                      'reliable', check=True)
        assert 'episode: 7' in echoed.stdout and 'done: true' in echoed.stdout, echoed.stdout
        split = ros2(env, 'service', 'call', '/recorder/split_bag', 'qg_msgs/srv/SplitBag',
                     f"{{output: '', topics: [encoder, tracking_error], "
                     f"last_steps: [{STEPS}, {STEPS - 1}]}}", check=True)
        assert 'success=True' in split.stdout and ' 0 missing' in split.stdout, split.stdout
        np.testing.assert_array_equal(read_tracking_error(tmp_path / 'a').error_m,
                                      simulate(scenario, 'conventional', steps=STEPS).error_m)
    finally:
        monitor.close()
        ros2(env, 'daemon', 'stop', timeout=30)     # the daemon the calls above started
