"""The pieces of qg_stack that need no node process: a graph's parameters, a run's scenario
file, and the /tracking_error bag of a closed-loop run read back by the tuner's reader."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from qg_common.errors import ScenarioError
from qg_common.scenario import load_scenario
from qg_recording.bag import read_tracking_error
from qg_recording.bag_writing import write_tracking_error_bag
from qg_stack.closed_loop import simulate
from qg_stack.graph import GraphConfig
from qg_stack.run_scenario import cycles_for_seconds, write_run_scenario


def params(args):
    """``--ros-args -p name:=value ...`` as a dict of strings."""
    assert args[0] == '--ros-args'
    return dict(a.split(':=', 1) for a in args[2::2])


def test_every_publisher_waits_for_the_recorder_and_the_observers():
    config = GraphConfig(steps=2000, bag='/tmp/bag', observers={'/clock': 1})
    controller, plant = params(config.controller_args()), params(config.plant_args())
    # The plant and the recorder read /current_command, the recorder /tracking_error ...
    assert controller['min_command_subscribers'] == '2' and controller['min_error_subscribers'] == '1'
    # ... the controller and the recorder /encoder, the recorder and the observer /clock.
    assert plant['min_encoder_subscribers'] == '2' and plant['min_clock_subscribers'] == '2'
    assert plant['min_diagnostics_subscribers'] == '1'
    # The controller answers samples 0 .. steps - 1, the plant samples up to steps.
    assert controller['stop_after_steps'] == '1999' and plant['stop_after_steps'] == '2000'
    assert params(config.recorder_args()) == {'output': '/tmp/bag', 'idle_timeout_s': '0.25'}


def test_without_recorder_or_observers_the_nodes_defaults_hold():
    config = GraphConfig(steps=10, mode='proposed', controller_params={'step_waveform': 'step'})
    controller, plant = params(config.controller_args()), params(config.plant_args())
    assert controller['min_command_subscribers'] == '1' and controller['min_error_subscribers'] == '0'
    assert (plant['min_encoder_subscribers'], plant['min_clock_subscribers'],
            plant['min_diagnostics_subscribers']) == ('1', '0', '0')
    assert controller['mode'] == 'proposed' and controller['step_waveform'] == 'step'
    assert 'scenario_file' not in controller and plant['mode'] == 'lockstep'
    with pytest.raises(ValueError):
        GraphConfig(steps=0)


def test_run_scenario_keeps_the_table_and_changes_only_what_is_asked(tmp_path):
    path = write_run_scenario(tmp_path / 'run.yaml', cycles=3, name='jammed',
                              sections={'plant': {'initial_position_m': 1e-3}})
    data = yaml.safe_load(path.read_text())
    scenario, default = load_scenario(path), load_scenario()
    assert scenario.reference.cycles == 3 and scenario.name == 'jammed'
    assert scenario.plant.initial_position_m == 1e-3
    assert scenario.plant.encoder_resolution_m == default.plant.encoder_resolution_m
    assert data['controller']['friction_table_file'] == default.controller.friction_table_file
    assert cycles_for_seconds(default, 2.5) == 3 and cycles_for_seconds(default, 1.0) == 1


def test_a_bad_source_scenario_writes_nothing(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('sample_period_s: -1\n')
    with pytest.raises(ScenarioError):
        write_run_scenario(tmp_path / 'run.yaml', bad)
    assert not (tmp_path / 'run.yaml').exists()


def test_closed_loop_bag_reads_back_bit_exact(tmp_path, scenario):
    run = simulate(scenario, 'conventional', steps=600)
    bag = write_tracking_error_bag(tmp_path / 'bag', run, 'conventional',
                                   scenario.sample_period_s, steps=500)
    trace = read_tracking_error(bag)
    assert trace.step.tolist() == list(range(500))
    np.testing.assert_allclose(trace.t_s, run.t_s[:500], rtol=0.0, atol=1e-12)
    for name in ('error_m', 'reference_m', 'position_m', 'time_since_reversal_s',
                 'current_total_a', 'current_friction_compensation_a'):
        np.testing.assert_array_equal(getattr(trace, name), getattr(run, name)[:500],
                                      err_msg=name)
    np.testing.assert_array_equal(trace.reversal_direction, run.reversal_direction[:500])
    assert set(trace.modes) == {'conventional'}


def test_domain_ids_are_claimed_machine_wide_until_released():
    import fcntl
    import os

    from qg_stack.processes import domain_lock_path, fresh_domain_id, release_domain_id
    ids = [fresh_domain_id() for _ in range(3)]
    assert len(set(ids)) == 3 and all(1 <= d <= 100 for d in ids)
    fd = os.open(domain_lock_path(ids[0]), os.O_RDWR)
    try:
        with pytest.raises(OSError):            # another process could not take it now ...
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        release_domain_id(ids[0])
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)    # ... and can once it is given back
    finally:
        os.close(fd)
        for domain in ids[1:]:
            release_domain_id(domain)


def test_a_domain_a_node_of_the_project_runs_on_here_is_not_claimed():
    """A graph started on a domain without its lock (seen: a /recorder on a test's domain in a
    fresh-clone CI) holds its nodes' name claims: that domain is not claimed until they end."""
    from qg_common.graph_guard import claim_names
    from qg_stack.processes import (
        claim_domain_id,
        fresh_domain_id,
        project_nodes_running,
        release_domain_id,
    )
    domain = fresh_domain_id()
    release_domain_id(domain)
    held, taken = claim_names(domain, None, ('recorder',))      # as a recorder node does
    try:
        assert not taken and project_nodes_running(domain) == ['/recorder']
        assert not claim_domain_id(domain)
    finally:
        for sock in held.values():
            sock.close()
    assert project_nodes_running(domain) == []
    assert claim_domain_id(domain)
    release_domain_id(domain)


def test_the_bench_claims_the_quiet_domain_it_picks_as_the_tests_claim_theirs():
    import fcntl
    import os

    from qg_bench.domains import pick_quiet_domain
    from qg_stack.processes import domain_lock_path, release_domain_id
    domain = pick_quiet_domain(listen_s=0.05)
    fd = os.open(domain_lock_path(domain), os.O_RDWR)
    try:
        with pytest.raises(OSError):            # a test's fresh_domain_id cannot take it
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    finally:
        os.close(fd)
        release_domain_id(domain)


def test_a_domain_given_back_is_the_last_one_taken_again():
    """What a test left on its domain (a node still ending, a participant DDS remembers after
    a SIGKILL) is not the next graph's: a released id comes after every other free one, in
    this process (its claims' order) and in any other (the lock file's time of release)."""
    from qg_stack.processes import fresh_domain_id, release_domain_id
    first = fresh_domain_id()
    release_domain_id(first)
    taken = [fresh_domain_id() for _ in range(10)]
    try:
        assert first not in taken and len(set(taken)) == 10
    finally:
        for domain in taken:
            release_domain_id(domain)
