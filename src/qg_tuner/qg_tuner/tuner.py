"""The tuner called as a function (no rclpy): a recording and typed options in, the rows and the
report out, the files named written (all or none). ``qg tune`` (``qg_tuner.cli``) parses its
command line into these options and calls ``tune``; run_stack (``qg_stack.stack``) calls it
directly, with no command line in between.

    run = tune(Path('bags/conventional'), TunerOptions(scenario='my.yaml'),
               files=TunerFiles(parameters=Path('step_injection.yaml')))
    run.rows, run.report          # the JSON rows per direction, the TuningReport

``tune`` says what it found through ``say`` / ``warn`` (one line each), as the command prints
it. A bad recording, scenario or option raises a QgError with one line (``TunerWriteError``
when the files cannot be written); an unreadable file an OSError.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Tuple, Union

from qg_common.atomic_files import Content, write_all
from qg_common.directions import direction_label
from qg_common.errors import QgError, one_line
from qg_common.scenario import Scenario, load_scenario
from qg_recording.axis_recording import AxisRecording
from qg_recording.bag import TopicFields, read_axis_recording
from qg_recording.csv_reader import CsvColumns, looks_like_csv, read_csv_trace

from .loop_model import LoopModel, loop_from_scenario
from .parameter_file import parameter_file_text
from .tune_options import TuneOptions
from .tune_recording import TuningReport, tune_recording
from .tuner_rows import result_table, results_as_dicts
from .tuning import TuningResult

__all__ = ['ReadOptions', 'TunerOptions', 'TunerFiles', 'TunerRun',
           'TunerWriteError', 'read_recording', 'tune', 'tune_bag']


class TunerWriteError(QgError):
    """The tuner's files could not be written (nothing was)."""


@dataclass(frozen=True)
class ReadOptions:
    """How to read the recording: a bag by ``bag`` (topic and field paths, scales, sign;
    ``qg_recording.bag.TopicFields``), a CSV trace (``csv``, or a .csv .tsv .txt file) by
    ``columns`` (``qg_recording.csv_reader.CsvColumns``); ``given``: the reading options as the
    command line gave them, for the HTML report."""

    bag: TopicFields = field(default_factory=TopicFields)
    columns: CsvColumns = field(default_factory=CsvColumns)
    csv: bool = False
    given: Tuple[str, ...] = ()


@dataclass(frozen=True)
class TunerOptions:
    """Everything the tuner takes besides the recording: the scenario (a file, '' the default
    scenario, or one already read), the closed loop of eq. (9) (None: the scenario's;
    ``loop_from_scenario`` with any value replaced), how to read the recording, how to tune."""

    scenario: Union[Scenario, str, Path] = ''
    loop: Optional[LoopModel] = None
    reading: ReadOptions = field(default_factory=ReadOptions)
    tuning: TuneOptions = field(default_factory=TuneOptions)


@dataclass(frozen=True)
class TunerFiles:
    """The files to write (None: not written): the ROS parameter file the controller loads
    (with its node key, None: ``/**``), the JSON rows, a figure like Fig. 7/9 (PNG), the HTML
    report."""

    parameters: Optional[Path] = None
    node: Optional[str] = None
    json: Optional[Path] = None
    figure: Optional[Path] = None
    report: Optional[Path] = None


@dataclass(frozen=True, eq=False)
class TunerRun:
    """One tuning: where from, the scenario and loop, the recording, the report, the JSON rows
    per direction, the parameter file's text and what was said (the warnings too)."""

    source: str
    scenario: Scenario
    loop: LoopModel
    trace: AxisRecording
    report: TuningReport
    rows: List[dict]
    parameters: str
    said: Tuple[str, ...]

    @property
    def results(self) -> Dict[int, TuningResult]:
        return self.report.results


def read_recording(path: Path, reading: Optional[ReadOptions] = None) -> AxisRecording:
    """The AxisRecording of a bag or a CSV trace, as ``reading`` says (QgError: one line)."""
    reading = reading or ReadOptions()
    if looks_like_csv(path) or reading.csv:
        return read_csv_trace(path, reading.columns)
    return read_axis_recording(path, reading.bag)


def _stderr(line: str) -> None:
    print(line, file=sys.stderr)


def tune(recording: Path, options: Optional[TunerOptions] = None, *,
         files: Optional[TunerFiles] = None, say: Callable[[str], None] = print,
         warn: Callable[[str], None] = _stderr) -> TunerRun:
    """Read ``recording``, tune it (``tune_recording``), say what was found (``say`` the
    lines, ``warn`` the warnings), write ``files`` (all or none) and name each written."""
    options = options or TunerOptions()
    files = files or TunerFiles()
    scenario = (options.scenario if isinstance(options.scenario, Scenario)
                else load_scenario(options.scenario or None))
    loop = options.loop or loop_from_scenario(scenario)
    trace = read_recording(recording, options.reading)
    report = tune_recording(trace, loop, options.tuning)
    source = str(recording)
    tuning = options.tuning
    said: List[str] = []          # what the command says, for the HTML report too

    def out(line: str) -> None:
        said.append(line)
        say(line)

    out(f'tuned from {source} (scenario "{scenario.name}", e_us model {tuning.step_model}, '
        f'eq. (10) over the {"inverse lobe" if tuning.eq10 == "lobe" else "whole window"})')
    out(f'closed loop: {loop.describe()}')
    for line in report.lines:
        out(line)
    for line in report.warnings:
        said.append(line)
        warn(line)
    for line in result_table(report.results).splitlines():
        out(line)
    rows = results_as_dicts(report.results, report)
    parameters = parameter_file_text(
        report.results, source, files.node,
        comments=[f'closed loop: {loop.describe()}'] + [
            f'{direction_label(d)}: {report.other_form[d]}' for d in sorted(report.other_form)])
    run = TunerRun(source=source, scenario=scenario, loop=loop, trace=trace, report=report,
                   rows=rows, parameters=parameters, said=tuple(said))
    written = _write_files(run, recording, options, files)
    names = {files.parameters: 'parameter file', files.json: 'json', files.figure: 'figure',
             files.report: 'report'}
    for path in written:
        say(f'{names[path]}: {path}')
    return run


def _write_files(run: TunerRun, recording: Path, options: TunerOptions,
                 files: TunerFiles) -> List[Path]:
    contents: Dict[Path, Content] = {}
    if files.parameters is not None:
        contents[files.parameters] = run.parameters
    if files.json:
        contents[files.json] = json.dumps(run.rows, indent=2) + '\n'
    if files.figure:
        from .figures import tuning_figure
        contents[files.figure] = lambda tmp: tuning_figure(run.results, tmp)
    if files.report:
        from .html_report import tuning_report_html
        contents[files.report] = lambda tmp: tmp.write_text(tuning_report_html(
            recording, run.trace, run.report, run.rows, list(run.said), run.parameters,
            files.parameters, list(options.reading.given)))
    try:
        write_all(contents)
    except (OSError, ValueError) as exc:
        raise TunerWriteError(f'cannot write the result: {one_line(exc)}') from None
    return list(contents)


def tune_bag(bag: Path, scenario: Scenario, *, topic: str = '/tracking_error',
             step_model: str = 'continuous', relaxation: str = 'cutoff',
             glitch_tolerance: float = 0.05, noise_floor_m: Optional[float] = None,
             window_s: Optional[float] = None, max_gap_samples: int = 3, eq10: str = 'lobe',
             report=print) -> Dict[int, TuningResult]:
    """Read a bag's /tracking_error (or ``topic``) and tune every reversal direction it holds.

    The defaults of the command line (noise floor None: one encoder count on a quantized
    trace). report(line) gets the tuner's lines. Raises BagError, TraceError or TuningError.
    """
    trace = read_axis_recording(bag, TopicFields(topic=topic))
    result = tune_recording(trace, loop_from_scenario(scenario), TuneOptions(
        step_model=step_model, relaxation=relaxation, glitch_tolerance=glitch_tolerance,
        noise_floor_m=noise_floor_m, window_s=window_s, max_gap_samples=max_gap_samples,
        eq10=eq10))
    for line in result.lines + result.warnings:
        report(line)
    return result.results
