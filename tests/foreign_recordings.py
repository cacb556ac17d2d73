"""Recordings as other tools make them, from a run's r, x (AxisRecording): a plain CSV in SI
units, a drive scope's export (preamble, tabs, decimal commas, German headers, the drive's
x - r in um) and a bag of sensor_msgs/JointState with the setpoint on a std_msgs/Float64
topic (rosbags' Writer, MCAP, the definitions embedded, as ``ros2 bag record`` writes them);
a bag with its topics renamed (a graph under a namespace)."""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List

import numpy as np

from qg_recording.axis_recording import AxisRecording

# The options that read each one with the tuner (besides the file).
DRIVE_SCOPE_OPTIONS = ['--csv-time-column', 'Zeit [ms]', '--csv-reference-column',
                       'Lagesollwert [mm]', '--csv-error-column', 'Schleppabstand [µm]',
                       '--error-sign', '-1']
JOINT_STATE_OPTIONS = ['--topic', '/joint_states', '--position-field', 'position[0]',
                       '--reference-field', '/axis/setpoint:data']


def write_si_csv(path: Path, run: AxisRecording) -> Path:
    """time [s], reference [m], position [m], comma-separated, one header row."""
    rows = np.column_stack([run.t_s, run.reference_m, run.position_m])
    np.savetxt(path, rows, delimiter=',', header='time,reference,position', comments='',
               fmt='%.15g')
    return Path(path)


def write_drive_scope_csv(path: Path, run: AxisRecording) -> Path:
    """A drive scope's export: preamble, tab-separated, decimal commas, German headers, time in
    ms, the setpoint in mm and the following error x - r in um."""
    lines: List[str] = ['Oszilloskop-Export Achse X', 'Abtastzeit 1 ms', '',
                        'Zeit [ms]\tLagesollwert [mm]\tSchleppabstand [µm]']
    for t, r, x in zip(run.t_s, run.reference_m, run.position_m):
        row = f'{t * 1e3:.3f}\t{r * 1e3:.12f}\t{(x - r) * 1e6:.9f}'
        lines.append(row.replace('.', ','))
    Path(path).write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return Path(path)


def write_joint_state_bag(path: Path, run: AxisRecording, period_ns: int = 1_000_000) -> Path:
    """/joint_states (sensor_msgs/JointState, position[0] = x [m], header stamp k Ts) and
    /axis/setpoint (std_msgs/Float64, data = r [m], no header), both received at k Ts."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    joint_state, float64 = store.types['sensor_msgs/msg/JointState'], store.types['std_msgs/msg/Float64']
    header, time = store.types['std_msgs/msg/Header'], store.types['builtin_interfaces/msg/Time']
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        states = writer.add_connection('/joint_states', 'sensor_msgs/msg/JointState', typestore=store)
        setpoints = writer.add_connection('/axis/setpoint', 'std_msgs/msg/Float64', typestore=store)
        for k, (r, x) in enumerate(zip(run.reference_m.tolist(), run.position_m.tolist())):
            ns = k * period_ns
            msg = joint_state(header=header(stamp=time(sec=ns // 1_000_000_000,
                                                       nanosec=ns % 1_000_000_000), frame_id=''),
                              name=['x'], position=np.array([x]), velocity=np.zeros(1),
                              effort=np.zeros(1))
            writer.write(states, ns, store.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
            writer.write(setpoints, ns, store.serialize_cdr(float64(data=r), 'std_msgs/msg/Float64'))
    return Path(path)


def renamed_topics(bag: Path, to: Path, names: Dict[str, str]) -> Path:
    """The bag copied to ``to`` with its topics renamed (``names``: old -> new), as a graph
    under a namespace records them; the messages as they were."""
    from rosbags.rosbag2 import Reader, Writer

    from qg_recording.bag_types import qg_typestore
    store = qg_typestore()
    with Reader(bag) as reader, Writer(to, version=9) as writer:
        out = {c.id: writer.add_connection(names.get(c.topic, c.topic), c.msgtype, typestore=store)
               for c in reader.connections}
        for connection, stamp, data in reader.messages():
            writer.write(out[connection.id], stamp, data)
    return Path(to)
