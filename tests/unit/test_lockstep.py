"""The plant's rules of the loop (qg_plant_sim.lockstep): which commands it applies, and what the
watchdog does on a clock the test sets (no sleeping); expectations written out by hand."""

import math

import pytest

from qg_plant_sim.lockstep import (
    EXIT_CONTROLLER_LOST,
    AxisBarrier,
    CommandDecision,
    CommandGate,
    SubscriberCount,
    Watchdog,
    WatchdogAction,
    start_line,
    subscribers_ready,
)

# -- commands ---------------------------------------------------------------------------------


def gate_at_100(realtime=False):
    """A gate that applied the command 1.5 A of step 99 (the plant is now at step 100)."""
    gate = CommandGate(realtime)
    assert gate.offer(99, 1.5, at_step=99).accepted
    return gate


def test_a_new_gate_holds_zero_and_no_command():
    gate = CommandGate(realtime=False)
    assert (gate.held_current_a, gate.latest_command_step) == (0.0, -1)
    assert not gate.has_command_for(0)


@pytest.mark.parametrize('realtime', [False, True])
def test_the_command_of_the_current_step_is_applied_and_held(realtime):
    gate = gate_at_100(realtime)
    assert gate.offer(100, -2.25, at_step=100) == CommandDecision(True)
    assert (gate.held_current_a, gate.latest_command_step) == (-2.25, 100)
    assert gate.has_command_for(100) and not gate.has_command_for(101)


@pytest.mark.parametrize('bad, shown', [(math.nan, 'nan'), (math.inf, 'inf'), (-math.inf, '-inf')])
def test_a_non_finite_current_is_dropped_and_the_held_one_stays(bad, shown):
    gate = gate_at_100()
    assert gate.offer(100, bad, at_step=100) == CommandDecision(
        False, 'non-finite', f'dropped a non-finite current command for step 100 ({shown} A) '
        'while at step 100')
    assert (gate.held_current_a, gate.latest_command_step) == (1.5, 99)


def test_a_non_finite_current_is_judged_before_its_step():
    assert CommandGate(False).offer(7, math.nan, at_step=3).kind == 'non-finite'


@pytest.mark.parametrize('realtime', [False, True])
def test_a_command_for_a_future_step_is_dropped(realtime):
    gate = gate_at_100(realtime)
    assert gate.offer(101, 1.0, at_step=100) == CommandDecision(
        False, 'future', 'dropped a command for step 101 while at step 100 (a step the plant '
        'has not sampled yet)')
    assert gate.held_current_a == 1.5


def test_lockstep_the_last_command_again_is_a_repeat_at_debug():
    assert gate_at_100().offer(99, 1.5, at_step=100) == CommandDecision(
        False, 'repeated', 'dropped a repeated command for step 99 while at step 100',
        level='debug')


@pytest.mark.parametrize('step, current', [(99, 7.0), (98, 1.5), (0, 0.0)])
def test_lockstep_any_other_old_command_is_dropped_as_old(step, current):
    gate = gate_at_100()
    assert gate.offer(step, current, at_step=100) == CommandDecision(
        False, 'old', f'dropped a command for step {step} while at step 100 (a step already done; '
        'a second controller?)')
    assert (gate.held_current_a, gate.latest_command_step) == (1.5, 99)


@pytest.mark.parametrize('step, current', [(99, 1.5), (99, 7.0), (50, 0.0)])
def test_realtime_an_old_command_is_late_at_debug(step, current):
    assert gate_at_100(realtime=True).offer(step, current, at_step=100) == CommandDecision(
        False, 'late', f'dropped a late command for step {step} while at step 100', level='debug')


def test_realtime_a_second_command_for_the_step_replaces_the_first():
    gate = CommandGate(realtime=True)
    assert gate.offer(5, 1.0, at_step=5).accepted and gate.offer(5, 2.0, at_step=5).accepted
    assert gate.held_current_a == 2.0


# -- start ------------------------------------------------------------------------------------

COUNTS = [SubscriberCount('/encoder', 2, 2), SubscriberCount('/clock', 0, 0),
          SubscriberCount('/plant/diagnostics', 1, 0)]


def test_subscribers_ready_needs_every_topic_at_its_count():
    assert subscribers_ready(COUNTS)
    assert not subscribers_ready(COUNTS[:1] + [SubscriberCount('/clock', 0, 1)])
    assert subscribers_ready([])


def test_start_line_names_every_topic_and_the_step():
    assert start_line(COUNTS, 0) == ('subscribers matched: /encoder 2, /clock 0, '
                                     '/plant/diagnostics 1; starting at step 0')


# -- watchdog ---------------------------------------------------------------------------------

NOTHING, RESEND = WatchdogAction(), WatchdogAction(resend=True)


def started_watchdog(on_loss='wait', timeout=2.0, at=10.0):
    watchdog = Watchdog(timeout, on_loss, now_s=0.0)
    watchdog.restart(at)
    return watchdog


def test_the_sample_is_resent_after_half_a_second_without_a_command():
    watchdog = started_watchdog()
    assert [watchdog.check(t, 7, started=True) for t in (10.2, 10.4, 10.5, 10.6, 11.8)] == \
        [NOTHING, NOTHING, NOTHING, RESEND, RESEND]


def test_a_command_restarts_the_wait():
    watchdog = started_watchdog()
    assert watchdog.progress(10.9, 7) is None
    assert watchdog.check(11.3, 8, started=True) == NOTHING
    assert watchdog.check(11.5, 8, started=True) == RESEND
    assert watchdog.check(12.8, 8, started=True) == RESEND      # 1.9 s: not lost yet


def test_lost_controller_reported_once_then_the_sample_resent_until_it_is_back():
    watchdog = started_watchdog()
    assert watchdog.check(12.0, 7, started=True) == WatchdogAction(
        resend=True, error='no current command for step 7 in 2.0 s: controller lost; waiting '
        'for a new one')
    assert [watchdog.check(t, 7, started=True) for t in (12.2, 30.0)] == [RESEND, RESEND]
    assert watchdog.progress(33.0, 7) == 'commands resumed at step 7 after 23.0 s'
    assert watchdog.progress(33.3, 8) is None               # said once
    assert watchdog.check(33.5, 9, started=True) == NOTHING


def test_lost_controller_with_exit_reports_and_exits_with_code_3():
    watchdog = started_watchdog(on_loss='exit', timeout=5.0)
    assert watchdog.check(14.9, 7, started=True) == RESEND
    assert watchdog.check(15.04, 7, started=True) == WatchdogAction(
        error='no current command for step 7 in 5.0 s: controller lost; exiting',
        exit_code=EXIT_CONTROLLER_LOST)
    assert EXIT_CONTROLLER_LOST == 3


def test_before_the_start_nothing_is_resent_and_the_missing_subscribers_are_named():
    watchdog = Watchdog(1.0, 'wait', now_s=100.0)
    missing = [SubscriberCount('/encoder', 1, 2), SubscriberCount('/clock', 0, 0)]
    assert watchdog.check(100.8, 0, started=False, subscribers=missing) == NOTHING
    assert watchdog.check(101.0, 0, started=False, subscribers=missing) == WatchdogAction(
        error='not every required subscriber matched (/encoder 1 of 2, /clock 0 of 0) in 1.0 s: '
        'controller lost; waiting for a new one')
    assert watchdog.check(101.2, 0, started=False, subscribers=missing) == NOTHING


def test_before_the_start_with_exit_exits():
    watchdog = Watchdog(1.0, 'exit', now_s=0.0)
    action = watchdog.check(1.0, 0, started=False, subscribers=[SubscriberCount('/encoder', 0, 1)])
    assert action.exit_code == EXIT_CONTROLLER_LOST and not action.resend
    assert action.error.startswith('not every required subscriber matched (/encoder 0 of 1) in 1.0 s')


def test_a_late_start_is_no_lost_controller():
    watchdog = Watchdog(1.0, 'wait', now_s=0.0)
    assert watchdog.check(1.5, 0, started=False).error is not None
    watchdog.restart(2.0)
    assert watchdog.check(2.2, 0, started=True) == NOTHING
    assert watchdog.progress(2.3, 0) is None                 # no 'commands resumed' line


def test_an_unknown_loss_policy_is_refused():
    with pytest.raises(ValueError, match='on_controller_loss'):
        Watchdog(1.0, 'retry', now_s=0.0)


# -- two axes of one machine ------------------------------------------------------------------

def test_without_another_axis_the_barrier_allows_every_step():
    barrier = AxisBarrier(enabled=False)
    assert barrier.allows(0) and barrier.allows(10**9)


def test_a_period_runs_only_once_the_other_axis_sampled_its_step():
    barrier = AxisBarrier(enabled=True)
    assert not barrier.allows(0)                      # the other plant has not started yet
    barrier.offer(0)
    assert barrier.allows(0) and not barrier.allows(1)
    barrier.offer(2)                                  # samples in between may be overtaken
    assert barrier.allows(2) and not barrier.allows(3)
    barrier.offer(1)                                  # a re-sent, older sample: no step back
    assert barrier.sampled == 2 and barrier.allows(2)


def test_loop_warm_up_counts_commands_in_a_row_within_a_period():
    from qg_plant_sim.lockstep import LoopWarmUp
    warm_up = LoopWarmUp(3, 1e-3)
    for round_trip_s in (0.4e-3, 0.9e-3, 1.2e-3, 0.5e-3, 1e-3):   # the slow one starts over
        warm_up.answered(round_trip_s)
        assert not warm_up.warm
    assert warm_up.in_a_row == 2
    assert warm_up.line(40).startswith('deadlines from step 40 without a warm loop: 2 commands')
    warm_up.answered(0.2e-3)
    assert warm_up.warm
    assert warm_up.line(41) == ('deadlines from step 41: the last 3 commands each came within '
                                '1 ms of their sample')
    assert LoopWarmUp(0, 1e-3).warm          # realtime_warmup_steps 0: deadlines at once


# -- what the silence is, as far as discovery tells -------------------------------------------

def test_a_plant_that_never_discovered_a_controller_says_so_with_the_likely_cause():
    watchdog = started_watchdog()
    watchdog.hint = 'on ROS_DOMAIN_ID=7 with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: ...'
    assert watchdog.check(12.0, 0, started=True, peers=0).error == (
        'no current command for step 0 in 2.0 s: no controller discovered (no node publishes '
        '/current_command on ROS_DOMAIN_ID=7 with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: ...); '
        'waiting for a new one')
    before = Watchdog(1.0, 'exit', now_s=100.0)
    missing = [SubscriberCount('/encoder', 0, 1)]
    assert before.check(101.0, 0, started=False, subscribers=missing, peers=0).error.startswith(
        'not every required subscriber matched (/encoder 0 of 1) in 1.0 s: no controller '
        'discovered (no node publishes /current_command); exiting')


def test_a_controller_that_left_the_graph_is_lost_and_said_so():
    watchdog = started_watchdog()
    assert watchdog.check(10.6, 7, started=True, peers=1) == RESEND
    assert watchdog.check(12.0, 7, started=True, peers=0).error == (
        'no current command for step 7 in 2.0 s: controller lost; waiting for a new one (its '
        '/current_command publisher left the graph: stopped, or the link to its host is down)')
    still_there = started_watchdog()
    assert still_there.progress(10.0, 6) is None             # a command: a controller was there
    assert still_there.check(12.1, 7, started=True, peers=1).error == (
        'no current command for step 7 in 2.1 s: controller lost; waiting for a new one')


def test_the_discovery_hint_names_the_settings_and_the_likely_causes():
    from qg_common.graph_guard import discovery_hint
    local = discovery_hint({'ROS_DOMAIN_ID': '7', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    assert local == ('on ROS_DOMAIN_ID=7 with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: LOCALHOST '
                     'finds nodes of this host only: for one on another host set SUBNET or '
                     'ROS_STATIC_PEERS=<its address> on both hosts; is it running, on the same '
                     'ROS_DOMAIN_ID?; a firewall must let UDP 9150-9399 and multicast 239.255.0.1 '
                     'through')
    subnet = discovery_hint({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                             'ROS_STATIC_PEERS': '10.200.0.1'})
    assert subnet.startswith('on ROS_DOMAIN_ID=0 with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, '
                             'ROS_STATIC_PEERS=10.200.0.1: is it running')
    assert 'LOCALHOST finds' not in subnet and 'UDP 7400-7649' in subnet
    assert 'unset (SUBNET)' in discovery_hint({})
