"""Every option of the user-facing commands is passed on a command line by some test
(tests/option_coverage.py says how that is found); the walker itself, on a fake parser and
fake test sources, finds a new option and is not fooled by a message, a comment or a check."""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

import option_coverage

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / 'docs' / '_ext'))
sys.path.insert(0, str(REPO / 'scripts'))

import qg_reference  # noqa: E402


def test_every_option_of_every_command_is_passed_by_a_test():
    parsers = {c: qg_reference.command_parser(t) for c, t in qg_reference.COMMANDS.items()}
    missing = option_coverage.uncovered_options(parsers, qg_reference.COMMANDS,
                                                option_coverage.source_texts())
    assert missing == {}, f'no test passes {missing} (add a test of each one\'s effect)'
    # the same walk with an option added to the tuner's parser finds it
    parsers['qg_tuner.cli'].add_argument('--an-option-no-test-passes', type=float)
    missing = option_coverage.uncovered_options(parsers, qg_reference.COMMANDS,
                                                option_coverage.source_texts())
    assert missing == {'qg_tuner.cli': ['--an-option-no-test-passes']}


def fake_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='fake')
    p.add_argument('path')
    p.add_argument('--old', type=float)
    p.add_argument('--fresh', '--fresh-alias', action='store_true')
    p.add_argument('--glued')
    return p


DRIVER = textwrap.dedent('''
    """Drives fake_tool: its docstring names --fresh, which does not count."""
    import subprocess
    from fake_pkg import fake_tool          # --fresh in a comment does not count either


    def test_it(capsys):
        out = subprocess.run(['python', '-m', 'fake_pkg.fake_tool', 'x', '--old', '2',
                              '--glued=3'], capture_output=True, text=True).stdout
        assert '--fresh' in out, 'no --fresh'
        assert out, ['--fresh']
        print('try --fresh')
''')


def missing_of(sources):
    return option_coverage.uncovered_options({'fake': fake_parser()},
                                             {'fake': 'fake_pkg.fake_tool:_parser'}, sources)


def test_a_new_option_no_test_passes_is_found():
    assert missing_of({'unit/test_fake.py': DRIVER}) == {'fake': ['--fresh']}


def test_an_option_passed_by_a_file_that_does_not_drive_the_command_does_not_count():
    other = "def test_other():\n    run(['other_tool', '--fresh'])\n"
    assert missing_of({'unit/test_fake.py': DRIVER, 'unit/test_other.py': other}) == \
        {'fake': ['--fresh']}


def test_an_alias_a_command_string_or_a_helper_s_list_counts():
    alias = DRIVER + "\n\ndef test_alias():\n    fake_tool.main(['x', '--fresh-alias'])\n"
    assert missing_of({'unit/test_fake.py': alias}) == {}
    checked = DRIVER + "\n\ndef test_checked():\n    assert fake_tool.main(['x', '--fresh']) == 0\n"
    assert missing_of({'unit/test_fake.py': checked}) == {}
    line = DRIVER + "\n\ndef test_line():\n    shell('python -m fake_pkg.fake_tool x --fresh')\n"
    assert missing_of({'unit/test_fake.py': line}) == {}
    helper = "FRESH_OPTIONS = ['--fresh']\n"
    importer = DRIVER + "\nfrom fake_helpers import FRESH_OPTIONS\n\n\ndef test_helped():\n" \
        "    fake_tool.main(['x', *FRESH_OPTIONS])\n"
    assert missing_of({'unit/test_fake.py': importer, 'fake_helpers.py': helper}) == {}
    unused = DRIVER + "\nfrom fake_helpers import FRESH_OPTIONS\n"
    assert missing_of({'unit/test_fake.py': unused, 'fake_helpers.py': helper}) == \
        {'fake': ['--fresh']}                   # imported, but no test passes it to the tool


def test_a_test_of_another_command_in_a_driving_file_does_not_count():
    other = DRIVER + "\n\ndef test_other(tmp_path):\n    run(['other_tool', '--fresh'])\n"
    assert missing_of({'unit/test_fake.py': other}) == {'fake': ['--fresh']}


def test_a_fixture_running_the_command_counts_for_the_tests_using_it():
    source = textwrap.dedent('''
        import pytest
        from fake_pkg.fake_tool import main


        @pytest.fixture
        def ran():
            return main(['x', '--fresh'])


        def test_it(ran):
            assert ran == 0
    ''')
    assert missing_of({'unit/test_fake.py': source}) == {'fake': ['--old', '--glued']}


def test_a_helper_that_drives_the_command_makes_its_importers_drivers():
    helper = "import subprocess\n\ndef fake(*args):\n    return subprocess.run(" \
             "['fake_tool.py', *args])\n"
    test = "from fake_runner import fake\n\ndef test_it():\n    fake('x', '--old', '1', " \
           "'--fresh', '--glued', 'g')\n"
    sources = {'fake_runner.py': helper, 'unit/test_fake.py': test}
    assert option_coverage.uncovered_options(
        {'scripts/fake_tool.py': fake_parser()}, {'scripts/fake_tool.py': 'fake_tool:_parser'},
        sources) == {}
