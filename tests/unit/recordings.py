"""Recordings for the tuner tests: simulated runs and planted cases as traces, bags and CSV files."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
from planted import planted_e_c

from qg_recording.axis_recording import AxisRecording
from qg_recording.bag_types import TRACKING_ERROR_TYPE, qg_typestore

RESOLUTION = 1e-9


def trace_of_run(run: AxisRecording, *, t_offset_s: float = 0.0, bookkeeping: bool = False,
                 drop: Optional[np.ndarray] = None, error_key: str = 'error_m') -> AxisRecording:
    """What a foreign recorder keeps of an in-process run (qg_stack.closed_loop.simulate):
    t, r, e, x; the controller's bookkeeping only with ``bookkeeping``."""
    keep = np.ones(run.t_s.size, dtype=bool)
    if drop is not None:
        keep[drop] = False
    kwargs = {}
    if bookkeeping:
        kwargs = dict(time_since_reversal_s=run.time_since_reversal_s[keep],
                      reversal_direction=run.reversal_direction[keep],
                      step=np.arange(run.t_s.size)[keep])
    return AxisRecording(t_s=run.t_s[keep] + t_offset_s, reference_m=run.reference_m[keep],
                         error_m=getattr(run, error_key)[keep],
                         position_m=(run.reference_m - getattr(run, error_key))[keep],
                         source='run', **kwargs)


def planted_run(e_us: np.ndarray, ts: float = 1e-3, cycles: int = 2,
                rounding_m: float = 0.0) -> AxisRecording:
    """The paper's reference r = A (1 - cos 2 pi t) with the planted e_c (planted.py) after
    every reversal (mirrored), and x = r - e; with rounding_m, x rounded to that grid (an
    encoder) and e = r - x again."""
    n = int(round(cycles / ts))
    t = np.arange(n) * ts
    r = 5e-3 * (1.0 - np.cos(2.0 * np.pi * t))
    e = np.zeros(n)
    window = planted_e_c(e_us)
    half = int(round(0.5 / ts))
    for m in range(1, 2 * cycles):
        d = -1 if m % 2 else 1
        k = m * half
        length = min(window.size, n - k, half)
        e[k:k + length] = -d * window[:length]
    x = r - e
    if rounding_m:
        x = np.round(x / rounding_m) * rounding_m
        e = r - x
    return AxisRecording(t_s=t, reference_m=r, error_m=e, position_m=x, source='planted')


def write_axis_bag(path: Path, run: AxisRecording, *, bookkeeping: bool = True, mode: str = 'conventional',
                   t0_ns: int = 0, period_ns: int = 1_000_000, keep: Optional[np.ndarray] = None,
                   msgtype: str = TRACKING_ERROR_TYPE, typestore=None, storage: str = 'mcap') -> Path:
    """A bag of /tracking_error written by rosbags' Writer; without bookkeeping only r, x, e and
    the header stamp are filled in (a foreign writer). storage: 'mcap' or 'sqlite3'."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    ts = typestore or qg_typestore()
    Header, Time = ts.types['std_msgs/msg/Header'], ts.types['builtin_interfaces/msg/Time']
    TrackingError = ts.types[msgtype]
    fields = {name for name in TrackingError.__dataclass_fields__}
    n = run.t_s.size
    indices = np.arange(n) if keep is None else np.flatnonzero(keep)
    plugin = StoragePlugin.SQLITE3 if storage == 'sqlite3' else StoragePlugin.MCAP
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        connection = writer.add_connection('/tracking_error', msgtype, typestore=ts)
        for k in indices:
            ns = t0_ns + int(k) * period_ns
            values = dict(header=Header(stamp=Time(sec=ns // 1_000_000_000,
                                                   nanosec=ns % 1_000_000_000), frame_id='x_axis'),
                          step=int(k) if bookkeeping else 0,
                          reference_m=float(run.reference_m[k]), position_m=float(run.position_m[k]),
                          error_m=float(run.error_m[k]))
            for name in ('current_feedforward_a', 'current_feedback_a',
                         'current_friction_compensation_a', 'current_step_injection_a',
                         'current_total_a'):
                values[name] = (float(getattr(run, name)[k])
                                if bookkeeping and getattr(run, name) is not None else 0.0)
            values['current_limited'] = False
            values['time_since_reversal_s'] = (float(run.time_since_reversal_s[k]) if bookkeeping
                                               else 0.0)
            values['reversal_direction'] = int(run.reversal_direction[k]) if bookkeeping else 0
            values['mode'] = mode if bookkeeping else ''
            msg = TrackingError(**{name: value for name, value in values.items() if name in fields})
            writer.write(connection, ns, ts.serialize_cdr(msg, msgtype))
    return path


def write_csv(path: Path, run: AxisRecording, *, t0_s: float = 0.0, decimal_comma: bool = True) -> Path:
    """A drive-tool style CSV: a preamble, a header with units, ';' and decimal commas."""
    lines = ['# Trace export, axis X', '# sample rate 1000 Hz', '',
             'Time [ms];Position setpoint [mm];Actual position [mm]']
    for t, r, x in zip(run.t_s, run.reference_m, run.position_m):
        row = f'{(t0_s + t) * 1e3:.6f};{r * 1e3:.12f};{x * 1e3:.12f}'
        lines.append(row.replace('.', ',') if decimal_comma else row)
    path.write_text('\n'.join(lines) + '\n')
    return path
