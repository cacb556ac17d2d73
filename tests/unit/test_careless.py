"""Issue 16 (a careless or unlucky user), the ROS-free parts: run_stack's checks before any
node starts, the namespace remaps, children that die with their parent, and the recorder's
bag kept readable (a chunk every second, /clock gaps counted, a full disk stops it in time)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from qg_common.topics import absolute_topic, namespace_remaps
from qg_recording.bag_recorder import DEFAULT_TOPIC_NAMES, BagRecorder, TopicSpec, parse_topics
from qg_recording.bag_types import CLOCK_TYPE, qg_typestore
from qg_stack.preflight import (
    PreflightError,
    check_json,
    check_namespace,
    check_out,
    check_ros_env,
    check_wall_time,
    estimate_wall_s,
)
from qg_stack.processes import with_namespace

TS = qg_typestore()


# -- preflight -----------------------------------------------------------------------------
def test_out_must_be_a_writable_new_or_empty_folder(tmp_path):
    check_out(tmp_path / 'new' / 'deeper')
    check_out(tmp_path)                                   # empty
    (tmp_path / 'file').write_text('x')
    with pytest.raises(PreflightError, match='is a file'):
        check_out(tmp_path / 'file')
    with pytest.raises(PreflightError, match='is a file'):
        check_out(tmp_path / 'file' / 'below')
    with pytest.raises(PreflightError, match='not empty'):
        check_out(tmp_path)


def test_out_in_a_read_only_folder(tmp_path):
    ro = tmp_path / 'ro'
    ro.mkdir()
    ro.chmod(0o555)
    try:
        if os.geteuid() == 0:                # root writes anyway: a read-only mount instead
            pytest.skip('root ignores permissions (the integration test mounts read-only)')
        with pytest.raises(PreflightError, match='cannot write'):
            check_out(ro / 'out')
    finally:
        ro.chmod(0o755)


def test_json_folder_must_exist(tmp_path):
    check_json(None)
    check_json(tmp_path / 'summary.json')
    with pytest.raises(PreflightError, match='does not exist'):
        check_json(tmp_path / 'missing' / 'summary.json')
    with pytest.raises(PreflightError, match='is a folder'):
        check_json(tmp_path)


@pytest.mark.parametrize('env, words', [
    ({'ROS_DOMAIN_ID': 'abc'}, "ROS_DOMAIN_ID='abc' is not a number"),
    ({'ROS_DOMAIN_ID': '500'}, 'ROS_DOMAIN_ID=500 is out of range'),
    ({'ROS_DOMAIN_ID': '-1'}, 'out of range'),
    ({'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}, 'rmw_cyclonedds_cpp is not installed'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}, 'would not find each other'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'NOWHERE'}, 'is not one of'),
])
def test_bad_ros_environment(env, words):
    with pytest.raises(PreflightError, match=words.replace('(', r'\(')):
        check_ros_env(env)


def test_good_ros_environment():
    assert check_ros_env({}) == 0
    assert check_ros_env({'ROS_DOMAIN_ID': '232', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                          'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp',
                          'LD_LIBRARY_PATH': os.environ.get('LD_LIBRARY_PATH', '')}) == 232


def test_namespace_names():
    assert check_namespace(None) is None
    assert check_namespace('/run_a/') == 'run_a'
    for bad in ('', '1x', 'a b', 'a-b'):
        with pytest.raises(PreflightError):
            check_namespace(bad)


def test_wall_time_limit():
    assert estimate_wall_s(2.0, False) < 60
    check_wall_time(2.0, False, yes=False)
    with pytest.raises(PreflightError, match=r'about .* days .* --yes'):
        check_wall_time(1e9, False, yes=False)
    assert check_wall_time(1e5, False, yes=True) > 1e5


# -- namespaces ------------------------------------------------------------------------------
def test_topics_resolve_as_before_without_a_namespace():
    assert [absolute_topic(t) for t in DEFAULT_TOPIC_NAMES] == [
        '/tracking_error', '/encoder', '/current_command', '/plant/diagnostics',
        '/step_injection', '/clock']
    assert absolute_topic('tracking_error', 'g1') == '/g1/tracking_error'
    assert absolute_topic('/clock', '/g1/') == '/g1/clock'
    assert namespace_remaps(None) == [] and namespace_remaps('') == []
    assert namespace_remaps('g1') == ['-r', '__ns:=/g1', '-r', '/clock:=/g1/clock']


def test_namespace_remaps_go_after_ros_args():
    assert with_namespace(['--ros-args', '-p', 'a:=1'], None) == ['--ros-args', '-p', 'a:=1']
    assert with_namespace(['--ros-args', '-p', 'a:=1'], 'g') == [
        '--ros-args', '-r', '__ns:=/g', '-r', '/clock:=/g/clock', '-p', 'a:=1']
    assert with_namespace([], 'g') == ['--ros-args', '-r', '__ns:=/g', '-r', '/clock:=/g/clock']


def test_recorder_topics_relative_and_absolute():
    specs = parse_topics(list(DEFAULT_TOPIC_NAMES))
    assert [s.name for s in specs] == [absolute_topic(t) for t in DEFAULT_TOPIC_NAMES]
    ns = parse_topics(['tracking_error', '/clock'],
                      resolve=lambda n: absolute_topic(n, 'g1'))
    assert [(s.name, s.msgtype) for s in ns] == [
        ('/g1/tracking_error', 'qg_msgs/msg/TrackingError'), ('/g1/clock', CLOCK_TYPE)]


# -- children die with their parent -----------------------------------------------------------
PARENT = textwrap.dedent('''
    import subprocess, sys, time
    from qg_stack.processes import die_with_parent
    child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'],
                             start_new_session=True, preexec_fn=die_with_parent())
    print(child.pid, flush=True)
    time.sleep(60)
''')


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f'/proc/{pid}/stat') as f:          # a zombie is gone too
        return f.read().split(') ')[-1][0] != 'Z'


def test_a_child_in_its_own_session_dies_with_its_killed_parent():
    parent = subprocess.Popen([sys.executable, '-c', PARENT], stdout=subprocess.PIPE, text=True)
    child = int(parent.stdout.readline())
    assert _alive(child)
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.monotonic() + 5
    while _alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(child)


# -- the recorder's bag ----------------------------------------------------------------------
def clock_raw(t_ns: int) -> bytes:
    Clock, Time = TS.types['rosgraph_msgs/msg/Clock'], TS.types['builtin_interfaces/msg/Time']
    return bytes(TS.serialize_cdr(Clock(clock=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)),
                                  CLOCK_TYPE))


def test_clock_gaps_are_counted(tmp_path):
    bag = BagRecorder(tmp_path / 'bag', [TopicSpec('/clock', CLOCK_TYPE)])
    for k in list(range(0, 100)) + list(range(150, 200)):
        bag.write('/clock', clock_raw(k * 10**6))
    summary = bag.close()
    stats = summary.topics[0]
    assert (stats.count, stats.published, stats.missing) == (150, 200, 50)
    assert summary.missing == 50
    assert '/clock: recorded 150 of 200 published' in stats.summary()
    assert not (tmp_path / 'bag' / '.qg_reserve').exists()


def test_a_chunk_every_second_lets_reindex_recover_a_killed_recorder(tmp_path):
    """A recorder killed (SIGKILL) after 2.5 s of writing: reindex recovers the first 2 s."""
    writer = textwrap.dedent('''
        import os, sys, time
        from pathlib import Path
        from qg_recording.bag_recorder import BagRecorder, TopicSpec
        from qg_recording.bag_types import CLOCK_TYPE, qg_typestore
        ts = qg_typestore()
        Clock, Time = ts.types['rosgraph_msgs/msg/Clock'], ts.types['builtin_interfaces/msg/Time']
        bag = BagRecorder(Path(sys.argv[1]), [TopicSpec('/clock', CLOCK_TYPE)])
        start = time.monotonic()
        k = 0
        mark = None
        while time.monotonic() - start < 2.5:
            if mark is None and time.monotonic() - start >= 1.4:
                mark = k
                print(k, flush=True)
            t = k * 10**6
            bag.write('/clock', bytes(ts.serialize_cdr(
                Clock(clock=Time(sec=t // 10**9, nanosec=t % 10**9)), CLOCK_TYPE)))
            k += 1
            time.sleep(0.001)
        os.kill(os.getpid(), 9)
    ''')
    path = tmp_path / 'bag'
    done = subprocess.run([sys.executable, '-c', writer, str(path)], env=dict(os.environ),
                          stdout=subprocess.PIPE, text=True)
    written_by_1_4_s = int(done.stdout.split()[0])
    assert not (path / 'metadata.yaml').exists()
    from qg_recording.reindex import reindex_bag
    report = reindex_bag(path)
    # everything written more than about a second before the kill is recovered
    assert report.messages['/clock'] >= written_by_1_4_s > 0


def test_a_nearly_full_disk_stops_the_bag_while_it_can_close(tmp_path, monkeypatch):
    bag = BagRecorder(tmp_path / 'bag', [TopicSpec('/clock', CLOCK_TYPE)])
    monkeypatch.setattr(bag, 'free_bytes', lambda: 10_000)
    monkeypatch.setattr('qg_recording.bag_recorder.CHUNK_EVERY_S', 0.0)
    from qg_recording.bag_recorder import CHECK_EVERY
    from qg_recording.errors import RecordingError
    with pytest.raises(RecordingError, match='is full'):
        for k in range(3 * CHECK_EVERY):
            bag.write('/clock', clock_raw(k * 10**6))
    bag.close()
    from rosbags.highlevel import AnyReader
    with AnyReader([tmp_path / 'bag']) as reader:
        assert reader.message_count == CHECK_EVERY       # stopped at the first look
