"""qg_common.parameters: specs checked without ROS, then declared on in-process rclpy nodes
(their own context, domain and loopback discovery) as a user sets them on the command line and
with ``ros2 param set`` (integers for doubles included)."""

import math

import pytest

rclpy = pytest.importorskip('rclpy')

from rcl_interfaces.msg import ParameterType, SetParametersResult  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from qg_common.errors import NodeConfigError  # noqa: E402
from qg_common.parameters import SCENARIO_FILE, ParameterSpec, ParameterTable, reference_table  # noqa: E402
from qg_stack.processes import fresh_domain_id  # noqa: E402

TAU = ParameterSpec('tau_s', 0.0, 'a time [s]', float_range=(0.0, 10.0))
STEPS = ParameterSpec('steps', 0, 'a count', read_only=True, integer_range=(0, 100))
MODE = ParameterSpec('mode', 'a', 'a choice', choices=('a', 'b'))
FLAG = ParameterSpec('flag', False, 'a switch', read_only=True)
NAMES = ParameterSpec('names', ('/x', '/y'), 'a list', read_only=True)
TABLE = (TAU, STEPS, MODE, FLAG, NAMES)


# -- specs, without ROS -----------------------------------------------------------------------

def test_the_type_is_that_of_the_default():
    assert [spec.type for spec in TABLE] == [
        ParameterType.PARAMETER_DOUBLE, ParameterType.PARAMETER_INTEGER,
        ParameterType.PARAMETER_STRING, ParameterType.PARAMETER_BOOL,
        ParameterType.PARAMETER_STRING_ARRAY]


@pytest.mark.parametrize('spec, value', [(TAU, 0.0), (TAU, 10.0), (TAU, 3), (STEPS, 100),
                                         (MODE, 'b'), (FLAG, True), (NAMES, ['/z']), (NAMES, ())])
def test_good_values_have_no_reason(spec, value):
    assert spec.validate(value) is None


@pytest.mark.parametrize('spec, value, reason', [
    (TAU, -1, 'tau_s must be within [0, 10], got -1.0'),
    (TAU, 10.5, 'tau_s must be within [0, 10], got 10.5'),
    (TAU, math.nan, 'tau_s must be finite, got nan'),
    (TAU, -math.inf, 'tau_s must be finite, got -inf'),
    (TAU, '0.01', "tau_s must be a number, got '0.01'"),
    (TAU, True, 'tau_s must be a number, got True'),
    (STEPS, 101, 'steps must be within [0, 100], got 101'),
    (STEPS, 2.0, 'steps must be an integer, got 2.0'),
    (STEPS, 'many', "steps must be an integer, got 'many'"),
    (MODE, 'c', 'mode must be one of a, b, got "c"'),
    (MODE, 2, 'mode must be a string, got 2'),
    (FLAG, 1, 'flag must be a boolean (true or false), got 1'),
    (NAMES, ['/x', 3], "names must be a list of strings, got ('/x', 3)"),
])
def test_bad_values_have_a_one_line_reason(spec, value, reason):
    assert spec.validate(value) == reason


def test_an_integer_for_a_double_becomes_a_float_and_nothing_else_changes():
    assert TAU.coerce(3) == 3.0 and isinstance(TAU.coerce(3), float)
    assert TAU.coerce(True) is True and STEPS.coerce(3) == 3 and NAMES.coerce(['/a']) == ('/a',)


def test_the_descriptor_carries_type_range_read_only_and_choices():
    tau, steps, mode = TAU.descriptor(), STEPS.descriptor(), MODE.descriptor()
    assert (tau.type, tau.read_only, tau.description) == (ParameterType.PARAMETER_DOUBLE, False,
                                                          'a time [s]')
    assert [(r.from_value, r.to_value) for r in tau.floating_point_range] == [(0.0, 10.0)]
    assert not tau.integer_range and not tau.additional_constraints
    assert steps.read_only
    assert [(r.from_value, r.to_value, r.step) for r in steps.integer_range] == [(0, 100, 1)]
    assert mode.additional_constraints == 'one of: a, b'


@pytest.mark.parametrize('kwargs', [dict(default=0, float_range=(0.0, 1.0)),
                                    dict(default=0.0, integer_range=(0, 1)),
                                    dict(default=1.0, choices=('a',)),
                                    dict(default=[1, 2])])
def test_inconsistent_specs_are_refused(kwargs):
    with pytest.raises(TypeError):
        ParameterSpec('p', description='', **kwargs)


def test_a_name_twice_in_a_table_is_refused():
    with pytest.raises(ValueError, match='tau_s'):
        ParameterTable((TAU, TAU))


def test_reason_of_a_set_names_the_first_bad_parameter():
    table = ParameterTable(TABLE)
    assert table.reason([Parameter('mode', value='b'), Parameter('other', value=1)]) is None
    assert table.reason([Parameter('mode', value='b'), Parameter('mode', value='z')]) == \
        'mode must be one of a, b, got "z"'


def test_coerce_converts_only_integers_for_doubles_of_the_table():
    table = ParameterTable(TABLE)
    out = table.coerce([Parameter('tau_s', value=2), Parameter('steps', value=2),
                        Parameter('other', value=2)])
    assert [(p.name, p.type_, p.value) for p in out] == [
        ('tau_s', Parameter.Type.DOUBLE, 2.0), ('steps', Parameter.Type.INTEGER, 2),
        ('other', Parameter.Type.INTEGER, 2)]


# -- declared on a node -----------------------------------------------------------------------

@pytest.fixture
def context(monkeypatch):
    """An rclpy context of its own, discovery on the loopback only."""
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=fresh_domain_id())
    yield context
    rclpy.shutdown(context=context)


def make_node(context, *overrides):
    """A node with ``-p name:=value`` overrides, as on the command line."""
    args = ['--ros-args'] + [a for o in overrides for a in ('-p', o)]
    return Node('parameters_test', context=context, cli_args=args)


def with_callbacks(node, table):
    """The node's callbacks as a node of qg registers them."""
    node.add_pre_set_parameters_callback(table.coerce)

    def on_set(params):
        reason = table.reason(params)
        return SetParametersResult(successful=reason is None, reason=reason or '')
    node.add_on_set_parameters_callback(on_set)
    return node


@pytest.mark.integration   # an rclpy node on DDS
def test_declare_gives_the_defaults_and_the_descriptors(context):
    node = make_node(context)
    try:
        values = ParameterTable(TABLE).declare(node)
        assert values == {'tau_s': 0.0, 'steps': 0, 'mode': 'a', 'flag': False,
                          'names': ('/x', '/y')}
        described = {d.name: d for d in node.describe_parameters([s.name for s in TABLE])}
        assert described['tau_s'].type == ParameterType.PARAMETER_DOUBLE
        assert described['tau_s'].floating_point_range[0].to_value == 10.0
        assert not described['tau_s'].dynamic_typing
        assert described['steps'].read_only and described['mode'].additional_constraints
        assert described['names'].type == ParameterType.PARAMETER_STRING_ARRAY
    finally:
        node.destroy_node()


@pytest.mark.integration   # an rclpy node on DDS
def test_an_integer_on_the_command_line_sets_a_double(context):
    node = make_node(context, 'tau_s:=1', 'steps:=7', 'names:=[/a]')
    try:
        values = ParameterTable(TABLE).declare(node)
        assert values['tau_s'] == 1.0 and isinstance(values['tau_s'], float)
        assert values['steps'] == 7 and values['names'] == ('/a',)
        param = node.get_parameter('tau_s')
        assert param.type_ == Parameter.Type.DOUBLE and param.value == 1.0
    finally:
        node.destroy_node()


@pytest.mark.parametrize('override, reason', [
    ('tau_s:=-1', 'parameter tau_s must be within [0, 10], got -1.0'),
    ('tau_s:=.nan', 'parameter tau_s must be finite, got nan'),
    ('steps:=many', "parameter steps must be an integer, got 'many'"),
    ('mode:=c', 'parameter mode must be one of a, b, got "c"'),
])
@pytest.mark.integration   # an rclpy node on DDS
def test_a_bad_value_on_the_command_line_is_a_config_error(context, override, reason):
    node = make_node(context, override)
    try:
        with pytest.raises(NodeConfigError) as error:
            ParameterTable(TABLE).declare(node)
        assert str(error.value) == reason
    finally:
        node.destroy_node()


@pytest.mark.integration   # an rclpy node on DDS
def test_a_set_integer_for_a_double_is_accepted_and_out_of_range_refused_for_the_range(context):
    node = make_node(context)
    try:
        table = ParameterTable(TABLE)
        table.declare(node)
        with_callbacks(node, table)
        (ok,) = node.set_parameters([Parameter('tau_s', value=1)])
        assert ok.successful, ok.reason
        param = node.get_parameter('tau_s')
        assert param.type_ == Parameter.Type.DOUBLE and param.value == 1.0
        (refused,) = node.set_parameters([Parameter('tau_s', value=-1)])
        assert not refused.successful
        assert 'tau_s' in refused.reason and 'Min: 0.0, Max: 10.0' in refused.reason
        assert 'type' not in refused.reason.lower()
        assert node.get_parameter('tau_s').value == 1.0
        # The descriptor stays a double with its range (rclpy does not retype it).
        assert node.describe_parameter('tau_s').type == ParameterType.PARAMETER_DOUBLE
    finally:
        node.destroy_node()


@pytest.mark.parametrize('param, why', [
    (Parameter('tau_s', value='0.01'), 'Wrong parameter type'),
    (Parameter('tau_s', value=math.nan), 'out of range'),
    (Parameter('mode', value='c'), 'mode must be one of a, b'),
    (Parameter('mode', value=2), 'Wrong parameter type'),
    (Parameter('steps', value=3), 'read-only'),
])
@pytest.mark.integration   # an rclpy node on DDS
def test_a_bad_set_is_refused_with_a_reason_and_the_value_stays(context, param, why):
    node = make_node(context)
    try:
        table = ParameterTable(TABLE)
        before = table.declare(node)
        with_callbacks(node, table)
        (result,) = node.set_parameters([param])
        assert not result.successful and why in result.reason, result.reason
        assert node.get_parameter(param.name).value == before[param.name]
    finally:
        node.destroy_node()


def test_reference_table_is_one_markdown_row_per_parameter_in_order():
    piped = ParameterSpec('ratio', 1.5, 'a | b [1]', float_range=(0.5, 2.0))
    lines = reference_table(TABLE + (piped,)).splitlines()
    assert lines[:2] == ['| parameter | type | default | allowed | settable | description |',
                         '|---|---|---|---|---|---|']
    assert lines[2:] == [
        '| `tau_s` | double | `0` | [0, 10] | live | a time [s] |',
        '| `steps` | integer | `0` | [0, 100] | at start | a count |',
        "| `mode` | string | `'a'` | `a`, `b` | live | a choice |",
        '| `flag` | bool | `false` |  | at start | a switch |',
        "| `names` | string array | `['/x', '/y']` |  | at start | a list |",
        '| `ratio` | double | `1.5` | [0.5, 2] | live | a \\| b [1] |']


def test_scenario_file_is_a_read_only_string():
    assert SCENARIO_FILE.name == 'scenario_file' and SCENARIO_FILE.read_only
    assert SCENARIO_FILE.type == ParameterType.PARAMETER_STRING


# -- the nodes' tables --------------------------------------------------------------------------

@pytest.fixture
def default_context(monkeypatch):
    """rclpy's default context (the nodes create theirs there), with command-line arguments."""
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

    def init(*overrides):
        rclpy.init(args=['--ros-args'] + [a for o in overrides for a in ('-p', o)],
                   domain_id=fresh_domain_id())
    yield init
    rclpy.try_shutdown()


@pytest.mark.integration   # an rclpy node on DDS
def test_controller_takes_an_integer_for_its_doubles_on_the_command_line_and_live(default_context):
    from qg_controller.node import ControllerNode
    default_context('step_injection.to_negative.tau_s:=1', 'following_error_limit_m:=0',
                    'mode:=proposed')
    node = ControllerNode()
    try:
        assert node.get_parameter('step_injection.to_negative.tau_s').value == 1.0
        assert node.get_parameter('following_error_limit_m').type_ == Parameter.Type.DOUBLE
        # As ``ros2 param set /controller step_injection.to_negative.tau_s 2`` sends it.
        ok = node.set_parameters([Parameter('step_injection.to_negative.tau_s', value=2),
                                  Parameter('step_injection.to_negative.g_s_a', value=1)])
        assert [r.successful for r in ok] == [True, True], ok
        param = node.get_parameter('step_injection.to_negative.tau_s')
        assert (param.type_, param.value) == (Parameter.Type.DOUBLE, 2.0)
        limit = node.scenario.controller.current_limit_a
        for name, value, bounds in (('step_injection.to_negative.tau_s', -1, 'Min: 0.0, Max: 10.0'),
                                    ('step_injection.to_positive.g_s_a', 100,
                                     f'Min: {-limit}, Max: {limit}')):
            (refused,) = node.set_parameters([Parameter(name, value=value)])
            assert not refused.successful and bounds in refused.reason, refused.reason
        (refused,) = node.set_parameters([Parameter('mode', value='turbo')])
        assert refused.reason == 'mode must be one of none, conventional, proposed, got "turbo"'
        assert node.get_parameter('step_injection.to_negative.tau_s').value == 2.0
        assert node.get_parameter('mode').value == 'proposed'
    finally:
        node.destroy_node()


@pytest.mark.parametrize('override, reason', [
    ('step_injection.to_negative.tau_s:=-1',
     'parameter step_injection.to_negative.tau_s must be within [0, 10], got -1.0'),
    ('step_injection.to_positive.g_s_a:=25',
     'parameter step_injection.to_positive.g_s_a must be within [-20, 20], got 25.0'),
    ('following_error_limit_m:=2', 'parameter following_error_limit_m must be within [0, 1], '
     'got 2.0'),
    ('step_waveform:=ramp', 'parameter step_waveform must be one of square, step, got "ramp"'),
])
@pytest.mark.integration   # an rclpy node on DDS
def test_controller_refuses_a_bad_command_line_value(default_context, override, reason):
    from qg_controller.node import ControllerNode
    default_context(override)
    with pytest.raises(NodeConfigError) as error:
        ControllerNode()
    assert str(error.value) == reason


@pytest.mark.integration   # an rclpy node on DDS
def test_plant_takes_an_integer_timeout_and_refuses_an_unknown_loss_policy(default_context):
    from qg_plant_sim.node import PlantNode
    default_context('command_timeout_s:=1', 'min_encoder_subscribers:=0')
    node = PlantNode()
    try:
        assert node.watchdog.command_timeout_s == 1.0
        assert node.get_parameter('command_timeout_s').type_ == Parameter.Type.DOUBLE
        (refused,) = node.set_parameters([Parameter('stop_after_steps', value=5)])
        assert not refused.successful and 'read-only' in refused.reason
    finally:
        node.destroy_node()
    rclpy.try_shutdown()
    default_context('on_controller_loss:=retry')
    with pytest.raises(NodeConfigError, match='on_controller_loss must be one of wait, exit'):
        PlantNode()


@pytest.mark.integration   # an rclpy node on DDS
def test_plant_diagnostics_friction_substeps_from_its_parameter_and_each_episode(default_context):
    """diagnostics_friction_substeps false: the diagnostics without the friction array; an
    episode's request chooses for itself, or leaves it to the parameter."""
    from rclpy.serialization import deserialize_message

    from qg_common.episodes import EpisodeRequest
    from qg_msgs.msg import PlantDiagnostics
    from qg_plant_sim.node import PARAMETERS, PlantNode
    assert {p.name: p.default for p in PARAMETERS}['diagnostics_friction_substeps'] is True
    default_context('diagnostics_friction_substeps:=false', 'episodes:=true')
    node = PlantNode()

    def substeps() -> int:      # in the diagnostics the plant publishes now
        raw = node.cdr.diagnostics(node.sim, 0, 0.0, 0)
        return len(deserialize_message(raw, PlantDiagnostics).friction_torque_nm)

    try:
        assert substeps() == 0
        (refused,) = node.set_parameters([Parameter('diagnostics_friction_substeps', value=True)])
        assert not refused.successful and 'read-only' in refused.reason
        for asked, expected in ((True, 100), (None, 0), (False, 0), (True, 100)):
            assert node._start_episode(EpisodeRequest(1, 'e', '', 10, friction_substeps=asked)) is None
            assert substeps() == expected, asked
    finally:
        node.destroy_node()
