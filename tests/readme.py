"""The shell blocks of the documentation's pages, for tests that run them exactly as printed."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
from pathlib import Path
from typing import Dict, Iterator, List, Tuple

REPO = Path(__file__).resolve().parents[1]


def shell_blocks(page: str, section: str) -> List[str]:
    """The ```bash blocks of the page ``page`` (a path from the repository's top, e.g.
    ``docs/guides/recording.md``) under the heading ``section``, up to the next heading of its
    level or above (a ``#`` line inside a block is a shell comment, not a heading)."""
    level = len(section) - len(section.lstrip('#'))
    lines = (REPO / page).read_text().splitlines()
    starts = [i for i, line in enumerate(lines) if line.startswith(section)]
    assert starts, f'no heading {section!r} in {page}'
    blocks: List[str] = []
    current = None
    for line in lines[starts[0] + 1:]:
        if current is None and line.startswith('#'):
            if len(line) - len(line.lstrip('#')) <= level:
                break
        elif current is None and line.strip() == '```bash':
            current = []
        elif current is not None and line.strip() == '```':
            blocks.append('\n'.join(current) + '\n')
            current = None
        elif current is not None:
            current.append(line)
    assert blocks, f'no bash block under {section!r} in {page}'
    return blocks


def new_terminal_env(env: Dict[str, str]) -> Dict[str, str]:
    """A new terminal's environment: none of the project's or ROS's variables until the
    guide's block sets them (its ``source`` and ``export`` lines)."""
    user_env = {k: env[k] for k in ('HOME', 'LANG', 'TMPDIR', 'USER') if k in env}
    user_env['PATH'] = '/usr/local/bin:/usr/bin:/bin'
    return user_env


def typed_lines(block: str, domain_id: str) -> Iterator[Tuple[str, str, str, bool]]:
    """A block's lines as a user types them in one shell: (the line as printed, its command
    with ``<id>`` replaced, the ``source``/``export`` lines before it, whether it streams until
    the user's Ctrl-C); those source/export lines stay in force for the next and are not
    yielded."""
    prefix = ''
    for line in block.strip().splitlines():
        command = line.split('#')[0].strip().replace('<id>', domain_id)
        if command.startswith(('source ', 'export ')):
            prefix += command + '\n'
            continue
        yield line, command, prefix, 'Ctrl-C' in line


def run_in_repository(script: str, folder: Path, timeout_s: float) -> Tuple[int, str]:
    """(exit code, output) of ``script`` run by ``bash -e`` in ``folder`` as "in the
    repository" (its ros2_ws linked there), on a domain of its own; every process it started
    is killed at its end."""
    from qg_stack.processes import fresh_domain_id, ros_env
    (folder / 'ros2_ws').symlink_to(REPO / 'ros2_ws')
    env = ros_env(fresh_domain_id())
    env.pop('QG_ENV_READY', None)
    log = folder / 'block.log'
    with open(log, 'w') as sink:
        shell = subprocess.Popen(['bash', '-e', '-c', script], cwd=folder, env=env,
                                 stdout=sink, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            code = shell.wait(timeout=timeout_s)
        finally:
            with contextlib.suppress(ProcessLookupError):   # every node the block started
                os.killpg(shell.pid, signal.SIGKILL)
    return code, log.read_text()


@contextlib.contextmanager
def kept_graph_shell(run_line: str, log_path: Path):
    """Shell 1 of a guide: ``run_line`` (``run_stack.py --keep-running``) run in the repository
    on a domain of its own, until 'The graph keeps running'; yields (the shell, its env, the
    ROS_DOMAIN_ID it printed). At the end its process group is killed, the ros2 daemon stopped
    and its results folder under runs/ removed."""
    import re
    import shutil

    from qg_stack.processes import fresh_domain_id, ros_env, wait_until
    assert run_line.startswith('python scripts/run_stack.py ') and '--keep-running' in run_line, \
        run_line
    domain = fresh_domain_id()
    env = ros_env(domain)
    env.pop('QG_ENV_READY', None)
    with open(log_path, 'w') as sink:
        # In the repository, as the guide says; its results go to runs/<time>, removed below.
        shell1 = subprocess.Popen(['bash', '-c', run_line], cwd=REPO, env=env, stdout=sink,
                                  stderr=subprocess.STDOUT, start_new_session=True)
    try:
        def log() -> str:
            return log_path.read_text()
        assert wait_until(lambda: 'The graph keeps running' in log() or shell1.poll() is not None,
                          900.0, interval=1.0), log()[-3000:]
        assert shell1.poll() is None, log()[-3000:]
        printed = re.search(r'ROS_DOMAIN_ID=(\d+)', log())
        assert printed and int(printed.group(1)) == domain, log()[:2000]
        yield shell1, env, printed.group(1)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(shell1.pid, signal.SIGKILL)
        from ros2cli import ros2_executable
        subprocess.run([str(ros2_executable()), 'daemon', 'stop'], env=env,
                       capture_output=True, timeout=30)
        results = re.search(r'results in (\S+)', log_path.read_text())
        if results and Path(results.group(1)).parent == REPO / 'runs':
            shutil.rmtree(results.group(1), ignore_errors=True)
