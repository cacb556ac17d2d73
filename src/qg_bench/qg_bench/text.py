"""How the bench prints: progress on stderr, figures on stdout, marks against the targets."""

from __future__ import annotations

import math
import os
import sys
from typing import Optional

__all__ = ['say', 'progress', 'mark', 'fmt', 'load_line', 'describe_load', 'foreign_note',
           'exit_note']


def say(text: str = '') -> None:
    print(text, flush=True)


def progress(text: str) -> None:
    sys.stderr.write(f'[bench] {text}\n')
    sys.stderr.flush()


def mark(ok: Optional[bool]) -> str:
    return '' if ok is None else ('  [met]' if ok else '  [NOT met]')


def fmt(value, spec: str = '.2f', none: str = 'n/a') -> str:
    """``value`` formatted with ``spec``; ``none`` for None and NaN."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return none
    return format(value, spec)


def load_line() -> dict:
    """The machine's core count and load averages (1 / 5 / 15 min)."""
    one, five, fifteen = os.getloadavg()
    return {'cores': os.cpu_count(), 'load_1min': one, 'load_5min': five, 'load_15min': fifteen}


def describe_load(load: dict) -> str:
    return (f'{load["cores"]} cores, load average {load["load_1min"]:.2f} / '
            f'{load["load_5min"]:.2f} / {load["load_15min"]:.2f} (1 / 5 / 15 min)')


def foreign_note(res: dict) -> str:
    """A warning when another graph shared the run's ROS domain, else ''."""
    seen = res.get('foreign_nodes') or []
    return (f'WARNING: another graph shared ROS domain {res.get("domain_id")} during this run ('
            + ', '.join(seen) + '): its figures are polluted') if seen else ''


def exit_note(res: dict) -> str:
    """The exit codes other than 0 of a run's processes, else ''."""
    bad = {k: v for k, v in res.get('exit_codes', {}).items() if v != 0}
    return ('exit codes ' + ', '.join(f'{k} {v}' for k, v in bad.items())) if bad else ''
