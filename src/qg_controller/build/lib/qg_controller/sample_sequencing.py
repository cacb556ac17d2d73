"""Which encoder samples the controller answers, and in which order (no rclpy).

The controller answers each encoder sample k with one current command of step k. The samples
come over DDS from a plant that may re-send a sample (lockstep, while it waits), lose samples
(real time), restart, or be joined by a faulty publisher. :class:`SampleSequencer` keeps the
step and position of the last sample answered and tells the node, for each arriving sample,
what to do with it. It does not run the control law: the node does, on ANSWER, JOIN and
RESUME, and then calls :meth:`SampleSequencer.answered` (a sample the law refuses is not
answered, so the next one is judged against the last answered).

The rules, in the order they apply (N: the step last answered):

* ``k <= N``: ``k < N`` DROP 'old'; ``k == N`` with the position answered REPEAT (the plant
  re-sent it: send the same command again); ``k == N`` with another position DROP 'repeated'.
* Nothing answered yet and the node not ready (``ready`` false: a required subscriber not yet
  matched, or a step injection still awaited): WAIT, nothing logged (the plant re-sends it).
  ``ready`` is only consulted before the first answer, so a node may pass
  ``sequencer.started or its_own_check()`` and skip its check once running.
* A NaN or +-inf position: DROP 'non-finite'.
* Nothing answered yet: ANSWER at step 0, JOIN at any later step (a controller started in a
  run in progress: its PID starts from rest).
* ``k == N + 1``: ANSWER.
* ``k > N + 1`` (ahead): DROP 'ahead', unless k is the step after the last sample dropped as
  ahead: then the samples in between were really lost, and the controller follows the plant
  there (RESUME).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Optional

__all__ = ['SampleAction', 'SampleDecision', 'SampleSequencer']


class SampleAction(enum.Enum):
    """What the node does with one encoder sample."""

    ANSWER = 'answer'   # a new sample: run the control law, publish its command
    JOIN = 'join'       # the first sample, at a step > 0: log the text (warning), then answer
    RESUME = 'resume'   # after a gap of lost samples: log the text (warning), then answer
    REPEAT = 'repeat'   # the sample answered last, again: publish the same command again
    DROP = 'drop'       # count and log it (DropReporter: kind, text); the PID is not touched
    WAIT = 'wait'       # not ready to answer a first sample: ignore it (the plant re-sends it)


@dataclass(frozen=True)
class SampleDecision:
    """One decision; ``kind`` (DROP only) and ``text`` (DROP, JOIN, RESUME) are for the log.

    ``runs_the_law``: true for ANSWER, JOIN and RESUME, the decisions on which the node computes
    and publishes a new command. A field, not a property: it is read once per sample at 1 kHz,
    and an Enum member lookup costs ~0.3 us in CPython 3.11.
    """

    action: SampleAction
    kind: Optional[str] = None
    text: Optional[str] = None
    runs_the_law: bool = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, 'runs_the_law', self.action in (
            SampleAction.ANSWER, SampleAction.JOIN, SampleAction.RESUME))


_ANSWER = SampleDecision(SampleAction.ANSWER)
_REPEAT = SampleDecision(SampleAction.REPEAT)
_WAIT = SampleDecision(SampleAction.WAIT)


def _drop(kind: str, text: str) -> SampleDecision:
    return SampleDecision(SampleAction.DROP, kind, text)


class SampleSequencer:
    """The controller's bookkeeping of encoder samples: step and position last answered.

    ``sample_period_s`` [s] is only used to state the time of a JOIN in its log line.
    """

    def __init__(self, sample_period_s: float) -> None:
        self.sample_period_s = sample_period_s
        self.last_step: Optional[int] = None        # step of the last sample answered
        self.last_position_m: Optional[float] = None
        self._dropped_ahead: Optional[int] = None   # the last sample dropped as ahead

    @property
    def started(self) -> bool:
        """True once a sample was answered."""
        return self.last_step is not None

    def decide(self, step: int, position_m: float, ready: bool = True) -> SampleDecision:
        """What to do with the sample of ``step`` at ``position_m`` [m] (rules: module doc)."""
        last = self.last_step
        if last is not None and step <= last:
            return self._at_or_before_last(step, position_m, last)
        if last is None and not ready:
            return _WAIT
        if not math.isfinite(position_m):
            return _drop('non-finite', f'dropped a non-finite encoder sample at step {step} '
                                       f'({position_m!r} m)')
        if last is None:
            decision = _ANSWER if step == 0 else SampleDecision(SampleAction.JOIN, text=(
                f'joining the run at step {step} (t = {step * self.sample_period_s:g} s): the '
                'PID starts from rest (integrator zero), expect a transient'))
        elif step == last + 1:
            decision = _ANSWER
        elif self._dropped_ahead is None or step != self._dropped_ahead + 1:
            self._dropped_ahead = step
            return _drop('ahead', f'dropped a sample for step {step} while at step {last} '
                                  f'(expected {last + 1})')
        else:
            decision = SampleDecision(SampleAction.RESUME, text=(
                f'encoder resumed at step {step} after a gap from step {last}: following it, '
                'the PID continues'))
        # A run of samples ahead ends with the sample the law is run on, answered or not.
        self._dropped_ahead = None
        return decision

    def answered(self, step: int, position_m: float) -> None:
        """The node published the command of this sample: it is now the last answered."""
        self.last_step = step
        self.last_position_m = position_m

    def _at_or_before_last(self, step: int, position_m: float, last: int) -> SampleDecision:
        if step < last:
            return _drop('old', f'dropped an old sample for step {step}: already at step {last}')
        if position_m == self.last_position_m:
            return _REPEAT
        return _drop('repeated', f'dropped a repeated sample for step {step} with another '
                                 f'position ({position_m!r} m, answered '
                                 f'{self.last_position_m!r} m)')
