"""How the tuner tunes (no rclpy): ``TuneOptions``, the choices of its fields, and their check."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from .checks import check_numbers
from .errors import TuningError
from .step_response import STEP_MODELS
from .tuning import EQ10_FORMS, RELAXATIONS

__all__ = ['TuneOptions', 'POOLING', 'WINDOW_STARTS']

POOLING = ('auto', 'per-direction', 'all')
WINDOW_STARTS = ('auto', 'reference')


@dataclass(frozen=True)
class TuneOptions:
    """How to tune (the CLI's options). None: the default described in the module docstring.

    loop_period_s: the period the loop ran at, when it is known to differ from the scenario's
    (the data must then be sampled at it). sample_period_s: take the samples as consecutive at
    this period (the times only order them). pooling: 'auto' (windows averaged where they
    agree), 'per-direction' or 'all'. rounding: 'auto' (the rounding interval on a quantized
    trace) or 'off'. require_conventional: refuse a trace whose controller says another mode.
    window_start: 'auto' (the controller's first sample of each reversal where its bookkeeping
    agrees within one sample, else the reference's extreme sample) or 'reference' (always the
    extreme sample; module docstring). window_s [s]: the windows cut to this length at most.
    """

    step_model: str = 'continuous'
    relaxation: str = 'cutoff'
    glitch_tolerance: float = 0.05
    eq10: str = 'lobe'
    noise_floor_m: Optional[float] = None
    rounding: str = 'auto'
    window_s: Optional[float] = None
    max_gap_samples: int = 3
    sample_period_s: Optional[float] = None
    loop_period_s: Optional[float] = None
    hysteresis_m: Optional[float] = None
    pooling: str = 'auto'
    require_conventional: bool = True
    window_start: str = 'auto'

    def check(self) -> None:
        if self.step_model not in STEP_MODELS:
            raise TuningError(f'step model must be one of {", ".join(STEP_MODELS)}')
        if self.relaxation not in RELAXATIONS:
            raise TuningError(f'relaxation must be one of {", ".join(RELAXATIONS)}')
        if self.eq10 not in EQ10_FORMS:
            raise TuningError(f'the form of eq. (10) must be one of {", ".join(EQ10_FORMS)}')
        if self.pooling not in POOLING:
            raise TuningError(f'pooling must be one of {", ".join(POOLING)}')
        if self.rounding not in ('auto', 'off'):
            raise TuningError('rounding must be auto or off')
        if self.window_start not in WINDOW_STARTS:
            raise TuningError(f'window_start must be one of {", ".join(WINDOW_STARTS)}')
        check_numbers({name: getattr(self, name) for name in (
            'glitch_tolerance', 'noise_floor_m', 'window_s', 'sample_period_s', 'loop_period_s',
            'hysteresis_m')}, positive=('window_s', 'sample_period_s', 'loop_period_s'))
