"""run_stack's roles across hosts (qg_stack.roles): which sets it splits at, and which nodes
seen on the network are the other side's and which a second graph's."""

import pytest

from qg_stack.roles import (
    ALL_ROLES,
    COORDINATOR,
    PLANT_SIDE,
    RolesError,
    parse_roles,
    refusal,
    remote_roles,
)


def test_the_roles_a_graph_splits_at():
    assert parse_roles(None) == ALL_ROLES
    assert parse_roles('plant') == PLANT_SIDE
    assert parse_roles('recorder, controller') == COORDINATOR
    assert parse_roles('plant,controller,recorder') == ALL_ROLES
    assert remote_roles(PLANT_SIDE) == ['controller', 'recorder']
    assert remote_roles(COORDINATOR) == ['plant']
    with pytest.raises(RolesError, match='unknown role tuner'):
        parse_roles('plant,tuner')
    with pytest.raises(RolesError, match='splits the graph as plant | controller,recorder'):
        parse_roles('controller')


def test_the_other_sides_nodes_are_accepted_and_a_second_graphs_refused():
    # The coordinator: the plant side's two nodes are its graph's.
    assert refusal(['/plant', '/run_stack_plant'], COORDINATOR) == []
    # ... a controller, a second coordinator, a second plant are another graph's.
    assert refusal(['/controller', '/plant', '/run_stack'], COORDINATOR) == ['/controller',
                                                                             '/run_stack']
    assert refusal(['/plant', '/plant'], COORDINATOR) == ['/plant']
    # The plant side: the coordinator's nodes are accepted, a plant or a plant side is not.
    assert refusal(['/controller', '/recorder', '/run_stack'], PLANT_SIDE) == []
    assert refusal(['/plant', '/run_stack_plant', '/recorder'], PLANT_SIDE) == [
        '/plant', '/run_stack_plant']
    assert refusal(['/tuner'], PLANT_SIDE) == ['/tuner']
