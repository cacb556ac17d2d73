"""The cases of an evaluation, declared once, and the order they are run and tuned in (no rclpy).

A case is what the controller does on the same motion: its mode, which step it injects and
from which case's recorded error that step is tuned, whether the friction table is read with
the tuned time offset, and how figures draw it. run_stack (on the node graph), the sweep (in
process) and the circle study (two axes, several feeds) run the same table through a
:class:`CaseRunner` of their own; adding a case is one entry of ``CASES``.

Steps: ``'fixed'`` is the paper's: one (tau_s, g_s) per reversal direction, tuned on one
motion (the circle study's tuning feed) and injected at every reversal; ``'per_acceleration'``
is a table of steps over the reversal acceleration, tuned on every acceleration of the
motions (on a motion of one acceleration, the single step of that acceleration). The time
offset is tuned once, from trial runs of the conventional compensation
(``qg_tuner.time_offset``), and used by every case that asks for it.

A case may tune its step with another relaxation of bound (11) than the paper's
(``relaxation``, the tuner's option) and bound what it does to the glitch where it counts, on
its recorded runs (``glitch_limit``): where the measured glitch at some reversal exceeds
(1 + glitch_limit) times the conventional one there, g_s is scaled back and the case run again
(:func:`run_cases`; at most ``MAX_GLITCH_CHECKS`` runs more). Superposition, eq. (4), predicts
the glitch the step adds from the nominal loop; on a plant unlike it the prediction is off, and
only a run says what the step really does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, Iterable, List, Mapping, Optional, Protocol, Sequence, Tuple

__all__ = ['Case', 'CASES', 'STEP_KINDS', 'STYLES', 'MAX_GLITCH_CHECKS', 'CaseRunner',
           'CaseResults', 'GlitchCheck', 'case_named', 'cases_for', 'glitch_ratio', 'run_cases']

STEP_KINDS = ('fixed', 'per_acceleration')
MAX_GLITCH_CHECKS = 3        # runs of a case with a scaled-back step, at most
# A scaled-back step aims this far into the glitch limit (the glitch's growth over g_s is
# only about linear, and the inverse response falls as g_s grows).
GLITCH_TARGET_SHARE = 0.8


@dataclass(frozen=True)
class Case:
    """One case. mode: the controller's ('none', 'conventional', 'proposed'). step: None or one
    of STEP_KINDS; step_from: the case whose recorded error e_c its step is tuned on.
    time_offset: the friction table read with the tuned time offset. several_accelerations:
    run only where the motions have more than one reversal acceleration (a table over one
    acceleration is the fixed step). relaxation: the tuner's relaxation of bound (11) (None:
    the runner's, the paper's). glitch_limit: the measured glitch at every reversal at most
    (1 + glitch_limit) times the conventional one (module docstring). style: matplotlib
    keywords of its line (label included)."""

    name: str
    mode: str
    style: Mapping[str, Any] = field(default_factory=dict)
    step: Optional[str] = None
    step_from: Optional[str] = None
    time_offset: bool = False
    several_accelerations: bool = False
    description: str = ''
    relaxation: Optional[str] = None
    glitch_limit: Optional[float] = None

    def __post_init__(self) -> None:
        if self.mode not in ('none', 'conventional', 'proposed'):
            raise ValueError(f'case {self.name}: unknown mode {self.mode!r}')
        if (self.step is None) != (self.step_from is None) or \
                (self.step is not None and self.step not in STEP_KINDS):
            raise ValueError(f'case {self.name}: a step needs a kind of {STEP_KINDS} and the '
                             'case it is tuned from')
        if (self.mode == 'proposed') != (self.step is not None):
            raise ValueError(f'case {self.name}: mode proposed and a step go together')
        if (self.relaxation is not None or self.glitch_limit is not None) and self.step is None:
            raise ValueError(f'case {self.name}: a relaxation or glitch limit needs a step')
        if self.glitch_limit is not None and not (math.isfinite(self.glitch_limit)
                                                  and self.glitch_limit > 0.0):
            raise ValueError(f'case {self.name}: the glitch limit must be > 0')


CASES: Tuple[Case, ...] = (
    Case('none', 'none', dict(color='black', linestyle='-', label='without compensation'),
         description='no friction compensation'),
    Case('conventional', 'conventional',
         dict(color='magenta', linestyle='-.', label='conventional compensation'),
         description='the friction table read with the reference (Section III)'),
    Case('proposed', 'proposed',
         dict(color='tab:blue', linestyle=':', linewidth=2.0, label='proposed (injected step)'),
         step='fixed', step_from='conventional',
         description="the paper's step, tuned on the conventional case's error (Section IV)"),
    Case('proposed_relaxed', 'proposed',
         dict(color='tab:orange', linestyle='-', linewidth=1.4,
              label='proposed, (11) relaxed to +5 % glitch, checked'),
         step='fixed', step_from='conventional', relaxation='glitch', glitch_limit=0.05,
         description="the paper's step with bound (11) relaxed to a predicted glitch 5 % above "
                     "e_q (the tuner's relaxation 'glitch'), checked on its recorded run: "
                     'scaled back where the measured glitch grew more than 5 %'),
    Case('proposed_table', 'proposed',
         dict(color='tab:cyan', linestyle='--', linewidth=1.6,
              label='proposed, table over acceleration'),
         step='per_acceleration', step_from='conventional', several_accelerations=True,
         description="the paper's step read at each reversal from a table over the reversal "
                     'acceleration'),
    Case('time_offset', 'conventional',
         dict(color='tab:green', linestyle='--', label='friction-table time offset'),
         time_offset=True,
         description='the friction table read at the reference of t + the tuned offset'),
    Case('time_offset_and_step', 'proposed',
         dict(color='tab:red', linestyle=(0, (1, 2)), linewidth=2.0,
              label='time offset + injected step'),
         step='per_acceleration', step_from='time_offset', time_offset=True,
         description="the time offset, and the paper's step tuned on its error"),
)

STYLES: Dict[str, Mapping[str, Any]] = {case.name: case.style for case in CASES}


def case_named(name: str, cases: Iterable[Case] = CASES) -> Case:
    for case in cases:
        if case.name == name:
            return case
    raise KeyError(f'no case {name!r} (cases: {", ".join(c.name for c in cases)})')


def cases_for(several_accelerations: bool, cases: Sequence[Case] = CASES) -> Tuple[Case, ...]:
    """The cases a runner whose motions have one (False) or several reversal accelerations runs."""
    return tuple(c for c in cases if several_accelerations or not c.several_accelerations)


class CaseRunner(Protocol):
    """What runs the cases: a node graph, the in-process loop, a real machine. Results, steps
    and offsets are the runner's own types (a bag, an AxisRecording, a CircleRun per feed)."""

    several_accelerations: bool

    def run(self, case: Case, step: Any, offset: Any) -> Any:
        """Run ``case`` with the tuned ``step`` (None without) and ``offset`` (None without)."""

    def tune_step(self, case: Case, tuned_on: Any) -> Any:
        """The step of kind ``case.step`` from the result of ``case.step_from``."""

    def tune_time_offset(self, conventional: Any) -> Tuple[Any, Optional[Any]]:
        """(offset, the result of the conventional case at that offset, if the tuning's trials
        ran it already; else None and the offset case is run)."""

    # A runner that can check a case's glitch (``glitch_limit``) has these two as well:
    # reversals(result) -> the result's qg_tuner.evaluation.ReversalMetrics, each reversal's
    # glitch_m at its t_s; scaled_step(step, factor) -> the step with g_s times factor.


@dataclass(frozen=True)
class GlitchCheck:
    """One run of a case with a glitch limit: the factor its tuned g_s was scaled by and the
    largest ratio of its glitch to the conventional one over the reversals. The case's
    result is the run of the last check."""

    scale: float
    glitch_ratio: float


@dataclass
class CaseResults:
    """{name: result} of the cases run, in order, and {name: why} of those left out;
    {name: the runs of its glitch check} of the cases with a glitch limit."""

    results: Dict[str, Any] = field(default_factory=dict)
    left_out: Dict[str, str] = field(default_factory=dict)
    glitch_checks: Dict[str, List[GlitchCheck]] = field(default_factory=dict)


def glitch_ratio(reversals: Sequence[Any], conventional: Sequence[Any]) -> float:
    """The largest glitch_m ratio over the reversals both have (matched by t_s within half a
    millisecond) of ``reversals`` to ``conventional`` (ReversalMetrics); nan without one."""
    ratios = [r.glitch_m / c.glitch_m for r in reversals for c in conventional
              if abs(r.t_s - c.t_s) < 5e-4 and c.glitch_m > 0.0]
    return max(ratios) if ratios else math.nan


def _within_glitch_limit(runner: CaseRunner, case: Case, step: Any, offset: Any,
                         result: Any, conventional: Any) -> Tuple[Any, List[GlitchCheck]]:
    """The run of ``case`` with the largest scale of its step whose glitch is within the
    case's limit, found by regula falsi on the measured glitch ratio over the scale (at scale
    0, no step, it is the conventional one: ratio 1), at most MAX_GLITCH_CHECKS runs more,
    stopping at one in the upper half of the limit; and every run's check."""
    reference = runner.reversals(conventional)
    checks = [GlitchCheck(1.0, glitch_ratio(runner.reversals(result), reference))]
    limit = 1.0 + case.glitch_limit
    if not checks[0].glitch_ratio > limit:           # within (or nan: nothing to compare)
        return result, checks
    lower, upper = GlitchCheck(0.0, 1.0), checks[0]
    best = None
    target = 1.0 + GLITCH_TARGET_SHARE * case.glitch_limit
    while len(checks) <= MAX_GLITCH_CHECKS:
        slope = (upper.glitch_ratio - lower.glitch_ratio) / (upper.scale - lower.scale)
        scale = lower.scale + (target - lower.glitch_ratio) / slope if slope > 0.0 else \
            0.5 * (lower.scale + upper.scale)
        scale = min(max(scale, lower.scale), upper.scale)
        run = runner.run(case, runner.scaled_step(step, scale), offset)
        check = GlitchCheck(scale, glitch_ratio(runner.reversals(run), reference))
        checks.append(check)
        if check.glitch_ratio > limit:
            upper = check
            continue
        lower, best = check, run
        if check.glitch_ratio >= 1.0 + 0.5 * case.glitch_limit:
            break
    if best is None:
        return run, checks                  # none within: the last, its check says so
    # The kept run is the last within the limit: its check last, so that it is the case's.
    kept = lower
    checks = [c for c in checks if c is not kept] + [kept]
    return best, checks


def run_cases(runner: CaseRunner, cases: Sequence[Case] = CASES,
              leave_out_on: Tuple[type, ...] = ()) -> CaseResults:
    """Every case the runner can run, in the table's order (a case after the one its step is
    tuned from). The time offset is tuned once, before the first case that reads it. A tuning
    that raises one of ``leave_out_on`` leaves its case out (and every case that needs it),
    with the reason; any other error propagates."""
    out = CaseResults()
    offset: Any = None
    offset_run: Any = None
    offset_failure: Optional[str] = None
    tuned = False
    for case in cases_for(runner.several_accelerations, cases):
        missing = case.step_from if case.step_from and case.step_from not in out.results else None
        if missing:
            out.left_out[case.name] = f'{missing}: {out.left_out.get(missing, "not run")}'
            continue
        if case.time_offset and not tuned:
            tuned = True
            try:
                offset, offset_run = runner.tune_time_offset(out.results['conventional'])
            except leave_out_on as exc:
                offset_failure = f'the time offset: {exc}'
        if case.time_offset and offset_failure:
            out.left_out[case.name] = offset_failure
            continue
        if case.glitch_limit is not None and not hasattr(runner, 'reversals'):
            out.left_out[case.name] = 'its runner cannot check the glitch of its runs'
            continue
        try:
            step = runner.tune_step(case, out.results[case.step_from]) if case.step else None
        except leave_out_on as exc:
            out.left_out[case.name] = str(exc)
            continue
        case_offset = offset if case.time_offset else None
        if case.time_offset and case.step is None and offset_run is not None:
            out.results[case.name] = offset_run       # the chosen trial is this case's run
        else:
            out.results[case.name] = runner.run(case, step, case_offset)
        if case.glitch_limit is not None:
            out.results[case.name], out.glitch_checks[case.name] = _within_glitch_limit(
                runner, case, step, case_offset, out.results[case.name],
                out.results['conventional'])
    return out
