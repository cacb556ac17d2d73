"""The case table: declared once, consistent, and run in its order by any runner."""

from __future__ import annotations

import pytest

from qg_tuner.cases import CASES, STYLES, Case, case_named, cases_for, run_cases
from qg_tuner.errors import TuningError


def test_every_case_is_declared_once_after_the_case_its_step_is_tuned_from():
    names = [case.name for case in CASES]
    assert len(names) == len(set(names))
    for index, case in enumerate(CASES):
        if case.step_from is not None:
            assert case.step_from in names[:index], case.name
        assert STYLES[case.name]['label'], case.name
    assert case_named('proposed').step == 'fixed'       # the paper's: one step per direction
    assert [c.name for c in cases_for(False)] == [n for n in names if n != 'proposed_table']


@pytest.mark.parametrize('kwargs', [
    dict(mode='servo'),
    dict(mode='proposed'),                                  # a step is needed
    dict(mode='conventional', step='fixed', step_from='conventional'),
    dict(mode='proposed', step='wobble', step_from='conventional'),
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


class Reversal:
    def __init__(self, t_s: float, glitch_m: float) -> None:
        self.t_s, self.glitch_m = t_s, glitch_m


class GlitchRunner(Recorder):
    """Runs whose glitch grows with the step's scale as ``ratio(scale)`` times the
    conventional one (1 um at 0.5 s and 1.0 s; the second reversal's the larger)."""

    def __init__(self, ratio):
        super().__init__(several=False)
        self.ratio = ratio

    def run(self, case, step, offset):
        self.calls.append(('run', case.name, step, offset))
        return (case.name, step[1] if isinstance(step, tuple) else 0.0)

    def tune_step(self, case, tuned_on):
        return (case.name, 1.0)

    def reversals(self, result):
        name, scale = result
        grows = self.ratio(scale) if name == 'proposed_relaxed' else 1.0
        return [Reversal(0.5, 1e-6 * (1 + 0.5 * (grows - 1))), Reversal(1.0, 1e-6 * grows)]

    @staticmethod
    def scaled_step(step, factor):
        return (step[0], factor)


def test_a_case_with_a_glitch_limit_is_scaled_back_until_its_glitch_is_within():
    from qg_tuner.cases import MAX_GLITCH_CHECKS
    runner = GlitchRunner(lambda scale: 1.0 + 0.12 * scale ** 2)    # +12 % at the tuned step
    done = run_cases(runner)
    checks = done.glitch_checks['proposed_relaxed']
    assert checks[0].scale == 1.0 and checks[0].glitch_ratio == pytest.approx(1.12)
    kept = checks[-1]
    assert 1.025 <= kept.glitch_ratio <= 1.05, checks                # in the limit's upper half
    assert kept.scale == pytest.approx(((kept.glitch_ratio - 1) / 0.12) ** 0.5)
    assert done.results['proposed_relaxed'] == ('proposed_relaxed', kept.scale)
    assert 2 <= len(checks) <= 1 + MAX_GLITCH_CHECKS
    # The cases after it run as before, on their own steps.
    assert list(done.results)[-2:] == ['time_offset', 'time_offset_and_step']


def test_a_case_within_its_glitch_limit_runs_once_and_one_out_of_reach_keeps_its_best():
    done = run_cases(GlitchRunner(lambda scale: 1.03))
    assert [(c.scale, c.glitch_ratio) for c in done.glitch_checks['proposed_relaxed']] == \
        [(1.0, pytest.approx(1.03))]
    # A glitch 20 % up whatever the step: none within, the last run and its check say so.
    done = run_cases(GlitchRunner(lambda scale: 1.2 if scale > 0 else 1.0))
    checks = done.glitch_checks['proposed_relaxed']
    assert all(c.glitch_ratio > 1.05 for c in checks) and len(checks) == 4


def test_a_runner_that_cannot_check_the_glitch_leaves_the_case_out():
    done = run_cases(Recorder(several=False))
    assert 'proposed_relaxed' not in done.results
    assert 'cannot check the glitch' in done.left_out['proposed_relaxed']


def test_a_step_set_scales_its_currents_only():
    from qg_controller.step_injection import StepInjection, StepInjectionSet
    step = StepInjectionSet(StepInjection(0.008, 0.4), None).scaled(0.5)
    assert step.to_positive == StepInjection(0.008, 0.2) and step.to_negative is None
