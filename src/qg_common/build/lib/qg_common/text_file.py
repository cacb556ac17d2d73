"""Reading a user's text file (a scenario, a table, a trace) with a one-line error."""

from __future__ import annotations

from pathlib import Path
from typing import Type

__all__ = ['read_text']


def read_text(path: Path, what: str, error: Type[Exception]) -> str:
    """The UTF-8 text of ``path``; ``error(message)`` naming ``what`` and the path when it
    cannot be read or is not UTF-8."""
    try:
        return Path(path).read_text(encoding='utf-8')
    except OSError as exc:
        raise error(f'cannot read {what} {path}: {exc.strerror or exc}') from None
    except UnicodeDecodeError:
        raise error(f'{path}: not a UTF-8 text file') from None
