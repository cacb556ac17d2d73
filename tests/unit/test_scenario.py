"""The scenario schema: every key checked, numbers as people write them, sane bounds."""

import copy

import pytest
import yaml

from qg_common.errors import QgError, ScenarioError
from qg_common.scenario import default_scenario_path, load_scenario, read_scenario_yaml, scenario_from_mapping

BASE = yaml.safe_load(default_scenario_path().read_text())


def with_change(section, key, value):
    data = copy.deepcopy(BASE)
    if section is None:
        data[key] = value
    else:
        data[section][key] = value
    return data


def test_default_scenario_loads_and_names_an_existing_table():
    scenario = load_scenario()
    assert scenario.controller.friction_table_file.endswith('friction_tables/paper_simulation.csv')


@pytest.mark.parametrize('section,typo,meant', [
    ('reference', 'cycle', 'cycles'),
    ('controller', 'current_limit', 'current_limit_a'),
    ('nominal_model', 'inertia_kgm', 'inertia_kgm2'),
    ('friction_model', 'shape_exponnent', 'shape_exponent'),
    (None, 'sample_period', 'sample_period_s'),
])
def test_unknown_key_anywhere_is_refused_with_the_nearest_known(section, typo, meant):
    with pytest.raises(ScenarioError) as info:
        scenario_from_mapping(with_change(section, typo, 1))
    assert f'unknown key "{typo}"' in str(info.value)
    assert f'did you mean "{meant}"' in str(info.value)


def test_numbers_as_a_person_writes_them():
    data = read_scenario_yaml('a: 1.0e6\nb: 5e-3\nc: 12\nd: .5\ne: -2E+3\nf: text1e3\n')
    assert data == {'a': 1e6, 'b': 5e-3, 'c': 12, 'd': 0.5, 'e': -2000.0, 'f': 'text1e3'}
    # PyYAML alone reads the first two as strings: the reason for the loader.
    assert yaml.safe_load('a: 1.0e6')['a'] == '1.0e6'


def test_a_scenario_file_with_exponents_without_sign_loads(tmp_path):
    text = default_scenario_path().read_text().replace('sample_period_s: 1.0e-3', 'sample_period_s: 1e-3')
    path = tmp_path / 's.yaml'
    path.write_text(text)
    assert load_scenario(path).sample_period_s == 1e-3


@pytest.mark.parametrize('section,key,value,words', [
    ('plant', 'substeps_per_sample', 100000000, 'exceeds'),
    (None, 'sample_period_s', 1e-7, 'within'),
    (None, 'sample_period_s', 2.0, 'within'),
    ('reference', 'cycles', 1000000000, 'exceeds'),
    ('controller', 'closed_loop_bandwidth_hz', 0.1, 'gives no PID'),
    ('controller', 'closed_loop_bandwidth_hz', 600.0, 'Nyquist'),
])
def test_bounds_with_their_reason(section, key, value, words):
    with pytest.raises(ScenarioError, match=words):
        scenario_from_mapping(with_change(section, key, value))


def test_missing_friction_table_is_refused_at_load(tmp_path):
    path = tmp_path / 's.yaml'
    path.write_text(yaml.safe_dump(with_change('controller', 'friction_table_file', 'absent.csv')))
    with pytest.raises(ScenarioError, match='absent.csv does not exist'):
        load_scenario(path)


def test_a_copied_bundled_scenario_keeps_its_table(tmp_path):
    path = tmp_path / 'mine.yaml'
    path.write_text(default_scenario_path().read_text())
    assert load_scenario(path).controller.friction_table_file == \
        load_scenario().controller.friction_table_file


def test_not_utf8_is_one_line(tmp_path):
    path = tmp_path / 'latin1.yaml'
    path.write_bytes('name: caf\xe9\n'.encode('latin-1'))
    with pytest.raises(ScenarioError, match='not a UTF-8'):
        load_scenario(path)


def test_scenario_error_is_a_qg_error():
    assert issubclass(ScenarioError, QgError) and issubclass(ScenarioError, ValueError)


def test_a_scenario_sent_as_text_needs_not_its_friction_table_here():
    # An episode's scenario from another host (StartEpisode's scenario_yaml): the table it
    # names is the controller's, on that host; the plant reads the rest.
    from qg_common.scenario import default_scenario_path, load_scenario, scenario_from_text
    text = default_scenario_path().read_text().replace(
        'friction_table_file:', 'friction_table_file: /elsewhere/table.csv  #', 1)
    scenario = scenario_from_text(text, '/on/the/other/host/scenario_cases.yaml')
    assert scenario.controller.friction_table_file == '/elsewhere/table.csv'
    assert scenario.reference == load_scenario().reference
    assert scenario.plant == load_scenario().plant
    with pytest.raises(ScenarioError, match='^/x.yaml: not valid YAML'):
        scenario_from_text('a: [', '/x.yaml')
    with pytest.raises(ScenarioError, match='^/x.yaml: a scenario must be a YAML mapping'):
        scenario_from_text('- 1', '/x.yaml')
