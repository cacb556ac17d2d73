"""A bag left by a killed writer is made readable again, nothing deleted."""

import os
import subprocess
import sys
import textwrap

from rosbags.highlevel import AnyReader

from qg_recording.bag_types import qg_typestore
from qg_recording.reindex import main, reindex_bag

# A writer that closes one chunk (as the recorder does every second), writes a few more
# messages into the next, unfinished chunk, and dies without closing the bag (as by SIGKILL).
KILLED_WRITER = textwrap.dedent('''
    import os, sys
    from pathlib import Path
    from rosbags.rosbag2 import StoragePlugin, Writer
    from qg_recording.bag_types import qg_typestore
    store = qg_typestore()
    Clock = store.types['rosgraph_msgs/msg/Clock']
    Time = store.types['builtin_interfaces/msg/Time']
    writer = Writer(Path(sys.argv[1]), version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connection = writer.add_connection('/clock', 'rosgraph_msgs/msg/Clock', typestore=store)
    for k in range(int(sys.argv[2])):
        raw = store.serialize_cdr(Clock(clock=Time(sec=k // 1000, nanosec=(k % 1000) * 10**6)),
                                  'rosgraph_msgs/msg/Clock')
        writer.write(connection, k * 10**6, raw)
        if k == int(sys.argv[3]):
            writer.storage.close_chunk()
            writer.storage.bio.flush()
    os._exit(0)
''')


def killed_bag(tmp_path, messages=500, chunk_at=299):
    bag = tmp_path / 'bag'
    subprocess.run([sys.executable, '-c', KILLED_WRITER, str(bag), str(messages), str(chunk_at)],
                   check=True, env=dict(os.environ))
    assert not (bag / 'metadata.yaml').exists()
    return bag


def test_killed_bag_is_readable_after_reindex_and_keeps_what_was_flushed(tmp_path):
    bag = killed_bag(tmp_path)
    report = reindex_bag(bag)
    assert report.messages == {'/clock': 300}       # the flushed chunk; the rest never reached disk
    assert (bag / 'bag.mcap.damaged').is_file()     # the original is kept
    with AnyReader([bag], default_typestore=qg_typestore()) as reader:
        stamps = [reader.deserialize(raw, c.msgtype).clock.nanosec
                  for c, _, raw in reader.messages()]
    assert stamps == [k * 10**6 for k in range(300)]


def test_command_line_one_line_errors(tmp_path, capsys):
    assert main([str(tmp_path / 'absent')]) == 2
    assert capsys.readouterr().err.startswith('error: ')
    (tmp_path / 'junk').mkdir()
    (tmp_path / 'junk' / 'junk.mcap').write_bytes(b'not an mcap file at all')
    assert main([str(tmp_path / 'junk')]) == 2
    err = capsys.readouterr().err
    assert err.startswith('error: ') and err.count('\n') == 1


def test_command_line_reports_counts(tmp_path, capsys):
    bag = killed_bag(tmp_path, messages=1200, chunk_at=999)
    assert main([str(bag)]) == 0
    assert '1000 messages recovered' in capsys.readouterr().out
