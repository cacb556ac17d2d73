"""A user's mistake in the scenario ends every program with one line ``error: ...`` and exit 2.

Each program of the graph is started as a user would (``python -m ...``), with a scenario that
names a missing friction table, one whose PID design cannot exist, and one with a misspelt key.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

pytest.importorskip('rclpy')

from qg_common.scenario import default_scenario_path  # noqa: E402
from qg_stack.processes import fresh_domain_id, ros_env  # noqa: E402

pytestmark = pytest.mark.integration

BAD_SCENARIOS = {
    'missing friction table': (('controller', 'friction_table_file', 'no_such_table.csv'),
                               'no_such_table.csv does not exist'),
    'design that fails': (('controller', 'closed_loop_bandwidth_hz', 0.1), 'gives no PID'),
    'misspelt key': (('reference', 'cycle', 1), 'unknown key "cycle"'),
}


def scenario_file(tmp_path: Path, change) -> Path:
    section, key, value = change
    data = yaml.safe_load(default_scenario_path().read_text())
    data[section][key] = value
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def commands(scenario: Path, tmp_path: Path):
    ros = ['--ros-args', '-p', f'scenario_file:={scenario}']
    return {
        'plant': ['-m', 'qg_plant_sim.node', *ros],
        'controller': ['-m', 'qg_controller.node', *ros],
        'recorder': ['-m', 'qg_recording.node', *ros, '-p', f'output:={tmp_path / "bag"}'],
        'tuner': ['-m', 'qg_tuner.cli', str(tmp_path), '--scenario', str(scenario), '--dry-run'],
    }


@pytest.mark.parametrize('program', ['plant', 'controller', 'recorder', 'tuner'])
@pytest.mark.parametrize('case', sorted(BAD_SCENARIOS))
def test_bad_scenario_is_one_line_and_exit_2(tmp_path, program, case):
    change, words = BAD_SCENARIOS[case]
    scenario = scenario_file(tmp_path, change)
    result = subprocess.run([sys.executable, *commands(scenario, tmp_path)[program]],
                            env=ros_env(fresh_domain_id()), capture_output=True, text=True,
                            timeout=60)
    output = result.stdout + result.stderr
    assert result.returncode == 2, output
    assert 'Traceback' not in output
    errors = [line for line in result.stderr.splitlines() if line.startswith('error: ')]
    assert len(errors) == 1 and words in errors[0], output
