"""The case table: declared once, consistent, and run in its order by any runner."""

from __future__ import annotations

import pytest

from qg_tuner.cases import CASES, STYLES, Case, case_named, cases_for, run_cases
from qg_tuner.errors import TuningError


def test_every_case_is_declared_once_after_the_case_its_step_is_tuned_from():
    names = [case.name for case in CASES]
    assert len(names) == len(set(names))
    for index, case in enumerate(CASES):
        for before in (case.step_from, case.learned_from):
            if before is not None:
                assert before in names[:index], case.name
        assert STYLES[case.name]['label'], case.name
    assert case_named('proposed').step == 'fixed'       # the paper's: one step per direction
    assert [c.name for c in cases_for(False)] == [
        n for n in names if n not in ('proposed_table', 'proposed_learned')]
    assert [c.name for c in cases_for(False, learns=True)] == [
        n for n in names if n != 'proposed_table']


@pytest.mark.parametrize('kwargs', [
    dict(mode='servo'),
    dict(mode='proposed'),                                  # a step is needed
    dict(mode='conventional', step='fixed', step_from='conventional'),
    dict(mode='proposed', step='wobble', step_from='conventional'),
    dict(mode='conventional', learned_from='proposed'),     # learning adds to a step
    dict(mode='proposed', step='fixed', step_from='conventional', learned_from='proposed'),
])
def test_an_inconsistent_case_is_refused(kwargs):
    with pytest.raises(ValueError):
        Case('x', **kwargs)


class Recorder:
    """A runner that records what it is asked, and fails where told."""

    def __init__(self, several: bool, fail_step: str = '', fail_offset: bool = False):
        self.several_accelerations = several
        self.calls = []
        self.fail_step, self.fail_offset = fail_step, fail_offset

    def run(self, case, step, offset):
        self.calls.append(('run', case.name, step, offset))
        return f'run {case.name}'

    def tune_step(self, case, tuned_on):
        self.calls.append(('tune', case.name, tuned_on))
        if case.name == self.fail_step:
            raise TuningError('no lobe')
        return f'step from {tuned_on}'

    def tune_time_offset(self, conventional):
        self.calls.append(('offset', conventional))
        if self.fail_offset:
            raise TuningError('no inverse response')
        return 0.5e-3, 'trial at 0.5 ms'


def test_cases_run_in_order_the_offset_tuned_once_and_its_trial_reused():
    runner = Recorder(several=False)
    done = run_cases(runner)
    assert list(done.results) == ['none', 'conventional', 'proposed', 'time_offset',
                                  'time_offset_and_step']
    assert done.results['time_offset'] == 'trial at 0.5 ms'      # not run again
    assert runner.calls == [
        ('run', 'none', None, None),
        ('run', 'conventional', None, None),
        ('tune', 'proposed', 'run conventional'),
        ('run', 'proposed', 'step from run conventional', None),
        ('offset', 'run conventional'),
        ('tune', 'time_offset_and_step', 'trial at 0.5 ms'),
        ('run', 'time_offset_and_step', 'step from trial at 0.5 ms', 0.5e-3),
    ]


def test_a_runner_of_several_accelerations_runs_the_table_case():
    done = run_cases(Recorder(several=True))
    assert 'proposed_table' in done.results


def test_a_tuning_that_fails_leaves_its_case_and_those_that_need_it_out():
    done = run_cases(Recorder(several=False, fail_offset=True), leave_out_on=(TuningError,))
    assert set(done.results) == {'none', 'conventional', 'proposed'}
    assert done.left_out['time_offset'] == 'the time offset: no inverse response'
    assert 'time_offset_and_step' in done.left_out
    done = run_cases(Recorder(several=False, fail_step='proposed'), leave_out_on=(TuningError,))
    assert 'proposed' not in done.results and done.left_out['proposed'] == 'no lobe'
    assert 'time_offset_and_step' in done.results
    with pytest.raises(TuningError):                      # not asked to leave out: it propagates
        run_cases(Recorder(several=False, fail_step='proposed'))


class Learner(Recorder):
    """A runner that learns: the learned case starts from the paper's case's run and step."""

    learns = True

    def __init__(self, refuse: str = ''):
        super().__init__(several=False)
        self.refuse = refuse

    def learn(self, case, step, start, conventional):
        self.calls.append(('learn', case.name, step, start, conventional))
        if self.refuse:
            raise TuningError(self.refuse)
        return f'learned from {start}'


def test_a_learned_case_starts_from_the_run_and_step_of_its_case_after_the_others():
    runner = Learner()
    done = run_cases(runner)
    assert list(done.results)[-1] == 'proposed_learned'
    assert runner.calls[-1] == ('learn', 'proposed_learned', 'step from run conventional',
                                'run proposed', 'run conventional')
    assert done.results['proposed_learned'] == 'learned from run proposed'
    assert 'proposed_learned' not in run_cases(Recorder(several=False)).results   # cannot learn


def test_a_learned_case_is_left_out_with_its_reason_or_when_its_start_is():
    done = run_cases(Learner(refuse='the step leaves 0.2 %'), leave_out_on=(TuningError,))
    assert done.left_out['proposed_learned'] == 'the step leaves 0.2 %'
    runner = Learner()
    runner.fail_step = 'proposed'
    done = run_cases(runner, leave_out_on=(TuningError,))
    assert done.left_out['proposed_learned'] == 'proposed: no lobe'


def test_a_runner_that_learns_without_a_step_learns_from_the_conventional_run():
    """No tuning (the step's case left out): such a runner learns the correction alone."""
    runner = Learner()
    runner.learns_without_step = True
    runner.fail_step = 'proposed'
    done = run_cases(runner, leave_out_on=(TuningError,))
    assert runner.calls[-1] == ('learn', 'proposed_learned', None, 'run conventional',
                                'run conventional')
    assert done.results['proposed_learned'] == 'learned from run conventional'
    assert 'proposed' in done.left_out
