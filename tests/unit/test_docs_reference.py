"""The documentation and the code name the same parameters, options, topics and JSON keys.

The reference pages are generated from the code (``docs/_ext/qg_reference.py``, without
Sphinx): these tests check that what they generate holds every name of the code, that every
table the code has is on a page, and that the hand-written pages (the guides, the README)
mention only parameters, options and topics the code has.
"""

from __future__ import annotations

import json
import re
import sys
from functools import lru_cache
from pathlib import Path
from typing import Dict, Iterator, List, Set, Tuple

import pytest

pytest.importorskip('rclpy')

REPO = Path(__file__).resolve().parents[2]
DOCS = REPO / 'docs'
sys.path.insert(0, str(DOCS / '_ext'))
sys.path.insert(0, str(REPO / 'scripts'))

import qg_reference  # noqa: E402

from qg_common.parameters import SCENARIO_FILE, reference_table  # noqa: E402

# The node tables and the page that renders each.
NODE_TABLES = {'plant': 'qg_plant_sim.node.PARAMETERS',
               'plant (MuJoCo)': 'qg_mujoco.node.PARAMETERS',
               'controller': 'qg_controller.settings.PARAMETERS',
               'recorder': 'qg_recording.node.PARAMETERS'}
# Each command a page names, by what its command line starts with, and its parser.
COMMANDS = qg_reference.COMMANDS
# Options of other programs the pages use: ROS 2's command line, Sphinx, pytest, the
# composed process's sections, the soak script (its parser is inside its __main__ block),
# the pingpong benchmark, record_results.py (no parser: --name, --study).
OTHER_OPTIONS = {'--ros-args', '--params-file', '--once', '--no-daemon', '--spin-time',
                 '--keep-going', '--node', '--minutes', '--messages', '--spin', '--count',
                 '--depth', '--warmup', '--help', '--study'}
# Names with a slash in the pages that are not topics of the graph: nodes, namespaces, an
# example of a foreign topic, Gazebo's service, the benchmark's topics, a folder.
NOT_TOPICS = {'/plant', '/controller', '/recorder', '/run_stack', '/axis/state', '/other_topic',
              '/reset_simulation', '/bench_ping', '/bench_pong', '/NAME', '/x', '/y', '/**',
              '/opt/ros/jazzy'}


def pages() -> Iterator[Tuple[Path, str]]:
    """The hand-written pages: README.md and docs/**/*.md (not the built site)."""
    yield REPO / 'README.md', (REPO / 'README.md').read_text()
    for path in sorted(DOCS.rglob('*.md')):
        if '_build' not in path.parts:
            yield path, path.read_text()


def parameters() -> Dict[str, Set[str]]:
    return {node: set(qg_reference.node_parameter_names(table)) for node, table in NODE_TABLES.items()}


@lru_cache(maxsize=None)
def options(command: str) -> Set[str]:
    return set(qg_reference.option_names(qg_reference.command_parser(COMMANDS[command])))


@lru_cache(maxsize=None)
def all_options() -> Set[str]:
    return set().union(*(options(c) for c in COMMANDS))


# -- the code's names are on the pages -----------------------------------------------------------

@pytest.mark.parametrize('node', sorted(NODE_TABLES))
def test_every_parameter_of_a_node_is_in_its_generated_table(node):
    page = (DOCS / 'reference' / 'parameters.md').read_text()
    assert f'```{{qg-parameters}} {NODE_TABLES[node]}\n:scenario-file:' in page
    specs = [SCENARIO_FILE, *qg_reference.resolve(NODE_TABLES[node])]
    table = reference_table(specs)
    for spec in specs:
        assert f'| `{spec.name}` |' in table


@pytest.mark.parametrize('command', sorted(COMMANDS))
def test_every_option_of_a_command_is_in_its_generated_table(command):
    page = (DOCS / 'reference' / 'commands.md').read_text()
    assert f'```{{qg-options}} {COMMANDS[command]}\n' in page
    parser = qg_reference.command_parser(COMMANDS[command])
    table = '\n'.join(qg_reference.options_markdown(parser))
    for action in parser._actions:
        for option in action.option_strings:
            assert option == '-h' or option == '--help' or f'`{option}`' in table, option


def test_the_commands_page_documents_the_listed_parsers_and_no_other():
    page = (DOCS / 'reference' / 'commands.md').read_text()
    assert sorted(re.findall(r'```\{qg-options\} (\S+)', page)) == sorted(COMMANDS.values())


def test_the_issue_s_names_are_in_the_reference():
    assert 'friction_table_time_offset_s' in parameters()['controller']
    for name in ('step_waveform', 'following_error_limit_m', 'step_injection_table_file'):
        assert name in parameters()['controller']
    assert 'realtime_warmup_steps' in parameters()['plant']
    assert {'--csv-reference-column', '--eq10'} <= options('qg_tuner.cli')
    assert '--friction-table' in options('scripts/run_stack.py')
    topics = {qg_reference.topic_name(c) for c, *_ in qg_reference.TOPICS}
    assert {'/plant/diagnostics', '/step_injection', '/episode_status'} <= topics


def test_the_topic_and_service_tables_match_the_code():
    assert qg_reference.topic_problems() == []


def test_a_topic_constant_missing_from_the_table_is_found(monkeypatch):
    monkeypatch.setattr(qg_reference, 'TOPICS', qg_reference.TOPICS[1:])
    problems = qg_reference.topic_problems()
    assert problems and 'CLOCK_TOPIC' in problems[0]


def test_a_documented_topic_the_code_does_not_have_is_found(monkeypatch):
    monkeypatch.setattr(qg_reference, 'TOPICS', qg_reference.TOPICS + (
        ('qg_common.topics.NO_SUCH_TOPIC', 'qg_msgs/msg/NoSuch', 'plant', 'nothing'),))
    problems = qg_reference.topic_problems()
    assert any('NO_SUCH_TOPIC' in p for p in problems) and any('NoSuch' in p for p in problems)


def test_every_interface_of_qg_msgs_is_on_the_topics_page():
    files = {p.name for p in qg_reference.interface_files()}
    assert {'StartEpisode.srv', 'SplitBag.srv', 'EpisodeStatus.msg', 'TrackingError.msg'} <= files
    assert '```{qg-interfaces}' in (DOCS / 'reference' / 'topics.md').read_text()


@pytest.mark.parametrize('summary', sorted(qg_reference.JSON_SUMMARIES))
def test_the_json_keys_match_the_code(summary):
    assert qg_reference.json_problems(summary) == []


def test_run_stack_s_json_keys_are_those_it_writes():
    top = qg_reference.JSON_SUMMARIES['run_stack'][0][2]
    assert list(top) == ['scenario', 'cases', 'tuning', 'bags', 'figures', 'recorder',
                         'steps_per_case', 'plant', 'friction_table', 'time_offset_s',
                         'time_offset_trials',
                         'time_offset_and_step_tuning', 'real_time_factors', 'learning',
                         'left_out', 'wall_time_s']


@pytest.mark.parametrize('run', ['main_job', 'experiment'])
def test_the_runs_behind_the_result_pages_are_run_stack_summaries(run):
    """The committed JSON of each result page has run_stack's keys (its scratch paths left
    out) and its provenance."""
    data = json.loads((qg_reference.RUNS / f'{run}.json').read_text())
    top = qg_reference.JSON_SUMMARIES['run_stack'][0][2]
    # A run recorded before the key `plant` (issue 31) ran qg_plant_sim's stage, its only plant.
    unwritten = {'bags', 'figures'} | ({'plant'} if 'plant' not in data['summary'] else set())
    assert set(data['summary']) == set(top) - unwritten
    assert set(data['provenance']) == {'command', 'commit', 'regenerate', 'date', 'machine',
                                       'machine_at_end'}


def test_the_headline_is_the_main_job_s():
    data = json.loads((qg_reference.RUNS / 'main_job.json').read_text())
    assert qg_reference.main_job_headline(data) == {
        'step': '0.1366 A at 9 ms', 'inverse': '0.300 um -> 0.0007 um', 'glitch': '0.7132 um'}
    assert '| tuned step | 0.1379 A at 9 ms (0.509 s) | 0.1366 A at 9 ms |' in \
        qg_reference.main_job_headline_markdown(data)


def test_a_json_key_the_code_does_not_write_is_found(monkeypatch):
    level, sources, described = qg_reference.JSON_SUMMARIES['run_stack'][0]
    monkeypatch.setitem(qg_reference.JSON_SUMMARIES, 'run_stack', (
        (level, sources, {**described, 'no_such_key': 'x'}),))
    assert qg_reference.json_problems('run_stack') == [
        'run_stack JSON (top level): key no_such_key is documented but the code does not write it']


# -- the pages name only what the code has -----------------------------------------------------

def _code_lines(text: str) -> Iterator[str]:
    """Every line of the page's code blocks, and every inline code span."""
    fence = False
    for line in text.splitlines():
        if line.strip().startswith('```'):
            fence = not fence
            continue
        if fence:
            yield line
        else:
            yield from re.findall(r'`([^`]+)`', line)


def test_the_pages_set_only_parameters_the_nodes_have():
    known = parameters()
    every = set().union(*known.values())
    wrong: List[str] = []
    for path, text in pages():
        for line in _code_lines(text):
            for name in re.findall(r'-p ([a-z_][\w.]*):=', line):
                if name not in every:
                    wrong.append(f'{path.name}: -p {name}')
            for node, name in re.findall(r'ros2 param (?:set|get|describe) /(\w+) ([\w.]+)', line):
                if name not in known.get(node, every):
                    wrong.append(f'{path.name}: /{node} {name}')
    assert wrong == []


def unknown_options(line: str) -> List[str]:
    """The options of ``line`` its command does not have (a line naming no command: that no
    command has), other programs' options aside."""
    command = next((c for c in COMMANDS if c in line), None)
    allowed = (options(command) if command else all_options()) | OTHER_OPTIONS
    return [o for o in re.findall(r'(?<![\w-])(--[a-z][a-z0-9-]*)', line) if o not in allowed]


def test_the_pages_give_only_options_the_commands_have():
    """A command line on a page: each option is its command's; an option named alone in the
    text: some command's (or another program's the pages use)."""
    wrong = [f'{path.relative_to(REPO)}: {line}: {unknown_options(line)}'
             for path, text in pages() for line in _code_lines(text) if unknown_options(line)]
    assert wrong == []


def test_an_option_a_command_does_not_have_is_found():
    assert unknown_options('python -m qg_tuner.cli my_bag --dry-run --eq11 lobe') == ['--eq11']
    assert unknown_options('python scripts/run_stack.py --eq10 lobe') == ['--eq10']
    assert unknown_options('--csv-reference-column') == []


def test_the_pages_name_only_topics_the_graph_has():
    topics = {qg_reference.topic_name(c) for c, *_ in qg_reference.TOPICS}
    services = {qg_reference.service_name(c, n) for c, _, n, _ in qg_reference.SERVICES}
    wrong: List[str] = []
    for path, text in pages():
        for span in re.findall(r'`([^`\s]+)`', text):
            name = re.sub(r'^/(x|y|NAME)(?=/)', '', span)      # an axis' or a namespace's
            if not re.fullmatch(r'/[a-z_]+(/[a-z_]+)*', span) or name in NOT_TOPICS:
                continue
            if name not in topics | services:
                wrong.append(f'{path.relative_to(REPO)}: {span}')
    assert wrong == []


# The guides' ```bash blocks and the tests that run them as printed (tests/readme.py).
RUN_BLOCKS = {'docs/guides/recording.md': 1,      # tests/integration/test_readme_recipe.py
              'docs/guides/watching.md': 2,       # tests/integration/test_readme_watching.py
              'docs/guides/lifecycle.md': 2,      # tests/integration/test_lifecycle.py
              'docs/guides/two-hosts.md': 2,      # tests/integration/test_two_hosts.py
              'docs/guides/joint-interfaces.md': 1,   # tests/integration/test_joint_interfaces.py
              'docs/guides/mujoco.md': 2}             # tests/integration/test_mujoco_stack.py


def test_every_bash_block_of_the_guides_is_run_by_a_test():
    """A ```bash block runs as printed in a test; a block only shown is ```sh."""
    found = {str(path.relative_to(REPO)): text.count('\n```bash\n') for path, text in pages()
             if 'guides' in path.parts and '\n```bash\n' in text}
    assert found == RUN_BLOCKS


def test_the_readme_is_a_front_page():
    lines = (REPO / 'README.md').read_text().splitlines()
    assert len(lines) <= 150
    head = '\n'.join(lines[:30])
    assert 'python scripts/run_stack.py' in head and 'python scripts/run_tests.py' in head
