"""The tuner's errors; each is a :class:`qg_common.errors.QgError` (one line)."""

from __future__ import annotations

from qg_common.errors import QgError

__all__ = ['IdentificationError', 'LearningError', 'RetuneError', 'StepResponseError', 'TuningError']


class LearningError(QgError, ValueError):
    """No correction can be learned (no usable window, bad option)."""


class RetuneError(QgError, ValueError):
    """Re-tuning impossible (no usable window, bad option)."""


class StepResponseError(QgError, ValueError):
    """Bad arguments for an e_us model (the message says which)."""


class TuningError(QgError, ValueError):
    """No usable tuning (no glitch, no zero-cross, no solution, bad input)."""


class IdentificationError(QgError, ValueError):
    """The recording cannot give a friction table (too short, no reversal, ...); one line."""
