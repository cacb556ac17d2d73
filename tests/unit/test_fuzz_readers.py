"""Property-based tests (Hypothesis) of the readers and the tuner command: whatever a file
holds (random text or numbers as CSV, random or truncated bytes as MCAP or db3, NaN and inf,
time going backwards, huge values, nothing at all) a reader gives a recording or raises one
QgError, and the command gives a result or one ``error:`` line with exit 2, never a
traceback, and writes nothing on error. The undamaged inputs must read, and give the numbers
written (a reader that refuses everything fails here); a damaged bag may still read (a byte
flipped inside a number is another number: SQLite keeps no checksum of it), else one QgError.
Derandomized, with a bounded number of examples, so that the module takes a few seconds in CI."""

from __future__ import annotations

import tempfile
import warnings
from pathlib import Path
from typing import List, Optional, Tuple

import numpy as np
import pytest
from foreign_recordings import JOINT_STATE_OPTIONS, write_joint_state_bag
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from recordings import trace_of_run, write_axis_bag

from qg_common.errors import QgError
from qg_recording.axis_recording import AxisRecording
from qg_recording.bag import TopicFields, read_axis_recording, read_motion_recording
from qg_recording.csv_reader import read_csv_motion, read_csv_trace
from qg_tuner import cli

FUZZ = settings(derandomize=True, database=None, deadline=None, max_examples=40,
                suppress_health_check=[HealthCheck.too_slow])
FEW = settings(FUZZ, max_examples=15)

# Floats as a drive's export may hold them: ordinary, tiny, huge, inf, NaN.
NUMBERS = st.one_of(st.floats(-1e3, 1e3), st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([0.0, 1e308, -1e308, 5e-324, float('nan'), float('inf')]))
HEADERS = ['time,reference,position', 'time;reference;error', 't\tr\tx', 'r,x',
           'Time [ms];Position setpoint [mm];Actual position [mm]', '']


def tune_in_process(recording: Path, folder: Path, *extra: str) -> Tuple[int, List[str], List[str]]:
    """The tune command on ``recording`` (dry run, the JSON named): exit code, output, errors."""
    out: List[str] = []
    err: List[str] = []
    args = cli.parse_args([str(recording), '--dry-run', '--json', str(folder / 'out.json'),
                           *extra])
    with warnings.catch_warnings():
        warnings.simplefilter('error')       # a warning printed is not one error line either
        code, _ = cli.run(args, say=out.append, warn=err.append)
    return code, out, err


def assert_result_or_one_error(code: int, err: List[str], folder: Path, inputs: set) -> None:
    written = {p.name for p in folder.iterdir()} - inputs
    if code == 0:
        assert written == {'out.json'}
        return
    assert code == 2
    errors = [line for line in err if line.startswith('error: ')]
    assert len(errors) == 1 and '\n' not in errors[0], err
    assert written == set(), f'written on error: {written}'


def read_or_qg_error(read, *args) -> None:
    try:
        read(*args)
    except QgError as exc:
        assert '\n' not in str(exc)


# -- CSV ----------------------------------------------------------------------------------

@FUZZ
@given(text=st.text(max_size=400))
@example(text='')
@example(text='time,reference,position\n')
@example(text='time,reference,position\n0,0,0\n')
def test_random_text_as_csv(text):
    with tempfile.TemporaryDirectory() as name:
        path = Path(name) / 'trace.csv'
        path.write_text(text, encoding='utf-8')
        read_or_qg_error(read_csv_trace, path)
        read_or_qg_error(read_csv_motion, path)


@FUZZ
@given(data=st.binary(max_size=300))
def test_random_bytes_as_csv(data):
    with tempfile.TemporaryDirectory() as name:
        path = Path(name) / 'trace.csv'
        path.write_bytes(data)
        read_or_qg_error(read_csv_trace, path)
        folder = Path(name)
        code, _, err = tune_in_process(path, folder)
        assert_result_or_one_error(code, err, folder, {'trace.csv'})


@FUZZ
@given(header=st.sampled_from(HEADERS), rows=st.lists(st.lists(NUMBERS, min_size=1, max_size=4),
                                                      max_size=40),
       delimiter=st.sampled_from([',', ';', '\t']), comma=st.booleans())
def test_random_numbers_as_csv(header, rows, delimiter, comma):
    lines = [header.replace(',', delimiter)] if header else []
    for row in rows:
        cells = [repr(v) for v in row]
        lines.append(delimiter.join(c.replace('.', ',') if comma and delimiter != ',' else c
                                    for c in cells))
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        path = folder / 'trace.csv'
        path.write_text('\n'.join(lines) + '\n')
        read_or_qg_error(read_csv_trace, path)
        code, _, err = tune_in_process(path, folder)
        assert_result_or_one_error(code, err, folder, {'trace.csv'})


@FUZZ
@given(header=st.sampled_from(['time_s,current_a,position_m', 't,i,x', '']),
       rows=st.lists(st.lists(NUMBERS, min_size=3, max_size=3), max_size=40))
def test_the_identification_on_random_numbers(header, rows):
    from qg_tuner import identify_cli
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        path = folder / 'motion.csv'
        path.write_text('\n'.join(([header] if header else []) + [
            ','.join(repr(v) for v in row) for row in rows]) + '\n')
        err: List[str] = []
        args = identify_cli.parse_args([str(path), '--csv', '--out', str(folder / 'out.json')])
        with warnings.catch_warnings():
            warnings.simplefilter('error')
            code = identify_cli.run(args, say=lambda line: None, warn=err.append)
        assert_result_or_one_error(code, err, folder, {'motion.csv'})


@pytest.fixture(scope='module')
def good_trace(scenario):
    """t, r, x and e of the conventional compensation on the paper's motion (2 s at 1 kHz)."""
    from qg_stack.closed_loop import simulate
    return trace_of_run(simulate(scenario, 'conventional'))


MUTATIONS = st.lists(st.tuples(
    st.sampled_from(['nan', 'inf', 'huge', 'backwards', 'repeat', 'cut']),
    st.integers(0, 999), st.integers(0, 2)), max_size=4)


@FEW
@given(mutations=MUTATIONS)
@example(mutations=[])
def test_damaged_traces_tune_or_fail_in_one_line(good_trace, mutations):
    t = good_trace.t_s.copy()
    columns = np.column_stack([t, good_trace.reference_m, good_trace.position_m])
    for kind, row, column in mutations:
        row = min(row, len(columns) - 1)
        if kind == 'nan':
            columns[row, column] = np.nan
        elif kind == 'inf':
            columns[row, column] = np.inf
        elif kind == 'huge':
            columns[row, column] = 1e300
        elif kind == 'backwards':
            columns[row:row + 50, 0] = columns[row:row + 50, 0][::-1]
        elif kind == 'repeat':
            columns[row:row + 5, 0] = columns[row, 0]
        elif kind == 'cut':
            columns = columns[:max(row, 1)]
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        path = folder / 'trace.csv'
        np.savetxt(path, columns, delimiter=',', header='time,reference,position', comments='')
        code, _, err = tune_in_process(path, folder)
        assert_result_or_one_error(code, err, folder, {'trace.csv'})
        if not mutations:
            assert code == 0, err
            read = read_csv_trace(path)
            for name in ('t_s', 'reference_m', 'position_m'):
                np.testing.assert_array_equal(getattr(read, name), getattr(good_trace, name))


# -- bags ---------------------------------------------------------------------------------

@pytest.fixture(scope='module')
def short_trace(good_trace):
    """The first 600 samples of the good trace: what the bags hold."""
    return trace_of_run(good_trace, drop=np.arange(600, len(good_trace)))


@pytest.fixture(scope='module')
def good_bags(tmp_path_factory, short_trace):
    """The bytes of small bags (rosbags' Writer): /tracking_error with r, x, e as MCAP
    ('.mcap') and SQLite3 ('.db3'); /joint_states with the setpoint on /axis/setpoint ('js')."""
    folder = tmp_path_factory.mktemp('fuzz_bags')
    short = short_trace
    bags = {f'.{suffix}': next(write_axis_bag(folder / storage, short, bookkeeping=False,
                                              storage=storage).glob(f'*.{suffix}'))
            for storage, suffix in (('mcap', 'mcap'), ('sqlite3', 'db3'))}
    bags['js'] = next(write_joint_state_bag(folder / 'js', short).glob('*.mcap'))
    return {name: Bytes(path.read_bytes()) for name, path in bags.items()}


class Bytes(bytes):
    """A bag's bytes, shown by their length in a failing example."""

    def __repr__(self) -> str:
        return f'<{len(self)} bytes>'


BAGS = ['.mcap', '.db3', 'js']
JOINT_STATES = TopicFields(topic='/joint_states', position='position[0]',
                           reference='/axis/setpoint:data')


def read_bag_file(kind: str, data: bytes, written: Optional[AxisRecording] = None) -> None:
    """Every reader on ``data`` as a bare bag file (kind: a key of good_bags). ``written``:
    the bag is undamaged and holds that trace: the reader of its topic gives its numbers, the
    readers of topics it lacks one QgError each."""
    with tempfile.TemporaryDirectory() as name:
        path = Path(name) / ('bag.mcap' if kind == 'js' else f'bag{kind}')
        path.write_bytes(data)
        own, other = ((JOINT_STATES, TopicFields(topic='/tracking_error')) if kind == 'js'
                      else (TopicFields(topic='/tracking_error'), JOINT_STATES))
        if written is None:
            for fields in (own, other):
                read_or_qg_error(read_axis_recording, path, fields)
            read_or_qg_error(read_motion_recording, path)
            return
        read = read_axis_recording(path, own)
        for name in ('reference_m', 'position_m'):
            np.testing.assert_array_equal(getattr(read, name), getattr(written, name))
        np.testing.assert_allclose(read.t_s - read.t_s[0], written.t_s - written.t_s[0],
                                   rtol=0.0, atol=1e-9)     # stamps in whole nanoseconds
        for lacking in (lambda: read_axis_recording(path, other),
                        lambda: read_motion_recording(path)):
            with pytest.raises(QgError) as refused:
                lacking()
            assert '\n' not in str(refused.value)


@FUZZ
@given(suffix=st.sampled_from(['.mcap', '.db3']), data=st.binary(max_size=400))
@example(suffix='.mcap', data=b'')
@example(suffix='.db3', data=b'')
@example(suffix='.mcap', data=b'\x89MCAP0\r\n')
@example(suffix='.db3', data=b'SQLite format 3\x00')
def test_random_bytes_as_a_bag(suffix, data):
    read_bag_file(suffix, data)


DAMAGE = dict(cut=st.floats(0.0, 1.0),
              flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), max_size=3))


def damaged(data: bytes, cut: float, flips) -> bytes:
    """``data`` with bytes overwritten at the fractions ``flips`` and cut at ``cut`` (1: whole)."""
    out = bytearray(data)
    for where, value in flips:
        out[min(int(where * len(out)), len(out) - 1)] = value
    return bytes(out[:int(cut * len(out))] if cut < 1.0 else out)


@FUZZ
@given(kind=st.sampled_from(BAGS), **DAMAGE)
@example(kind='.mcap', cut=1.0, flips=[])
@example(kind='.db3', cut=1.0, flips=[])
@example(kind='js', cut=1.0, flips=[])
def test_truncated_or_damaged_bags(good_bags, short_trace, kind, cut, flips):
    data = damaged(good_bags[kind], cut, flips)
    read_bag_file(kind, data, short_trace if data == good_bags[kind] else None)


@FEW
@given(kind=st.sampled_from(BAGS), **DAMAGE)
def test_the_tuner_on_damaged_bags(good_bags, kind, cut, flips):
    options = JOINT_STATE_OPTIONS if kind == 'js' else []
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        path = folder / ('bag.mcap' if kind == 'js' else f'bag{kind}')
        path.write_bytes(damaged(good_bags[kind], cut, flips))
        code, _, err = tune_in_process(path, folder, *options)
        assert_result_or_one_error(code, err, folder, {path.name})
