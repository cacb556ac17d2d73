"""Data-based friction table of ref. [6] / Fig. 5: default table, lookup, mirror, files."""

import dataclasses

import numpy as np
import pytest

from qg_common.scenario import load_scenario
from qg_controller.friction_table import (
    FrictionTable,
    FrictionTableError,
    from_scenario,
    load_table,
    save_csv,
)

FRICTION = load_scenario().friction_model


def branch(d, fp=FRICTION):
    """The reversal branch written out here (independent of qg_plant_sim)."""
    Tc, d_pr, n = fp.coulomb_torque_nm, fp.pre_rolling_displacement_m, fp.shape_exponent
    d = np.minimum(np.asarray(d, dtype=float), d_pr)
    return -Tc + 2 * Tc * (1 - (1 - d / d_pr) ** n)


@pytest.fixture(scope='module')
def table(scenario):
    return from_scenario(scenario)


def test_default_table_grid_and_values(scenario, table):
    # The paper's table: 0.1 um resolution over the 10 um pre-rolling region.
    assert scenario.controller.friction_table_resolution_m == 1e-7
    assert FRICTION.pre_rolling_displacement_m == 10e-6
    Tc = FRICTION.coulomb_torque_nm
    d = np.array(table.displacement_m)
    assert len(d) == 101
    np.testing.assert_allclose(d, np.arange(101) * 1e-7, rtol=0, atol=1e-18)
    assert d[-1] == 10e-6
    np.testing.assert_allclose(table.values_nm, branch(d), rtol=0, atol=1e-12)
    assert table.values_nm[0] == pytest.approx(-Tc) and table.values_nm[-1] == pytest.approx(Tc)
    for dk in d:
        assert table.torque_nm(float(dk), +1) == pytest.approx(float(branch(dk)), abs=1e-12)


def test_matches_the_plant_model(scenario, table):
    from qg_plant_sim.friction import reversal_branch_torque_nm
    fp = scenario.friction_model
    d = np.array(table.displacement_m)
    model = reversal_branch_torque_nm(d, fp.coulomb_torque_nm, fp.pre_rolling_displacement_m,
                                      fp.shape_exponent)
    np.testing.assert_allclose(table.values_nm, model, atol=1e-12)


def test_interpolation_hold_and_mirror(table):
    v = table.values_nm
    mid = table.torque_nm(0.55e-6, +1)
    assert mid == pytest.approx(0.5 * (v[5] + v[6]), abs=1e-12)
    # linear interpolation error <= h^2/8 max|T''| on the 0.1 um grid (n >= 2: max at d = 0)
    Tc, d_pr, n = (FRICTION.coulomb_torque_nm, FRICTION.pre_rolling_displacement_m,
                   FRICTION.shape_exponent)
    bound = (1e-7) ** 2 / 8 * 2 * Tc * n * max(n - 1, 1) / d_pr ** 2
    assert abs(mid - float(branch(0.55e-6))) <= 1.01 * bound
    for d in (10e-6, 10.0001e-6, 1e-3, 1.0):
        assert table.torque_nm(d, +1) == pytest.approx(FRICTION.coulomb_torque_nm)
    assert table.torque_nm(-1e-9, +1) == v[0]
    for d in (0.0, 0.33e-6, 5e-6, 9.99e-6, 20e-6):
        assert table.torque_nm(d, -1) == -table.torque_nm(d, +1)


def test_csv_round_trip(tmp_path, table):
    path = tmp_path / 'table.csv'
    save_csv(table, path)
    again = load_table(path)
    assert again.displacement_m == table.displacement_m
    assert again.values_nm == table.values_nm


def test_yaml_and_commented_csv(tmp_path):
    y = tmp_path / 't.yaml'
    y.write_text('displacement_m: [0.0, 1.0e-6, 2.0e-6]\ntorque_nm: [-1.0, 0.0, 1.0]\n')
    t = load_table(y)
    assert t.torque_nm(0.5e-6, +1) == pytest.approx(-0.5)
    c = tmp_path / 't.csv'
    c.write_text('# measured\n\n displacement_m , torque_nm \n0,-2\n# mid\n1e-6, 2\n')
    assert load_table(c).torque_nm(0.25e-6, -1) == pytest.approx(1.0)


BAD_FILES = {
    'nonmonotone.csv': 'displacement_m,torque_nm\n0,-1\n2e-6,0\n1e-6,1\n',
    'repeated.csv': 'displacement_m,torque_nm\n0,-1\n1e-6,0\n1e-6,1\n',
    'nan.csv': 'displacement_m,torque_nm\n0,-1\n1e-6,nan\n',
    'inf.csv': 'displacement_m,torque_nm\n0,-1\n1e-6,inf\n',
    'one_point.csv': 'displacement_m,torque_nm\n0,-1\n',
    'empty.csv': '# nothing\n',
    'wrong_header.csv': 'd,T\n0,-1\n1e-6,1\n',
    'three_columns.csv': 'displacement_m,torque_nm\n0,-1,5\n1e-6,1,5\n',
    'text.csv': 'displacement_m,torque_nm\n0,-1\nabc,1\n',
    'negative.csv': 'displacement_m,torque_nm\n-1e-6,-1\n1e-6,1\n',
    'missing_key.yaml': 'displacement_m: [0, 1.0e-6]\n',
    'lengths.yaml': 'displacement_m: [0, 1.0e-6]\ntorque_nm: [1]\n',
    'strings.yaml': 'displacement_m: [0, a]\ntorque_nm: [1, 2]\n',
    'list.yaml': '- 1\n- 2\n',
    'broken.yaml': 'displacement_m: [0, 1\n',
    'table.json': '{}',
}


@pytest.mark.parametrize('name', sorted(BAD_FILES))
def test_bad_files_raise_one_line_errors(tmp_path, name):
    path = tmp_path / name
    path.write_text(BAD_FILES[name])
    with pytest.raises(FrictionTableError) as info:
        load_table(path)
    message = str(info.value)
    assert '\n' not in message and message
    assert isinstance(info.value, ValueError)


def test_missing_file(tmp_path):
    with pytest.raises(FrictionTableError, match='cannot read'):
        load_table(tmp_path / 'absent.csv')


def test_constructor_checks():
    with pytest.raises(FrictionTableError):
        FrictionTable([0.0], [1.0])
    with pytest.raises(FrictionTableError):
        FrictionTable([0.0, 1.0], [1.0])
    with pytest.raises(FrictionTableError):
        FrictionTable([0.0, float('nan')], [1.0, 2.0])


def test_from_scenario_reads_the_file(tmp_path, scenario):
    path = tmp_path / 'measured.csv'
    save_csv(FrictionTable([0.0, 5e-6], [-1.0, 1.0]), path)
    with_file = dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller, friction_table_file=str(path)))
    t = from_scenario(with_file)
    assert len(t) == 2 and t.torque_nm(2.5e-6, +1) == pytest.approx(0.0)
