"""Make the MCAP bag of a killed recorder readable again (as ``ros2 bag reindex`` does).

A recorder killed by SIGKILL (or a full disk, or a power cut) leaves its ``.mcap`` without the
summary section and the bag folder without ``metadata.yaml``: no rosbag2 reader opens it.
Every complete record before the damage is still in the file (the recorder closes a chunk at
least every second, see ``qg_recording.bag_recorder``). ``reindex_bag`` reads the file as a stream up
to its last complete record, writes a complete bag (MCAP with summary, ``metadata.yaml`` v9,
the message definitions and QoS of the original) and keeps the damaged file beside it as
``<name>.mcap.damaged``: nothing is deleted.

    python -m qg_recording.reindex BAG      # BAG: the bag folder, or its .mcap file
"""

from __future__ import annotations

import argparse
import shutil
import struct
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.interfaces import Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import get_types_from_msg

from qg_common.errors import EXIT_USER_ERROR, QgError, one_line

from .bag_types import qg_typestore
from .errors import BagError

__all__ = ['ReindexReport', 'reindex_bag', 'main']

_SEPARATOR = '=' * 80


@dataclass(frozen=True)
class ReindexReport:
    bag: Path                    # the readable bag folder
    damaged_copy: Path           # the original file, kept
    messages: Dict[str, int]     # topic -> messages recovered
    complete: bool               # the original ended cleanly (only its index was missing)

    def lines(self) -> List[str]:
        total = sum(self.messages.values())
        head = (f'{self.bag}: {total} messages recovered'
                + ('' if self.complete else ' (the file ended in an incomplete record: the part '
                   'after the last complete chunk was lost)'))
        return [head] + [f'  {topic}: {count}' for topic, count in sorted(self.messages.items())]


def _mcap_file(path: Path) -> Tuple[Path, Path]:
    """(bag folder, its .mcap file) of a folder or a file path; BagError when there is none."""
    if path.is_file():
        return path.parent, path
    if not path.is_dir():
        raise BagError(f'{path}: no such bag folder or .mcap file')
    files = sorted(path.glob('*.mcap'))
    if len(files) != 1:
        raise BagError(f'{path}: expected one .mcap file in the bag folder, found {len(files)}')
    return path, files[0]


def _read_stream(mcap: Path):
    """Schemas, channels and messages of every complete record, and whether the file ended cleanly."""
    schemas: Dict[int, Schema] = {}
    channels: Dict[int, Channel] = {}
    messages: List[Message] = []
    footer = False
    try:
        with mcap.open('rb') as stream:
            for record in StreamReader(stream, emit_chunks=False).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    messages.append(record)
                elif isinstance(record, Footer):
                    footer = True
    except (McapError, EOFError, ValueError, struct.error):
        pass   # a torn tail (the reader's EndOfFile is an McapError): keep what came before
    if not schemas and not messages:
        raise BagError(f'{mcap}: not an MCAP file, or nothing complete in it')
    return schemas, channels, messages, footer


def _typestore_for(schemas: Dict[int, Schema]):
    """qg's and ROS's types, plus any other type the file defines (to hash it for the bag)."""
    store = qg_typestore()
    for schema in schemas.values():
        if schema.name in store.fielddefs or schema.encoding != 'ros2msg':
            continue
        text = schema.data.decode()
        parts = text.split('\n' + _SEPARATOR + '\n')
        types = get_types_from_msg(parts[0], schema.name)
        for part in parts[1:]:
            header, _, body = part.partition('\n')
            types.update(get_types_from_msg(body, header.removeprefix('MSG: ').strip()))
        store.register(types)
    return store


def _qos(channel: Channel) -> List[Qos]:
    text = channel.metadata.get('offered_qos_profiles', '')
    try:
        return parse_qos(text) if text else []
    except Exception:  # noqa: BLE001 - unreadable QoS metadata: record without it
        return []


def reindex_bag(path: Path) -> ReindexReport:
    folder, mcap = _mcap_file(Path(path))
    schemas, channels, messages, complete = _read_stream(mcap)
    store = _typestore_for(schemas)
    rebuilt = folder.with_name(folder.name + '.reindexing')
    if rebuilt.exists():
        shutil.rmtree(rebuilt)
    counts: Dict[str, int] = {}
    with Writer(rebuilt, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {}
        for cid, channel in sorted(channels.items()):
            schema = schemas.get(channel.schema_id)
            if schema is None:
                continue
            connections[cid] = writer.add_connection(
                channel.topic, schema.name, typestore=store, offered_qos_profiles=_qos(channel))
            counts.setdefault(channel.topic, 0)
        for message in messages:
            connection = connections.get(message.channel_id)
            if connection is not None:
                writer.write(connection, message.log_time, message.data)
                counts[connection.topic] += 1
    damaged = mcap.with_name(mcap.name + '.damaged')
    mcap.rename(damaged)
    new_mcap = rebuilt / f'{rebuilt.name}.mcap'
    new_mcap.rename(folder / mcap.name)
    metadata = (rebuilt / 'metadata.yaml').read_text().replace(rebuilt.name + '.mcap', mcap.name)
    (folder / 'metadata.yaml').write_text(metadata)
    shutil.rmtree(rebuilt)
    return ReindexReport(folder, damaged, counts, complete)


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog='qg-reindex', description=__doc__.split('\n\n')[0])
    parser.add_argument('bag', type=Path, help='the bag folder, or its .mcap file')
    args = parser.parse_args(argv)
    try:
        report = reindex_bag(args.bag)
    except (QgError, OSError) as exc:
        sys.stderr.write(f'error: {one_line(exc)}\n')
        return EXIT_USER_ERROR
    print('\n'.join(report.lines()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
