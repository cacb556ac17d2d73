"""The helpers that replaced code written more than once: files written all or none, a
tuning option's range check, the scenario an episode runs, and what a procedure says."""

import math
from pathlib import Path

import pytest

from qg_common.atomic_files import write_all
from qg_common.episodes import EpisodeRequest, episode_scenario
from qg_common.errors import ScenarioError
from qg_common.notes import Notes
from qg_common.scenario import default_scenario_path, load_scenario
from qg_tuner.checks import check_numbers
from qg_tuner.errors import TuningError


def test_all_files_are_written(tmp_path):
    text, drawn = tmp_path / 'a.yaml', tmp_path / 'b.png'
    seen = []
    write_all({text: 'x: 1\n', drawn: lambda tmp: seen.append(tmp.suffix) or tmp.write_text('png')})
    assert text.read_text() == 'x: 1\n' and drawn.read_text() == 'png'
    assert seen == ['.png']                  # a writer that goes by the suffix gets the target's
    assert sorted(p.name for p in tmp_path.iterdir()) == ['a.yaml', 'b.png']


def test_a_failing_writer_leaves_every_target_as_it_was(tmp_path):
    kept = tmp_path / 'kept.yaml'
    kept.write_text('old\n')

    def fails(tmp: Path) -> None:
        tmp.write_text('half')
        raise OSError('disk full')

    with pytest.raises(OSError, match='disk full'):
        write_all({kept: 'new\n', tmp_path / 'new.png': fails})
    assert kept.read_text() == 'old\n'
    assert [p.name for p in tmp_path.iterdir()] == ['kept.yaml']     # no temporary left


@pytest.mark.parametrize('values, positive, wanted', [
    ({'a': -1.0}, (), 'a must be a finite number >= 0, got -1.0'),
    ({'a': math.inf}, (), 'a must be a finite number >= 0, got inf'),
    ({'a': math.nan}, (), 'a must be a finite number >= 0, got nan'),
    ({'a': 0.0}, ('a',), 'a must be > 0, got 0.0'),
    # every value's finiteness before any zero: the negative one is said first
    ({'a': 0.0, 'b': -2.0}, ('a',), 'b must be a finite number >= 0, got -2.0'),
])
def test_a_number_out_of_range_is_refused(values, positive, wanted):
    with pytest.raises(TuningError) as info:
        check_numbers(values, positive)
    assert str(info.value) == wanted


def test_numbers_in_range_or_not_given_pass():
    check_numbers({'a': 0.0, 'b': None, 'c': 3.5}, positive=('b', 'c'))
    refused = []
    with pytest.raises(ValueError):
        check_numbers({'wait_s': -1.0}, refuse=lambda name, what, value: refused.append(
            (name, what)) or ValueError(what))
    assert refused == [('wait_s', 'must be a finite number >= 0')]


def _request(scenario_file: str = '', scenario_yaml: str = '') -> EpisodeRequest:
    return EpisodeRequest(episode=1, name='case', scenario_file=scenario_file, steps=10,
                          scenario_yaml=scenario_yaml)


def test_an_episode_runs_the_text_sent_else_the_file_else_the_node_s_own(tmp_path):
    own = load_scenario()
    assert episode_scenario(_request(), own) is own
    other = tmp_path / 'other.yaml'
    other.write_text(default_scenario_path().read_text().replace('cycles: 2', 'cycles: 3'))
    from_file = episode_scenario(_request(str(other)), own)
    assert from_file.reference.cycles == 3 and from_file.source_path == str(other)
    # The text wins over the file it names (the file is on another host).
    text = default_scenario_path().read_text().replace('cycles: 2', 'cycles: 5')
    sent = episode_scenario(_request('/elsewhere/x.yaml', text), own)
    assert sent.reference.cycles == 5
    with pytest.raises(ScenarioError):
        episode_scenario(_request(str(tmp_path / 'missing.yaml')), own)


def test_notes_keep_lines_and_warnings_apart_in_order():
    notes = Notes(['a', 'warning: b', 'c'])
    notes.say('d')
    notes.warn('warning: e')
    assert notes.lines == ['a', 'c', 'd'] and notes.warnings == ['warning: b', 'warning: e']
    total = Notes(['x'])
    total.extend(notes, 'file: ')
    assert total.lines == ['x', 'file: a', 'file: c', 'file: d']
    assert total.warnings == ['warning: b', 'warning: e']
