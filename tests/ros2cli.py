"""The real Jazzy ``ros2`` command line, for tests that drive the graph as a ROS user does.

ros2cli has no PyPI wheel; ``../shared/vendor`` (beside the repository) holds its unmodified
Jazzy sources. :func:`ros2_executable` installs them into the project's venv once (copied to a
temporary folder first: pip builds inside the source folder, which may be read-only) and
returns the ``ros2`` executable, or skips the calling test with the reason where the folder is
absent. The product never needs them.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Dict, List, Optional

import pytest

REPO = Path(__file__).resolve().parents[1]
VENDOR = REPO.parent / 'shared' / 'vendor'
PACKAGES = ('ros2cli', 'ros2topic', 'ros2param', 'ros2node', 'ros2service', 'ros2interface',
            'ros2pkg', 'ros2run', 'ros2lifecycle')
SUPPORT = ('argcomplete', 'packaging', 'psutil', 'catkin_pkg', 'setuptools', 'wheel')


def _installed(ros2: Path) -> bool:
    """``ros2`` runs and has every command of PACKAGES (one added later is installed then)."""
    import importlib.util
    if not all(importlib.util.find_spec(name) is not None for name in PACKAGES):
        return False
    return ros2.exists() and subprocess.run(
        [str(ros2), '--help'], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        timeout=60).returncode == 0


def ros2_executable() -> Path:
    """``ros2`` in the venv, installed from ../shared/vendor on first use (or the test skips)."""
    ros2 = Path(sys.prefix) / 'bin' / 'ros2'
    if _installed(ros2):
        return ros2
    if not (VENDOR / 'ros2cli-jazzy' / 'ros2cli').is_dir():
        pytest.skip(f'the real ros2 command line is not available: {VENDOR} is absent')
    pip = [sys.executable, '-m', 'pip', 'install', '-q', '--disable-pip-version-check']
    with tempfile.TemporaryDirectory() as tmp:
        copies: List[str] = []
        for source in [VENDOR / 'rosidl_runtime_py-jazzy'] + [
                VENDOR / 'ros2cli-jazzy' / name for name in PACKAGES]:
            target = Path(tmp) / source.name
            shutil.copytree(source, target)
            for path in [target, *target.rglob('*')]:
                path.chmod(path.stat().st_mode | 0o200)
            copies.append(str(target))
        subprocess.run(pip + list(SUPPORT), check=True, timeout=600)
        subprocess.run(pip + ['--no-build-isolation', '--no-deps', *copies], check=True, timeout=600)
    if not _installed(ros2):
        pytest.fail(f'ros2cli installed from {VENDOR} but {ros2} does not run')
    return ros2


def ros2(env: Dict[str, str], *args: str, timeout: float = 60.0,
         check: bool = False) -> subprocess.CompletedProcess:
    """Run ``ros2 ARGS`` in ``env`` (the test's domain, loopback discovery), output as text."""
    result = subprocess.run([str(ros2_executable()), *args], env=_cli_env(env),
                            capture_output=True, text=True, timeout=timeout)
    if check and result.returncode != 0:
        raise AssertionError(f'ros2 {" ".join(args)} -> {result.returncode}\n'
                             f'{result.stdout}\n{result.stderr}')
    return result


def _cli_env(env: Optional[Dict[str, str]]) -> Dict[str, str]:
    out = dict(os.environ if env is None else env)
    prefix = out.get('AMENT_PREFIX_PATH', '')
    if sys.prefix not in prefix.split(os.pathsep):
        out['AMENT_PREFIX_PATH'] = sys.prefix + (os.pathsep + prefix if prefix else '')
    out.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    out['ROS_AUTOMATIC_DISCOVERY_RANGE'] = out.get('ROS_AUTOMATIC_DISCOVERY_RANGE') or 'LOCALHOST'
    return out


def run_interrupted(cmd: List[str], env: Dict[str, str], seconds: float, cwd=None
                    ) -> subprocess.CompletedProcess:
    """``cmd`` in a process group of its own; if it has not ended after ``seconds``, the user's
    Ctrl-C (SIGINT to the group), then SIGKILL after 15 s more. Its output as text."""
    import signal
    proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=seconds)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out, _ = proc.communicate()
    return subprocess.CompletedProcess(cmd, proc.returncode, out, None)


def ros2_interrupted(env: Dict[str, str], seconds: float, *args: str) -> subprocess.CompletedProcess:
    """Run a ``ros2 ARGS`` that streams (``topic hz``, ``topic echo``) for ``seconds``, then the
    user's Ctrl-C; its output as text."""
    return run_interrupted([str(ros2_executable()), *args], _cli_env(env), seconds)
