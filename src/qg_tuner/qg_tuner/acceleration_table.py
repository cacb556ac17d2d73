"""A step-injection table over the reversal acceleration, tuned from conventional runs.

Industrial quadrant compensations adapt their pulse to the acceleration at the reversal; the
paper tunes one (tau_s, g_s) for one reversal. Here the paper's procedure (Fig. 8, eqs.
(10)-(12), ``qg_tuner.tuning.tune_trace``, unchanged) is run once per reversal direction on
the conventional error of each acceleration, and the results become the points of a
``qg_controller.step_injection.StepInjectionTable`` (interpolated linearly in a by the
controller, held at the ends), written as its CSV file.

Reversals off the sample grid. A reference whose reversals fall between samples (any circle)
has tau in [0, Ts) at the first sample after a reversal. The controller switches the step at
the first sample with tau >= tau_s, which is the k_s-th sample of the window for tau_s = k_s
Ts whatever that offset; the tuner's e_us and eq. (4) count samples from the window's first
one the same way. ``samples_since_reversal`` gives the trace that count (k Ts from the first
sample of each window), so that the tuner, which expects tau on the grid from ~0, takes every
window (with the raw tau it leaves out, as incomplete, each window whose first sample is more
than Ts / 2 after the reversal: about half of a circle's).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from qg_common.scenario import NominalModel
from qg_controller.design import PidDesign
from qg_controller.step_injection import StepInjectionTable

from .errors import TuningError
from .tuning import TuningResult, tune_trace

__all__ = ['samples_since_reversal', 'ConventionalTrace', 'TablePoint',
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
class ConventionalTrace:
    """One conventional run of one axis from its start (t[0] = 0): per-sample t [s], tau [s]
    since the last reversal, e [m] (= r - x) and direction (+1 / -1), as on /tracking_error, and
    the magnitude of the reference's acceleration at its reversals [m/s^2]. label names it in
    messages (e.g. 'x 3.0 m/min ccw')."""

    acceleration_m_s2: float
    t: np.ndarray
    tau: np.ndarray
    e: np.ndarray
    direction: np.ndarray
    label: str = ''


@dataclass(frozen=True, eq=False)
class TablePoint:
    """The tuning at one acceleration: its results per direction (+1 / -1) and the traces'
    labels."""

    acceleration_m_s2: float
    results: Dict[int, TuningResult]
    labels: Tuple[str, ...]


def _group_key(acceleration: float) -> float:
    return float(f'{acceleration:.12g}')


def _stacked(traces: Sequence[ConventionalTrace],
             sample_period_s: float) -> Tuple[np.ndarray, ...]:
    """The traces one after the other: grid tau, e, direction, is_start (the window before
    each trace's first reversal, the start of motion)."""
    taus, es, dirs, starts = [], [], [], []
    for trace in traces:
        direction = np.asarray(trace.direction).reshape(-1)
        grid = samples_since_reversal(trace.tau, direction, sample_period_s)
        first = np.flatnonzero(np.diff(grid) < 0)
        is_start = np.zeros(grid.size, dtype=bool)
        is_start[:(int(first[0]) + 1) if first.size else grid.size] = True
        taus.append(grid)
        es.append(np.asarray(trace.e, dtype=float).reshape(-1))
        dirs.append(direction)
        starts.append(is_start)
    return (np.concatenate(taus), np.concatenate(es), np.concatenate(dirs),
            np.concatenate(starts))


def tune_acceleration_table(traces: Sequence[ConventionalTrace], design: PidDesign,
                            nominal_model: NominalModel, sample_period_s: float, *,
                            noise_floor_m: float = 0.0, relaxation: str = 'cutoff',
                            step_model: str = 'continuous',
                            window_s: Optional[float] = None,
                            current_limit_a: float = float('inf'),
                            ) -> Tuple[StepInjectionTable, List[TablePoint]]:
    """Tune one axis' table: traces of equal acceleration (to 12 digits) are tuned together
    (their windows averaged per direction by tune_trace); each acceleration gives one point per
    direction, at the first trace's acceleration exactly (so that the controller, reading the
    table at that reference's acceleration, gets the tuned step itself).

    design, nominal_model, sample_period_s: the axis' own (its scenario's). Options go to
    tune_trace. Raises TuningError naming the acceleration and traces when one cannot be tuned.
    """
    if not traces:
        raise TuningError('no conventional trace to tune a table from')
    groups: Dict[float, List[ConventionalTrace]] = {}
    for trace in traces:
        if not (np.isfinite(trace.acceleration_m_s2) and trace.acceleration_m_s2 > 0.0):
            raise TuningError(f'{trace.label or "trace"}: acceleration must be finite and > 0, '
                              f'got {trace.acceleration_m_s2!r}')
        groups.setdefault(_group_key(trace.acceleration_m_s2), []).append(trace)
    points: List[TablePoint] = []
    rows: Dict[int, List[Tuple[float, float, float]]] = {1: [], -1: []}
    for key in sorted(groups):
        members = groups[key]
        acceleration = float(members[0].acceleration_m_s2)   # the reference's own value
        labels = tuple(m.label for m in members)
        tau, e, direction, is_start = _stacked(members, sample_period_s)
        try:
            results = tune_trace(tau, e, direction, design, nominal_model, sample_period_s,
                                 is_start=is_start, window_s=window_s, step_model=step_model,
                                 relaxation=relaxation, noise_floor_m=noise_floor_m)
        except TuningError as exc:
            raise TuningError(f'a = {acceleration:.4g} m/s^2 ({", ".join(labels)}): {exc}') \
                from None
        for d, result in results.items():
            rows[d].append((acceleration, result.tau_s, result.g_s_a))
        points.append(TablePoint(acceleration, results, labels))
    table = StepInjectionTable(rows[1], rows[-1], current_limit_a=current_limit_a)
    return table, points
