"""A step-injection table over the reversal acceleration, tuned from conventional runs.

Industrial quadrant compensations adapt their pulse to the acceleration at the reversal; the
paper tunes one (tau_s, g_s) for one reversal. Here the project's one tuner
(``qg_tuner.tune_recording``: Fig. 8, eqs. (10)-(12)) is run once per acceleration on the
conventional recordings of one axis at that acceleration (their reversal windows pooled), and
its results per reversal direction become the points of a
``qg_controller.step_injection.StepInjectionTable`` (interpolated linearly in a by the
controller, held at the ends), written as its CSV file.

Reversals off the sample grid. A reference whose reversals fall between samples (any circle)
has tau in [0, Ts) at the controller's first sample after a reversal, and the controller
switches the step at the first sample with tau >= tau_s: the k_s-th sample of the window for
tau_s = k_s Ts, whatever that offset. The tuner starts each window at that sample when the
recording has the controller's bookkeeping (``TuneOptions.window_start``), so its tau_s is the
controller's. ``samples_since_reversal`` gives the same count from the bookkeeping alone (k Ts
from the first sample of each window), for the circular test's metrics.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from qg_controller.step_injection import StepInjectionTable
from qg_recording.axis_recording import AxisRecording

from .errors import TuningError
from .tune_recording import LoopModel, TuneOptions, TuningReport, tune_recording
from .tuning import TuningResult

__all__ = ['samples_since_reversal', 'RecordingAtAcceleration', 'TablePoint',
           'tune_acceleration_table']


def samples_since_reversal(tau: np.ndarray, direction: np.ndarray,
                           sample_period_s: float) -> np.ndarray:
    """k Ts from the first sample of each reversal window (a window starts where tau falls back
    or the direction changes, and at the first sample): tau [s] rebased on the sample grid."""
    tau = np.asarray(tau, dtype=float).reshape(-1)
    direction = np.asarray(direction).reshape(-1)
    if tau.size != direction.size:
        raise TuningError(f'tau has {tau.size} samples, direction {direction.size}')
    if tau.size == 0:
        return tau.copy()
    cut = (np.diff(tau) < -0.5 * sample_period_s) | (np.diff(direction) != 0)
    starts = np.concatenate(([0], np.flatnonzero(cut) + 1))
    index = np.arange(tau.size)
    first = starts[np.searchsorted(starts, index, side='right') - 1]
    return (index - first) * float(sample_period_s)


@dataclass(frozen=True, eq=False)
class RecordingAtAcceleration:
    """One conventional run of one axis (the recording itself, not a copy) and the magnitude of
    its reference's acceleration at the reversals [m/s^2]. The recording's source names it in
    the tuner's lines and errors (e.g. 'x 3000 mm/min ccw')."""

    acceleration_m_s2: float
    recording: AxisRecording


@dataclass(frozen=True, eq=False)
class TablePoint:
    """The tuning at one acceleration: its results per direction (+1 / -1), the tuner's report
    (its lines say how the windows were cut, pooled and tuned) and the recordings' sources."""

    acceleration_m_s2: float
    results: Dict[int, TuningResult]
    labels: Tuple[str, ...]
    report: TuningReport


def _group_key(acceleration: float) -> float:
    return float(f'{acceleration:.12g}')


def tune_acceleration_table(recordings: Sequence[RecordingAtAcceleration], loop: LoopModel,
                            options: Optional[TuneOptions] = None, *,
                            current_limit_a: float = float('inf'),
                            ) -> Tuple[StepInjectionTable, List[TablePoint]]:
    """Tune one axis' table: recordings of equal acceleration (to 12 digits) are tuned together
    by ``tune_recording`` (their windows pooled); each acceleration gives one point per
    direction, at the first recording's acceleration exactly (so that the controller, reading
    the table at that reference's acceleration, gets the tuned step itself).

    loop: the axis' own (``loop_from_scenario`` of its scenario); options: the tuner's (None:
    its defaults). current_limit_a [A]: the controller's, which the table's g_s must respect.
    Raises TuningError naming the acceleration and recordings when one cannot be tuned.
    """
    if not recordings:
        raise TuningError('no conventional recording to tune a table from')
    groups: Dict[float, List[RecordingAtAcceleration]] = {}
    for run in recordings:
        if not (np.isfinite(run.acceleration_m_s2) and run.acceleration_m_s2 > 0.0):
            raise TuningError(f'{run.recording.source or "recording"}: acceleration must be '
                              f'finite and > 0, got {run.acceleration_m_s2!r}')
        groups.setdefault(_group_key(run.acceleration_m_s2), []).append(run)
    points: List[TablePoint] = []
    rows: Dict[int, List[Tuple[float, float, float]]] = {1: [], -1: []}
    for key in sorted(groups):
        members = groups[key]
        acceleration = float(members[0].acceleration_m_s2)   # the reference's own value
        labels = tuple(m.recording.source for m in members)
        try:
            report = tune_recording([m.recording for m in members], loop, options)
        except TuningError as exc:
            raise TuningError(f'a = {acceleration:.4g} m/s^2 ({", ".join(labels)}): {exc}') \
                from None
        for d, result in report.results.items():
            rows[d].append((acceleration, result.tau_s, result.g_s_a))
        points.append(TablePoint(acceleration, report.results, labels, report))
    table = StepInjectionTable(rows[1], rows[-1], current_limit_a=current_limit_a)
    return table, points
