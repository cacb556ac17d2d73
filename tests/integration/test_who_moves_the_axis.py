"""Who may move the axis: a controller started with ``lock_live_changes:=true`` refuses every
live change, and ``step_injection_limit_a`` bounds the step, from the real ``ros2 param set``
(skips where ../shared/vendor is absent) and from a /step_injection message on the domain."""

from __future__ import annotations

import re

import pytest

rclpy = pytest.importorskip('rclpy')

from qg_stack.processes import ros_params, wait_until  # noqa: E402

pytestmark = pytest.mark.integration

LOCKED = ('lock_live_changes:=true (no live change of mode, step, step table, learned '
          'correction or time offset')


def _controller(group, namespace, **params):
    return group.start('qg_controller.node', *ros_params(**params), '-r', f'__ns:=/{namespace}',
                       name=f'controller_{namespace}')


def _param(env, *args, check=False):
    """``ros2 param ARGS``; again while its daemon has not discovered the node yet (its first
    graph query after the daemon's start answers 'Node not found')."""
    from ros2cli import ros2
    for _ in range(10):
        result = ros2(env, 'param', *args)
        if 'Node not found' not in result.stderr:
            break
    if check:
        assert result.returncode == 0, result.stdout + result.stderr
    return result


def _refused(result) -> str:
    text = result.stdout + result.stderr
    assert re.search(r'Set(ting)? parameter failed', text), text
    return text


def test_ros2_param_set_cannot_move_a_locked_or_bounded_controller(ros_processes, tmp_path):
    from ros2cli import ros2, ros2_executable
    ros2_executable()
    env = ros_processes.env
    locked = _controller(ros_processes, 'locked', lock_live_changes=True, mode='conventional',
                         **{'step_injection.to_negative.tau_s': 0.009,
                            'step_injection.to_negative.g_s_a': 0.1379})
    bounded = _controller(ros_processes, 'bounded', step_injection_limit_a=0.5)
    try:
        assert wait_until(lambda: 'live changes locked' in locked.log(), 60.0), locked.log()
        assert wait_until(lambda: '|g_s| at most 0.5 A' in bounded.log(), 60.0), bounded.log()
        for name, value in (('mode', 'proposed'), ('step_injection.to_negative.g_s_a', '20.0'),
                            ('step_injection.to_positive.tau_s', '0.01'),
                            ('step_injection_table_file', str(tmp_path / 'table.csv')),
                            ('friction_table_time_offset_s', '0.0005')):
            text = _refused(_param(env, 'set', '/locked/controller', name, value))
            assert f'{name} not changed' in text and LOCKED in text, text
        # The switch itself is read-only: no one lifts it with the same command.
        text = _refused(_param(env, 'set', '/locked/controller', 'lock_live_changes',
                             'false'))
        assert 'read-only' in text or 'read only' in text, text
        got = _param(env, 'get', '/locked/controller', 'step_injection.to_negative.g_s_a',
                   check=True)
        assert '0.1379' in got.stdout, got.stdout
        assert 'conventional' in _param(env, 'get', '/locked/controller', 'mode',
                                      check=True).stdout

        text = _refused(_param(env, 'set', '/bounded/controller',
                             'step_injection.to_negative.g_s_a', '0.6'))
        assert '|g_s| = 0.6 A exceeds step_injection_limit_a 0.5 A' in text, text
        ok = _param(env, 'set', '/bounded/controller', 'step_injection.to_negative.g_s_a',
                  '0.4', check=True)
        assert 'Set parameter successful' in ok.stdout, ok.stdout
        text = _refused(_param(env, 'set', '/bounded/controller',
                             'step_injection_limit_a', '20.0'))
        assert 'read-only' in text or 'read only' in text, text
        # No plant on the domain: said once, with the discovery settings (a clear wait).
        assert wait_until(lambda: 'no plant discovered in' in bounded.log(), 30.0), bounded.log()
        assert 'no node publishes /encoder on ROS_DOMAIN_ID=' in bounded.log(), bounded.log()
    finally:
        ros2(env, 'daemon', 'stop', timeout=30)
    assert locked.alive() and bounded.alive()


def test_a_step_on_the_topic_is_refused_by_a_locked_controller(ros_processes):
    from qg_controller.step_injection import StepInjection, TunedStepInjection
    from qg_stack.monitor import Monitor
    locked = _controller(ros_processes, 'locked', lock_live_changes=True)
    monitor = Monitor('locked', domain_id=ros_processes.domain_id, watch_clock=False)
    try:
        assert wait_until(lambda: 'live changes locked' in locked.log(), 60.0), locked.log()
        monitor.hold_step_injection([TunedStepInjection(-1, StepInjection(0.009, 0.2))],
                                    'a node on the network')
        assert wait_until(lambda: (monitor.spin(0.05), 'not changed' in locked.log())[1], 30.0), \
            locked.log()
        assert 'step_injection.to_negative.tau_s not changed' in locked.log(), locked.log()
        got = monitor.controller_parameters(['step_injection.to_negative.g_s_a'])
        assert got == {'step_injection.to_negative.g_s_a': 0.0}
    finally:
        monitor.close()
