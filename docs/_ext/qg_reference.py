"""What the reference pages say, read from the code, without Sphinx (the tests use it too).

The graph's topics and services (names from the code's constants, each with its type and what
it carries), the commands' argparse parsers, the keys the JSON summaries are written with, the
main job's tables from a run's JSON: as Markdown lines for ``qg_docs``' directives, and as the
lists of what disagrees with the code (``topic_problems``, ``json_problems``).
"""

from __future__ import annotations

import argparse
import ast
import importlib
import importlib.util
import inspect
import textwrap
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Dict, List, Sequence, Tuple

REPO = Path(__file__).resolve().parents[2]
MSGS = REPO / 'src' / 'qg_msgs'
RUNS = REPO / 'docs' / 'results' / 'data'      # one run's JSON each: scripts/record_results.py

# -- the graph's topics and services ----------------------------------------------------------

# (the constant that names it, type, who publishes, what it carries)
TOPICS: Tuple[Tuple[str, str, str, str], ...] = (
    ('qg_common.topics.CLOCK_TOPIC', 'rosgraph_msgs/msg/Clock', 'plant (unless publish_clock '
     'is false)', 'simulated time, one tick per 1 ms control step'),
    ('qg_common.topics.ENCODER_TOPIC', 'qg_msgs/msg/EncoderSample', 'plant',
     'step k, encoder counts, position [m]'),
    ('qg_common.topics.CURRENT_COMMAND_TOPIC', 'qg_msgs/msg/CurrentCommand', 'controller',
     'the current for step k [A], after the limit'),
    ('qg_common.topics.TRACKING_ERROR_TOPIC', 'qg_msgs/msg/TrackingError', 'controller',
     'r, x, e = r - x and each part of the current (feedforward, feedback, friction '
     'compensation, injected step, total)'),
    ('qg_common.topics.PLANT_DIAGNOSTICS_TOPIC', 'qg_msgs/msg/PlantDiagnostics', 'plant',
     'the true state at the end of the period (position, velocity) and the true friction at '
     'each 10 us substep; that array only in the episodes that draw Fig. 6 (run_stack\'s '
     'none, conventional, proposed), empty in the others (identification, time-offset '
     'trials, the other cases) and in the circular test (StartEpisode `friction_substeps`; '
     'outside episodes the parameter `diagnostics_friction_substeps`, default filled)'),
    ('qg_common.topics.JOINT_STATES_TOPIC', 'sensor_msgs/msg/JointState', 'plant (unless '
     'publish_joint_states is false; the topic: joint_state_topic)', 'the stage as a joint, '
     'stamped t = k Ts: position (the encoder\'s, m; or rad = x / R with joint_type revolute), '
     'velocity, effort (the applied command in command_unit); the controller\'s samples with '
     'state_interface joint_state'),
    ('qg_common.topics.EFFORT_COMMANDS_TOPIC', 'std_msgs/msg/Float64MultiArray', 'controller '
     '(command_interface float64_multi_array; the topic: command_topic)', 'a '
     'forward_command_controller\'s commands: one value per command_joints, the stage\'s in '
     'command_unit, the others 0; no stamp (a lockstep plant takes it for the step it waits at)'),
    ('qg_common.topics.JOINT_COMMANDS_TOPIC', 'sensor_msgs/msg/JointState', 'controller '
     '(command_interface joint_state; the topic: command_topic)', 'the topic-based system '
     'interface\'s command: effort per command_joints in command_unit, stamped as the sample '
     'it answers (its step)'),
    ('qg_common.topics.STEP_INJECTION_TOPIC', 'qg_msgs/msg/StepInjectionSet', 'tuner, run_stack',
     '(tau_s, g_s) per reversal direction; transient local, so a controller started later '
     'gets the last one'),
    ('qg_plant_sim.node.PLANT_STATUS_TOPIC', 'qg_msgs/msg/PlantStatus', 'plant',
     'once a second of wall time: real-time factor, missed deadlines, command timeouts'),
    ('qg_common.episodes.EPISODE_STATUS_TOPIC', 'qg_msgs/msg/EpisodeStatus',
     'plant, controller (episodes:=true)', 'each node\'s end of an episode: steps done, exit '
     'code, real-time factor; latched, one message per node'),
    ('qg_common.diagnostics.DIAGNOSTICS_TOPIC', 'diagnostic_msgs/msg/DiagnosticArray',
     'plant, controller', 'once a second of wall time and at once when worse: each node\'s '
     'DiagnosticStatus (`qg: plant`, `qg: controller`), OK / WARN / ERROR with missed '
     'deadlines and late commands per second, following error, saturation, real-time factor, '
     'peers ([the lifecycle guide](../guides/lifecycle.md#diagnostics))'),
)

# (the constant that names it, type, the node that serves it, what it does)
SERVICES: Tuple[Tuple[str, str, str, str], ...] = (
    ('qg_common.episodes.START_EPISODE_SERVICE', 'qg_msgs/srv/StartEpisode', 'plant',
     'with episodes:=true: a new simulator of the episode\'s scenario at its initial state '
     '(friction memory, integrator, encoder, step 0), then `steps` periods, its diagnostics '
     'with or without the friction at each substep (`friction_substeps`); refused while an '
     'episode runs; the last `request_id` again (its answer lost) gets the same answer and '
     'starts nothing'),
    ('qg_common.episodes.START_EPISODE_SERVICE', 'qg_msgs/srv/StartEpisode', 'controller',
     'with episodes:=true: the law built afresh from the episode\'s scenario and the live '
     'parameters (mode, time offset, step): PID at rest, reference from its start, no reversal '
     'seen; answers samples 0 .. steps - 1; refused while an episode runs; the last '
     '`request_id` again gets the same answer and starts nothing'),
    ('qg_recording.node.SPLIT_BAG_SERVICE', 'qg_msgs/srv/SplitBag', 'recorder',
     'closes the bag once it holds each named topic up to its last step, opens the next '
     '(`output: \'\'`: records nothing until the next); the last `request_id` again gets '
     'the same answer and splits nothing'),
)

# Modules whose *_TOPIC / *_SERVICE constants are the graph's names: each must be above.
NAME_MODULES = ('qg_common.topics', 'qg_common.episodes', 'qg_common.diagnostics', 'qg_plant_sim.node',
                'qg_recording.node')

# -- the JSON summaries -------------------------------------------------------------------------

# name -> (functions whose literal keys make the level, key -> description), per level
JSON_SUMMARIES: Dict[str, Tuple[Tuple[str, Tuple[str, ...], Dict[str, str]], ...]] = {
    'run_stack': (
        ('top level', ('qg_stack.stack_report:summary', 'qg_stack.run_stack:report'), {
            'scenario': 'the scenario\'s name',
            'cases': 'per case: `{"reversals": [...]}`, one row per reversal (below)',
            'tuning': 'the tuned step of the paper\'s case (proposed), one row per direction '
                      '(below)',
            'bags': 'case -> its bag folder',
            'figures': 'the figure files written',
            'recorder': 'case -> the recorder\'s lines (`recorded N of N published ...`)',
            'steps_per_case': 'control steps of each case',
            'plant': 'which plant ran: `name` (qg_plant_sim or mujoco), `model_file` (MuJoCo\'s '
                     'MJCF file, else null), `joint`, `actuator` and a `note`: on MuJoCo the '
                     'model file is the plant and the scenario the controller\'s nominal model',
            'friction_table': 'which table the cases used (identified, model or a file) and, for '
                              'qg_plant_sim\'s stage, its largest deviation from the plant\'s true '
                              'branch over 0..10 um (`max_error_fraction_of_tc`; null on MuJoCo)',
            'time_offset_s': 'the tuned friction-table time offset [s] (null without one)',
            'time_offset_trials': 'the offsets tried and what each gave',
            'time_offset_and_step_tuning': 'the step tuned on the chosen offset\'s recording '
                                           '(case time_offset_and_step)',
            'real_time_factors': 'case -> simulated time per wall time, as its plant counted it',
            'learning': 'learned case -> its rounds (qg_tuner.learning): learned_from, runs, '
                        'kept_round, stop_reason, correction_file, options, rounds[] with each '
                        'round\'s RMS, glitch check, the lifted response its update used '
                        '(nominal, identified), peak current and reversals',
            'left_out': 'case -> why it was not run (the learned case where the paper\'s step '
                        'leaves little)',
            'wall_time_s': 'wall time of the whole run [s]',
        }),
        ('cases.CASE.reversals[]', ('qg_tuner.evaluation:ReversalMetrics.as_json',), {
            't_s': 'time of the reversal [s]',
            'direction': 'sign of the reference velocity after it',
            'glitch_um': 'the quadrant glitch, a magnitude [um]',
            'glitch_after_s': 'its time after the reversal, tau_q [s]',
            'inverse_peak_um': 'the inverse response\'s peak, a magnitude [um]',
            'inverse_after_s': 'its time after the reversal [s] (null: none)',
            'rms_um': 'RMS of the error over the window [um]',
        }),
        ('tuning[]', ('qg_stack.stack_report:summary.tuning',), {
            'direction': 'the reversal direction (-1: the paper\'s, + to -)',
            'tau_s': 'the step\'s time after the reversal [s]',
            'g_s_a': 'its size [A]',
            'relaxed': 'whether the relaxation of Section V-B was needed',
            'relaxation': 'which one (`cutoff ...`) or empty',
            'tau_q_s': 'time of the glitch [s]',
            'e_q_um': 'the glitch e_q [um]',
            'tau_i_s': 'start of the inverse response [s]',
            'method': 'how it was found',
        }),
    ),
    'tuner': (
        ('one row per direction', ('qg_tuner.tuner_rows:results_as_dicts',), {
            'direction': 'the reversal direction',
            'tau_q_s': 'time of the glitch [s]', 'e_q_m': 'the glitch e_q [m]',
            'tau_i_s': 'start of the inverse response [s]', 'tau_s': 'the step\'s time [s]',
            'g_s_a': 'the step\'s size [A]', 'relaxed': 'whether a relaxation was needed',
            'relaxation': 'which one', 'method': 'how it was found',
            'predicted_error_min_m': 'e_p of eq. (4) over the window, its minimum, in the '
                                     'original sign (e = r - x) [m]',
            'predicted_error_max_m': 'the same, its maximum [m]',
            'n_reversals': 'the reversals tuned on',
            'e_p_min_m': 'e_p in the paper\'s frame: the predicted glitch [m]',
            'e_p_max_m': 'e_p in the paper\'s frame: the inverse response left over the range '
                         'of eq. (10) [m]',
            'eq10': '`lobe` or `window`', 'lobe_end_s': 'where the inverse lobe ends [s]',
            'noise_floor_m': 'the noise floor used [m]',
            'rounding_m': 'the rounding interval used [m]', 'step_model': '`continuous` or '
            '`sampled`',
            'sample_period_s': 'the data\'s sample period [s]',
            'pooled_directions': 'whether both directions were averaged into one e_c',
            'reversal_times_s': 'the reversals used [s]',
            'g_s_windows_a': 'the g_s of each window alone [A]',
            'g_s_as_recorded_a': 'g_s on the samples as recorded, without the rounding interval [A]',
            'other_form': 'the result of the other form of eq. (10)',
            'quantized': 'whether the positions lie on the encoder\'s grid',
            'resolution_m': 'the encoder grid found [m]',
            'noise_estimate_m': 'the noise estimated from the trace [m]',
            'time_origin_s': 'the recording\'s first time [s]',
            'warnings': 'the warning lines',
        }),
    ),
}


def resolve(dotted: str):
    """``pkg.module.NAME`` or ``pkg.module:NAME`` (``NAME`` may be ``Class.attr``)."""
    if ':' in dotted:
        module_name, _, attr = dotted.partition(':')
    else:
        module_name, _, attr = dotted.rpartition('.')
    obj = importlib.import_module(module_name)
    for part in attr.split('.'):
        obj = getattr(obj, part)
    return obj


def node_parameter_names(table: str, scenario_file: bool = True) -> List[str]:
    """The names of a node's parameters, from its table (the reference shows these)."""
    from qg_common.parameters import SCENARIO_FILE
    specs = list(resolve(table))
    return [s.name for s in ([SCENARIO_FILE] if scenario_file else []) + specs]


# -- topics ----------------------------------------------------------------------------------

def topic_name(constant: str) -> str:
    return '/' + resolve(constant).lstrip('/')


def service_name(constant: str, node_name: str) -> str:
    """A node's private service (``~/start_episode``) under the node's name."""
    return resolve(constant).replace('~', '/' + node_name)


def interface_files() -> List[Path]:
    return sorted(MSGS.glob('msg/*.msg')) + sorted(MSGS.glob('srv/*.srv'))


def interface_exists(msgtype: str) -> bool:
    package, kind, name = msgtype.split('/')
    if package != 'qg_msgs':
        return importlib.util.find_spec(package) is not None
    return (MSGS / kind / f'{name}.{kind}').is_file()


def code_names() -> List[str]:
    """Every *_TOPIC and *_SERVICE constant of NAME_MODULES, as ``module.NAME``."""
    found = []
    for module_name in NAME_MODULES:
        module = importlib.import_module(module_name)
        for name, value in vars(module).items():
            if (name.endswith('_TOPIC') or name.endswith('_SERVICE')) and isinstance(value, str) \
                    and _defined_in(module, name):
                found.append(f'{module_name}.{name}')
    return found


def _defined_in(module, name: str) -> bool:
    """``name`` is assigned in ``module``'s own source (not imported into it)."""
    tree = ast.parse(inspect.getsource(module))
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else (
            [node.target] if isinstance(node, ast.AnnAssign) else [])
        if any(isinstance(t, ast.Name) and t.id == name for t in targets):
            return True
    return False


def topic_problems() -> List[str]:
    """Why the topic and service tables disagree with the code (empty: they agree)."""
    documented = [c for c, *_ in TOPICS] + [c for c, *_ in SERVICES]
    problems = [f'{c} names a topic or service the reference does not document'
                for c in code_names() if c not in documented]
    for constant in documented:
        try:
            resolve(constant)
        except (ImportError, AttributeError):
            problems.append(f'{constant} is documented but not in the code')
    for _, msgtype, *_ in TOPICS + SERVICES:
        if not interface_exists(msgtype):
            problems.append(f'{msgtype} is documented but no such interface exists')
    return problems


def markdown_table(header: Sequence[str], rows) -> List[str]:
    """A Markdown table: the header's cells, then one line per row of cells (Markdown text)."""
    return (['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
            + ['| ' + ' | '.join(row) + ' |' for row in rows])


def topics_markdown() -> List[str]:
    return markdown_table(('topic', 'type', 'from', 'what'), (
        (f'`{topic_name(constant)}`', f'`{msgtype}`', source, md_cell(what))
        for constant, msgtype, source, what in TOPICS))


def services_markdown() -> List[str]:
    return markdown_table(('service', 'type', 'what it does'), (
        (f'`{service_name(constant, node)}`', f'`{srvtype}`', md_cell(what))
        for constant, srvtype, node, what in SERVICES))


# -- commands ----------------------------------------------------------------------------------

# Each command the commands page documents, by what its command line starts with, and its
# parser (``module:function``, read by ``command_parser``): the one list of the user-facing
# parsers (the page's tests and the walker of tests/option_coverage.py read it).
COMMANDS: Dict[str, str] = {
    'scripts/run_stack.py': 'qg_stack.run_stack:parse_args',
    'qg_tuner.cli': 'qg_tuner.cli:_parser',
    'qg_tuner.identify_cli': 'qg_tuner.identify_cli:_parser',
    'qg_tuner.learn_cli': 'qg_tuner.learn_cli:_parser',
    'scripts/circle_test.py': 'qg_stack.circle_cli:parser',
    'scripts/sweep.py': 'qg_stack.sweep_cli:parse_args',
    'scripts/bench.py': 'qg_bench.cli:parse_args',
    'scripts/calibrate_friction.py': 'calibrate_friction:main',
    'scripts/learning_study.py': 'qg_stack.learning_study:main',
    'qg_recording.reindex': 'qg_recording.reindex:main',
}

class _Captured(Exception):
    def __init__(self, parser: argparse.ArgumentParser) -> None:
        super().__init__('parser captured')
        self.parser = parser


@contextmanager
def _capturing():
    original = argparse.ArgumentParser.parse_args

    def capture(self, *args, **kwargs):
        raise _Captured(self)
    argparse.ArgumentParser.parse_args = capture
    try:
        yield
    finally:
        argparse.ArgumentParser.parse_args = original


def command_parser(target: str) -> argparse.ArgumentParser:
    """The parser of ``module:function``: what it returns, or the one it parses with."""
    function = resolve(target)
    if isinstance(function, argparse.ArgumentParser):
        return function
    with _capturing():
        try:
            result = _call_for_parser(function)
        except _Captured as captured:
            return captured.parser
    if isinstance(result, argparse.ArgumentParser):
        return result
    raise ValueError(f'{target} neither returns nor parses with an argparse parser')


def _call_for_parser(function: Callable):
    """Call ``function`` with None for each required positional (run_stack's, the sweep's
    parse_args take the command line and a default folder)."""
    required = [p for p in inspect.signature(function).parameters.values()
                if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty]
    return function(*[None] * len(required))


def option_names(parser: argparse.ArgumentParser) -> List[str]:
    """Every option string (``--eq10``, ``-h`` ...) and positional's name of ``parser``."""
    names = []
    for action in parser._actions:
        names += list(action.option_strings) or [action.metavar or action.dest]
    return names


def _argument_text(action: argparse.Action) -> str:
    if action.nargs == 0:
        return ''
    if action.choices:
        return ' \\| '.join(f'`{c}`' for c in action.choices)
    metavar = action.metavar or (action.dest.upper() if action.option_strings else action.dest)
    return md_cell(f'`{metavar}`')


def _default_text(action: argparse.Action) -> str:
    if action.nargs == 0 or action.default in (None, argparse.SUPPRESS, False):
        return ''
    return f'`{action.default}`'


def no_html(text: str) -> str:
    """Outside its code spans, a ``<`` of ``text`` that would open raw HTML (``runs/<time>``)
    escaped."""
    parts = text.split('`')
    return '`'.join(part if i % 2 else part.replace('<', '\\<') for i, part in enumerate(parts))


def md_cell(text: str) -> str:
    """``text`` as one Markdown table cell: on one line, its pipes escaped, no raw HTML."""
    return no_html(' '.join(str(text).split()).replace('|', '\\|'))


def options_markdown(parser: argparse.ArgumentParser) -> List[str]:
    lines = []
    if parser.description:
        lines += [md_cell(parser.description), '']
    lines += ['| option | argument | default | what |', '|---|---|---|---|']
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        name = ', '.join(f'`{o}`' for o in action.option_strings) or f'`{action.metavar or action.dest}`'
        help_text = (action.help or '') % {'default': action.default} if action.help else ''
        lines.append(f'| {name} | {_argument_text(action)} | {_default_text(action)} | '
                     f'{md_cell(help_text)} |')
    if parser.epilog:
        lines += ['', '```text', textwrap.dedent(parser.epilog).rstrip(), '```']
    return lines


# -- JSON keys -----------------------------------------------------------------------------------

def literal_keys(target: str) -> List[str]:
    """The string keys the function ``target`` writes: of the dict it returns or assigns,
    of ``x.update({...})``, and of ``x['key'] = ...``; ``function.field`` takes the dict of
    the list comprehension that the returned dict's ``field`` holds."""
    field = None
    try:
        function = resolve(target)
    except AttributeError:
        target, _, field = target.rpartition('.')
        function = resolve(target)
    tree = ast.parse(textwrap.dedent(inspect.getsource(function)))
    keys: List[str] = []

    def add(d: ast.Dict) -> None:
        keys.extend(k.value for k in d.keys if isinstance(k, ast.Constant) and isinstance(k.value, str))

    for node in ast.walk(tree):
        if field is not None:
            if isinstance(node, ast.Dict):
                for k, v in zip(node.keys, node.values):
                    if isinstance(k, ast.Constant) and k.value == field and isinstance(v, ast.ListComp) \
                            and isinstance(v.elt, ast.Dict):
                        add(v.elt)
            continue
        if isinstance(node, (ast.Return, ast.Assign)) and isinstance(node.value, ast.Dict):
            add(node.value)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and node.func.attr == 'update' and node.args and isinstance(node.args[0], ast.Dict):
            add(node.args[0])
        elif isinstance(node, ast.Assign):
            for t in node.targets:
                if isinstance(t, ast.Subscript) and isinstance(t.slice, ast.Constant) \
                        and isinstance(t.slice.value, str):
                    keys.append(t.slice.value)
    return list(dict.fromkeys(keys))


def json_keys_markdown(name: str) -> List[str]:
    """Each level of the JSON summary ``name``: where it is written, its keys and what each is."""
    lines: List[str] = []
    for level, sources, described in JSON_SUMMARIES[name]:
        lines += [f'**{level}** (written by ' + ', '.join(f'`{s}`' for s in sources) + ')', '']
        lines += markdown_table(('key', 'what'), ((f'`{k}`', md_cell(v)) for k, v in described.items()))
        lines.append('')
    return lines


def json_problems(name: str) -> List[str]:
    problems = []
    for level, sources, described in JSON_SUMMARIES[name]:
        written = [k for source in sources for k in literal_keys(source)]
        problems += [f'{name} JSON ({level}): key {k} is written by the code but not documented'
                     for k in written if k not in described]
        problems += [f'{name} JSON ({level}): key {k} is documented but the code does not write it'
                     for k in described if k not in written]
    return problems


# -- the main job's results ------------------------------------------------------------------------

def _ms(seconds: float) -> str:
    return f'{seconds * 1e3:.3g} ms'


def _step(tuning: Sequence[dict]) -> str:
    """The tuned step of the paper's reversal direction (-1), and its relaxation if any."""
    step = next(t for t in tuning if t['direction'] < 0)
    relaxed = f' ({step["relaxation"]})' if step['relaxed'] else ''
    return f'{step["g_s_a"]:.4f} A at {_ms(step["tau_s"])}{relaxed}'


def provenance_markdown(data: dict) -> List[str]:
    prov, run = data['provenance'], data['summary']
    return [f'Measured with `{prov["command"]}` at commit `{prov["commit"]}` on {prov["date"]}, '
            f'{prov["machine"]} (at the end: {prov["machine_at_end"].rsplit(", ", 1)[-1]}); '
            f'wall time {run["wall_time_s"]:.1f} s. To regenerate: `{prov["regenerate"]}`, then '
            '`python scripts/build_docs.py`.', '']


def _at(rows: Sequence[dict], reversal_s: float) -> dict:
    return next(r for r in rows if abs(r['t_s'] - reversal_s) < 1e-6)


def main_job_summary(data: dict, reversal_s: float = 1.5) -> List[str]:
    """One row per case at the reversal at ``reversal_s``: what was tuned, glitch, inverse."""
    run = data['summary']
    tuned = {'proposed': _step(run['tuning'])}
    if run.get('time_offset_s') is not None:
        trials = ', '.join(f'{t["offset_s"] * 1e3:.3g}' for t in run.get('time_offset_trials', [])
                           if t['offset_s'] > 0)
        tuned['time_offset'] = f'{_ms(run["time_offset_s"])} (trials {trials} ms)'
        if run.get('time_offset_and_step_tuning'):
            tuned['time_offset_and_step'] = (f'{_ms(run["time_offset_s"])} + '
                                             f'{_step(run["time_offset_and_step_tuning"])}')
    lines = [f'Reversal at {reversal_s:g} s:', '',
             '| case | tuned | glitch [um] | inverse response [um] |', '|---|---|---|---|']
    for case, rows in run['cases'].items():
        r = _at(rows['reversals'], reversal_s)
        lines.append(f'| {case} | {tuned.get(case, "")} | {r["glitch_um"]:.4f} | '
                     f'{r["inverse_peak_um"]:.4f} |')
    table = run.get('friction_table') or {}
    if isinstance(table, dict) and table.get('max_error_fraction_of_tc') is not None:
        lines += ['', f'The friction table: {table.get("source")}, at most '
                  f'{100 * table["max_error_fraction_of_tc"]:.2f} % of Tc from the plant\'s '
                  'true branch over 0..10 um.']
    return lines


def main_job_reversals(data: dict) -> List[str]:
    """Every case and reversal, and each case's real-time factor."""
    run = data['summary']
    factors = run.get('real_time_factors', {})
    lines = ['| case | reversal [s] | direction | glitch [um] | at [ms] | inverse [um] | at [ms] | '
             'RMS [um] |', '|---|---|---|---|---|---|---|---|']
    for case, rows in run['cases'].items():
        for r in rows['reversals']:
            after = '' if r['inverse_after_s'] is None else f'{r["inverse_after_s"] * 1e3:.0f}'
            lines.append(f'| {case} | {r["t_s"]:g} | {r["direction"]:+d} | {r["glitch_um"]:.4f} | '
                         f'{r["glitch_after_s"] * 1e3:.0f} | {r["inverse_peak_um"]:.4f} | {after} | '
                         f'{r["rms_um"]:.4f} |')
    lines += ['', '| run | real-time factor (its plant\'s count) |', '|---|---|']
    lines += [f'| {case} | {factor:.2f} |' for case, factor in factors.items()]
    return lines


def _runs_after_conventional(run: dict, case: str) -> str:
    """The runs of the graph a case needs after the conventional one (its own included)."""
    trials = len([t for t in run.get('time_offset_trials', []) if t['offset_s'] > 0])
    learning = run.get('learning', {}).get(case)
    if learning is not None:
        return f'{1 + learning["runs"]} (the step\'s run + {learning["runs"]} rounds)'
    return {'none': '-', 'conventional': '-', 'proposed': '1',
            'time_offset': f'{trials} (trials)' if trials else '0 (the offset 0 is the '
                                                                'conventional run)',
            'time_offset_and_step': f'{trials + 1}'}.get(case, '?')


METHOD_PARAMETERS = {
    'none': '', 'conventional': 'the friction table',
    'proposed': '(tau_s, g_s) per direction',
    'time_offset': 'friction_table_time_offset_s',
    'time_offset_and_step': 'the offset and (tau_s, g_s) per direction',
    'proposed_learned': '(tau_s, g_s) and a current per sample of 150 ms per direction '
                        '(learned_correction_file); the nominal model P_n, as the step',
}


def main_job_methods(data: dict) -> List[str]:
    """Each case against the conventional one at every reversal: the worst inverse response
    left and its cut, the largest glitch change, the runs and parameters it needs."""
    run = data['summary']
    conv = {r['t_s']: r for r in run['cases']['conventional']['reversals']}
    lines = ['| case | runs after the conventional one | what it sets | inverse left, worst '
             'reversal [um] | smallest cut [%] | largest glitch change [%] |',
             '|---|---|---|---|---|---|']
    for case, rows in run['cases'].items():
        if case == 'none':
            continue
        worst = max(r['inverse_peak_um'] for r in rows['reversals'])
        cuts = [100.0 * (1.0 - r['inverse_peak_um'] / conv[r['t_s']]['inverse_peak_um'])
                for r in rows['reversals']]
        glitch = [100.0 * (r['glitch_um'] / conv[r['t_s']]['glitch_um'] - 1.0)
                  for r in rows['reversals']]
        lines.append(f'| {case} | {_runs_after_conventional(run, case)} | '
                     f'{METHOD_PARAMETERS.get(case, "")} | {worst:.4f} | {min(cuts):.1f} | '
                     f'{max(glitch):+.1f} |')
    for case, why in run.get('left_out', {}).items():
        lines.append(f'| {case} | not run | {why} | | | |')
    return lines


def learning_steps(data: dict) -> List[str]:
    """The learning study's single steps (qg_stack.learning_study): eq. (4) and measured."""
    data = data['summary']
    conv = data['conventional']
    lines = [f'Reversal at {data["reversal_s"]:g} s; conventional: glitch '
             f'{conv["glitch_um"]:.4f} um, inverse response {conv["inverse_um"]:.4f} um.', '',
             '| single step | chosen by | tau_s [ms] | g_s [A] | inverse left, eq. (4) [um] | '
             'measured glitch [um] | measured inverse [um] |', '|---|---|---|---|---|---|---|']
    lines += [f'| {v["name"]} | {v["how"]} | {v["tau_ms"]:.0f} | {v["g_s_a"]:.4f} | '
              + ('-' if v['predicted_inverse_um'] is None else f'{v["predicted_inverse_um"]:.4f}')
              + f' | {v["glitch_um"]:.4f} | {v["inverse_um"]:.4f} |' for v in data['single_steps']]
    return lines


def learning_rounds(data: dict) -> List[str]:
    """The learning study's rounds, at every reversal."""
    data = data['summary']
    observed_ms = data['learning'].get('observe_window_s', 0.3) * 1e3
    lines = [f'| round | response of its update | RMS over {observed_ms:.0f} ms [um] (weighted) | '
             'peak current [A] | glitch [um] (per reversal) | inverse [um] (per reversal) |',
             '|---|---|---|---|---|---|']
    for r in data['learning']['rounds']:
        glitch = ', '.join(f'{m["glitch_um"]:.4f}' for m in r['reversals'])
        inverse = ', '.join(f'{m["inverse_peak_um"]:.4f}' for m in r['reversals'])
        lines.append(f'| {r["round"]} | {r.get("response", "nominal")} | {r["rms_um"]:.4f} | '
                     f'{r["peak_current_a"]:.3f} | {glitch} | {inverse} |')
    return lines


def learning_sweep(data: dict) -> List[str]:
    """The sweep's hardest rows, every method: inverse left (cut, glitch change, runs)."""
    data = data['summary']
    names = ["paper's step", 're-tuned step', 'time offset', 'learned correction']
    lines = ['| row | conventional inverse [um] | ' + ' | '.join(names) + ' |',
             '|---|---|' + '---|' * len(names)]
    for row in data['sweep_rows']:
        cells = []
        for name in names:
            m = row['methods'].get(name)
            cells.append('not run' if m is None else
                         f'{m["inverse_um"]:.3f} um ({m["inverse_cut_pct"]:.0f} %), glitch '
                         f'{m["glitch_change_pct"]:+.1f} %, runs {m["runs"] or "2-3 trials"}')
        lines.append(f'| {row["parameter"]} = {row["value"]} | '
                     f'{row["conventional"]["inverse_um"]:.3f} | ' + ' | '.join(cells) + ' |')
    return lines


def main_job_headline(data: dict, reversal_s: float = 1.5) -> Dict[str, str]:
    """The project's side of the headline: the tuned step, the inverse response before and
    after, the glitch (text, as the tables print them)."""
    run = data['summary']
    conventional = _at(run['cases']['conventional']['reversals'], reversal_s)
    proposed = _at(run['cases']['proposed']['reversals'], reversal_s)
    return {'step': _step(run['tuning']),
            'inverse': f'{conventional["inverse_peak_um"]:.3f} um -> {proposed["inverse_peak_um"]:.4f} um',
            'glitch': f'{proposed["glitch_um"]:.4f} um'}


def main_job_headline_markdown(data: dict) -> List[str]:
    """The paper's Section V-A beside the run's numbers."""
    h = main_job_headline(data)
    return markdown_table(('', 'the paper (Section V-A)', 'this project'), (
        ('tuned step', '0.1379 A at 9 ms (0.509 s)', h['step']),
        ('inverse response', 'suppressed', h['inverse']),
        ('quadrant glitch', 'not increased', f'{h["glitch"]}, unchanged')))
