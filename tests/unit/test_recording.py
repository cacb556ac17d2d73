"""The recorder's ROS-free core: stamps and steps read from CDR bytes, counts, gaps, the bag it writes,
and the session's decisions: polling in turns, the stop rules, the final drain, the exit codes."""

from __future__ import annotations

import pytest
from test_bag import tracking_error

from qg_recording.bag import read_tracking_error
from qg_recording.bag_recorder import (
    DEFAULT_TOPICS,
    BagRecorder,
    RecordingError,
    TopicSpec,
    TopicStats,
    cdr_header_step,
    cdr_layout,
    cdr_stamp_ns,
    parse_topics,
)
from qg_recording.bag_types import (
    CLOCK_TYPE,
    CURRENT_COMMAND_TYPE,
    ENCODER_SAMPLE_TYPE,
    PLANT_DIAGNOSTICS_TYPE,
    STEP_INJECTION_SET_TYPE,
    TRACKING_ERROR_TYPE,
    qg_typestore,
)
from qg_recording.recording_session import (
    BATCH_LIMIT,
    DRAIN_LIMIT_S,
    EXIT_FOREIGN_PUBLISHER,
    EXIT_WRITE_FAILED,
    PUBLISHER_CHECK_S,
    TAKE_ROUND,
    RecordingSession,
    StopRules,
    catch_up_target,
)

TS = qg_typestore()


def header(sec: int, nanosec: int, frame_id: str):
    return TS.types['std_msgs/msg/Header'](
        stamp=TS.types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id=frame_id)


def stepped(msgtype: str, step: int, frame_id: str, sec: int = 3, nanosec: int = 4_000_000):
    h = header(sec, nanosec, frame_id)
    if msgtype == ENCODER_SAMPLE_TYPE:
        return TS.types[msgtype](header=h, step=step, position_counts=-5, position_m=-5e-9, resolution_m=1e-9)
    if msgtype == CURRENT_COMMAND_TYPE:
        return TS.types[msgtype](header=h, step=step, current_a=1.5)
    if msgtype == PLANT_DIAGNOSTICS_TYPE:
        import numpy as np
        return TS.types[msgtype](header=h, step=step, substep_period_s=1e-5, current_a=0.0,
                                 friction_torque_nm=np.arange(100, dtype=np.float64), position_m=0.0,
                                 velocity_mps=0.0, torque_constant_nm_per_a=0.1, missed_deadlines=0)
    msg = tracking_error(step)
    msg.header = h
    return msg


@pytest.mark.parametrize('msgtype', [TRACKING_ERROR_TYPE, ENCODER_SAMPLE_TYPE, CURRENT_COMMAND_TYPE,
                                     PLANT_DIAGNOSTICS_TYPE])
@pytest.mark.parametrize('frame_id', ['', 'x', 'x_axis', 'abcdefgh', 'a' * 13])
@pytest.mark.parametrize('little_endian', [True, False])
def test_stamp_and_step_from_cdr(msgtype, frame_id, little_endian):
    step = 2**40 + 17
    raw = bytes(TS.serialize_cdr(stepped(msgtype, step, frame_id), msgtype, little_endian=little_endian))
    assert cdr_layout(TS, msgtype).has_step
    assert cdr_header_step(raw) == step
    assert cdr_stamp_ns(raw) == 3_004_000_000


def test_clock_stamp_and_layouts():
    clock = TS.types[CLOCK_TYPE](clock=TS.types['builtin_interfaces/msg/Time'](sec=12, nanosec=34))
    raw = bytes(TS.serialize_cdr(clock, CLOCK_TYPE))
    assert cdr_stamp_ns(raw) == 12_000_000_034
    layout = cdr_layout(TS, CLOCK_TYPE)
    assert layout.stamped and not layout.has_step
    layout = cdr_layout(TS, STEP_INJECTION_SET_TYPE)
    assert layout.stamped and not layout.has_step
    assert not cdr_layout(TS, 'std_msgs/msg/String').stamped
    assert cdr_stamp_ns(b'\x00\x01') is None and cdr_header_step(b'\x00\x01\x00\x00') is None


def test_topic_stats_gaps_and_repeats():
    stats = TopicStats('/encoder', has_step=True)
    for step in [10, 11, 12, 12, 15, 16]:
        stats.add(step)
    assert (stats.count, stats.published, stats.missing, stats.repeated) == (6, 7, 2, 1)
    assert stats.summary() == '/encoder: recorded 6 of 7 published (steps 10..16, 2 missing, 1 repeated)'
    clock = TopicStats('/clock', has_step=False)
    clock.add(None)
    assert clock.summary() == '/clock: recorded 1 message'


def test_parse_topics():
    assert parse_topics(['/tracking_error', '/step_injection']) == [DEFAULT_TOPICS[0], DEFAULT_TOPICS[4]]
    assert parse_topics(['/chatter:std_msgs/String']) == [TopicSpec('/chatter', 'std_msgs/msg/String')]
    for bad in (['/unknown'], ['relative'], [], ['/encoder', '/encoder'], ['/x:nonsense'],
                ['/a//b:std_msgs/String'], ['/1abc:std_msgs/String']):
        with pytest.raises(RecordingError) as info:
            parse_topics(bad)
        assert '\n' not in str(info.value)


def test_recorder_writes_a_complete_bag(tmp_path):
    offered = []
    bag = BagRecorder(tmp_path / 'bag', DEFAULT_TOPICS,
                      offered_qos=lambda topic: offered.append(topic) or (), clock_ns=lambda: 123)
    injection = TS.types[STEP_INJECTION_SET_TYPE](header=header(0, 0, ''), injections=[], source='manual')
    bag.write('/step_injection', bytes(TS.serialize_cdr(injection, STEP_INJECTION_SET_TYPE)))
    for k in list(range(0, 100)) + list(range(103, 200)):
        bag.write('/tracking_error', bytes(TS.serialize_cdr(tracking_error(k), TRACKING_ERROR_TYPE)))
    summary = bag.close()
    assert summary is bag.close()                              # idempotent
    # asked once per topic: at its first message, or at the end for topics without any
    assert offered[:2] == ['/step_injection', '/tracking_error']
    assert sorted(offered) == sorted(spec.name for spec in DEFAULT_TOPICS)
    lines = summary.lines()
    assert lines[0] == '/tracking_error: recorded 197 of 200 published (steps 0..199, 3 missing)'
    assert '/step_injection: recorded 1 message' in lines
    assert lines[-1].endswith('198 messages on 6 topics, 3 missing')
    trace = read_tracking_error(tmp_path / 'bag')
    assert trace.step.tolist() == list(range(0, 100)) + list(range(103, 200))
    text = (tmp_path / 'bag' / 'metadata.yaml').read_text()
    assert 'version: 9' in text and 'storage_identifier: mcap' in text
    assert text.count('name: /') == 6                          # topics without messages are listed too
    with pytest.raises(RecordingError):
        bag.write('/tracking_error', b'')


def _bag_stamps(path):
    from rosbags.highlevel import AnyReader
    with AnyReader([path]) as reader:
        return [(c.topic, t) for c, t, _ in reader.messages()]


def test_recorder_stamps_messages_without_header_on_the_bag_clock(tmp_path):
    """One clock per bag: an unstamped message before the first stamp is written at the bag's
    start, one after at the latest stamp; the receive time (777) never enters the bag."""
    bag = BagRecorder(tmp_path / 'bag', parse_topics(['/tracking_error', '/chatter:std_msgs/msg/String']),
                      clock_ns=lambda: 777)
    chatter = bytes(TS.serialize_cdr(TS.types['std_msgs/msg/String'](data='hi'), 'std_msgs/msg/String'))
    bag.write('/chatter', chatter)                                   # before any stamp: held
    bag.write('/tracking_error', bytes(TS.serialize_cdr(tracking_error(2500), TRACKING_ERROR_TYPE)))
    bag.write('/chatter', chatter)                                   # after: the latest stamp
    bag.write('/tracking_error', bytes(TS.serialize_cdr(tracking_error(2501), TRACKING_ERROR_TYPE)))
    bag.close()
    assert _bag_stamps(tmp_path / 'bag') == [
        ('/chatter', 2_500_000_000), ('/tracking_error', 2_500_000_000),
        ('/chatter', 2_500_000_000), ('/tracking_error', 2_501_000_000)]


def test_latched_message_on_another_clock_is_written_at_the_bags_start(tmp_path):
    """The tuner's /step_injection is stamped with the wall clock (1.797e9 s); the graph runs on
    simulated time from 0: the latched message published before the run is written at the bag's
    start, one that arrives during the run at the bag's current time, and the summary says so."""
    bag = BagRecorder(tmp_path / 'bag', DEFAULT_TOPICS, clock_ns=lambda: 1_797_000_000_000_000_000)
    wall = header(1_797_000_000, 5, '')
    injection = bytes(TS.serialize_cdr(TS.types[STEP_INJECTION_SET_TYPE](
        header=wall, injections=[], source='tuner'), STEP_INJECTION_SET_TYPE))
    bag.write('/step_injection', injection)                          # latched, before the run
    for k in range(0, 50):
        bag.write('/tracking_error', bytes(TS.serialize_cdr(tracking_error(k), TRACKING_ERROR_TYPE)))
    bag.write('/step_injection', injection)                          # again, during the run
    bag.write('/tracking_error', bytes(TS.serialize_cdr(tracking_error(50), TRACKING_ERROR_TYPE)))
    summary = bag.close()
    stamps = _bag_stamps(tmp_path / 'bag')
    assert max(t for _, t in stamps) == 50_000_000 and min(t for _, t in stamps) == 0
    injections = [t for topic, t in stamps if topic == '/step_injection']
    assert injections == [0, 49_000_000]
    line = next(line for line in summary.lines() if line.startswith('/step_injection'))
    assert '2 stamped on another clock' in line and '1.797e+09 s' in line


def test_a_bag_without_stamps_uses_the_receive_time_for_everything(tmp_path):
    times = iter(range(1000, 10**6, 1000))
    bag = BagRecorder(tmp_path / 'bag', parse_topics(['/chatter:std_msgs/msg/String']),
                      clock_ns=lambda: next(times))
    chatter = bytes(TS.serialize_cdr(TS.types['std_msgs/msg/String'](data='hi'), 'std_msgs/msg/String'))
    for _ in range(3):
        bag.write('/chatter', chatter)
    bag.close()
    assert [t for _, t in _bag_stamps(tmp_path / 'bag')] == [1000, 2000, 3000]


def test_a_stamped_streamed_topic_on_another_clock_is_not_mixed_in(tmp_path):
    bag = BagRecorder(tmp_path / 'bag', parse_topics(['/tracking_error', '/encoder']))
    bag.write('/tracking_error', bytes(TS.serialize_cdr(tracking_error(10), TRACKING_ERROR_TYPE)))
    wall = TS.types[ENCODER_SAMPLE_TYPE](header=header(1_797_000_000, 0, ''), step=3,
                                          position_counts=0, position_m=0.0, resolution_m=1e-9)
    bag.write('/encoder', bytes(TS.serialize_cdr(wall, ENCODER_SAMPLE_TYPE)))
    bag.close()
    assert _bag_stamps(tmp_path / 'bag') == [('/tracking_error', 10_000_000), ('/encoder', 10_000_000)]


def test_output_must_not_exist(tmp_path):
    (tmp_path / 'bag').mkdir()
    with pytest.raises(RecordingError) as info:
        BagRecorder(tmp_path / 'bag', DEFAULT_TOPICS)
    assert 'exists already' in str(info.value) and '\n' not in str(info.value)


# -- the recording session: what the recorder node decides, without ROS --------------------------

class FakeReaders:
    """The recorder's readers: a queue of CDR messages and a publisher count per topic."""

    def __init__(self, queues, publishers=None, nodes=None):
        self.queues = {topic: list(raws) for topic, raws in queues.items()}
        self.publishers = dict(publishers or {})
        self.nodes = dict(nodes or {})
        self.taken = []                    # the topics in the order they were taken from

    def take(self, topic):
        if not self.queues.get(topic):
            return None
        self.taken.append(topic)
        return self.queues[topic].pop(0)

    def publisher_count(self, topic):
        return self.publishers.get(topic, 1)

    def publisher_nodes(self, topic):
        return self.nodes.get(topic, [])


class FakeClock:
    """Monotonic time [s] that moves only when told or slept; ``on_sleep`` runs at each sleep."""

    def __init__(self):
        self.now_s = 100.0
        self.on_sleep = None

    def __call__(self):
        return self.now_s

    def sleep(self, seconds):
        self.now_s += seconds
        if self.on_sleep is not None:
            self.on_sleep()


class Lines:
    """The session's log: (level, line) in the order logged."""

    def __init__(self):
        self.lines = []
        for level in ('debug', 'info', 'error'):
            setattr(self, level, lambda message, level=level: self.lines.append((level, message)))

    def of(self, level):
        return [text for at, text in self.lines if at == level]


def errors_raw(steps):
    return [bytes(TS.serialize_cdr(tracking_error(k), TRACKING_ERROR_TYPE)) for k in steps]


def encoder_raw(steps):
    return [bytes(TS.serialize_cdr(stepped(ENCODER_SAMPLE_TYPE, k, '', sec=k // 1000,
                                           nanosec=(k % 1000) * 1_000_000), ENCODER_SAMPLE_TYPE))
            for k in steps]


def clock_raw(steps):
    return [bytes(TS.serialize_cdr(TS.types[CLOCK_TYPE](clock=TS.types['builtin_interfaces/msg/Time'](
        sec=k // 1000, nanosec=(k % 1000) * 1_000_000)), CLOCK_TYPE)) for k in steps]


def session_of(tmp_path, readers, topics=('/tracking_error', '/encoder'), rules=None):
    clock, log = FakeClock(), Lines()
    bag = BagRecorder(tmp_path / 'bag', parse_topics(list(topics)))
    session = RecordingSession(bag, readers, rules or StopRules(), log, monotonic=clock, sleep=clock.sleep)
    return session, clock, log


def test_topics_take_turns_a_round_each_up_to_the_batch_limit(tmp_path):
    readers = FakeReaders({'/tracking_error': errors_raw(range(300)), '/encoder': encoder_raw(range(100))})
    session, _, _ = session_of(tmp_path, readers)
    limit = 2 * TAKE_ROUND + 40
    assert session.take_waiting(limit) == limit
    assert readers.taken == (['/tracking_error'] * TAKE_ROUND + ['/encoder'] * TAKE_ROUND
                             + ['/tracking_error'] * 40)
    readers.taken.clear()
    session.poll()                              # everything left: well below BATCH_LIMIT
    assert readers.taken == (['/tracking_error'] * TAKE_ROUND + ['/encoder'] * (100 - TAKE_ROUND)
                             + ['/tracking_error'] * (300 - 40 - 2 * TAKE_ROUND))
    assert session.bag.message_count == 400 and BATCH_LIMIT > 400
    session.close()
    assert read_tracking_error(tmp_path / 'bag').step.tolist() == list(range(300))


def test_a_failed_write_stops_the_recording_with_exit_code_1(tmp_path):
    readers = FakeReaders({'/tracking_error': errors_raw(range(10))})
    session, _, log = session_of(tmp_path, readers, topics=('/tracking_error',))
    written = []

    def full_disk(topic, raw):
        if len(written) == 3:
            raise OSError(28, 'No space left on device')
        written.append(raw)
    session.bag.write = full_disk
    assert session.take_waiting(BATCH_LIMIT) == 3
    assert session.failed and session.done and session.exit_code == EXIT_WRITE_FAILED
    (line,) = log.of('error')
    assert line == (f'cannot write to {tmp_path / "bag"}: No space left on device: '
                    f'{tmp_path / "bag"}; stopping')
    session.poll()
    session.receive('/tracking_error', b'')
    assert len(readers.queues['/tracking_error']) == 6 and len(written) == 3


def test_stop_after_messages_and_duration(tmp_path):
    readers = FakeReaders({'/tracking_error': errors_raw(range(10))})
    session, clock, _ = session_of(tmp_path, readers, rules=StopRules(stop_after_messages=10))
    session.take_waiting(9)
    assert not session.done
    session.take_waiting(9)
    assert session.done and session.exit_code == 0
    timed, clock, _ = session_of(tmp_path / 'timed', FakeReaders({}), rules=StopRules(duration_s=2.5))
    clock.now_s += 2.4
    assert not timed.done
    clock.now_s += 0.1
    assert timed.done and timed.exit_code == 0
    session.request_stop()
    assert session.stop_requested and session.done


def test_idle_timeout_once_every_streamed_publisher_left(tmp_path):
    injection = bytes(TS.serialize_cdr(TS.types[STEP_INJECTION_SET_TYPE](
        header=header(0, 0, ''), injections=[], source='manual'), STEP_INJECTION_SET_TYPE))
    readers = FakeReaders({'/step_injection': [injection]},
                          publishers={'/tracking_error': 1, '/step_injection': 1})
    session, clock, _ = session_of(tmp_path, readers, topics=('/tracking_error', '/step_injection'),
                                   rules=StopRules(idle_timeout_s=2.0))
    session.poll()
    readers.publishers['/tracking_error'] = 0
    clock.now_s += 10.0
    assert not session.done                     # a latched message is not the graph running
    readers.queues['/tracking_error'] = errors_raw([0])
    readers.publishers['/tracking_error'] = 1
    session.poll()
    clock.now_s += 2.0
    assert not session.done                     # quiet, but its publisher is still there
    readers.publishers['/tracking_error'] = 0   # the latched publisher stays: not waited for
    assert session.done and session.exit_code == 0


def test_a_second_publisher_on_a_streamed_topic_stops_with_exit_code_3(tmp_path):
    readers = FakeReaders({}, publishers={'/encoder': 2},
                          nodes={'/encoder': ['/plant', '/other/plant', '/plant']})
    session, clock, log = session_of(tmp_path, readers)
    assert not session.done                     # looked at once a second, from the start
    clock.now_s += PUBLISHER_CHECK_S
    assert session.done and session.failed and session.exit_code == EXIT_FOREIGN_PUBLISHER
    (line,) = log.of('error')
    assert line.startswith('2 publishers on /encoder (/other/plant, /plant): another graph')
    latched = FakeReaders({}, publishers={'/step_injection': 3})
    session, clock, log = session_of(tmp_path / 'latched', latched,
                                     topics=('/tracking_error', '/step_injection'))
    clock.now_s += PUBLISHER_CHECK_S
    assert not session.done and log.of('error') == []


def test_close_drains_the_queues_and_logs_the_summary(tmp_path):
    readers = FakeReaders({'/tracking_error': errors_raw(range(50)), '/encoder': encoder_raw(range(50))})
    session, _, log = session_of(tmp_path, readers)
    session.take_waiting(30)
    summary = session.close()
    assert session.close() is None and session.closed           # idempotent
    assert summary.message_count == 100 and session.exit_code == 0
    lines = log.of('info')
    assert lines[0] == '70 messages taken from the queues at the end'
    assert lines[1:] == summary.lines()
    assert '/encoder: recorded 50 of 50 published (steps 0..49, 0 missing)' in lines


def test_close_waits_for_a_lagging_topic_while_its_publisher_is_there(tmp_path):
    readers = FakeReaders({'/tracking_error': errors_raw(range(100)), '/encoder': encoder_raw(range(60)),
                           '/clock': clock_raw(range(90))})
    session, clock, _ = session_of(tmp_path, readers, topics=('/tracking_error', '/encoder', '/clock'))
    session.poll()
    assert catch_up_target([session.bag.stats(t) for t in ('/tracking_error', '/encoder', '/clock')]) == {
        '/tracking_error': (99, None), '/encoder': (99, None), '/clock': (None, 99_000_000)}
    resent = {'/encoder': encoder_raw(range(60, 100)), '/clock': clock_raw(range(90, 100))}

    def resend():                                # the reliable writers re-send after a while
        if clock.now_s >= 100.05:
            for topic, raws in resent.items():
                readers.queues[topic].extend(raws)
            resent.clear()
    clock.on_sleep = resend
    summary = session.close()
    assert {t.topic: t.count for t in summary.topics} == {'/tracking_error': 100, '/encoder': 100,
                                                         '/clock': 100}
    assert clock.now_s < 100.0 + DRAIN_LIMIT_S


def test_the_end_of_an_episode_is_waited_for_topic_by_topic(tmp_path):
    # Every topic alike at step 59 when the close comes: no topic lags the others, but the
    # episode's plant ran to step 60 (its last sample) and its controller answered 0 .. 59.
    readers = FakeReaders({'/tracking_error': errors_raw(range(60)), '/encoder': encoder_raw(range(60)),
                           '/clock': clock_raw(range(60))})
    session, clock, _ = session_of(tmp_path, readers, topics=('/tracking_error', '/encoder', '/clock'))
    session.poll()
    target = session.target_at({'/tracking_error': 59, '/encoder': 60, '/clock': 60, '/other': 3})
    assert target == {'/tracking_error': (59, None), '/encoder': (60, None),
                      '/clock': (None, 60_000_000)}            # a topic not recorded left out
    late = {'/encoder': encoder_raw([60]), '/clock': clock_raw([60])}

    def resend():
        if clock.now_s >= 100.05:
            for topic, raws in late.items():
                readers.queues[topic].extend(raws)
            late.clear()
    clock.on_sleep = resend
    summary = session.close(target=target)
    assert {t.topic: t.count for t in summary.topics} == {'/tracking_error': 60, '/encoder': 61,
                                                         '/clock': 61}
    assert clock.now_s < 100.0 + DRAIN_LIMIT_S


def test_close_waits_no_longer_than_the_drain_limit_nor_for_publishers_gone(tmp_path):
    readers = FakeReaders({'/tracking_error': errors_raw(range(100)), '/encoder': encoder_raw(range(60))})
    session, clock, _ = session_of(tmp_path, readers)
    session.poll()
    session.close()
    assert clock.now_s == pytest.approx(100.0 + DRAIN_LIMIT_S, abs=0.02)
    gone = FakeReaders({'/tracking_error': errors_raw(range(100)), '/encoder': encoder_raw(range(60))},
                       publishers={'/encoder': 0})
    session, clock, _ = session_of(tmp_path / 'gone', gone)
    session.poll()
    session.close()
    assert clock.now_s == 100.0
    composed = FakeReaders({'/tracking_error': errors_raw(range(100)), '/encoder': encoder_raw(range(60))})
    session, clock, _ = session_of(tmp_path / 'composed', composed)
    session.poll()
    session.close(wait_for_lagging=False)
    assert clock.now_s == 100.0


def test_repeated_steps_while_two_publishers_were_matched_are_exit_code_3(tmp_path):
    for most, code in ((1, 0), (2, EXIT_FOREIGN_PUBLISHER)):
        readers = FakeReaders({'/tracking_error': errors_raw([0, 1, 2, 1, 2, 3])})
        session, _, log = session_of(tmp_path / str(most), readers, topics=('/tracking_error',))
        session.publishers_matched('/tracking_error', most)
        session.close()
        assert session.exit_code == code
        assert log.of('info')[0] == f'/tracking_error: matched {most} publisher{"s" if most > 1 else ""}'
        assert any('repeated steps on /tracking_error' in line for line in log.of('error')) == bool(code)


def test_a_bag_that_cannot_be_finished_is_exit_code_1(tmp_path):
    session, _, log = session_of(tmp_path, FakeReaders({}))

    def cannot_finish():
        raise RecordingError('cannot finish bag x: No space left on device')
    session.bag.close = cannot_finish
    assert session.close() is None
    assert session.exit_code == EXIT_WRITE_FAILED and log.of('error') == [
        'cannot finish bag x: No space left on device']
