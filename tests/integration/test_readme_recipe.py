"""The guide "Recording and re-tuning from a bag by hand" (docs/guides/recording.md), its block run
exactly as printed."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess

import pytest

pytest.importorskip('rclpy')

from readme import REPO, shell_blocks  # noqa: E402

from qg_stack.processes import fresh_domain_id, ros_env  # noqa: E402

pytestmark = pytest.mark.integration

PAGE = 'docs/guides/recording.md'
SECTION = '# Recording and re-tuning from a bag by hand'


def test_the_guides_recipe_records_tunes_and_applies_the_step_live(tmp_path):
    script = shell_blocks(PAGE, SECTION)[0]
    (tmp_path / 'ros2_ws').symlink_to(REPO / 'ros2_ws')      # the recipe runs "in the repository"
    env = ros_env(fresh_domain_id())
    env.pop('QG_ENV_READY', None)
    log = tmp_path / 'recipe.log'
    with open(log, 'w') as sink:
        shell = subprocess.Popen(['bash', '-e', '-c', script], cwd=tmp_path, env=env,
                                 stdout=sink, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            code = shell.wait(timeout=400)
        finally:
            with contextlib.suppress(ProcessLookupError):   # every node the recipe started
                os.killpg(shell.pid, signal.SIGKILL)
    out = log.read_text()
    assert code == 0, out
    assert 'Traceback' not in out
    assert (tmp_path / 'my_bag' / 'metadata.yaml').is_file(), out
    assert (tmp_path / 'step_injection.yaml').is_file(), out
    assert re.search(r'published on \S*step_injection to [12] subscriber', out), out
    assert 'mode proposed' in out and re.search(r'step injection from \S*my_bag applied', out), out
    assert out.count('stopping after 2000 steps') == 2, out
