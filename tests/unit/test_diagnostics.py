"""The /diagnostics levels (qg_common.diagnostics): thresholds, a lost peer, recovery."""

import pytest

from qg_common.diagnostics import (
    DIAGNOSTICS_PARAMETERS,
    ERROR,
    OK,
    WARN,
    HealthMonitor,
    HealthThresholds,
    LoopCounts,
    LoopView,
)

RUNNING = LoopView('active', peers=1, expecting=True)
T = HealthThresholds(warn_missed_deadlines_per_s=2.0, error_missed_deadlines_per_s=50.0,
                     warn_late_commands_per_s=2.0, error_late_commands_per_s=50.0,
                     warn_following_error_m=1e-4, warn_saturated_fraction=0.5,
                     peer_timeout_s=0.3)


def monitor(counts: LoopCounts) -> HealthMonitor:
    counts.heard(0.0)
    return HealthMonitor(T, counts, now_s=0.0)


def test_the_thresholds_are_the_parameters_defaults():
    values = {spec.name: spec.default for spec in DIAGNOSTICS_PARAMETERS}
    assert HealthThresholds.from_parameters(values) == HealthThresholds()


@pytest.mark.parametrize('missed, level', [(0, OK), (1, OK), (2, WARN), (49, WARN), (50, ERROR)])
def test_missed_deadlines_per_second_against_the_thresholds(missed, level):
    counts = LoopCounts()
    health = monitor(counts)
    counts.missed_deadlines = missed * 2          # over a window of 2 s
    counts.heard(2.0)
    report = health.report(RUNNING, 2.0)
    assert report.level == level
    assert dict(report.values)['missed deadlines per s'] == f'{missed:.3g}'


def test_a_level_recovers_at_the_first_clean_window():
    counts = LoopCounts()
    health = monitor(counts)
    counts.late_commands = 100
    counts.heard(1.0)
    assert health.report(RUNNING, 1.0).level == ERROR
    counts.heard(2.0)
    assert health.report(RUNNING, 2.0).level == OK


def test_a_silent_peer_is_an_error_until_it_is_heard_again_and_only_while_expected():
    counts = LoopCounts()
    health = monitor(counts)
    assert health.report(RUNNING, T.peer_timeout_s * 0.9, window_end=False).level == OK
    report = health.report(RUNNING, T.peer_timeout_s * 1.1, window_end=False)
    assert report.level == ERROR and 'silent' in report.message
    idle = LoopView('inactive', peers=1, expecting=False)
    assert health.report(idle, 5.0).level == OK
    assert health.report(LoopView('active', peers=0, expecting=True), 5.0).level == ERROR
    counts.heard(5.0)
    assert health.report(RUNNING, 5.1).level == OK


def test_following_error_and_saturation_warn_over_their_window_only():
    counts = LoopCounts()
    health = monitor(counts)
    for k in range(10):
        counts.answered(error_m=-2e-4 if k == 3 else 1e-5, saturated=k < 5)
    counts.heard(1.0)
    report = health.report(RUNNING, 1.0)
    assert report.level == WARN
    assert dict(report.values)['following error max [m]'] == f'{2e-4:.6g}'
    assert dict(report.values)['saturated fraction'] == '0.5'
    counts.answered(error_m=1e-5, saturated=False)
    counts.heard(2.0)
    assert health.report(RUNNING, 2.0).level == OK


def test_a_fault_is_an_error_with_its_line():
    counts = LoopCounts()
    health = monitor(counts)
    report = health.report(LoopView('active', 1, True, fault='following-error alarm'), 0.1)
    assert (report.level, report.message) == (ERROR, 'following-error alarm')
