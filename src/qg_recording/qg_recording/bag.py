"""Reading the tracking error e_c from a rosbag2 bag (no rclpy).

``read_tracking_error(path)`` opens, with rosbags' ``AnyReader``:

- a bag folder (``metadata.yaml`` + MCAP or SQLite3 storage): from the ``recorder`` node,
  from rosbags' own Writer, or from ``ros2 bag record`` of Jazzy (MCAP by default);
- a bare ``.mcap`` or ``.db3`` file, or a folder holding exactly one of them without
  ``metadata.yaml`` (a recording whose metadata was never written).

Messages are decoded with the definitions embedded in the bag; a bag without them
(older rosbag2 SQLite3 bags) is decoded with the qg_msgs typestore of ``bag_types``.

``read_axis_recording(path, fields)`` reads any topic of any type into an ``AxisRecording`` (the
reference, the error or the position, and a time, by field paths such as ``reference_m``,
``pose.position.x``, ``position[0]``), the controller's bookkeeping only when the topic is qg's
TrackingError and has it filled in (a foreign bag of that type with only r, x and e is fine,
and so is an older TrackingError without ``current_limited`` or ``mode``).

``read_motion_recording(path)`` reads an identification run: the encoder (/encoder, step and
position) and the commanded current (/current_command, step and current), joined by step into
one ``AxisRecording`` (``position_m``, ``current_total_a``; NaN where one topic lacks a step).

Every problem with the bag is a ``BagError`` whose message is one line naming the path:
missing path, unreadable (permission), not a bag, a bag still being written (an MCAP
without its footer, or a folder without metadata.yaml whose storage file a live process
holds open), a storage file that metadata.yaml lists but that is missing, truncated or
corrupt storage, no such topic (the topics the bag has are listed), wrong message type or
fields, no messages, non-finite samples.

The readers live beside this module, one job each: ``bag_open`` (paths, storage, errors,
typestore), ``bag_tracking`` (TrackingError), ``field_path`` + ``axis_reader`` (any topic),
``bag_diagnostics`` (the plant's diagnostics), ``bag_motion`` (an identification run). This
module is their one public face: every name below is importable from here.
"""

from .axis_reader import TopicFields, read_axis_recording
from .bag_diagnostics import (
    PLANT_DIAGNOSTICS_TYPE,
    read_graph_topics,
    read_plant_diagnostics,
    with_plant_diagnostics,
)
from .bag_motion import read_motion_recording
from .bag_open import (
    CURRENT_COMMAND_TOPIC,
    ENCODER_TOPIC,
    STORAGE_SUFFIXES,
    TRACKING_ERROR_TOPIC,
    bag_topics,
    resolve_bag_path,
)
from .bag_tracking import read_tracking_error
from .errors import BagError
from .field_path import RECEIVE_TIME

__all__ = ['BagError', 'TRACKING_ERROR_TOPIC', 'ENCODER_TOPIC', 'CURRENT_COMMAND_TOPIC',
           'STORAGE_SUFFIXES', 'RECEIVE_TIME', 'PLANT_DIAGNOSTICS_TYPE', 'TopicFields',
           'resolve_bag_path', 'bag_topics', 'read_tracking_error', 'read_axis_recording',
           'read_plant_diagnostics', 'read_graph_topics', 'with_plant_diagnostics',
           'read_motion_recording']
