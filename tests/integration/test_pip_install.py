"""The tuner on a machine without ROS: a fresh venv (no system site packages, so no rclpy),
``pip install src/qg_common src/qg_controller src/qg_tuner`` (qg_recording comes with qg_tuner,
by its direct reference to the source tree) at the pinned versions of requirements/python.txt,
then ``tune`` on a CSV in SI units, a drive scope's export, a JointState bag and a bag of
qg's /tracking_error (its definitions embedded), ``--report``,
a parameter file written without publishing, and ``identify --report``. Each tunes as in the
project's (ROS) environment; no traceback anywhere.

Needs pip to reach its index (or its cache); skipped, with the reason, only when it cannot.
About a minute: most of it pip unpacking numpy, scipy and matplotlib (from pip's cache)."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Dict, List

import pytest
from foreign_recordings import (
    DRIVE_SCOPE_OPTIONS,
    JOINT_STATE_OPTIONS,
    write_drive_scope_csv,
    write_joint_state_bag,
    write_si_csv,
)
from identification_data import identification_run, write_identification_csv

from qg_common.scenario import load_scenario
from qg_tuner import cli

pytestmark = pytest.mark.venv

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ['src/qg_common', 'src/qg_controller', 'src/qg_tuner']      # as the issue types it
NETWORK_TROUBLE = ('Could not fetch', 'NewConnectionError', 'Temporary failure in name resolution',
                   'No matching distribution found', 'Network is unreachable', 'ProxyError',
                   'Max retries exceeded', 'ConnectTimeout', 'ReadTimeout')
NOT_PUBLISHED = 'the step was not published: ROS 2 (rclpy) is not installed here'


def _clean_env(venv: Path) -> Dict[str, str]:
    """A user's shell with only the venv: no ROS setup, no PYTHONPATH, no workspace; pip's
    own settings and proxies kept."""
    keep = ('PIP_', 'HTTP_PROXY', 'HTTPS_PROXY', 'NO_PROXY', 'http_proxy', 'https_proxy',
            'no_proxy', 'SSL_CERT', 'REQUESTS_CA_BUNDLE', 'HOME', 'LANG', 'TMPDIR', 'XDG_CACHE_HOME')
    env = {k: v for k, v in os.environ.items() if k.startswith(keep)}
    env['PATH'] = f'{venv / "bin"}{os.pathsep}/usr/bin{os.pathsep}/bin'
    env['VIRTUAL_ENV'] = str(venv)
    return env


@pytest.fixture(scope='module')
def plain_venv(tmp_path_factory):
    """The venv with the packages pip-installed, and its environment."""
    venv = tmp_path_factory.mktemp('plain') / 'venv'
    made = subprocess.run([sys.executable, '-m', 'venv', str(venv)], stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, universal_newlines=True, timeout=120)
    if made.returncode != 0:
        pytest.skip(f'cannot make a venv here (python -m venv: {made.stdout.strip()[-300:]})')
    env = _clean_env(venv)
    python = venv / 'bin' / 'python'
    # From a copy of the four source folders: pip builds in the folder it installs (build/,
    # *.egg-info), and the checkout stays as it is.
    copy = venv.parent / 'src'
    for name in ('qg_common', 'qg_controller', 'qg_recording', 'qg_tuner'):
        shutil.copytree(REPO / 'src' / name, copy / name,
                        ignore=shutil.ignore_patterns('build', '*.egg-info', '__pycache__'))
    # --no-compile: no .pyc of numpy, scipy and matplotlib at install (a third of its time).
    install = subprocess.run(
        [str(python), '-m', 'pip', 'install', '--disable-pip-version-check', '--no-compile',
         '-c', str(REPO / 'requirements' / 'python.txt'), *PACKAGES],
        cwd=copy.parent, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        universal_newlines=True, timeout=600)
    if install.returncode != 0:
        trouble = [line.strip() for line in install.stdout.splitlines()
                   if any(word in line for word in NETWORK_TROUBLE)]
        if trouble:
            pytest.skip(f'pip cannot reach its index here: {trouble[0]}')
        pytest.fail(f'pip install failed:\n{install.stdout[-3000:]}')
    return venv, env


def in_venv(plain_venv, args: List[str], cwd: Path) -> subprocess.CompletedProcess:
    venv, env = plain_venv
    command = [str(venv / 'bin' / args[0]), *map(str, args[1:])]
    result = subprocess.run(command, cwd=cwd, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, universal_newlines=True, timeout=300)
    assert 'Traceback' not in result.stderr, result.stderr
    return result


@pytest.fixture(scope='module')
def recordings(tmp_path_factory):
    """The conventional compensation's run as the three foreign recordings and as qg's own bag,
    with the options that read them."""
    from qg_recording.bag_writing import write_tracking_error_bag
    from qg_stack.closed_loop import simulate
    scenario = load_scenario()
    run = simulate(scenario, 'conventional')
    folder = tmp_path_factory.mktemp('recordings')
    return {'csv': [write_si_csv(folder / 'trace.csv', run)],
            'qg bag': [write_tracking_error_bag(folder / 'qg', run, 'conventional',
                                                scenario.sample_period_s)],
            'drive scope': [write_drive_scope_csv(folder / 'scope.txt', run), *DRIVE_SCOPE_OPTIONS],
            'bag': [write_joint_state_bag(folder / 'joint_states', run), *JOINT_STATE_OPTIONS]}


def steps(rows: List[dict]) -> Dict[str, float]:
    """{'+1 tau_s': ..., '+1 g_s': ..., '-1 tau_s': ..., '-1 g_s': ...} of the JSON rows."""
    out = {}
    for row in rows:
        out[f'{row["direction"]:+d} tau_s'] = row['tau_s']
        out[f'{row["direction"]:+d} g_s'] = row['g_s_a']
    return out


def test_the_tuner_without_ros(plain_venv, recordings, tmp_path):
    no_rclpy = 'import importlib.util, sys; sys.exit(importlib.util.find_spec("rclpy") is not None)'
    assert in_venv(plain_venv, ['python', '-c', no_rclpy], tmp_path).returncode == 0
    assert in_venv(plain_venv, ['python', '-m', 'qg_tuner.cli', '--help'], tmp_path).returncode == 0

    for name, args in recordings.items():
        out = tmp_path / f'{name.replace(" ", "_")}.json'
        result = in_venv(plain_venv, ['tune', *args, '--dry-run', '--json', out], tmp_path)
        assert result.returncode == 0, f'{name}: {result.stderr}'
        code, expected = cli.run(cli.parse_args([str(a) for a in args] + ['--dry-run']),
                                 say=lambda line: None, warn=lambda line: None)
        assert code == 0
        assert steps(json.loads(out.read_text())) == pytest.approx(steps(expected), rel=1e-12), name
        assert steps(expected)['+1 g_s'] == pytest.approx(0.1366, abs=5e-4)      # README: 0.1366 A

    trace = recordings['csv'][0]
    report_dir = tmp_path / 'report'
    report_dir.mkdir()
    result = in_venv(plain_venv, ['tune', trace, '--dry-run', '--report', 'report.html'], report_dir)
    assert result.returncode == 0, result.stderr
    assert [p.name for p in report_dir.iterdir()] == ['report.html']
    page = (report_dir / 'report.html').read_text()
    assert page.count('src="data:image/png;base64,') == 2
    assert not re.search(r'(src|href)="(?!data:)', page) and '<script' not in page
    g_s = re.search(r'g_s = (\d\.\d{5}) A', page).group(1)
    assert float(g_s) == pytest.approx(steps(expected)['+1 g_s'], abs=1e-5)

    live_dir = tmp_path / 'live'
    live_dir.mkdir()
    result = in_venv(plain_venv, ['tune', trace, '--output', 'p.yaml'], live_dir)
    assert result.returncode == 0, result.stderr
    assert NOT_PUBLISHED in result.stdout.splitlines()
    assert (live_dir / 'p.yaml').read_text().count('g_s_a:') == 4     # /** and controller:


def test_the_identification_without_ros(plain_venv, tmp_path):
    trace = write_identification_csv(tmp_path / 'motion.csv', identification_run(load_scenario()))
    result = in_venv(plain_venv, ['identify', trace, '--csv', '--out', 'table.csv', '--report',
                                  'identify.html'], tmp_path)
    assert result.returncode == 0, result.stderr
    assert 'plateau Tc' in result.stdout
    page = (tmp_path / 'identify.html').read_text()
    assert page.count('src="data:image/png;base64,') == 1
    rows = [line for line in (tmp_path / 'table.csv').read_text().splitlines()
            if line and not line.startswith('#')]
    assert rows[-1] in page                 # the table file's text, in the report
