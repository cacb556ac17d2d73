"""A correction learned over the circle's reversals, per axis, over the reversal acceleration.

The case ``learned_correction`` of the circle study (issue 33), the quadrant-error
compensation learned as Siemens' learns it: no step and no model of the lobe, a current
waveform after each axis reversal learned over repeats of the circle (``qg_tuner.learning``:
the first update on the nominal loop, the later ones on the response identified from the
repeats, the guard) on top of the conventional compensation, at each tuned feed (its
acceleration v^2 / R), and at any other feed interpolated over the acceleration in the
pre-rolling's own time (``interpolated``: each waveform read at tau sqrt(a_i / a)), as the
step table interpolates its steps.

In process or through the XY node graph (the controllers' learned_correction_file). Each axis
learns in its own repeats (the axes do not interact in the plants), the other axis
running with what it has learned so far; the runs are of the first direction of the study and
the correction serves both (an axis' reversals are the same at ccw and cw). Units: s, A, m.
"""

from __future__ import annotations

from typing import Callable, Dict, Sequence, Tuple, Union

import numpy as np

from qg_controller.design import design_from_scenario
from qg_controller.learned_correction import LearnedCorrection
from qg_tuner.learning import LearningError, LearningOptions, LearningResult, learn_correction

from .circle import AXES, CircleRun, CircleScenarios, simulate_circle

__all__ = ['interpolated', 'time_scaled', 'learn_at_feed', 'learned_runs', 'mirrored_where_missing', 'CASE',
           'CIRCLE_LEARNING']

CASE = 'learned_correction'
# Eight repeats per feed and axis: the slowest feed's (2000 mm/min) rounds still swing at five
# (measured: 41 % of its inverse response left after five, 6 % after eight).
CIRCLE_LEARNING = LearningOptions(rounds=8)


def time_scaled(waveform_a: np.ndarray, scale: float, n: int) -> np.ndarray:
    """``waveform_a`` [A] on the sample grid, read at tau * ``scale``: n samples, linear
    between samples, zero after its end."""
    tau = np.arange(n) * scale
    grid = np.arange(waveform_a.size)
    return np.where(tau <= grid[-1], np.interp(tau, grid, waveform_a), 0.0) \
        if waveform_a.size else np.zeros(n)


def interpolated(corrections: Dict[float, LearnedCorrection],
                 acceleration_m_s2: float) -> LearnedCorrection:
    """The correction at ``acceleration_m_s2`` [m/s^2] from those learned at the accelerations
    of ``corrections``, in the pre-rolling's own time: the displacement after a reversal is
    a tau^2 / 2, so that the friction the waveform answers is the same at tau sqrt(a_i / a)
    for the waveform learned at a_i. Each of the nearest two is read at that time and the two
    are weighed linearly in the acceleration (the nearest one alone beyond the ends). Sample by
    sample at equal tau instead, two lobes at different times average into two half lobes
    (measured: the check feed 2500 mm/min kept 54 % of its inverse response)."""
    accelerations = sorted(corrections)
    ts = corrections[accelerations[0]].sample_period_s
    a = float(acceleration_m_s2)
    upper = int(np.clip(np.searchsorted(accelerations, a), 1, max(len(accelerations) - 1, 1)))
    pair = accelerations[max(upper - 1, 0):upper + 1]
    weight = 0.0 if len(pair) == 1 else float(np.clip((a - pair[0]) / (pair[1] - pair[0]),
                                                      0.0, 1.0))
    weights = [1.0 - weight, weight][:len(pair)]
    waveforms = {}
    for d in (-1, 1):
        learned = [corrections[ai].waveform(d) for ai in pair]
        scales = [np.sqrt(a / ai) for ai in pair]
        # The samples each covers: tau scale <= its last sample.
        n = max((int(np.floor((w.size - 1) / scale + 1e-9)) + 1
                 for w, scale, wi in zip(learned, scales, weights) if w.size and wi > 0.0),
                default=0)
        if n == 0:
            continue
        waveforms[d] = sum(wi * time_scaled(w, scale, n)
                           for wi, w, scale in zip(weights, learned, scales) if wi > 0.0)
    return LearnedCorrection.from_arrays(ts, waveforms)


def learn_at_feed(circle: CircleScenarios, settle_s: float,
                  options: LearningOptions = CIRCLE_LEARNING,
                  say: Callable[[str], object] = lambda line: None,
                  runner: Callable[..., CircleRun] = simulate_circle
                  ) -> Tuple[Dict[str, LearnedCorrection], Dict[str, Union[LearningResult, str]]]:
    """({axis: the correction kept}, {axis: its learning}) on ``circle`` (one feed and
    direction), from its conventional run; an axis whose round 0 is kept, or with nothing to
    learn (its LearningError's reason in place of its learning), gets an empty one.
    ``runner``: runs a circle as ``simulate_circle`` (in process) does, or through the XY
    graph (``qg_stack.xy_graph.CircleGraphRunner``)."""
    conventional = runner(circle, 'conventional', settle_s=settle_s)
    corrections: Dict[str, LearnedCorrection] = {}
    results: Dict[str, LearningResult] = {}
    for axis in AXES:
        scenario = circle.axis(axis)
        ts = scenario.sample_period_s

        def run(correction: LearnedCorrection, axis: str = axis):
            result = runner(circle, 'proposed', settle_s=settle_s,
                            learned_corrections={**corrections, axis: correction})
            return result, result.axes[axis]

        try:
            result = learn_correction(
                run, conventional, conventional.axes[axis], conventional.axes[axis],
                design_from_scenario(scenario), scenario.nominal_model, ts,
                scenario.controller.current_limit_a, options,
                floor_m=2.0 * scenario.plant.encoder_resolution_m,
                say=lambda line, axis=axis: say(f'    {axis}: {line}'))
        except LearningError as exc:      # nothing to learn on this axis (e.g. no lobe): none
            say(f'    {axis}: no learning: {exc}')
            results[axis] = str(exc)
            corrections[axis] = LearnedCorrection.from_arrays(ts, {})
            continue
        results[axis] = result
        corrections[axis] = mirrored_where_missing(
            result.best.correction or LearnedCorrection.from_arrays(ts, {}))
    return corrections, results


def mirrored_where_missing(correction: LearnedCorrection) -> LearnedCorrection:
    """A direction the learning saw no complete window of takes the other direction's
    waveform (in the paper's sign the two are alike: the mirrored frame)."""
    waveforms = {d: correction.waveform(d) for d in (-1, 1)}
    for d in (-1, 1):
        if not waveforms[d].size:
            waveforms[d] = waveforms[-d]
    return LearnedCorrection.from_arrays(correction.sample_period_s,
                                         {d: w for d, w in waveforms.items() if w.size})


def learned_runs(circles: Dict[Tuple[float, str], CircleScenarios], tuned: Sequence[float],
                 feeds: Sequence[float], directions: Sequence[str], settle_s: float,
                 options: LearningOptions = CIRCLE_LEARNING,
                 say: Callable[[str], object] = lambda line: None,
                 runner: Callable[..., CircleRun] = simulate_circle):
    """{(feed, direction): the run with the correction} at every feed: learned at the ``tuned``
    feeds (their first direction), interpolated over the acceleration at the others; and
    {feed: {axis: LearningResult}} of the tuned ones."""
    def acceleration(feed: float) -> float:
        return circles[(feed, directions[0])].circle.reversal_acceleration_m_s2

    per_axis: Dict[str, Dict[float, LearnedCorrection]] = {axis: {} for axis in AXES}
    learning = {}
    for feed in tuned:
        say(f'  learning at {feed * 1000:.0f} mm/min ({directions[0]})')
        corrections, learning[feed] = learn_at_feed(circles[(feed, directions[0])], settle_s,
                                                    options, say, runner)
        for axis in AXES:
            per_axis[axis][acceleration(feed)] = corrections[axis]
    runs = {}
    for feed in feeds:
        at = {axis: interpolated(per_axis[axis], acceleration(feed)) for axis in AXES}
        for direction in directions:
            runs[(feed, direction)] = runner(circles[(feed, direction)], 'proposed',
                                             settle_s=settle_s, learned_corrections=at)
    return runs, learning
