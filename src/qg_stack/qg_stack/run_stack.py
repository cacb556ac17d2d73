"""The paper's evaluation of Section V, end to end, as a ROS 2 node graph.

    python scripts/run_stack.py [--cycles N] [--scenario FILE] [--out DIR] [--realtime]
                                [--composed] [--keep-running] [--json PATH] [--namespace NAME]
                                [--plant qg_plant_sim|mujoco] [--model FILE] [--yes]
    ros2 run qg_stack run_stack ...                          (where ros2 exists)

Starts the plant, the controller and the recorder as separate processes (no launch) and runs,
on simulated time (lockstep; --realtime: the plant paced by the wall clock at 1 kHz):
  (a) without compensation, (b) the conventional compensation, recorded to a bag; then the
  tuner on that bag; (c) the proposed compensation: the tuned step published to the running
  controller (transient local) and applied live, recorded to a bag.
--composed: the three nodes of each case in one process on one executor (ROS 2 composition,
``qg_stack.composed``): the same topics, bags and numbers, without the transport between
processes.
--plant mujoco (or --model FILE alone): the plant is a MuJoCo model (``qg_mujoco``; default
models/paper_stage.xml, the paper's stage), the scenario the controller's nominal model.
Every case is recorded (rosbag2, MCAP). At the end: a table per case and reversal, the tuned
(tau_s, g_s), figures like Fig. 6 and Fig. 9, and with --json a machine-readable summary.
The nodes use the caller's ROS_DOMAIN_ID; discovery stays on this host unless the caller's
environment sets ROS_AUTOMATIC_DISCOVERY_RANGE. Every process it started is ended, on
Ctrl-C too, and dies with it however it dies (SIGKILL included).

Before any node starts (``qg_stack.preflight``), each mistake is one ``error:`` line and
exit 2: --json and --out, the ROS environment, the scenario, a run longer than
``WALL_LIMIT_S`` without --yes, and a graph of this project already on the domain (in the
same namespace): --namespace NAME puts this whole graph under /NAME, so two graphs share a
domain without cross-talk.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import signal
import sys
import time
from pathlib import Path
from typing import List, Optional, Sequence

from qg_common.errors import QgError, ScenarioError
from qg_common.graph_guard import DISCOVERY_WAIT_S
from qg_tuner.cases import run_cases as run_table

from .graph import GraphError
from .plants import PLANTS, check_plant, plant_choice
from .preflight import (
    PreflightError,
    check_domain_free,
    check_json,
    check_namespace,
    check_out,
    check_ros_env,
    check_wall_time,
)
from .roles import (
    ALL_ROLES,
    PEER_TIMEOUT_S,
    PLANT_SIDE,
    RolesError,
    not_found_text,
    parse_roles,
    remote_roles,
    serve_plant,
    wait_for_nodes,
)
from .run_scenario import write_run_scenario
from .stack import GraphCases, Stack, StackError, say
from .stack_figures import draw_figures
from .stack_report import metrics_text, read_cases, summary, tuned_step_text

__all__ = ['parse_args', 'run_cases', 'report', 'main', 'console_main']

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


def parse_args(argv: Optional[Sequence[str]] = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--cycles', type=int, default=None,
                   help='cycles of the reference (default: the scenario\'s)')
    p.add_argument('--scenario', type=Path, default=None, help='scenario file')
    p.add_argument('--out', type=Path, default=None,
                   help='output folder (default: runs/<timestamp>)')
    p.add_argument('--realtime', action='store_true',
                   help='plant paced by the wall clock at 1 kHz instead of lockstep')
    p.add_argument('--composed', action='store_true',
                   help='plant, controller and recorder of each case in one process on one '
                        'executor (the same topics, bags and numbers)')
    p.add_argument('--keep-running', action='store_true',
                   help='afterwards keep the graph running on the proposed parameters')
    p.add_argument('--json', type=Path, default=None, help='write a JSON summary here')
    p.add_argument('--friction-table', default='identified', metavar='identified|model|FILE',
                   help='the cases\' friction table: identified from a recorded identification '
                        'run (default), the scenario\'s model table, or a table file')
    p.add_argument('--namespace', default=None, metavar='NAME',
                   help='put the whole graph under /NAME (two graphs on one ROS_DOMAIN_ID)')
    p.add_argument('--plant', choices=PLANTS, default=None,
                   help='the plant: qg_plant_sim\'s stage (default) or a MuJoCo model (qg_mujoco; '
                        'the scenario is then the controller\'s nominal model)')
    p.add_argument('--model', type=Path, default=None, metavar='FILE',
                   help='the MJCF file of the MuJoCo plant (implies --plant mujoco; default: '
                        'models/paper_stage.xml, the paper\'s stage)')
    p.add_argument('--joint', default='', metavar='NAME',
                   help='the MuJoCo model\'s joint of the axis (default: its only joint, else the one '
                        'its actuator drives)')
    p.add_argument('--actuator', default='', metavar='NAME',
                   help='the MuJoCo model\'s actuator on that joint (default: its only one)')
    p.add_argument('--yes', action='store_true',
                   help='run even when the estimated wall time is over the limit')
    p.add_argument('--roles', default=None, metavar='plant|controller,recorder',
                   help='the roles this host runs (default: all three); the others are expected '
                        'on the network: plant on the drive\'s host, controller,recorder on the '
                        'coordinator (the tuner, the cases, the JSON and figures); give both sides '
                        'the same ROS_DOMAIN_ID, --namespace (the graph id) and a discovery range '
                        'that reaches the other host (SUBNET or ROS_STATIC_PEERS)')
    p.add_argument('--discovery-wait', type=float, default=None, metavar='S',
                   help='how long the check for another graph on the domain looks [s] (default '
                        f'{DISCOVERY_WAIT_S:g}; longer on a slow network)')
    p.add_argument('--peer-timeout', type=float, default=PEER_TIMEOUT_S, metavar='S',
                   help='with --roles: how long to wait for the other side\'s nodes [s] (default '
                        f'{PEER_TIMEOUT_S:g})')
    args = p.parse_args(argv)
    try:
        args.roles = parse_roles(args.roles)
    except RolesError as exc:
        p.error(str(exc))
    if args.roles != ALL_ROLES and (args.composed or args.keep_running):
        p.error('--roles: --composed and --keep-running run every role on this host')
    if args.roles == PLANT_SIDE and args.json is not None:
        p.error('--roles plant: the coordinator (--roles controller,recorder) writes the JSON')
    for name in ('discovery_wait', 'peer_timeout'):
        value = getattr(args, name)
        if value is not None and not 0.0 <= value <= 3600.0:
            p.error(f'--{name.replace("_", "-")} must be within [0, 3600] s, got {value:g}')
    if args.cycles is not None and args.cycles < 1:
        p.error('--cycles must be >= 1')
    mujoco_only = [o for o, v in (('--model', args.model), ('--joint', args.joint),
                                  ('--actuator', args.actuator)) if v]
    if args.plant is None:
        args.plant = 'mujoco' if mujoco_only else 'qg_plant_sim'
    if args.plant != 'mujoco' and mujoco_only:
        p.error(f'{", ".join(mujoco_only)}: options of --plant mujoco')
    if args.friction_table not in ('identified', 'model') and not Path(args.friction_table).is_file():
        p.error(f'--friction-table: no table file {args.friction_table}')
    return args


def run_cases(stack: Stack, friction_table: str = 'identified') -> List[dict]:
    """The friction table (identified by default), then the case table (``qg_tuner.cases``) on
    the graph; returns the tuning of the paper's case (proposed)."""
    from qg_tuner.cases import CASES
    from qg_tuner.errors import LearningError
    first = ('identification', 'none') if friction_table == 'identified' else (CASES[0].name,
                                                                              CASES[0].mode)
    stack.start_graph(*first)
    stack.identify_friction_table(friction_table)
    runner = GraphCases(stack)
    stack.left_out = run_table(runner, leave_out_on=(LearningError,)).left_out
    return runner.tuning['proposed']


def report(stack: Stack, tuning: List[dict], started: float, json_path: Optional[Path]) -> None:
    """The table, the figures, the tuned step, where everything is; the JSON summary."""
    traces, metrics = read_cases(stack.bags, stack.scenario.sample_period_s,
                                 getattr(stack, 'namespace', None))
    say(metrics_text(metrics))
    figures = draw_figures(traces, metrics, stack.scenario, stack.out_dir / 'figures')
    result = summary(stack.scenario, metrics, tuning, stack.bags, figures,
                     stack.recorder_reports, stack.steps)
    result['plant'] = stack.plant.as_json()
    result['friction_table'] = stack.friction_table
    result['time_offset_s'] = stack.time_offset['offset_s'] if stack.time_offset else None
    if stack.time_offset:
        result['time_offset_trials'] = stack.time_offset['trials']
    offset_tuning = stack.out_dir / 'time_offset_tuning.json'
    if offset_tuning.exists():
        result['time_offset_and_step_tuning'] = json.loads(offset_tuning.read_text())
    result['real_time_factors'] = dict(stack.real_time_factors)
    result['learning'] = dict(stack.learning)
    result['left_out'] = dict(stack.left_out)
    result['wall_time_s'] = time.monotonic() - started
    say(tuned_step_text(tuning))
    say(f'\nbags:    {stack.out_dir / "bags"}')
    say(f'figures: {stack.out_dir / "figures"}')
    say(f'tuned parameter file: {stack.out_dir / "step_injection.yaml"}')
    if json_path:
        json_path.write_text(json.dumps(result, indent=2) + '\n')
        say(f'summary: {json_path}')
    say(f'wall time {result["wall_time_s"]:.1f} s')


def _load_scenario(args: argparse.Namespace, scratch: Path):
    """The run's scenario as it will be written (``--cycles`` applied), checked; nothing is
    left behind."""
    from qg_common.scenario import load_scenario
    path = scratch / 'scenario.yaml'
    try:
        write_run_scenario(path, args.scenario, cycles=args.cycles)
        return load_scenario(path)
    except ScenarioError as exc:           # name what the user gave, not the scratch copy
        given = f'{args.scenario or "the default scenario"}' + (
            f' with --cycles {args.cycles}' if args.cycles is not None else '')
        raise ScenarioError(str(exc).replace(str(path), given)) from None
    except OSError:            # no room for the scratch copy: the source, its cycles scaled
        scenario = load_scenario(args.scenario)
        if args.cycles is not None:
            return _Scaled(scenario, args.cycles)
        return scenario
    finally:
        _remove(path)
        _remove_dir(scratch)


class _Scaled:
    """A scenario's duration and steps for ``cycles`` of its reference (preflight only)."""

    def __init__(self, scenario, cycles: int) -> None:
        ref = scenario.reference
        self.sample_period_s = scenario.sample_period_s
        self.reference = argparse.Namespace(
            duration_s=ref.duration_s * cycles / max(ref.cycles, 1), cycles=cycles)


def _remove(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


def _remove_dir(path: Path) -> None:
    try:
        path.rmdir()
    except OSError:
        pass


def preflight(args: argparse.Namespace, out_dir: Path) -> None:
    """Every check before a node starts (PreflightError or ScenarioError, one line)."""
    check_json(args.json)
    check_out(out_dir)
    domain = check_ros_env()
    # Discovery as the nodes will have it: the user's range, LOCALHOST where none is set.
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if not os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'].strip():
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    args.namespace = check_namespace(args.namespace)
    import tempfile
    scenario = _load_scenario(args, Path(tempfile.mkdtemp(prefix='qg-preflight-')))
    estimate = check_wall_time(scenario.reference.duration_s, args.realtime, args.yes)
    args.estimate_s = estimate
    args.steps = int(round(scenario.reference.duration_s / scenario.sample_period_s))
    args.plant_choice = plant_choice(args.plant, args.model, args.joint, args.actuator)
    # The model's mistakes before any node (a _Scaled scenario: the source's models).
    from qg_common.scenario import load_scenario
    check_plant(args.plant_choice, scenario if hasattr(scenario, 'nominal_model')
                else load_scenario(args.scenario))
    args.found = check_domain_free(domain, args.namespace, args.discovery_wait, args.roles)


def _made_dirs(path: Path) -> List[Path]:
    """The folders ``path.mkdir(parents=True)`` would create, deepest first."""
    made = []
    while not path.exists():
        made.append(path)
        path = path.parent
    return made


def _preload_figures() -> None:
    """matplotlib (about 0.8 s of imports) in a thread of its own while the graph runs: this
    process mostly waits on the nodes then, and the figures are drawn at the end."""
    import threading

    def load() -> None:
        try:
            import qg_tuner.figures  # noqa: F401 - loaded for later
        except Exception:  # noqa: BLE001 - the report imports it again and says what fails
            pass
    threading.Thread(target=load, name='preload figures', daemon=True).start()


def _error(text: str) -> None:
    print(f'error: {" ".join(text.split())}', file=sys.stderr)


def main(argv: Optional[Sequence[str]] = None, runs_dir: Optional[Path] = None) -> int:
    """run_stack; results in --out, else ``runs_dir`` (default ./runs) / <timestamp>."""
    args = parse_args(argv)
    stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
    if args.roles == PLANT_SIDE:
        stamp += '-plant'        # two sides on one file system (a shared folder) do not meet
    out_dir = (args.out or (runs_dir or Path.cwd() / 'runs') / stamp).absolute()
    try:
        preflight(args, out_dir)
    except (PreflightError, ScenarioError, QgError) as exc:     # QgError: a MuJoCo model's
        _error(str(exc))
        return EXIT_BAD_INPUT
    except OSError as exc:
        _error(f'{exc.filename or out_dir}: {exc.strerror or exc}')
        return EXIT_BAD_INPUT
    made = _made_dirs(out_dir)
    scenario_file = out_dir / 'scenario.yaml'
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        scenario_path = write_run_scenario(scenario_file, args.scenario, cycles=args.cycles)
    except (ScenarioError, OSError) as exc:
        _remove(scenario_file)                 # nothing left that would refuse a rerun
        for folder in made:
            _remove_dir(folder)
        if isinstance(exc, OSError):
            _error(f'cannot write {exc.filename or scenario_file}: {exc.strerror or exc}')
        else:
            _error(str(exc))
        return EXIT_BAD_INPUT

    def terminate(signum, frame):
        raise KeyboardInterrupt  # SIGTERM ends the stack like Ctrl-C: every node is stopped

    signal.signal(signal.SIGTERM, terminate)
    # Ctrl-C as KeyboardInterrupt even where SIGINT came ignored (a shell's background job, a
    # CI runner): every node must be stopped, and Python keeps an ignored SIGINT ignored.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    started = time.monotonic()
    if args.roles != ALL_ROLES:
        say(f'qg: roles {",".join(sorted(args.roles))} on this host; expected on the network: '
            f'{", ".join(remote_roles(args.roles))}; found there already: '
            f'{", ".join(args.found) or "none yet"}; results in {out_dir}')
    if args.roles == PLANT_SIDE:
        try:
            return serve_plant(out_dir, scenario_path, args.namespace, args.realtime, args.steps,
                               say, args.peer_timeout, plant_choice=args.plant_choice)
        except KeyboardInterrupt:
            say('\ninterrupted: stopping the plant')
            return EXIT_INTERRUPTED
    _preload_figures()
    stack = Stack(out_dir, scenario_path, realtime=args.realtime, namespace=args.namespace,
                  composed=args.composed, roles=args.roles, plant=args.plant_choice)
    say(f'qg: scenario "{stack.scenario.name}", {stack.scenario.reference.cycles} cycle(s), '
        f'{stack.steps} steps per case, {"real time" if args.realtime else "lockstep"}'
        f'{", composed in one process" if args.composed else ""}'
        + (f', MuJoCo plant {args.plant_choice.model_file}' if args.plant == 'mujoco' else '')
        + f', '
        f'ROS_DOMAIN_ID={stack.group.domain_id}'
        + (f', namespace /{args.namespace}' if args.namespace else '')
        + f'; about {args.estimate_s:.0f} s of wall time; results in {out_dir}')
    try:
        if args.roles != ALL_ROLES:
            missing = wait_for_nodes(stack.monitor.node, stack.monitor.spin, ['plant'],
                                     args.namespace, args.peer_timeout)
            if missing:
                _error(not_found_text(missing, args.namespace, args.peer_timeout))
                return EXIT_FAILED
            say(f'found {stack.launcher.remote_name("plant")} on the network')
        report(stack, run_cases(stack, args.friction_table), started, args.json)
        if args.keep_running:
            return stack.keep_running()
        return 0
    except KeyboardInterrupt:
        say('\ninterrupted: stopping every node')
        return EXIT_INTERRUPTED
    except (StackError, GraphError, QgError) as exc:     # QgError: e.g. a bag the report cannot read
        _error(str(exc))
        return EXIT_FAILED
    except OSError as exc:                       # e.g. the disk filled while writing results
        _error(f'cannot write {exc.filename or out_dir}: {exc.strerror or exc}')
        return EXIT_FAILED
    finally:
        stack.close()


def console_main(argv: Optional[Sequence[str]] = None, runs_dir: Optional[Path] = None) -> None:
    """``main``, then the process ends at once with its exit code (scripts/run_stack.py and
    ``ros2 run qg_stack run_stack``): every node is stopped, every file written and closed and
    the ROS context shut down by then, and the interpreter's own teardown of the DDS library's
    objects took about a second more (the bench's exit phase)."""
    import os
    code = main(argv, runs_dir)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)

