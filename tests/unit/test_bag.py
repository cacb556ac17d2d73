"""Reading e_c from bags written by rosbags' own Writer (and mcap's): exact values, one-line errors."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin

from qg_recording.axis_recording import AxisRecording
from qg_recording.bag import BagError, bag_topics, read_tracking_error
from qg_recording.bag_types import ENCODER_SAMPLE_TYPE, TRACKING_ERROR_TYPE, find_msg_dir, qg_typestore
from qg_recording.bag_writing import write_messages
from qg_recording.bag_writing import write_messages as write_bag

REPO = Path(__file__).resolve().parents[2]


def tracking_error(k: int, mode: str = 'conventional', error_m: Optional[float] = None):
    """A TrackingError of step k with distinct values in every field."""
    ts = qg_typestore()
    header = ts.types['std_msgs/msg/Header'](
        stamp=ts.types['builtin_interfaces/msg/Time'](sec=k // 1000, nanosec=(k % 1000) * 1_000_000),
        frame_id='x_axis')
    return ts.types[TRACKING_ERROR_TYPE](
        header=header, step=k, reference_m=1e-3 * math.sin(k / 50.0), position_m=1e-3 * math.sin(k / 51.0),
        error_m=(1e-6 * math.cos(k / 7.0)) if error_m is None else error_m,
        current_feedforward_a=0.1 * k, current_feedback_a=-0.01 * k, current_friction_compensation_a=0.25,
        current_step_injection_a=0.5 if k % 3 == 0 else 0.0, current_total_a=0.09 * k + 0.25,
        current_limited=(k % 5 == 0), time_since_reversal_s=1e-3 * (k % 100),
        reversal_direction=(-1, 0, 1)[k % 3], mode=mode)


def assert_one_line(exc: BaseException, *words: str) -> None:
    text = str(exc)
    assert '\n' not in text and text.strip() == text and text
    for word in words:
        assert word in text, text


def assert_trace_equals(trace: AxisRecording, msgs) -> None:
    assert len(trace) == len(msgs)
    assert trace.step.tolist() == [m.step for m in msgs]
    assert trace.t_s.tolist() == [(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec) / 1e9 for m in msgs]
    for name in ('reference_m', 'position_m', 'error_m', 'current_feedforward_a', 'current_feedback_a',
                 'current_friction_compensation_a', 'current_step_injection_a', 'current_total_a',
                 'time_since_reversal_s'):
        assert getattr(trace, name).tolist() == [getattr(m, name) for m in msgs], name   # bit-exact
    assert trace.current_limited.tolist() == [m.current_limited for m in msgs]
    assert trace.reversal_direction.tolist() == [m.reversal_direction for m in msgs]
    assert list(trace.modes) == [m.mode for m in msgs]


# -- reading back exactly --------------------------------------------------------------
@pytest.mark.parametrize('storage', [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_reads_back_exactly(tmp_path, storage):
    msgs = [tracking_error(k) for k in range(1500)]
    bag = write_messages(tmp_path / 'bag', msgs, storage=storage)
    trace = read_tracking_error(bag)
    assert_trace_equals(trace, msgs)
    assert trace.mode == 'conventional' and trace.missing_steps == 0
    assert trace.source == str(bag) and trace.topic == '/tracking_error'
    assert trace.step.dtype == np.int64 and trace.reversal_direction.dtype == np.int8
    with pytest.raises(ValueError):
        trace.error_m[0] = 1.0           # read-only arrays: the trace is really frozen


def test_metadata_is_version_9_mcap(tmp_path):
    bag = write_messages(tmp_path / 'bag', [tracking_error(0)])
    text = (bag / 'metadata.yaml').read_text()
    assert 'version: 9' in text and 'storage_identifier: mcap' in text


def test_bare_mcap_file_and_folder_without_metadata(tmp_path):
    msgs = [tracking_error(k) for k in range(50)]
    bag = write_messages(tmp_path / 'bag', msgs)
    assert_trace_equals(read_tracking_error(bag / 'bag.mcap'), msgs)
    assert_trace_equals(read_tracking_error(bag / 'metadata.yaml'), msgs)
    (bag / 'metadata.yaml').unlink()                   # a recording whose metadata was never written
    assert_trace_equals(read_tracking_error(bag), msgs)


def test_mixed_modes_and_other_topic_name(tmp_path):
    msgs = [tracking_error(k, 'conventional' if k < 10 else 'proposed') for k in range(20)]
    bag = write_messages(tmp_path / 'bag', msgs, topic='/run2/tracking_error')
    trace = read_tracking_error(bag, topic='/run2/tracking_error')
    assert trace.mode == 'mixed'
    proposed = trace.select([m == 'proposed' for m in trace.modes])
    assert proposed.mode == 'proposed' and proposed.step.tolist() == list(range(10, 20))


def test_gaps_are_reported_not_hidden(tmp_path):
    steps = [0, 1, 2, 5, 6]
    bag = write_messages(tmp_path / 'bag', [tracking_error(k) for k in steps])
    trace = read_tracking_error(bag)
    assert trace.step.tolist() == steps and trace.missing_steps == 2


def test_bag_without_embedded_definitions_uses_the_qg_typestore(tmp_path):
    """Older rosbag2 SQLite3 bags carry no message definitions."""
    import sqlite3
    msgs = [tracking_error(k) for k in range(30)]
    bag = write_messages(tmp_path / 'bag', msgs, storage=StoragePlugin.SQLITE3)
    db = bag / 'bag.db3'
    with sqlite3.connect(db) as con:
        con.execute('DELETE FROM message_definitions')
    assert_trace_equals(read_tracking_error(bag), msgs)


def test_bag_from_the_mcap_library_with_commented_definitions(tmp_path):
    """A bag like Jazzy's ``ros2 bag record``: original .msg text (comments) embedded by another writer."""
    from mcap_ros2.writer import Writer as McapRos2Writer
    sep = '=' * 80 + '\n'
    msgdef = ((find_msg_dir() / 'TrackingError.msg').read_text()
              + sep + 'MSG: std_msgs/Header\n# Standard metadata\n'
              + 'builtin_interfaces/Time stamp\nstring frame_id\n'
              + sep + 'MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n')
    folder = tmp_path / 'ros2_bag'
    folder.mkdir()
    msgs = [tracking_error(k) for k in range(100)]
    with open(folder / 'ros2_bag_0.mcap', 'wb') as stream:
        writer = McapRos2Writer(stream)
        schema = writer.register_msgdef(TRACKING_ERROR_TYPE, msgdef)
        for k, msg in enumerate(msgs):
            fields = {name: getattr(msg, name) for name in msg.__dataclass_fields__ if name != 'header'}
            fields['header'] = {'stamp': {'sec': msg.header.stamp.sec, 'nanosec': msg.header.stamp.nanosec},
                                'frame_id': msg.header.frame_id}
            writer.write_message('/tracking_error', schema, fields,
                                 log_time=k * 10**6, publish_time=k * 10**6)
        writer.finish()
    assert_trace_equals(read_tracking_error(folder / 'ros2_bag_0.mcap'), msgs)
    assert_trace_equals(read_tracking_error(folder), msgs)


def test_mcap_reader_decodes_a_rosbags_bag(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    msgs = [tracking_error(k) for k in range(200)]
    bag = write_messages(tmp_path / 'bag', msgs, extra_topics=[('/encoder', ENCODER_SAMPLE_TYPE)])
    with open(bag / 'bag.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        decoded = [(channel.topic, schema.name, schema.encoding, msg)
                   for schema, channel, _, msg in reader.iter_decoded_messages(topics=['/tracking_error'])]
    assert len(decoded) == 200
    assert {(t, n, e) for t, n, e, _ in decoded} == {('/tracking_error', TRACKING_ERROR_TYPE, 'ros2msg')}
    for (_, _, _, got), want in zip(decoded, msgs):
        assert got.step == want.step and got.error_m == want.error_m and got.mode == want.mode
        assert got.header.stamp.nanosec == want.header.stamp.nanosec


def test_bag_topics(tmp_path):
    bag = write_messages(tmp_path / 'bag', [tracking_error(0)],
                         extra_topics=[('/encoder', ENCODER_SAMPLE_TYPE)])
    assert bag_topics(bag) == {'/tracking_error': (TRACKING_ERROR_TYPE, 1),
                               '/encoder': (ENCODER_SAMPLE_TYPE, 0)}


# -- bad bags: one line each -----------------------------------------------------------
def test_missing_path(tmp_path):
    with pytest.raises(BagError) as info:
        read_tracking_error(tmp_path / 'nope')
    assert_one_line(info.value, 'nope', 'does not exist')


def test_random_file_is_not_a_bag(tmp_path):
    junk = tmp_path / 'junk.bin'
    junk.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(BagError) as info:
        read_tracking_error(junk)
    assert_one_line(info.value, 'junk.bin', 'not a rosbag2 bag')


def test_random_bytes_named_mcap(tmp_path):
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(np.random.default_rng(1).bytes(4096))
    with pytest.raises(BagError) as info:
        read_tracking_error(junk)
    assert_one_line(info.value, 'junk.mcap', 'MCAP')


def test_folder_without_metadata_or_storage(tmp_path):
    (tmp_path / 'empty').mkdir()
    (tmp_path / 'empty' / 'notes.txt').write_text('hello')
    with pytest.raises(BagError) as info:
        read_tracking_error(tmp_path / 'empty')
    assert_one_line(info.value, 'empty', 'not a rosbag2 bag', 'metadata.yaml')


@pytest.mark.parametrize('bare', [False, True])
def test_truncated_mcap(tmp_path, bare):
    bag = write_messages(tmp_path / 'bag', [tracking_error(k) for k in range(20000)])   # several chunks
    mcap = bag / 'bag.mcap'
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    with pytest.raises(BagError) as info:
        read_tracking_error(mcap if bare else bag)
    assert_one_line(info.value, 'truncated or corrupt')


def test_corrupt_metadata(tmp_path):
    bag = write_messages(tmp_path / 'bag', [tracking_error(0)])
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9\n  - [oops')
    with pytest.raises(BagError) as info:
        read_tracking_error(bag)
    assert_one_line(info.value, 'metadata')


def test_no_tracking_error_topic_lists_the_topics(tmp_path):
    ts = qg_typestore()
    encoder = ts.types[ENCODER_SAMPLE_TYPE](
        header=ts.types['std_msgs/msg/Header'](
            stamp=ts.types['builtin_interfaces/msg/Time'](sec=0, nanosec=0), frame_id=''),
        step=0, position_counts=0, position_m=0.0, resolution_m=1e-9)
    bag = write_messages(tmp_path / 'bag', [encoder], topic='/encoder', msgtype=ENCODER_SAMPLE_TYPE)
    with pytest.raises(BagError) as info:
        read_tracking_error(bag)
    assert_one_line(info.value, 'no topic /tracking_error', '/encoder', ENCODER_SAMPLE_TYPE)


def test_no_messages(tmp_path):
    bag = write_messages(tmp_path / 'bag', [])
    with pytest.raises(BagError) as info:
        read_tracking_error(bag)
    assert_one_line(info.value, '/tracking_error has no messages')


def test_non_finite_samples(tmp_path):
    msgs = [tracking_error(k, error_m=(math.nan if k in (7, 9) else math.inf if k == 12 else None))
            for k in range(20)]
    bag = write_messages(tmp_path / 'bag', msgs)
    with pytest.raises(BagError) as info:
        read_tracking_error(bag)
    assert_one_line(info.value, '3 samples', 'NaN or infinite', 'step 7', 'error_m')


def test_wrong_message_type(tmp_path):
    ts = qg_typestore()
    clock = ts.types['rosgraph_msgs/msg/Clock'](
        clock=ts.types['builtin_interfaces/msg/Time'](sec=1, nanosec=0))
    bag = write_messages(tmp_path / 'bag', [clock], msgtype='rosgraph_msgs/msg/Clock')
    with pytest.raises(BagError) as info:
        read_tracking_error(bag)
    assert_one_line(info.value, 'rosgraph_msgs/msg/Clock', 'not qg_msgs/msg/TrackingError')


def test_bag_error_is_a_value_error():
    assert issubclass(BagError, ValueError)


# -- the typestore ---------------------------------------------------------------------
def test_typestore_hash_matches_rosidl():
    """The RIHS01 hash rosbags computes from the .msg equals rosidl's (ros2 bag info / readers check it)."""
    import json
    generated = REPO / 'ros2_ws' / 'install' / 'qg_msgs' / 'share' / 'qg_msgs' / 'msg' / 'TrackingError.json'
    assert generated.is_file(), 'qg_msgs is not built (scripts/run_tests.py builds it)'
    hashes = json.loads(generated.read_text())['type_hashes']
    rosidl = next(h['hash_string'] for h in hashes if h['type_name'] == TRACKING_ERROR_TYPE)
    assert qg_typestore().hash_rihs01(TRACKING_ERROR_TYPE) == rosidl


def test_msg_dir_source_tree_fallback():
    assert find_msg_dir(REPO / 'src' / 'qg_msgs' / 'msg').name == 'msg'
    assert (find_msg_dir() / 'TrackingError.msg').is_file()


# -- recordings of other writers and layouts -------------------------------------------------
def test_unreadable_folder_is_one_line(tmp_path, monkeypatch):
    import os

    import qg_recording.bag_open as bag_module
    bag = write_bag(tmp_path / 'bag', [tracking_error(k) for k in range(20)])
    real_access = os.access
    monkeypatch.setattr(bag_module.os, 'access',
                        lambda p, mode: False if Path(p) == bag else real_access(p, mode))
    with pytest.raises(BagError) as info:
        read_tracking_error(bag)
    assert_one_line(info.value, 'permission denied')


@pytest.mark.skipif(not hasattr(__import__('os'), 'geteuid') or __import__('os').geteuid() == 0,
                    reason='root reads any folder')
def test_unreadable_folder_for_real(tmp_path):
    bag = write_bag(tmp_path / 'bag', [tracking_error(k) for k in range(20)])
    bag.chmod(0)
    try:
        with pytest.raises(BagError) as info:
            read_tracking_error(bag)
        assert_one_line(info.value, 'permission denied')
    finally:
        bag.chmod(0o755)


def test_a_listed_storage_file_that_is_missing(tmp_path):
    bag = write_bag(tmp_path / 'bag', [tracking_error(k) for k in range(20)])
    (bag / 'bag.mcap').unlink()
    with pytest.raises(BagError) as info:
        read_tracking_error(bag)
    assert_one_line(info.value, 'metadata.yaml lists bag.mcap, which is missing')
    assert 'SQLite' not in str(info.value)


@pytest.fixture
def holder():
    """Another process holding a file open, as a recorder does while it writes."""
    import subprocess
    import sys
    started = []

    def hold(path):
        proc = subprocess.Popen([sys.executable, '-c', 'import sys, time\n'
                                 'f = open(sys.argv[1], "ab"); print("open", flush=True); '
                                 'time.sleep(60)', str(path)], stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == 'open'
        started.append(proc)
        return proc
    yield hold
    for proc in started:
        proc.kill()
        proc.wait()


@pytest.mark.parametrize('bare', [False, True])
def test_a_bag_still_being_written(tmp_path, holder, bare):
    bag = write_bag(tmp_path / 'bag', [tracking_error(k) for k in range(3000)])
    mcap = bag / 'bag.mcap'
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * 0.6)])            # no footer and summary yet
    (bag / 'metadata.yaml').unlink()                          # written at the end
    proc = holder(mcap)
    with pytest.raises(BagError) as info:
        read_tracking_error(mcap if bare else bag)
    assert_one_line(info.value, 'the bag is not closed', 'stop the recorder first', str(proc.pid))


def test_a_folder_without_metadata_whose_writer_is_alive(tmp_path, holder):
    bag = write_bag(tmp_path / 'bag', [tracking_error(k) for k in range(50)],
                    storage=StoragePlugin.SQLITE3)
    (bag / 'metadata.yaml').unlink()
    holder(bag / 'bag.db3')
    with pytest.raises(BagError) as info:
        read_tracking_error(bag)
    assert_one_line(info.value, 'the bag is not closed')


def test_an_mcap_without_footer_and_no_writer_is_truncated(tmp_path):
    bag = write_bag(tmp_path / 'bag', [tracking_error(k) for k in range(3000)])
    mcap = bag / 'bag.mcap'
    mcap.write_bytes(mcap.read_bytes()[:-100])
    with pytest.raises(BagError) as info:
        read_tracking_error(bag)
    assert_one_line(info.value, 'truncated or corrupt MCAP file')


OLD_TRACKING_ERROR = """std_msgs/Header header
uint64 step
float64 reference_m
float64 position_m
float64 error_m
float64 current_feedforward_a
float64 current_feedback_a
float64 current_friction_compensation_a
float64 current_step_injection_a
float64 current_total_a
float64 time_since_reversal_s
int8 reversal_direction
"""


def test_an_older_tracking_error_without_current_limited_and_mode(tmp_path):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from qg_recording.bag import read_axis_recording
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(OLD_TRACKING_ERROR, TRACKING_ERROR_TYPE))
    Old = store.types[TRACKING_ERROR_TYPE]
    Header, Time = store.types['std_msgs/msg/Header'], store.types['builtin_interfaces/msg/Time']
    with Writer(tmp_path / 'old', version=9) as writer:
        conn = writer.add_connection('/tracking_error', TRACKING_ERROR_TYPE, typestore=store)
        for k in range(30):
            msg = Old(header=Header(stamp=Time(sec=0, nanosec=k * 1_000_000), frame_id=''), step=k,
                      reference_m=1e-6 * k, position_m=1e-6 * k - 1e-9, error_m=1e-9,
                      current_feedforward_a=0.0, current_feedback_a=0.0,
                      current_friction_compensation_a=0.0, current_step_injection_a=0.0,
                      current_total_a=0.0, time_since_reversal_s=0.0, reversal_direction=0)
            writer.write(conn, k * 1_000_000, store.serialize_cdr(msg, TRACKING_ERROR_TYPE))
    trace = read_tracking_error(tmp_path / 'old')
    assert trace.step.tolist() == list(range(30)) and set(trace.modes) == {''}
    assert not trace.current_limited.any()
    axis = read_axis_recording(tmp_path / 'old')
    assert axis.modes is None and not axis.has_bookkeeping
    assert axis.error_m.tolist() == [1e-9] * 30
    assert any('older TrackingError without current_limited, mode' in n for n in axis.notes)


def test_generic_fields_of_the_wrong_type_or_missing(tmp_path):
    from qg_recording.bag import TopicFields, read_axis_recording
    bag = write_bag(tmp_path / 'bag', [tracking_error(k) for k in range(30)])
    with pytest.raises(BagError) as info:
        read_axis_recording(bag, TopicFields(reference='nope_m', error='error_m'))
    assert_one_line(info.value, 'has no field "nope_m"', 'reference_m')
    with pytest.raises(BagError) as info:
        read_axis_recording(bag, TopicFields(reference='header', error='error_m'))
    assert_one_line(info.value, 'not a number')
    ts = qg_typestore()
    encoder = ts.types[ENCODER_SAMPLE_TYPE](
        header=ts.types['std_msgs/msg/Header'](
            stamp=ts.types['builtin_interfaces/msg/Time'](sec=0, nanosec=0), frame_id=''),
        step=0, position_counts=0, position_m=0.0, resolution_m=1e-9)
    other = write_bag(tmp_path / 'enc', [encoder], topic='/encoder', msgtype=ENCODER_SAMPLE_TYPE)
    with pytest.raises(BagError) as info:
        read_axis_recording(other, TopicFields(topic='/encoder'))
    assert_one_line(info.value, 'carries qg_msgs/msg/EncoderSample', '--reference-field')


def test_header_stamps_not_filled_in_fall_back_to_receive_times(tmp_path):
    from qg_recording.bag import read_axis_recording
    msgs = [tracking_error(k) for k in range(40)]
    for msg in msgs:
        msg.header.stamp.sec, msg.header.stamp.nanosec = 0, 0
    trace = read_axis_recording(write_bag(tmp_path / 'bag', msgs))
    assert trace.time_source == 'bag receive time'
    assert trace.t_s.tolist() == pytest.approx([k * 1e-3 for k in range(40)])


# -- gathered with numpy, as decoded ----------------------------------------------------
def _diagnostics(k: int, substeps: int):
    ts = qg_typestore()
    header = ts.types['std_msgs/msg/Header'](
        stamp=ts.types['builtin_interfaces/msg/Time'](sec=k // 1000, nanosec=(k % 1000) * 1_000_000),
        frame_id='x_axis')
    return ts.types['qg_msgs/msg/PlantDiagnostics'](
        header=header, step=k, substep_period_s=1e-5, current_a=0.01 * k,
        friction_torque_nm=np.array([1e-3 * math.sin(k + i / 7.0) for i in range(substeps)]),
        position_m=1e-7 * k, velocity_mps=1e-4, torque_constant_nm_per_a=0.3, missed_deadlines=0)


def _equal_recordings(a: AxisRecording, b: AxisRecording) -> None:
    from dataclasses import fields
    for f in fields(AxisRecording):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape, f.name
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        else:
            assert x == y, f.name


def test_the_columns_gathered_with_numpy_are_those_decoded_message_by_message(tmp_path,
                                                                               monkeypatch):
    """read_tracking_error and read_plant_diagnostics take the vectorized path on a bag of
    one layout (qg_recording.fast_read) and give exactly what decoding each message gives;
    diagnostics without the substep friction read as friction_substeps_a None."""
    import qg_recording.bag_diagnostics as bag_diagnostics
    import qg_recording.bag_tracking as bag_tracking
    from qg_recording.bag import read_graph_topics, read_plant_diagnostics
    msgs = [tracking_error(k, mode=('conventional', 'proposed')[k // 700 % 2]) for k in range(1500)]
    errors = write_messages(tmp_path / 'errors', msgs)
    full = write_messages(tmp_path / 'full', [_diagnostics(k, 100) for k in range(300)],
                          topic='/plant/diagnostics', msgtype='qg_msgs/msg/PlantDiagnostics')
    empty = write_messages(tmp_path / 'empty', [_diagnostics(k, 0) for k in range(300)],
                           topic='/plant/diagnostics', msgtype='qg_msgs/msg/PlantDiagnostics')
    taken = []
    for module, name in ((bag_tracking, '_fast_tracking_columns'),
                         (bag_diagnostics, '_fast_diagnostics')):
        real = getattr(module, name)
        monkeypatch.setattr(module, name,
                            lambda *a, real=real: taken.append(real(*a) is not None) or real(*a))
    gathered = (read_tracking_error(errors), read_plant_diagnostics(full),
                read_plant_diagnostics(empty))
    assert taken == [True, True, True]
    for module, name in ((bag_tracking, '_fast_tracking_columns'),
                         (bag_diagnostics, '_fast_diagnostics')):
        monkeypatch.setattr(module, name, lambda *a: None)
    decoded = (read_tracking_error(errors), read_plant_diagnostics(full),
               read_plant_diagnostics(empty))
    for a, b in zip(gathered, decoded):
        _equal_recordings(a, b)
    assert_trace_equals(gathered[0], msgs)
    assert gathered[1].friction_substeps_a.shape == (300, 100)
    assert gathered[2].friction_substeps_a is None
    np.testing.assert_array_equal(gathered[2].position_true_m[1:], 1e-7 * np.arange(299))
    # Several topics of one bag, opened once: the same.
    traces, diagnostics = read_graph_topics(errors, ['/tracking_error'], ['/plant/diagnostics'])
    _equal_recordings(traces['/tracking_error'], decoded[0])
    assert diagnostics == {'/plant/diagnostics': None}


# -- the plant's diagnostics -------------------------------------------------------------
def plant_diagnostics(k: int, substeps: int):
    """The PlantDiagnostics of period k, with ``substeps`` friction values (0: an empty array,
    as a plant asked for the true state alone publishes it)."""
    from qg_recording.bag import PLANT_DIAGNOSTICS_TYPE
    ts = qg_typestore()
    header = ts.types['std_msgs/msg/Header'](
        stamp=ts.types['builtin_interfaces/msg/Time'](sec=0, nanosec=k * 1_000_000), frame_id='x_axis')
    return ts.types[PLANT_DIAGNOSTICS_TYPE](
        header=header, step=k, substep_period_s=1e-5, current_a=0.1 * k,
        friction_torque_nm=np.full(substeps, 0.05 * k), position_m=1e-6 * k + 1e-9,
        velocity_mps=1e-3 * k, torque_constant_nm_per_a=0.5, missed_deadlines=0)


def write_diagnostics(path: Path, msgs) -> Path:
    from qg_recording.bag import PLANT_DIAGNOSTICS_TYPE
    return write_messages(path, msgs, topic='/plant/diagnostics', msgtype=PLANT_DIAGNOSTICS_TYPE)


def test_plant_diagnostics_without_the_friction_array(tmp_path):
    """Empty arrays: no friction (None, not an (n, 0) array), the true position as ever, and
    a recording joined with them has none either."""
    from qg_recording.bag import read_plant_diagnostics, with_plant_diagnostics
    msgs = [plant_diagnostics(k, 0) for k in range(50)]
    diag = read_plant_diagnostics(write_diagnostics(tmp_path / 'bag', msgs))
    assert diag.friction_substeps_a is None
    assert diag.step.tolist() == list(range(50))
    assert diag.current_total_a.tolist() == [m.current_a for m in msgs]
    assert math.isnan(diag.position_true_m[0])
    assert diag.position_true_m[1:].tolist() == [m.position_m for m in msgs[:-1]]
    trace = AxisRecording(t_s=np.arange(60) * 1e-3, step=np.arange(60))
    joined = with_plant_diagnostics(trace, diag)
    assert joined.friction_substeps_a is None
    assert joined.position_true_m[1:50].tolist() == [m.position_m for m in msgs[:-1]]
    assert np.isnan(joined.position_true_m[50:]).all()


def test_plant_diagnostics_with_and_without_the_friction_array(tmp_path):
    """A bag of periods with the array and periods without: NaN rows for those without."""
    from qg_recording.bag import read_plant_diagnostics
    msgs = [plant_diagnostics(k, 0 if k % 2 else 100) for k in range(20)]
    friction = read_plant_diagnostics(write_diagnostics(tmp_path / 'bag', msgs)).friction_substeps_a
    assert friction.shape == (20, 100)
    assert np.isnan(friction[1::2]).all()
    assert friction[::2, 0].tolist() == [0.05 * k / 0.5 for k in range(0, 20, 2)]
