"""The base of every error qg reports to a user as one line.

Each package keeps its own error classes (``qg_controller.errors``, ``qg_tuner.errors``, ...);
each derives from :class:`QgError` (and from the builtin it replaced, so ``except ValueError``
in older callers still works). Every node entry point and every command catches ``QgError``
at its boundary and prints ``error: <message>`` with exit code 2 (:data:`EXIT_USER_ERROR`).
"""

from __future__ import annotations

__all__ = ['QgError', 'ScenarioError', 'NodeConfigError', 'EXIT_USER_ERROR', 'one_line']

EXIT_USER_ERROR = 2


class QgError(Exception):
    """An error whose message is one line a user can act on (no traceback is shown)."""


class ScenarioError(QgError, ValueError):
    """A scenario file is missing, unreadable or holds an invalid value."""


class NodeConfigError(QgError, RuntimeError):
    """A node cannot start with the parameters it was given."""


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (newlines and runs of spaces folded)."""
    return ' '.join(str(exc).split()) or exc.__class__.__name__
