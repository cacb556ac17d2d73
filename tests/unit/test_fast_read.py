"""The vectorized reader gives exactly what rosbags decodes message by message, or steps aside."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin
from test_bag import tracking_error

import qg_recording.field_path as field_path
from qg_recording.bag import TopicFields, read_axis_recording
from qg_recording.bag_types import ENCODER_SAMPLE_TYPE, TRACKING_ERROR_TYPE, find_msg_dir, qg_typestore
from qg_recording.bag_writing import write_messages as write_bag
from qg_recording.fast_read import gather_fields, raw_messages

ARRAYS = ('t_s', 'reference_m', 'error_m', 'position_m', 'step', 'time_since_reversal_s',
          'reversal_direction')


def slow(path, fields=None, monkeypatch=None):
    monkeypatch.setattr(field_path, '_fast_columns', lambda *a, **k: None)
    try:
        return read_axis_recording(path, fields)
    finally:
        monkeypatch.undo()


def assert_same(a, b):
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=name)
    assert a.modes == b.modes and a.time_source == b.time_source


def messages(n=3000):
    msgs = [tracking_error(k, mode=('conventional' if k % 700 else 'none')) for k in range(n)]
    for k, msg in enumerate(msgs):
        msg.error_m = math.nan if k == 5 else msg.error_m
    return msgs


@pytest.mark.parametrize('storage', [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_fast_equals_slow(tmp_path, storage, monkeypatch):
    msgs = [tracking_error(k) for k in range(3000)]
    bag = write_bag(tmp_path / 'bag', msgs, storage=storage,
                    extra_topics=[('/encoder', ENCODER_SAMPLE_TYPE)])
    files = sorted(p for p in bag.iterdir() if p.suffix in ('.mcap', '.db3'))
    raw = raw_messages(files, '/tracking_error')
    assert raw is not None and len(raw) == 3000
    fast = read_axis_recording(bag)
    assert_same(fast, slow(bag, monkeypatch=monkeypatch))


def test_strings_that_vary_and_a_nan(tmp_path):
    store = qg_typestore()
    bag = write_bag(tmp_path / 'bag', messages())
    raw = raw_messages([bag / 'bag.mcap'], '/tracking_error')
    got = gather_fields(store, TRACKING_ERROR_TYPE, raw, ['mode', 'error_m', 'header.stamp', 'step'])
    assert got is not None
    assert got['mode'][0] == 'none' and got['mode'][1] == 'conventional' and got['mode'][700] == 'none'
    assert math.isnan(got['error_m'][5]) and got['step'].tolist() == list(range(3000))
    assert got['header.stamp'][1500] == 1_500_000_000


def test_a_layout_that_varies_falls_back(tmp_path, monkeypatch):
    msgs = [tracking_error(k) for k in range(200)]
    for k, msg in enumerate(msgs):
        msg.header.frame_id = 'x' * (k % 3)                 # offsets move with the frame id
    bag = write_bag(tmp_path / 'bag', msgs)
    raw = raw_messages([bag / 'bag.mcap'], '/tracking_error')
    assert gather_fields(qg_typestore(), TRACKING_ERROR_TYPE, raw, ['error_m']) is None
    assert_same(read_axis_recording(bag), slow(bag, monkeypatch=monkeypatch))


def test_zstd_chunks_of_the_mcap_library(tmp_path, monkeypatch):
    """Written like Jazzy's ros2 bag record (the mcap writer, zstd chunks, .msg text embedded)."""
    from mcap_ros2.writer import Writer as McapRos2Writer
    sep = '=' * 80 + '\n'
    msgdef = ((find_msg_dir() / 'TrackingError.msg').read_text()
              + sep + 'MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n'
              + sep + 'MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n')
    path = tmp_path / 'ros2.mcap'
    with open(path, 'wb') as stream:
        writer = McapRos2Writer(stream)
        schema = writer.register_msgdef(TRACKING_ERROR_TYPE, msgdef)
        for k in range(5000):
            msg = tracking_error(k)
            fields = {name: getattr(msg, name) for name in msg.__dataclass_fields__ if name != 'header'}
            fields['header'] = {'stamp': {'sec': msg.header.stamp.sec,
                                          'nanosec': msg.header.stamp.nanosec}, 'frame_id': 'x'}
            writer.write_message('/tracking_error', schema, fields, log_time=k * 10**6,
                                 publish_time=k * 10**6)
        writer.finish()
    raw = raw_messages([path], '/tracking_error')
    assert raw is not None and len(raw) == 5000
    assert_same(read_axis_recording(path), slow(path, monkeypatch=monkeypatch))


def test_generic_paths_with_an_index(tmp_path, monkeypatch):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    JointState = store.types['sensor_msgs/msg/JointState']
    Header, Time = store.types['std_msgs/msg/Header'], store.types['builtin_interfaces/msg/Time']
    with Writer(tmp_path / 'js', version=9) as writer:
        conn = writer.add_connection('/joint_states', 'sensor_msgs/msg/JointState', typestore=store)
        for k in range(500):
            msg = JointState(header=Header(stamp=Time(sec=100, nanosec=k * 2_000_000), frame_id=''),
                             name=['a', 'b'], position=np.array([np.sin(k / 40), 1e-3 * k]),
                             velocity=np.zeros(2), effort=np.zeros(2))
            writer.write(conn, k * 2_000_000, store.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
    fields = TopicFields(topic='/joint_states', reference='position[0]', position='position[1]')
    fast = read_axis_recording(tmp_path / 'js', fields)
    assert_same(fast, slow(tmp_path / 'js', fields, monkeypatch=monkeypatch))
    assert fast.reference_m[40] == pytest.approx(np.sin(1.0))
