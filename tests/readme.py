"""The shell blocks of the documentation's pages, for tests that run them exactly as printed."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
from pathlib import Path
from typing import List, Tuple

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
