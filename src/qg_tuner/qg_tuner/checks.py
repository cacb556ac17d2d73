"""The range check of a tuning option's number, one rule for every layer that takes one (the
CLI's flags, ``TuneOptions``, the loop's overrides, ``tuning.tune_direction``): finite and
>= 0, and some of them > 0. Each caller words the error its own way (a flag, a field)."""

from __future__ import annotations

import math
from typing import Callable, Collection, Mapping, Optional

from .errors import TuningError

__all__ = ['check_numbers']


def _tuning_error(name: str, what: str, value: float) -> Exception:
    return TuningError(f'{name} {what}, got {value!r}')


def check_numbers(values: Mapping[str, Optional[float]], positive: Collection[str] = (),
                  refuse: Callable[[str, str, float], Exception] = _tuning_error) -> None:
    """Raise ``refuse(name, what, value)`` (default a TuningError naming the field and the
    value) for the first value (None: not given) that is not a finite number >= 0, then for
    the first of ``positive`` that is 0; ``what`` is 'must be a finite number >= 0' or 'must
    be > 0'."""
    for name, value in values.items():
        if value is not None and not (math.isfinite(value) and value >= 0.0):
            raise refuse(name, 'must be a finite number >= 0', value)
    for name, value in values.items():
        if name in positive and value == 0.0:
            raise refuse(name, 'must be > 0', value)
