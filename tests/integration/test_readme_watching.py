"""The README's "Watching it, and changing it live", run exactly as printed, with the real ros2 CLI.

Shell 1 runs the first block (``run_stack.py --keep-running``); shell 2 runs the second block's
lines one by one as a user types them, the id run_stack printed in place of ``<id>``; a line
that does not end by itself (``topic hz``, ``topic echo`` of a stream) gets the user's Ctrl-C
after a few seconds. Each line's effect is checked: the rate, the node list the README names,
the inverse response back in mode conventional and gone in mode proposed (from /tracking_error
at the next reversals), the refusal and its reason. Then Ctrl-C to shell 1: run_stack and
every node it started end within 2 s (plus Python's start-up margin), no traceback.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')

from graph_probe import GraphProbe  # noqa: E402
from readme import REPO, readme_blocks  # noqa: E402
from ros2cli import ros2_executable  # noqa: E402

from qg_bench.soak import child_pids  # noqa: E402
from qg_stack.processes import fresh_domain_id, ros_env, wait_until  # noqa: E402
from qg_tuner.evaluation import DEFAULT_WINDOW_S, window_metrics  # noqa: E402

pytestmark = pytest.mark.integration

SECTION = '## Watching it, and changing it live'
STREAMS_S = 6.0               # how long a line that streams runs before its Ctrl-C
STOP_S = 2.0
TS = 1e-3


def _shell(line: str, prefix: str, cwd, env, timeout_s: float) -> subprocess.CompletedProcess:
    """``line`` in bash after ``prefix``; Ctrl-C (SIGINT to its group) after ``timeout_s``."""
    proc = subprocess.Popen(['bash', '-c', f'{prefix}\n{line}'], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out, _ = proc.communicate()
    return subprocess.CompletedProcess(line, proc.returncode, out, None)


def _reversal_inverse_m(probe: GraphProbe, first_step: int, mode: str):
    """Inverse-response peaks [m] of the complete reversal windows from ``first_step`` on in
    which every sample was received and computed in ``mode``."""
    window = int(round(DEFAULT_WINDOW_S / TS))
    steps = sorted(k for k in probe.errors if k >= first_step)
    found = []
    for k in steps:
        m = probe.errors[k]
        if m.time_since_reversal_s != 0.0 or m.reversal_direction == 0:
            continue
        samples = [probe.errors.get(j) for j in range(k, k + window)]
        if any(s is None or s.mode != mode for s in samples):
            continue
        e = np.array([s.error_m for s in samples])
        found.append(window_metrics(e, m.reversal_direction, TS)[2])
    return found


def _first_step_in_mode(probe: GraphProbe, mode: str, after: int) -> int:
    steps = [k for k, m in probe.errors.items() if k > after and m.mode == mode]
    return min(steps) if steps else -1


def test_the_readme_watching_block_as_printed(tmp_path):
    ros2_executable()                               # installs ros2cli, or skips with the reason
    run_block, watch_block = readme_blocks(SECTION)[:2]
    run_line = run_block.strip().splitlines()[0]
    assert run_line.startswith('python scripts/run_stack.py --keep-running'), run_line
    for name in ('ros2_ws', 'scripts'):            # "in the repository's folder"
        (tmp_path / name).symlink_to(REPO / name)
    domain = fresh_domain_id()
    env = ros_env(domain)
    env.pop('QG_ENV_READY', None)
    log_path = tmp_path / 'shell1.log'
    with open(log_path, 'w') as sink:
        shell1 = subprocess.Popen(['bash', '-c', run_line], cwd=tmp_path, env=env, stdout=sink,
                                  stderr=subprocess.STDOUT, start_new_session=True)
    probe = None
    try:
        def log() -> str:
            return log_path.read_text()
        assert wait_until(lambda: 'The graph keeps running' in log() or shell1.poll() is not None,
                          900.0, interval=1.0), log()[-3000:]
        assert shell1.poll() is None, log()[-3000:]
        printed = re.search(r'ROS_DOMAIN_ID=(\d+)', log())
        assert printed and int(printed.group(1)) == domain, log()[:2000]
        probe = GraphProbe(domain)
        assert probe.spin_until(lambda: len(probe.errors) >= 1000, 60.0), log()[-3000:]

        # Shell 2: one line at a time; its source/export lines stay in force for the next.
        # A new terminal: none of the project's or ROS's variables until the block sets them.
        user_env = {k: env[k] for k in ('HOME', 'LANG', 'TMPDIR', 'USER') if k in env}
        user_env['PATH'] = '/usr/local/bin:/usr/bin:/bin'
        prefix = ''
        outputs = {}
        for line in watch_block.strip().splitlines():
            line = line.replace('<id>', printed.group(1))
            command = line.split('#')[0].strip()
            if command.startswith(('source ', 'export ')):
                prefix += command + '\n'
                continue
            streams = 'Ctrl-C' in line
            before = max(probe.errors)
            result = _shell(command, prefix, tmp_path, user_env, STREAMS_S if streams else 120.0)
            probe.spin_until(lambda: False, 0.2)
            outputs[command] = (result, before)
            assert 'Traceback' not in result.stdout, (command, result.stdout)
            if not streams and 'refused' not in line:
                assert result.returncode == 0, (command, result.stdout)

        def out(start: str):
            [(result, before)] = [v for k, v in outputs.items() if k.startswith(start)]
            return result.stdout, before

        echo, _ = out('ros2 topic echo /tracking_error --once')
        assert 'error_m:' in echo and 'mode: proposed' in echo, echo
        hz, _ = out('ros2 topic hz /tracking_error')
        rates = [float(r) for r in re.findall(r'average rate: ([\d.]+)', hz)]
        # Paced at real-time factor 1: never faster; slower only on a machine that is busy.
        floor = 900.0 if os.getloadavg()[0] < os.cpu_count() else 100.0
        assert rates and all(floor <= r <= 1100.0 for r in rates[-3:]), hz
        status, _ = out('ros2 topic echo /plant/status')
        assert 'real_time_factor:' in status and 'missed_deadlines: 0' in status, status
        names_line = [line for line in watch_block.splitlines() if 'ros2 node list' in line][0]
        nodes, _ = out('ros2 node list')
        expected = names_line.split('#')[1].split() + ['/graph_probe']
        assert sorted(nodes.split()) == sorted(expected), nodes

        conventional, before_c = out('ros2 param set /controller mode conventional')
        assert 'Set parameter successful' in conventional, conventional
        proposed, before_p = out('ros2 param set /controller mode proposed')
        assert 'Set parameter successful' in proposed, proposed
        assert probe.spin_until(lambda: max(probe.errors) > before_p + 2000, 30.0)
        k_c = _first_step_in_mode(probe, 'conventional', before_c)
        k_p = _first_step_in_mode(probe, 'proposed', max(k_c, before_p))
        assert 0 < k_c < k_p, (k_c, k_p)
        back = _reversal_inverse_m(probe, k_c, 'conventional')
        gone = _reversal_inverse_m(probe, k_p, 'proposed')
        assert back and min(back) > 0.2e-6, back          # conventional: 0.34 um at each reversal
        assert gone and max(gone) < 0.05e-6, gone         # proposed: the inverse response removed
        g, _ = out('ros2 param set /controller step_injection.to_negative.g_s_a 0.2')
        assert 'Set parameter successful' in g, g
        assert probe.controller_parameters(['step_injection.to_negative.g_s_a']) == {
            'step_injection.to_negative.g_s_a': 0.2}
        refused, _ = out('ros2 param set /controller step_injection.to_negative.tau_s -1')
        assert 'Set parameter failed' in refused and 'tau_s' in refused, refused
        assert re.search(r'range|>=|at least|positive', refused), refused
        assert probe.controller_parameters(['step_injection.to_negative.tau_s'])[
            'step_injection.to_negative.tau_s'] > 0.0

        # Ctrl-C in shell 1: everything it started ends.
        children = child_pids(shell1.pid)
        assert len(children) >= 3, children                 # python run_stack, plant, controller
        started = time.monotonic()
        os.killpg(shell1.pid, signal.SIGINT)
        code = shell1.wait(timeout=30)
        took = time.monotonic() - started
        assert code == 130, (code, log()[-3000:])           # run_stack's exit on Ctrl-C
        assert took <= STOP_S + 1.0, took
        assert wait_until(lambda: not any(os.path.exists(f'/proc/{p}') for p in children), 5.0), \
            [p for p in children if os.path.exists(f'/proc/{p}')]
        assert 'Traceback' not in log(), log()[-3000:]
    finally:
        if probe is not None:
            probe.close()
        with contextlib.suppress(ProcessLookupError):
            os.killpg(shell1.pid, signal.SIGKILL)
        subprocess.run([str(ros2_executable()), 'daemon', 'stop'], env=env,
                       capture_output=True, timeout=30)
