"""The documentation site builds, warnings as errors, as ``python scripts/build_docs.py`` does."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

REPO = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.integration

BUILD_S = 300     # about 40 s on 2 idle cores; the first build installs the docs' tools


def test_the_site_builds_with_warnings_as_errors_and_holds_the_reference(tmp_path):
    out = tmp_path / 'html'
    started = time.monotonic()
    done = subprocess.run([sys.executable, str(REPO / 'scripts' / 'build_docs.py'), '--out', str(out)],
                          cwd=tmp_path, capture_output=True, text=True, timeout=BUILD_S)
    took = time.monotonic() - started
    assert done.returncode == 0, done.stdout + done.stderr
    assert (out / 'index.html').is_file()
    assert f'site: {out / "index.html"}' in done.stdout
    page = {name: (out / name).read_text() for name in (
        'reference/parameters.html', 'reference/commands.html', 'reference/topics.html',
        'reference/json.html', 'reference/api/qg_tuner.html', 'results/fidelity.html')}
    for name in ('friction_table_time_offset_s', 'step_waveform', 'following_error_limit_m',
                 'realtime_warmup_steps', 'step_injection_table_file'):
        assert name in page['reference/parameters.html'], name
    for option in ('--csv-reference-column', '--eq10', '--friction-table'):
        assert option in page['reference/commands.html'], option
    for topic in ('/plant/diagnostics', '/step_injection', 'qg_msgs/srv/StartEpisode',
                  'qg_msgs/srv/SplitBag', 'qg_msgs/msg/EpisodeStatus'):
        assert topic in page['reference/topics.html'], topic
    assert 'real_time_factors' in page['reference/json.html']
    assert 'qg_tuner.tune_recording' in page['reference/api/qg_tuner.html']
    assert 'qg_tuner.friction_identification' in page['reference/api/qg_tuner.html']
    assert '0.1379 A' in page['results/fidelity.html']
    print(f'built in {took:.1f} s')
