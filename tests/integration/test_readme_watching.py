"""The guide "Watching it, and changing it live" (docs/guides/watching.md), run exactly as printed,
with the real ros2 CLI.

Shell 1 runs the first block (``run_stack.py --keep-running``); shell 2 runs the second block's
lines one by one as a user types them, the id run_stack printed in place of ``<id>``; a line
that does not end by itself (``topic hz``, ``topic echo`` of a stream) gets the user's Ctrl-C
after a few seconds. Each line's effect is checked: the rate, the node list the guide names,
the inverse response back in mode conventional and gone in mode proposed (from /tracking_error
at the next reversals), the refusal and its reason, and beyond the guide a mode that does not
exist refused (this is also the test of the real ros2 CLI against a paced graph: the kept graph
is one). Then Ctrl-C to shell 1: run_stack and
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
from readme import REPO, kept_graph_shell, new_terminal_env, shell_blocks, typed_lines  # noqa: E402
from ros2cli import ros2_executable, run_interrupted  # noqa: E402
from stop_time import assert_stopped_in_time  # noqa: E402

from qg_bench.soak import child_pids  # noqa: E402
from qg_stack.processes import wait_until  # noqa: E402
from qg_tuner.evaluation import DEFAULT_WINDOW_S, window_metrics  # noqa: E402

pytestmark = pytest.mark.integration

PAGE = 'docs/guides/watching.md'
SECTION = '# Watching it, and changing it live'
STREAMS_S = 15.0              # how long a line that streams runs before its Ctrl-C (start-up and
                              # discovery of the CLI take several seconds on a loaded machine)
TS = 1e-3
# Switched on mid-motion, the square wave's held level is a step of g_s / 2 at the switch; a
# reversal just after it is still in that step's answer, not the proposed mode's own (in
# process, switched 5 / 1 / 0 samples before a reversal: 82 / 48 / 45 nm; 20 or more: 0.7 nm;
# seen once here: 59 nm). The first reversal counted is this long after the switch.
SWITCH_SETTLE_STEPS = 250


def _shell(line: str, prefix: str, cwd, env, timeout_s: float) -> subprocess.CompletedProcess:
    """``line`` in bash after ``prefix``; Ctrl-C (SIGINT to its group) after ``timeout_s``."""
    return run_interrupted(['bash', '-c', f'{prefix}\n{line}'], env, timeout_s, cwd=cwd)


def _reversal_inverse_m(probe: GraphProbe, first_step: int, mode: str):
    """(step, direction, inverse-response peak [m]) of the complete reversal windows from
    ``first_step`` on in which every sample was received and computed in ``mode``."""
    window = int(round(DEFAULT_WINDOW_S / TS))
    errors = dict(probe.errors)            # a copy: the probe is spun in another thread
    found = []
    for k in sorted(k for k in errors if k >= first_step):
        m = errors[k]
        if m.time_since_reversal_s != 0.0 or m.reversal_direction == 0:
            continue
        samples = [errors.get(j) for j in range(k, k + window)]
        if any(s is None or s.mode != mode for s in samples):
            continue
        e = np.array([s.error_m for s in samples])
        found.append((k, m.reversal_direction, window_metrics(e, m.reversal_direction, TS)[2]))
    return found


def _first_step_in_mode(probe: GraphProbe, mode: str, after: int) -> int:
    steps = [k for k, m in dict(probe.errors).items() if k > after and m.mode == mode]
    return min(steps) if steps else -1


def test_the_guides_watching_blocks_as_printed(tmp_path):
    ros2_executable()                               # installs ros2cli, or skips with the reason
    run_block, watch_block = shell_blocks(PAGE, SECTION)[:2]
    run_line = run_block.strip().splitlines()[0]
    with contextlib.ExitStack() as stack:
        shell1, env, domain_id = stack.enter_context(kept_graph_shell(run_line,
                                                                      tmp_path / 'shell1.log'))
        probe = GraphProbe(int(domain_id))
        stack.callback(probe.close)
        _watch(watch_block, shell1, env, domain_id, probe, tmp_path / 'shell1.log')


def _watch(watch_block: str, shell1, env, domain_id, probe, log_path) -> None:
    """Shell 2's lines, their effects, and Ctrl-C in shell 1."""
    def log() -> str:
        return log_path.read_text()
    probe.spin_in_background()       # all along, while the lines below run
    assert wait_until(lambda: len(probe.errors) >= 1000, 60.0), log()[-3000:]

    # Shell 2: one line at a time; its source/export lines stay in force for the next.
    # A new terminal: none of the project's or ROS's variables until the block sets them.
    user_env = new_terminal_env(env)
    outputs = {}
    ended = {}            # the last step seen when each line had returned
    for line, command, prefix, streams in typed_lines(watch_block, domain_id):
        before = max(list(probe.errors))
        result = _shell(command, prefix, REPO, user_env, STREAMS_S if streams else 120.0)
        outputs[command] = (result, before)
        ended[command] = max(list(probe.errors))
        if command.startswith('ros2 param set'):
            # The user watches the next reversals (two, 0.5 s apart) before the next line.
            done = ended[command]
            assert wait_until(lambda d=done: max(list(probe.errors)) >= d + 1200, 60.0)
        assert 'Traceback' not in result.stdout, (command, result.stdout)
        if not streams and 'refused' not in line:
            assert result.returncode == 0, (command, result.stdout)

    def out(start: str):
        [(result, before)] = [v for k, v in outputs.items() if k.startswith(start)]
        return result.stdout, before

    echo, _ = out('ros2 topic echo /tracking_error')
    assert 'error_m:' in echo and 'mode: proposed' in echo, echo
    hz, _ = out('ros2 topic hz /tracking_error')
    rates = [float(r) for r in re.findall(r'average rate: ([\d.]+)', hz)]
    # Paced at real-time factor 1: never faster; ros2 topic hz itself takes a core, so on
    # 2 cores the graph runs below 1 while it measures, and a stall of a loaded host drags
    # hz's running average down (test_live's CLI test says more): it streams, at most 1x.
    assert rates and max(rates) >= 100.0 and all(r <= 1100.0 for r in rates), hz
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
    assert wait_until(lambda: max(list(probe.errors)) > before_p + 2000, 30.0)
    k_c = _first_step_in_mode(probe, 'conventional', before_c)
    k_p = _first_step_in_mode(probe, 'proposed', max(k_c, before_p))
    assert 0 < k_c < k_p, (k_c, k_p)
    g, before_g = out('ros2 param set /controller step_injection.to_negative.g_s_a 0.2')
    assert 'Set parameter successful' in g, g
    back = _reversal_inverse_m(probe, k_c, 'conventional')
    gone = [w for w in _reversal_inverse_m(probe, k_p + SWITCH_SETTLE_STEPS, 'proposed')
            if w[0] + 200 < before_g]
    where = (k_c, k_p, before_c, before_p, {k: v[1] for k, v in outputs.items()})
    assert back and min(v for _, _, v in back) > 0.2e-6, (back, where)   # conventional: 0.3 um
    assert gone and max(v for _, _, v in gone) < 0.05e-6, (gone, where)  # proposed: removed
    # The new step at the next reversals to -x: half of g_s on each side (square wave).
    assert wait_until(lambda: max(list(probe.errors)) > before_g + 2500, 30.0)
    errors = dict(probe.errors)
    new_step = [k for k, m in errors.items() if k > before_g and m.reversal_direction == -1
                and abs(m.current_step_injection_a - 0.1) < 1e-12]
    g_line = 'ros2 param set /controller step_injection.to_negative.g_s_a 0.2'
    # At the first reversal to -x after the CLI returned (one every 1000 steps), not before
    # the line was typed.
    assert new_step and before_g < min(new_step) < ended[g_line] + 1500, \
        (before_g, ended[g_line], min(new_step) if new_step else None)
    got = _shell('ros2 param get /controller step_injection.to_negative.g_s_a', prefix, REPO,
                 user_env, 120.0).stdout
    assert 'value is: 0.2' in got, got
    refused, _ = out('ros2 param set /controller step_injection.to_negative.tau_s -1')
    assert re.search(r'Set(ting)? parameter failed', refused) and 'tau_s' in refused, refused
    assert re.search(r'range|>=|at least|positive', refused), refused
    got = _shell('ros2 param get /controller step_injection.to_negative.tau_s', prefix, REPO,
                 user_env, 120.0).stdout
    assert float(got.split('value is:')[1]) > 0.0, got         # the last good value kept
    # Beyond the guide's lines: a mode that does not exist, refused, the mode kept.
    bad = _shell('ros2 param set /controller mode fast', prefix, REPO, user_env, 120.0).stdout
    assert re.search(r'Set(ting)? parameter failed', bad) and 'mode' in bad, bad
    got = _shell('ros2 param get /controller mode', prefix, REPO, user_env, 120.0).stdout
    assert 'proposed' in got, got

    # Ctrl-C in shell 1: everything it started ends.
    children = child_pids(shell1.pid)
    assert len(children) >= 2, children                 # run_stack's plant and controller
    started = time.monotonic()
    os.killpg(shell1.pid, signal.SIGINT)
    code = shell1.wait(timeout=30)
    took = time.monotonic() - started
    assert code == 130, (code, log()[-3000:])           # run_stack's exit on Ctrl-C
    assert_stopped_in_time(took, 'run_stack on Ctrl-C')
    assert wait_until(lambda: not any(os.path.exists(f'/proc/{p}') for p in children), 5.0), \
        [p for p in children if os.path.exists(f'/proc/{p}')]
    assert 'Traceback' not in log(), log()[-3000:]
