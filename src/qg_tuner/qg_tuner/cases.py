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

A learned case (``learned_from``) takes the step of that case and its run as round 0 and
learns a correction current over repeats of the motion (``qg_tuner.learning``); only runners
with ``learns = True`` run it (a motion repeated unchanged: not the circle study's feeds), and
they leave it out, with the reason, where the paper's step already leaves little.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, Iterable, Mapping, Optional, Protocol, Sequence, Tuple

__all__ = ['Case', 'CASES', 'STEP_KINDS', 'STYLES', 'CaseRunner', 'CaseResults', 'case_named',
           'cases_for', 'run_cases']

STEP_KINDS = ('fixed', 'per_acceleration')


@dataclass(frozen=True)
class Case:
    """One case. mode: the controller's ('none', 'conventional', 'proposed'). step: None or one
    of STEP_KINDS; step_from: the case whose recorded error e_c its step is tuned on.
    time_offset: the friction table read with the tuned time offset. several_accelerations:
    run only where the motions have more than one reversal acceleration (a table over one
    acceleration is the fixed step). learned_from: the case whose step and run a correction is
    learned from, over repeats (qg_tuner.learning). style: matplotlib keywords of its line
    (label included)."""

    name: str
    mode: str
    style: Mapping[str, Any] = field(default_factory=dict)
    step: Optional[str] = None
    step_from: Optional[str] = None
    time_offset: bool = False
    several_accelerations: bool = False
    learned_from: Optional[str] = None
    description: str = ''

    def __post_init__(self) -> None:
        if self.mode not in ('none', 'conventional', 'proposed'):
            raise ValueError(f'case {self.name}: unknown mode {self.mode!r}')
        if (self.step is None) != (self.step_from is None) or \
                (self.step is not None and self.step not in STEP_KINDS):
            raise ValueError(f'case {self.name}: a step needs a kind of {STEP_KINDS} and the '
                             'case it is tuned from')
        if self.learned_from is not None and self.step is not None:
            raise ValueError(f'case {self.name}: a learned case takes the step of its '
                             'learned_from case')
        if (self.mode == 'proposed') != (self.step is not None or self.learned_from is not None):
            raise ValueError(f'case {self.name}: mode proposed and a step go together')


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
    Case('proposed_learned', 'proposed',
         dict(color='tab:orange', linestyle='-', linewidth=1.4,
              label="paper's step + learned correction"),
         learned_from='proposed',
         description="the paper's step and a correction current learned over repeats of the "
                     'motion (iterative learning, qg_tuner.learning), where the step leaves '
                     'more than 20 % of the inverse response'),
)

STYLES: Dict[str, Mapping[str, Any]] = {case.name: case.style for case in CASES}


def case_named(name: str, cases: Iterable[Case] = CASES) -> Case:
    for case in cases:
        if case.name == name:
            return case
    raise KeyError(f'no case {name!r} (cases: {", ".join(c.name for c in cases)})')


def cases_for(several_accelerations: bool, cases: Sequence[Case] = CASES,
              learns: bool = False) -> Tuple[Case, ...]:
    """The cases a runner whose motions have one (False) or several reversal accelerations
    runs; the learned ones only for a runner that ``learns``."""
    return tuple(c for c in cases if (several_accelerations or not c.several_accelerations)
                 and (learns or c.learned_from is None))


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

    # A runner with ``learns = True`` also has:
    #   learn(case, step, start_result, conventional_result) -> result
    # the learning rounds from ``start_result`` (the run of case.learned_from with ``step``).
    # With ``learns_without_step = True`` a learned case whose learned_from case was left out
    # (no tuning) learns from the conventional run with step None.


@dataclass
class CaseResults:
    """{name: result} of the cases run, in order, and {name: why} of those left out."""

    results: Dict[str, Any] = field(default_factory=dict)
    left_out: Dict[str, str] = field(default_factory=dict)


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
    steps: Dict[str, Any] = {}
    for case in cases_for(runner.several_accelerations, cases, getattr(runner, 'learns', False)):
        if case.learned_from is not None:
            start = case.learned_from
            if start not in out.results and not getattr(runner, 'learns_without_step', False):
                out.left_out[case.name] = f'{start}: {out.left_out.get(start, "not run")}'
                continue
            # Without the step (no tuning), from the conventional run: the correction alone.
            begin = out.results.get(start, out.results['conventional'])
            try:
                out.results[case.name] = runner.learn(case, steps.get(start), begin,
                                                      out.results['conventional'])
            except leave_out_on as exc:
                out.left_out[case.name] = str(exc)
            continue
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
        try:
            step = runner.tune_step(case, out.results[case.step_from]) if case.step else None
        except leave_out_on as exc:
            out.left_out[case.name] = str(exc)
            continue
        steps[case.name] = step
        if case.time_offset and case.step is None and offset_run is not None:
            out.results[case.name] = offset_run       # the chosen trial is this case's run
        else:
            out.results[case.name] = runner.run(case, step, offset if case.time_offset else None)
    return out
