"""Recordings of the identification motion for the tests: in-process runs (mode none) written
as /encoder and /current_command by rosbags' Writer (another tool than qg's recorder), or as
a drive's CSV trace."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Optional, Sequence

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from qg_common.scenario import Scenario, read_scenario_yaml, scenario_directory, scenario_from_mapping
from qg_recording.bag_types import CURRENT_COMMAND_TYPE, ENCODER_SAMPLE_TYPE, qg_typestore
from qg_stack.closed_loop import simulate
from qg_tuner.friction_identification import identification_motion


def scenario_with(plant: Optional[Dict[str, Any]] = None, friction: Optional[Dict[str, Any]] = None,
                  name: str = 'default.yaml') -> Scenario:
    """A bundled scenario with some plant keys (and plant friction keys) changed."""
    data = read_scenario_yaml((scenario_directory() / name).read_text())
    data['plant'].update(plant or {})
    if friction:
        data['plant'].setdefault('friction', {})
        data['plant']['friction'] = {**(data['plant']['friction'] or {}), **friction}
    return scenario_from_mapping(data)


def identification_run(scenario: Scenario, cycles: Optional[int] = None) -> Dict[str, np.ndarray]:
    """The scenario's identification motion run by the controller in mode none."""
    motion = identification_motion(scenario)
    changes = {} if cycles is None else {'cycles': cycles}
    run_scenario = motion.apply(scenario).with_reference(**changes)
    return simulate(run_scenario, 'none')


def _stamp(ts, ns: int):
    return ts.types['builtin_interfaces/msg/Time'](sec=ns // 1_000_000_000,
                                                   nanosec=ns % 1_000_000_000)


def write_identification_bag(path: Path, run: Dict[str, np.ndarray], sample_period_s: float,
                             resolution_m: float = 1e-9, first: int = 0,
                             last: Optional[int] = None, topics=('/encoder', '/current_command'),
                             position_override: Optional[np.ndarray] = None,
                             lost_encoder_steps: Sequence[int] = ()) -> Path:
    """/encoder and /current_command of samples first .. last of ``run`` (as the nodes publish),
    the encoder samples of ``lost_encoder_steps`` left out (lost on the way)."""
    ts = qg_typestore()
    header_type = ts.types['std_msgs/msg/Header']
    encoder_type = ts.types[ENCODER_SAMPLE_TYPE]
    command_type = ts.types[CURRENT_COMMAND_TYPE]
    period_ns = int(round(sample_period_s * 1e9))
    position = run.position_m if position_override is None else position_override
    last = run.t_s.size if last is None else last
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {}
        if '/encoder' in topics:
            connections['/encoder'] = writer.add_connection('/encoder', ENCODER_SAMPLE_TYPE,
                                                            typestore=ts)
        if '/current_command' in topics:
            connections['/current_command'] = writer.add_connection(
                '/current_command', CURRENT_COMMAND_TYPE, typestore=ts)
        for k in range(first, last):
            ns = k * period_ns
            header = header_type(stamp=_stamp(ts, ns), frame_id='x_axis')
            x = float(position[k])
            if '/encoder' in connections and k not in lost_encoder_steps:
                msg = encoder_type(header=header, step=k,
                                   position_counts=int(round(x / resolution_m)) if np.isfinite(x) else 0,
                                   position_m=x, resolution_m=resolution_m)
                writer.write(connections['/encoder'], ns,
                             ts.serialize_cdr(msg, ENCODER_SAMPLE_TYPE))
            if '/current_command' in connections:
                msg = command_type(header=header, step=k,
                                   current_a=float(run.current_total_a[k]))
                writer.write(connections['/current_command'], ns + 1000,
                             ts.serialize_cdr(msg, CURRENT_COMMAND_TYPE))
    return path


def write_identification_csv(path: Path, run: Dict[str, np.ndarray],
                             header: str = 'time_s,current_a,position_m',
                             order=('t_s', 'current_total_a', 'position_m')) -> Path:
    """A drive's trace: one row per period (columns in ``order``)."""
    lines = [header] if header else []
    columns = [getattr(run, name) for name in order]
    lines += [','.join(repr(float(c[k])) for c in columns) for k in range(run.t_s.size)]
    path.write_text('\n'.join(lines) + '\n')
    return path
