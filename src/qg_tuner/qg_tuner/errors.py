"""The tuner's and recorder's errors; each is a :class:`qg_common.errors.QgError` (one line)."""

from __future__ import annotations

from qg_common.errors import QgError

__all__ = ['BagError', 'BagTypesError', 'RecordingError', 'RetuneError', 'StepResponseError',
           'TraceError', 'TuningError']


class BagError(QgError, ValueError):
    """A bag cannot be used: the message names the bag."""


class BagTypesError(QgError, RuntimeError):
    """The qg_msgs definitions cannot be found or parsed."""


class RecordingError(QgError, RuntimeError):
    """The bag cannot be created or written."""


class RetuneError(QgError, ValueError):
    """Re-tuning impossible (no usable window, bad option)."""


class StepResponseError(QgError, ValueError):
    """Bad arguments for an e_us model (the message says which)."""


class TuningError(QgError, ValueError):
    """No usable tuning (no glitch, no zero-cross, no solution, bad input)."""


class TraceError(QgError, ValueError):
    """A recording cannot be used as a trace of one axis (the message says why)."""
