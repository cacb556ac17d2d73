"""What each option of the identify command does (``python -m qg_tuner.identify_cli``,
in-process, on the identification motion run in process and written by rosbags' Writer):
the topics it reads, the scenario it compares with, the repeats it needs, its smoother."""

from __future__ import annotations

import re

import pytest
from foreign_recordings import renamed_topics
from identification_data import identification_run, write_identification_bag

from qg_common.scenario import load_scenario, scenario_directory
from qg_controller.friction_table import load_table
from qg_tuner import identify_cli
from qg_tuner.friction_identification import identification_motion


@pytest.fixture(scope='module')
def bag(tmp_path_factory, scenario):
    return write_identification_bag(tmp_path_factory.mktemp('bags') / 'identification',
                                    identification_run(scenario), scenario.sample_period_s)


def identify(*argv):
    """(exit code, output lines, error lines) of the command."""
    said, errors = [], []
    code = identify_cli.run(identify_cli.parse_args([str(a) for a in argv]), say=said.append,
                            warn=errors.append)
    return code, said, errors


def identified(*argv):
    code, said, errors = identify(*argv)
    assert code == 0, errors
    return said


def test_the_topics_it_reads(tmp_path, bag):
    axis = renamed_topics(bag, tmp_path / 'axis', {'/encoder': '/axis/encoder',
                                            '/current_command': '/axis/current'})
    code, _, errors = identify(axis, '--out', tmp_path / 'no.csv')
    assert code == 2 and '/encoder' in errors[0] and len(errors) == 1
    identified(bag, '--out', tmp_path / 'plain.csv')
    identified(axis, '--out', tmp_path / 'axis.csv', '--encoder-topic', '/axis/encoder',
               '--current-topic', '/axis/current')
    def rows(path):                     # the table without its header (which names the bag)
        return [line for line in path.read_text().splitlines() if not line.startswith('#')]
    assert rows(tmp_path / 'axis.csv') == rows(tmp_path / 'plain.csv')
    assert len(load_table(tmp_path / 'axis.csv').displacement_m) > 10


def test_the_scenario_it_compares_with(tmp_path, bag, scenario):
    """A scenario whose friction model says Tc 20 % higher: the identified Tc (the plant's,
    3.4 N m) is reported 1/1.2 - 1 = -16.7 % off it."""
    text = (scenario_directory() / 'default.yaml').read_text()
    tc = scenario.friction_model.coulomb_torque_nm
    line = re.search(r'^  coulomb_torque_nm: .*$', text, re.M).group(0)
    higher = tmp_path / 'higher.yaml'
    higher.write_text(text.replace(line, f'  coulomb_torque_nm: {1.2 * tc!r}', 1)
                      .replace('friction_tables/', f'{scenario_directory()}/friction_tables/'))
    assert load_scenario(str(higher)).friction_model.coulomb_torque_nm == pytest.approx(1.2 * tc)
    plain = identified(bag, '--out', tmp_path / 'a.csv')
    other = identified(bag, '--out', tmp_path / 'b.csv', '--scenario', higher)
    assert not any('differs by' in line for line in plain)
    note = next(line for line in other if 'differs by' in line)
    assert f'{1 / 1.2 - 1:+.1%}' in note


def test_the_repeats_it_needs(tmp_path, bag, scenario):
    """The motion's reversals to +x: one per cycle after the first (its start is no reversal)."""
    to_plus = identification_motion(scenario).cycles - 1
    said = identified(bag, '--out', tmp_path / 't.csv', '--min-repeats', to_plus)
    assert f'{to_plus} to +x' in '\n'.join(said)
    code, _, errors = identify(bag, '--out', tmp_path / 't.csv', '--min-repeats', to_plus + 1)
    assert code == 2 and f'{to_plus} usable reversal(s) to +x, need {to_plus + 1}' in errors[0]


def inertia_term_nm(said) -> float:
    line = next(line for line in said if line.startswith('model terms removed'))
    return float(re.search(r'inertia up to ([\d.]+) N m', line).group(1))


def test_a_wider_smoother_lowers_the_acceleration_it_sees(tmp_path, bag):
    """A Savitzky-Golay window twice as wide flattens the estimated acceleration's peaks, so
    the inertia term J_n a taken out of the torque is smaller; an even window is refused."""
    narrow = inertia_term_nm(identified(bag, '--out', tmp_path / 'a.csv', '--smoother-window', 15))
    wide = inertia_term_nm(identified(bag, '--out', tmp_path / 'b.csv', '--smoother-window', 31))
    assert wide < narrow
    code, _, errors = identify(bag, '--out', tmp_path / 'c.csv', '--smoother-window', 16)
    assert code == 2 and len(errors) == 1 and 'odd' in errors[0]
