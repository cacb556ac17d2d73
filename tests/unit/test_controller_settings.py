"""The controller node's ROS-free core: its parameters checked and applied all or nothing
(qg_controller.settings), its start gate, run monitor and exit codes (qg_controller.supervision)."""

import math
from typing import Any, List, NamedTuple

import pytest

from qg_common.errors import NodeConfigError
from qg_common.parameters import reference_table
from qg_controller.law import ControlOutput
from qg_controller.learned_correction import LearnedCorrection, save_learned_correction
from qg_controller.settings import (
    LEARNED_CORRECTION_FILE,
    LOCK_LIVE_CHANGES,
    PARAMETERS,
    STEP_INJECTION_LIMIT,
    STEP_INJECTION_TABLE_FILE,
    ControllerSettings,
    controller_from_parameters,
    parameter_table,
    step_injection_changes,
)
from qg_controller.step_injection import StepInjection, StepInjectionTable, TunedStepInjection
from qg_controller.supervision import (
    EXIT_FOLLOWING_ERROR,
    PeerWait,
    RunMonitor,
    StartGate,
    step_injection_refused,
)

TAU_NEG, G_NEG = 'step_injection.to_negative.tau_s', 'step_injection.to_negative.g_s_a'
TAU_POS, G_POS = 'step_injection.to_positive.tau_s', 'step_injection.to_positive.g_s_a'


class Change(NamedTuple):
    """One parameter of a set, as rclpy hands it to the callback (name, value)."""

    name: str
    value: Any


class Log:
    """A logger that keeps its lines: (level, text)."""

    def __init__(self) -> None:
        self.lines: List[tuple] = []

    def __getattr__(self, level):
        return lambda text: self.lines.append((level, text))

    def texts(self, level):
        return [text for lv, text in self.lines if lv == level]


def _defaults(**overrides):
    values = {spec.name: spec.default for spec in PARAMETERS}
    values.update(overrides)
    return values


def _settings(scenario, **overrides):
    values = _defaults(**overrides)
    controller = controller_from_parameters(scenario, values)
    log = Log()
    table = parameter_table(scenario.controller.current_limit_a)
    return ControllerSettings(controller, table, values, log), log


def _table_file(tmp_path, g_s_a=0.14, name='table.csv'):
    path = tmp_path / name
    path.write_text('# tuned\ndirection,acceleration_m_s2,tau_s,g_s_a\n'
                    f'-1,0.1,0.009,{g_s_a}\n+1,0.1,0.009,{g_s_a}\n', encoding='utf-8')
    return str(path)


# -- settings ------------------------------------------------------------------------------------

def test_every_parameter_has_a_description_and_the_reference_table_lists_them_all():
    text = reference_table(PARAMETERS)
    assert all(spec.description for spec in PARAMETERS)
    assert all(f'`{spec.name}`' in text for spec in PARAMETERS)
    assert len(text.splitlines()) == len(PARAMETERS) + 2


def test_the_start_values_configure_the_law_and_its_step_injections(scenario):
    settings, log = _settings(scenario, mode='proposed', following_error_limit_m=0.0,
                              **{TAU_NEG: 0.009, G_NEG: 0.1379})
    controller = settings.controller
    assert controller.mode == 'proposed' and controller.following_error_limit_m == 0.0
    assert controller.step_injections.to_negative == StepInjection(0.009, 0.1379)
    assert controller.step_injections.to_positive is None      # g_s = 0: no injection
    assert settings.describe() == 'mode proposed, current limit 20 A, following-error limit off'


def test_a_start_table_file_is_applied_and_a_bad_one_ends_the_start_with_its_reason(scenario, tmp_path):
    settings, log = _settings(scenario, **{STEP_INJECTION_TABLE_FILE: _table_file(tmp_path)})
    assert isinstance(settings.controller.step_injection_table, StepInjectionTable)
    assert log.texts('info')[-1].startswith('step-injection table ')
    with pytest.raises(NodeConfigError, match='parameter step_injection_table_file: .*nowhere'):
        _settings(scenario, **{STEP_INJECTION_TABLE_FILE: str(tmp_path / 'nowhere.csv')})


def test_a_good_set_is_applied_whole_and_said(scenario):
    settings, log = _settings(scenario)
    assert settings.change([Change('mode', 'proposed'), Change(TAU_POS, 0.01),
                            Change(G_POS, 0.2), Change('friction_table_time_offset_s', 5e-4)]) is None
    controller = settings.controller
    assert controller.mode == 'proposed' and controller.friction_table_time_offset_s == 5e-4
    assert controller.step_injections.to_positive == StepInjection(0.01, 0.2)
    assert settings.values[TAU_POS] == 0.01 and settings.values['mode'] == 'proposed'
    assert log.texts('info') == [f'step injection: {G_POS} = 0.2, {TAU_POS} = 0.01', 'mode proposed']
    # Only the direction set changes; the other keeps its last good values.
    assert settings.change([Change(G_NEG, 0.1)]) is None
    assert controller.step_injections.to_positive == StepInjection(0.01, 0.2)
    assert controller.step_injections.to_negative == StepInjection(0.0, 0.1)


@pytest.mark.parametrize('changes, reason', [
    ([Change('mode', 'turbo')], 'mode must be one of none, conventional, proposed, got "turbo"'),
    ([Change(G_POS, 25.0)], f'{G_POS} must be within [-20, 20], got 25.0'),
    ([Change(TAU_NEG, math.nan)], f'{TAU_NEG} must be finite, got nan'),
    ([Change('mode', 'none'), Change(TAU_NEG, -1.0)], f'{TAU_NEG} must be within [0, 10], got -1.0'),
])
def test_a_bad_set_is_refused_with_its_reason_and_nothing_changes(scenario, changes, reason):
    settings, log = _settings(scenario, **{TAU_NEG: 0.009, G_NEG: 0.1379})
    before = dict(settings.values)
    assert settings.change(changes) == reason
    assert settings.values == before and settings.controller.mode == 'conventional'
    assert settings.controller.step_injections.to_negative == StepInjection(0.009, 0.1379)
    assert log.lines == []


def test_an_injection_the_law_cannot_use_is_refused_even_within_the_parameter_ranges(scenario):
    settings, _ = _settings(scenario)
    settings.table = parameter_table(math.inf)       # a table wider than the current limit
    assert settings.change([Change(G_NEG, 21.0)]) == ('to_negative: |g_s| = 21 A exceeds the '
                                                      'current limit 20 A')
    assert settings.controller.step_injections.to_negative is None


def test_a_bad_table_file_is_refused_with_the_file_and_the_whole_set_kept(scenario, tmp_path):
    settings, log = _settings(scenario)
    too_big = _table_file(tmp_path, g_s_a=30.0)
    reason = settings.change([Change('mode', 'proposed'), Change(STEP_INJECTION_TABLE_FILE, too_big)])
    assert reason.startswith(f'{STEP_INJECTION_TABLE_FILE}: {too_big}: ') and '30 A' in reason
    assert settings.controller.mode == 'conventional'
    assert settings.controller.step_injection_table is None
    bad = tmp_path / 'bad.csv'
    bad.write_text('direction,acceleration_m_s2,tau_s,g_s_a\n+1,0.1,soon,0.1\n', encoding='utf-8')
    reason = settings.change([Change(STEP_INJECTION_TABLE_FILE, str(bad))])
    assert reason == f'{STEP_INJECTION_TABLE_FILE}: {bad}: line 2: not a number: "+1,0.1,soon,0.1"'


def test_a_table_file_set_live_then_cleared(scenario, tmp_path):
    settings, log = _settings(scenario)
    assert settings.change([Change(STEP_INJECTION_TABLE_FILE, _table_file(tmp_path))]) is None
    assert settings.controller.step_injection_table is not None
    assert settings.change([Change(STEP_INJECTION_TABLE_FILE, '')]) is None
    assert settings.controller.step_injection_table is None
    assert log.texts('info')[-1] == 'step-injection table off: the fixed step_injection.* values apply'


# -- who may move the axis ----------------------------------------------------------------------

LIVE = [Change('mode', 'proposed'), Change(TAU_NEG, 0.01), Change(G_NEG, 0.2),
        Change(STEP_INJECTION_TABLE_FILE, 'table.csv'), Change('friction_table_time_offset_s', 5e-4),
        Change(LEARNED_CORRECTION_FILE, 'learned.csv')]


@pytest.mark.parametrize('change', LIVE, ids=lambda c: c.name)
def test_a_locked_controller_refuses_every_live_change_with_the_reason_and_keeps_its_values(
        scenario, change):
    settings, log = _settings(scenario, **{LOCK_LIVE_CHANGES: True, TAU_NEG: 0.009, G_NEG: 0.1379})
    before = dict(settings.values)
    reason = settings.change([Change(TAU_POS, 0.0), change])   # the first, unchanged, passes
    assert reason == (f'{change.name} not changed: this controller was started with '
                      'lock_live_changes:=true (no live change of mode, step, step table, learned '
                      'correction or time offset, whoever asks); restart it to change it')
    assert settings.values == before and settings.controller.mode == 'conventional'
    assert settings.controller.step_injections.to_negative == StepInjection(0.009, 0.1379)
    assert settings.controller.friction_table_time_offset_s == 0.0
    assert settings.controller.step_injection_table is None and log.lines == []
    assert settings.describe().endswith(', live changes locked')


def test_a_locked_controller_takes_a_set_of_the_values_it_holds(scenario):
    # The latched /step_injection it was started on, delivered again: no change, no refusal.
    settings, _ = _settings(scenario, **{LOCK_LIVE_CHANGES: True, TAU_NEG: 0.009, G_NEG: 0.1379})
    assert settings.change([Change(TAU_NEG, 0.009), Change(G_NEG, 0.1379)]) is None
    assert settings.change([Change(G_NEG, 0.13790001)]) is not None


def test_the_step_bound_is_tighter_than_the_current_limit_live_at_start_and_in_tables(
        scenario, tmp_path):
    assert parameter_table(20.0)[STEP_INJECTION_LIMIT].float_range == (0.0, 20.0)
    settings, _ = _settings(scenario, **{STEP_INJECTION_LIMIT: 0.5, TAU_NEG: 0.009, G_NEG: 0.1379})
    assert settings.step_limit_a == 0.5
    assert 'current limit 20 A, |g_s| at most 0.5 A' in settings.describe()
    assert settings.change([Change(G_NEG, 0.5)]) is None                 # the bound itself
    assert settings.change([Change(G_POS, -0.6), Change('mode', 'proposed')]) == (
        f'to_positive: |g_s| = 0.6 A exceeds {STEP_INJECTION_LIMIT} 0.5 A')
    assert settings.controller.mode == 'conventional'
    assert settings.controller.step_injections.to_positive is None
    reason = settings.change([Change(STEP_INJECTION_TABLE_FILE, _table_file(tmp_path, g_s_a=0.7))])
    assert reason.endswith(f'|g_s| = 0.7 A exceeds {STEP_INJECTION_LIMIT} 0.5 A')
    with pytest.raises(NodeConfigError, match=f'parameter to_negative: .* exceeds {STEP_INJECTION_LIMIT}'):
        _settings(scenario, **{STEP_INJECTION_LIMIT: 0.1, TAU_NEG: 0.009, G_NEG: 0.1379})
    with pytest.raises(NodeConfigError, match=f'parameter {STEP_INJECTION_TABLE_FILE}: .*0.14 A'):
        _settings(scenario, **{STEP_INJECTION_LIMIT: 0.1,
                               STEP_INJECTION_TABLE_FILE: _table_file(tmp_path, name='t2.csv')})
    unbounded, _ = _settings(scenario)           # 0: the current limit
    assert unbounded.step_limit_a == 20.0
def test_a_learned_correction_file_set_live_refused_when_bad_and_cleared(scenario, tmp_path):
    settings, log = _settings(scenario)
    good = save_learned_correction(tmp_path / 'good.csv', LearnedCorrection(
        scenario.sample_period_s, to_positive=(0.1, 0.2), to_negative=(0.3, 0.1)))
    assert settings.change([Change(LEARNED_CORRECTION_FILE, str(good))]) is None
    assert settings.controller.learned_correction.to_negative == (0.3, 0.1)
    assert log.texts('info')[-1].startswith(f'learned correction {good}: to_negative 2 samples')
    # Above the current limit, or learned at another period: refused, the last good kept.
    big = save_learned_correction(tmp_path / 'big.csv', LearnedCorrection(
        scenario.sample_period_s, to_positive=(25.0, 0.0)))
    reason = settings.change([Change('mode', 'proposed'), Change(LEARNED_CORRECTION_FILE, str(big))])
    assert reason == (f'{LEARNED_CORRECTION_FILE}: {big}: |current| = 25 A exceeds the current '
                      'limit 20 A')
    slow = save_learned_correction(tmp_path / 'slow.csv', LearnedCorrection(2e-3, (0.1, 0.1)))
    assert 'learned at Ts = 0.002 s' in settings.change([Change(LEARNED_CORRECTION_FILE, str(slow))])
    missing = tmp_path / 'x.csv'
    assert settings.change([Change(LEARNED_CORRECTION_FILE, str(missing))]) == (
        f'{LEARNED_CORRECTION_FILE}: cannot read learned correction {missing}: No such file or '
        'directory')
    assert settings.controller.mode == 'conventional'
    assert settings.controller.learned_correction.to_negative == (0.3, 0.1)
    assert settings.change([Change(LEARNED_CORRECTION_FILE, '')]) is None
    assert settings.controller.learned_correction is None
    assert log.texts('info')[-1] == 'learned correction off'


def test_a_start_learned_correction_file_that_is_bad_ends_the_start_with_its_reason(scenario,
                                                                                    tmp_path):
    bad = tmp_path / 'bad.csv'
    bad.write_text('direction,tau_s,current_a\n+1,0.0,x\n', encoding='utf-8')
    with pytest.raises(NodeConfigError, match=f'parameter {LEARNED_CORRECTION_FILE}: .*not a number'):
        _settings(scenario, **{LEARNED_CORRECTION_FILE: str(bad)})


def test_a_tuned_step_injection_becomes_the_parameters_of_its_direction():
    steps = [TunedStepInjection(-1, StepInjection(0.009, 0.1379)),
             TunedStepInjection(1, StepInjection(0.01, -0.05))]
    assert step_injection_changes(steps) == [(TAU_NEG, 0.009), (G_NEG, 0.1379),
                                             (TAU_POS, 0.01), (G_POS, -0.05)]


# -- supervision ---------------------------------------------------------------------------------

def test_the_first_sample_waits_for_the_subscribers_and_the_step_injection():
    log = Log()
    gate = StartGate(min_command_subscribers=2, min_error_subscribers=1,
                     wait_for_step_injection=True, log=log)
    assert not gate.ready(1, 1) and not gate.ready(2, 0)
    assert log.lines == []                           # the subscribers first, said nothing
    assert not gate.ready(2, 1) and not gate.ready(2, 1)
    assert log.texts('info') == ['waiting for a step injection on /step_injection before '
                                 'answering the first sample']             # said once
    assert gate.ready_but_for_the_plant(1, 1) is False
    gate.applied_step_injection('', None)
    assert gate.ready(2, 1) and gate.ready_but_for_the_plant(1, 1) and not gate.ready(1, 1)
    gate.applied_step_injection('tuner', 1500)
    assert log.texts('info')[1:] == [
        'step injection from the step-injection topic applied before the first sample',
        'step injection from tuner applied after step 1500']


def test_a_gate_closed_for_long_says_once_what_it_waits_for():
    log, now = Log(), [100.0]
    gate = StartGate(2, 1, False, log, clock=lambda: now[0])
    assert not gate.ready(1, 0)                      # the first sample: the wait starts
    now[0] += 4.9
    assert not gate.ready(1, 0) and log.lines == []
    now[0] += 0.2
    assert not gate.ready(1, 1) and not gate.ready(1, 1)
    assert log.texts('warning') == ['not answering the plant\'s samples for 5.1 s: '
                                    'current_command has 1 of 2 matched subscribers, '
                                    'tracking_error 1 of 1']           # said once


def test_without_requirements_the_gate_is_open():
    gate = StartGate(0, 0, False, Log())
    assert gate.ready(0, 0) and gate.ready_but_for_the_plant(0, 0)


def test_a_refused_step_injection_is_one_error_line():
    assert step_injection_refused('', 'tau_s must be >= 0 s, got -1') == (
        'rejected the step injection from topic: tau_s must be >= 0 s, got -1; keeping the last '
        'good values')


def _output(limited=False, stopped=False):
    return ControlOutput(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, limited or stopped, 0.0, 1,
                         stopped)


def test_the_current_limit_is_logged_at_the_first_clip_and_every_thousandth(scenario):
    settings, _ = _settings(scenario)
    log = Log()
    monitor = RunMonitor(settings.controller, 0, log)
    for step in range(2500):
        assert monitor.answered(step, _output(limited=True)) == 'conventional'
    assert log.texts('warning') == [
        f'current limit 20 A clipped the command at step {k} ({n} samples so far)'
        for k, n in ((0, 1), (999, 1000), (1999, 2000))]
    assert monitor.exit_code == 0 and not monitor.done


def test_the_following_error_alarm_is_said_once_and_ends_with_exit_code_4(scenario):
    settings, _ = _settings(scenario)
    controller = settings.controller
    log = Log()
    monitor = RunMonitor(controller, 12, log)
    controller.update(0, 0.0)
    for step in (10, 11, 12):
        out = controller.update(step, 0.5)           # |e| = 0.5 m: far beyond 1 mm
        assert monitor.answered(step, out) == 'stopped'
    assert monitor.exit_code == EXIT_FOLLOWING_ERROR == 4 and monitor.done
    alarm, stopping = log.texts('error')
    assert alarm == controller.following_error_alarm.describe() and 'step 10' in alarm
    assert stopping == 'stopping after step 12 with the following-error alarm latched since step 10'


def test_the_run_ends_at_stop_after_steps_with_exit_code_0(scenario):
    settings, _ = _settings(scenario)
    monitor = RunMonitor(settings.controller, 3, Log())
    monitor.answered(2, _output())
    assert not monitor.done
    monitor.answered(3, _output())
    assert monitor.done and monitor.exit_code == 0


def test_a_controller_without_a_plant_says_so_once_with_the_cause_and_when_one_is_found():
    log = Log()
    wait = PeerWait(100.0, 'on ROS_DOMAIN_ID=7 with ...', log)
    wait.check(104.0, 0)
    assert log.lines == []
    wait.check(105.0, 0)
    wait.check(106.0, 0)
    assert log.texts('warning') == ['no plant discovered in 5.0 s (no node publishes /encoder on '
                                    'ROS_DOMAIN_ID=7 with ...); waiting for one']
    wait.check(107.5, 1)
    assert log.texts('info') == ['plant discovered after 7.5 s (/encoder: 1 publisher(s))']
    assert wait.done
    quiet = PeerWait(0.0, '', Log())
    quiet.check(1.0, 1)
    assert quiet.done and quiet.log.lines == []
