"""Managed nodes with the real ``ros2 lifecycle`` (docs/guides/lifecycle.md).

1. The guide's two blocks as printed: ``run_stack.py --keep-running`` in shell 1, shell 2's
   lines one by one as a user types them: both nodes active; deactivated, every command of the
   controller 0 A; activated, the law's commands again within a second; /diagnostics shows
   both nodes with their levels.
2. A controller started by hand unconfigured with a table file that does not exist:
   ``configure`` fails with the reason in its log, the node stays unconfigured; the parameter
   set to a good value while unconfigured, ``configure`` and ``activate`` succeed.
"""

from __future__ import annotations

import contextlib
import re
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip('rclpy')

from graph_probe import GraphProbe  # noqa: E402
from readme import REPO, kept_graph_shell, new_terminal_env, shell_blocks, typed_lines  # noqa: E402
from ros2cli import ros2, ros2_executable, run_interrupted  # noqa: E402

from qg_stack.processes import fresh_domain_id, ros_env, wait_until  # noqa: E402

pytestmark = pytest.mark.integration

PAGE = 'docs/guides/lifecycle.md'
SECTION = '## Switching the kept graph'
STREAMS_S = 15.0


class CommandProbe(GraphProbe):
    """The graph's probe, with the controller's /current_command as it arrives: (wall time
    [s], step, current [A]); spun in the background from its start."""

    def __init__(self, domain_id: int) -> None:
        from qg_common.qos import loop_qos
        from qg_common.topics import CURRENT_COMMAND_TOPIC
        from qg_msgs.msg import CurrentCommand
        super().__init__(domain_id)
        self.commands = []
        self.node.create_subscription(CurrentCommand, CURRENT_COMMAND_TOPIC, lambda m: (
            self.commands.append((time.monotonic(), m.step, m.current_a))), loop_qos(10000))
        self.spin_in_background()

    def since(self, t_s: float):
        return [c for c in list(self.commands) if c[0] >= t_s]


def _user_shell(line: str, prefix: str, env, timeout_s: float) -> subprocess.CompletedProcess:
    return run_interrupted(['bash', '-c', f'{prefix}\n{line}'], env, timeout_s, cwd=REPO)


def test_the_guides_lifecycle_blocks_as_printed(tmp_path):
    ros2_executable()                               # installs ros2cli, or skips with the reason
    run_block, user_block = shell_blocks(PAGE, SECTION)[:2]
    run_line = run_block.strip().splitlines()[0]
    with contextlib.ExitStack() as stack:
        shell1, env, domain_id = stack.enter_context(kept_graph_shell(run_line,
                                                                      tmp_path / 'shell1.log'))
        probe = CommandProbe(int(domain_id))
        stack.callback(probe.close)
        _switch(user_block, env, domain_id, probe, tmp_path / 'shell1.log')


def _switch(user_block: str, env, domain_id: str, probe: CommandProbe, log_path) -> None:
    """Shell 2's lines one by one, then their effects."""
    def log() -> str:
        return log_path.read_text()
    assert wait_until(lambda: len(probe.commands) >= 1000, 60.0), log()[-3000:]

    user_env = new_terminal_env(env)
    outputs = []          # (command, its output, when typed, when it returned)
    for _, command, prefix, streams in typed_lines(user_block, domain_id):
        started = time.monotonic()
        result = _user_shell(command, prefix, user_env, STREAMS_S if streams else 120.0)
        outputs.append((command, result.stdout, started, time.monotonic()))
        assert 'Traceback' not in result.stdout, (command, result.stdout)
        if not streams:
            assert result.returncode == 0, (command, result.stdout)
        if command.endswith('deactivate'):
            time.sleep(2.0)               # the user looks at the stream of 0 A

    def out(command: str, nth: int = 0):
        return [o[1:] for o in outputs if o[0] == command][nth]

    assert sorted(out('ros2 lifecycle nodes --spin-time 5')[0].split()) == ['/controller',
                                                                       '/plant']
    assert out('ros2 lifecycle get /controller')[0].split()[0] == 'active'
    assert out('ros2 lifecycle get /plant')[0].split()[0] == 'active'
    text, _, deactivated = out('ros2 lifecycle set /controller deactivate')
    assert 'Transitioning successful' in text, text
    _, asked, activated = out('ros2 lifecycle set /controller activate')
    inactive = [c for c in probe.since(deactivated) if c[0] < asked]
    # The probe stamps a command when its background spin takes it: under load a few sent
    # before the transition are taken after ros2cli returned (5 once in CI). Those come before
    # every 0 A one, and are few.
    zeros = [c for c in inactive if c[2] == 0.0]
    sent_before = [c for c in inactive if c[2] != 0.0]
    assert len(zeros) > 100 and len(sent_before) <= 50, inactive[:5]
    assert all(c[1] < min(z[1] for z in zeros) for c in sent_before), (sent_before[:5],
                                                                         zeros[:5])
    assert out('ros2 lifecycle get /controller', 1)[0].split()[0] == 'inactive'
    law = [c for c in probe.since(asked) if c[2] != 0.0]
    assert law and law[0][0] - activated <= 1.0, (activated, law[:3])
    steps = [c[1] for c in probe.since(deactivated)]
    assert steps == sorted(steps) and len(set(steps)) > 1000     # the stream went on

    echo = out('ros2 topic echo /diagnostics diagnostic_msgs/msg/DiagnosticArray')[0]
    for name in ('qg: controller', 'qg: plant'):
        assert re.search(rf"level: .*\n\s+name: '{name}'\n\s+message: running", echo), echo
    assert 'hardware_id: x_axis' in echo and 'real-time factor' in echo, echo


def test_a_refused_configure_leaves_the_node_unconfigured_until_the_parameter_is_fixed(tmp_path):
    ros2_executable()
    domain = fresh_domain_id()
    env = ros_env(domain)
    missing = tmp_path / 'missing.csv'
    log_path = tmp_path / 'controller.log'
    with open(log_path, 'w') as sink:
        node = subprocess.Popen(
            [sys.executable, '-m', 'qg_controller.node', '--ros-args', '-p', 'autostart:=false',
             '-p', f'step_injection_table_file:={missing}'], env=env, stdout=sink,
            stderr=subprocess.STDOUT)
    try:
        def state() -> str:
            return ros2(env, 'lifecycle', 'get', '/controller').stdout.strip()
        assert wait_until(lambda: state().startswith('unconfigured'), 60.0, interval=0.5), \
            log_path.read_text()

        def transition(name: str):
            # ros2cli's look-up of the node can miss it for a moment under load ("Node not
            # found" just after `lifecycle get` saw it, once in a full suite): nothing was
            # asked of the node then, so asking again is what a user does.
            done = []

            def attempt() -> bool:
                done.append(ros2(env, 'lifecycle', 'set', '/controller', name))
                return 'Node not found' not in done[-1].stdout + done[-1].stderr
            wait_until(attempt, 20.0, interval=0.5)
            return done[-1]
        refused = transition('configure')
        assert 'Transitioning failed' in refused.stdout + refused.stderr, refused
        assert wait_until(lambda: 'configure refused: parameter' in log_path.read_text(), 10.0)
        line = [x for x in log_path.read_text().splitlines() if 'configure refused' in x][0]
        assert str(missing) in line, line
        assert state().startswith('unconfigured')
        assert node.poll() is None, log_path.read_text()
        fixed = ros2(env, 'param', 'set', '/controller', 'step_injection_table_file', "''")
        assert 'Set parameter successful' in fixed.stdout, fixed
        assert 'Transitioning successful' in transition('configure').stdout
        assert state().startswith('inactive')
        assert 'Transitioning successful' in transition('activate').stdout
        assert state().startswith('active')
        assert 'Traceback' not in log_path.read_text()
    finally:
        node.send_signal(signal.SIGINT)
        try:
            node.wait(timeout=15)
        except subprocess.TimeoutExpired:
            node.kill()
            node.wait()
        ros2(env, 'daemon', 'stop', timeout=30)
