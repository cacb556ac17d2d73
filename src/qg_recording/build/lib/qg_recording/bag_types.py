"""A rosbags typestore of ROS 2 Jazzy that also knows the qg_msgs types (no rclpy).

The qg_msgs definitions are read from the ``.msg`` files themselves, so the typestore
always matches the messages the nodes publish:

1. the installed ``share/qg_msgs/msg`` found through the ament index (a sourced
   workspace, or ``AMENT_PREFIX_PATH`` without ``ament_index_python``);
2. else ``src/qg_msgs/msg`` of the source tree this file lives in.

Bags written with this typestore embed the full ``ros2msg`` definitions (nested types
included), so a machine without qg_msgs decodes them.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path
from typing import Dict, List, Optional, Tuple

from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from .errors import BagTypesError

PACKAGE = 'qg_msgs'

# Full rosbags / rosbag2 type names of the messages the graph publishes.
TRACKING_ERROR_TYPE = 'qg_msgs/msg/TrackingError'
ENCODER_SAMPLE_TYPE = 'qg_msgs/msg/EncoderSample'
CURRENT_COMMAND_TYPE = 'qg_msgs/msg/CurrentCommand'
PLANT_DIAGNOSTICS_TYPE = 'qg_msgs/msg/PlantDiagnostics'
STEP_INJECTION_TYPE = 'qg_msgs/msg/StepInjection'
STEP_INJECTION_SET_TYPE = 'qg_msgs/msg/StepInjectionSet'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'

HEADER_TYPE = 'std_msgs/msg/Header'
TIME_TYPE = 'builtin_interfaces/msg/Time'


def _share_dirs_from_ament() -> List[Path]:
    dirs: List[Path] = []
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            dirs.append(Path(get_package_share_directory(PACKAGE)) / 'msg')
        except (PackageNotFoundError, OSError, ValueError):
            pass  # not installed, or AMENT_PREFIX_PATH unset
    except ImportError:
        pass
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / 'share' / PACKAGE / 'msg')
    return dirs


def _source_tree_dir() -> Path:
    # src/qg_recording/qg_recording/bag_types.py -> src/qg_msgs/msg
    return Path(__file__).resolve().parent.parent.parent / PACKAGE / 'msg'


def find_msg_dir(explicit: Optional[Path] = None) -> Path:
    """The folder holding qg_msgs' ``*.msg`` files (installed first, then the source tree)."""
    candidates = [Path(explicit)] if explicit is not None else (
        _share_dirs_from_ament() + [_source_tree_dir()])
    for candidate in candidates:
        if candidate.is_dir() and any(candidate.glob('*.msg')):
            return candidate
    raise BagTypesError(
        f'the {PACKAGE} message definitions were not found (looked in '
        + ', '.join(str(c) for c in candidates)
        + '): source the workspace (ros2_ws/install/setup.bash) or run from the source tree')


def qg_msg_definitions(msg_dir: Optional[Path] = None) -> Dict[str, str]:
    """``{'qg_msgs/msg/Name': text of Name.msg}`` for every message of qg_msgs."""
    folder = find_msg_dir(msg_dir)
    return {f'{PACKAGE}/msg/{path.stem}': path.read_text()
            for path in sorted(folder.glob('*.msg'))}


def register_qg_types(typestore: Typestore, msg_dir: Optional[Path] = None) -> Typestore:
    """Register every qg_msgs type in ``typestore`` (in place) and return it."""
    types = {}
    for name, text in qg_msg_definitions(msg_dir).items():
        try:
            types.update(get_types_from_msg(text, name))
        except TypesysError as exc:
            raise BagTypesError(f'cannot parse {name}: {exc}') from None
    try:
        typestore.register(types)
    except TypesysError as exc:
        raise BagTypesError(f'cannot register the {PACKAGE} types: {exc}') from None
    return typestore


@functools.lru_cache(maxsize=None)
def qg_typestore() -> Typestore:
    """The ROS 2 Jazzy typestore with qg_msgs registered (built once per process)."""
    return register_qg_types(get_typestore(Stores.ROS2_JAZZY))


def first_fields(typestore: Typestore, msgtype: str, count: int = 2) -> List[Tuple[str, str]]:
    """``[(field name, type name), ...]`` of the first fields of ``msgtype``.

    The type name is the full message name for nested messages and the primitive
    name (``uint64``, ``float64``, ...) for base types; arrays give ``''``.
    """
    try:
        _, fields = typestore.fielddefs[msgtype]
    except KeyError:
        raise BagTypesError(f'message type {msgtype} is not in the typestore') from None
    out: List[Tuple[str, str]] = []
    for name, desc in fields[:count]:
        kind, detail = desc
        # rosbags: Nodetype.BASE = 1 -> (name, size); Nodetype.NAME = 2 -> 'pkg/msg/Type'
        if int(kind) == 1:
            out.append((name, str(detail[0])))
        elif int(kind) == 2:
            out.append((name, str(detail)))
        else:
            out.append((name, ''))
    return out
