"""The controller's rules for arriving encoder samples (qg_controller.sample_sequencing), each
rule as a sequence of samples and the decisions expected, written out by hand."""

import math

import pytest

from qg_controller.sample_sequencing import SampleAction, SampleDecision, SampleSequencer

ANSWER, JOIN, RESUME = SampleAction.ANSWER, SampleAction.JOIN, SampleAction.RESUME
REPEAT, DROP, WAIT = SampleAction.REPEAT, SampleAction.DROP, SampleAction.WAIT
TS = 1e-3


def x(step: int) -> float:
    """A position for each step (any distinct values do)."""
    return step * 1e-7


def run(samples, sequencer=None, refused=(), ready=True):
    """Feed (step, position) samples; answer every law decision unless its step is in
    ``refused`` (the law raised). Returns (action, kind) per sample, and the sequencer."""
    sequencer = sequencer or SampleSequencer(TS)
    decisions = []
    for step, position in samples:
        decision = sequencer.decide(step, position, ready)
        if decision.runs_the_law and step not in refused:
            sequencer.answered(step, position)
        decisions.append((decision.action, decision.kind))
    return decisions, sequencer


def in_order(steps):
    return [(k, x(k)) for k in steps]


def test_samples_in_order_are_answered():
    decisions, seq = run(in_order(range(5)))
    assert decisions == [(ANSWER, None)] * 5
    assert (seq.last_step, seq.last_position_m) == (4, x(4))


def test_first_sample_at_step_zero_is_answered_without_a_line():
    decision = SampleSequencer(TS).decide(0, 0.0)
    assert decision == SampleDecision(ANSWER) and decision.text is None


def test_first_sample_later_joins_the_run_with_its_time():
    decision = SampleSequencer(TS).decide(2500, x(2500))
    assert decision.action is JOIN and decision.runs_the_law
    assert decision.text == ('joining the run at step 2500 (t = 2.5 s): the PID starts from rest '
                             '(integrator zero), expect a transient')
    decisions, _ = run(in_order([2500, 2501, 2502]))
    assert decisions == [(JOIN, None), (ANSWER, None), (ANSWER, None)]


def test_the_same_sample_again_is_answered_again_and_changes_nothing():
    decisions, seq = run(in_order([0, 1, 1, 1, 2]))
    assert decisions == [(ANSWER, None), (ANSWER, None), (REPEAT, None), (REPEAT, None),
                         (ANSWER, None)]
    assert seq.last_step == 2


def test_the_same_step_with_another_position_is_dropped():
    seq = SampleSequencer(TS)
    run(in_order([0, 1]), seq)
    decision = seq.decide(1, 0.5)
    assert decision == SampleDecision(DROP, 'repeated', 'dropped a repeated sample for step 1 with '
                                      f'another position (0.5 m, answered {x(1)!r} m)')
    assert seq.decide(2, x(2)).action is ANSWER      # the last answered is still step 1


def test_an_older_step_is_dropped():
    seq = SampleSequencer(TS)
    run(in_order(range(101)), seq)
    assert seq.decide(50, 0.0) == SampleDecision(
        DROP, 'old', 'dropped an old sample for step 50: already at step 100')
    assert seq.decide(101, x(101)).action is ANSWER


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_a_non_finite_position_is_dropped_and_the_real_sample_answered(bad):
    seq = SampleSequencer(TS)
    run(in_order(range(3)), seq)
    decision = seq.decide(3, bad)
    assert decision == SampleDecision(DROP, 'non-finite',
                                      f'dropped a non-finite encoder sample at step 3 ({bad!r} m)')
    assert seq.decide(3, x(3)).action is ANSWER


def test_a_non_finite_first_sample_is_dropped_not_joined():
    decisions, seq = run([(7, math.nan), (7, x(7))])
    assert decisions == [(DROP, 'non-finite'), (JOIN, None)]


def test_a_non_finite_position_for_the_step_answered_is_a_repeated_sample():
    # The step is judged first: a second sample for step 1 is not the one answered.
    decisions, _ = run([(0, 0.0), (1, x(1)), (1, math.nan)])
    assert decisions[-1] == (DROP, 'repeated')


def test_a_sample_ahead_is_dropped_then_followed_when_the_next_continues_from_it():
    seq = SampleSequencer(TS)
    run(in_order(range(6)), seq)
    ahead = seq.decide(10, x(10))
    assert ahead == SampleDecision(DROP, 'ahead',
                                   'dropped a sample for step 10 while at step 5 (expected 6)')
    resumed = seq.decide(11, x(11))
    assert resumed.action is RESUME and resumed.runs_the_law
    assert resumed.text == ('encoder resumed at step 11 after a gap from step 5: following it, '
                            'the PID continues')
    seq.answered(11, x(11))
    assert seq.decide(12, x(12)).action is ANSWER


def test_a_far_sample_ahead_then_the_expected_one_goes_on_in_order():
    decisions, _ = run(in_order([0, 1, 10**6, 2, 3]))
    assert decisions == [(ANSWER, None), (ANSWER, None), (DROP, 'ahead'), (ANSWER, None),
                         (ANSWER, None)]


def test_an_answer_forgets_the_sample_dropped_ahead():
    # 10 dropped, 6 answered: 11 is not "the step after the one dropped" any more.
    decisions, _ = run(in_order([4, 5, 10, 6, 11]))
    assert decisions[2:] == [(DROP, 'ahead'), (ANSWER, None), (DROP, 'ahead')]


def test_only_the_last_sample_dropped_ahead_counts():
    # 11 follows 10, but 20 was dropped after it; 12 follows 11, the last one dropped.
    decisions, _ = run(in_order([0, 10, 20, 11, 12]))
    assert decisions == [(ANSWER, None), (DROP, 'ahead'), (DROP, 'ahead'), (DROP, 'ahead'),
                         (RESUME, None)]


def test_the_same_sample_ahead_twice_is_dropped_twice():
    decisions, _ = run(in_order([0, 10, 10, 11]))
    assert decisions == [(ANSWER, None), (DROP, 'ahead'), (DROP, 'ahead'), (RESUME, None)]


def test_not_ready_before_the_first_answer_waits_without_a_line():
    seq = SampleSequencer(TS)
    for step, position in [(0, 0.0), (0, math.nan), (5, x(5))]:
        assert seq.decide(step, position, ready=False) == SampleDecision(WAIT)
    assert not seq.started
    assert seq.decide(0, 0.0, ready=True).action is ANSWER


def test_ready_is_not_consulted_once_started():
    decisions, seq = run(in_order([0]))
    assert seq.started
    assert seq.decide(1, x(1), ready=False).action is ANSWER


def test_a_sample_the_law_refuses_is_not_answered():
    # Step 1 refused by the law: step 1 is judged again as new, step 2 is ahead of step 0.
    decisions, seq = run(in_order([0, 1, 1, 2]), refused={1})
    assert decisions == [(ANSWER, None), (ANSWER, None), (ANSWER, None), (DROP, 'ahead')]
    assert seq.last_step == 0


def test_a_refused_resume_still_ends_the_run_of_samples_ahead():
    decisions, _ = run(in_order([5, 10, 11, 12]), refused={11})
    assert decisions == [(JOIN, None), (DROP, 'ahead'), (RESUME, None), (DROP, 'ahead')]


def test_only_answer_join_and_resume_run_the_law():
    runs = {action: SampleDecision(action).runs_the_law for action in SampleAction}
    assert runs == {ANSWER: True, JOIN: True, RESUME: True, REPEAT: False, DROP: False,
                    WAIT: False}
