"""The errors of reading and writing recordings; each is a :class:`qg_common.errors.QgError`
(one line that names the file)."""

from __future__ import annotations

from qg_common.errors import QgError

__all__ = ['BagError', 'BagTypesError', 'RecordingError', 'TraceError']


class BagError(QgError, ValueError):
    """A bag cannot be used: the message names the bag."""


class BagTypesError(QgError, RuntimeError):
    """The qg_msgs definitions cannot be found or parsed."""


class RecordingError(QgError, RuntimeError):
    """The bag cannot be created or written."""


class TraceError(QgError, ValueError):
    """A recording cannot be used as the samples of one axis (the message says why)."""
