"""The controller's errors; each is a :class:`qg_common.errors.QgError` with a one-line message."""

from __future__ import annotations

from qg_common.errors import QgError

__all__ = ['ControllerError', 'DesignError', 'FilterError', 'FrictionTableError',
           'LearnedCorrectionError', 'ReferenceSpecError', 'StepInjectionError']


class ControllerError(QgError, ValueError):
    """Invalid controller configuration, or a sample it cannot use."""


class DesignError(QgError, ValueError):
    """The requested design is not possible (bad numbers or a singular Diophantine system)."""


class FilterError(QgError, ValueError):
    """Bad transfer-function coefficients."""


class FrictionTableError(QgError, ValueError):
    """A friction table (or its file) is invalid."""


class ReferenceSpecError(QgError, ValueError):
    """Invalid reference parameters."""


class StepInjectionError(QgError, ValueError):
    """An invalid step injection (the message says why)."""


class LearnedCorrectionError(QgError, ValueError):
    """An invalid learned correction, or a file that does not hold one (the message says why)."""
