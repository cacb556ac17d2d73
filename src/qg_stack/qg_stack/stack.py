"""run_stack's graph and the case table on it (``GraphCases``, a ``qg_tuner.cases`` runner).

The plant, the controller and the recorder are started once; each case is an episode on them
(``qg_stack.episodes``), recorded to ``<out>/bags/<case>``; the tuner runs on
the bag of the case a step is tuned from, in this process as a function with the command's
own output (``qg_tuner.tuner.tune``: no process to start), and its result goes to the controller
already running in mode ``proposed`` on /step_injection, which it must apply live before the
plant starts (checked through the controller's parameters); the friction identification
runs in this process too (``qg_tuner.identify_cli.identify``); the time offset is tuned from
recorded conventional runs at trial offsets.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import time
from pathlib import Path
from typing import Callable, Dict, List, Optional, Tuple

from qg_common.errors import QgError, one_line
from qg_common.scenario import load_scenario
from qg_common.topics import CURRENT_COMMAND_TOPIC, ENCODER_TOPIC, TRACKING_ERROR_TOPIC, absolute_topic
from qg_controller.step_injection import StepInjection, TunedStepInjection
from qg_recording.axis_recording import AxisRecording
from qg_tuner.cases import Case

from .closed_loop import default_steps
from .episodes import EpisodeGraph
from .graph import DEFAULT_PLANT_MODULE, PLANT_MODULE_OPTION, GraphConfig
from .monitor import Monitor
from .plants import PlantChoice
from .processes import ProcessGroup, ros_params
from .run_scenario import write_run_scenario
from .stack_figures import FRICTION_CASES

__all__ = ['StackError', 'Stack', 'GraphCases', 'say', 'tuned_steps', 'bag_trace']

KEEP_RUNNING_CYCLES = 100000   # the scenario schema's cap: about 28 h at 1 Hz
KEEP_RUNNING_STATUS_S = 5.0     # wall time between two status lines of a kept graph


class StackError(QgError, RuntimeError):
    """A step of the evaluation failed (the tuner, the live application)."""


def say(text: str) -> None:
    print(text, flush=True)


def bag_trace(bag: Path, namespace: Optional[str] = None) -> AxisRecording:
    """A recorded run's /tracking_error (under ``namespace`` when the graph ran under one)."""
    from qg_common.topics import TRACKING_ERROR_TOPIC
    from qg_recording.bag import read_tracking_error
    return read_tracking_error(bag, absolute_topic(TRACKING_ERROR_TOPIC, namespace))


def direction_name(direction: int) -> str:
    return 'to_positive' if direction > 0 else 'to_negative'


def step_parameters(rows: List[dict]) -> Dict[str, float]:
    """The controller's step_injection.* parameters of the tuner's ``--json`` rows."""
    from qg_controller.settings import injection_parameter
    return {injection_parameter(direction_name(row['direction']), field): row[field]
            for row in rows for field in ('tau_s', 'g_s_a')}


def tuned_steps(rows: List[dict]) -> List[TunedStepInjection]:
    """The tuner's ``--json`` rows as the steps /step_injection carries (as the tuner
    publishes them: its method with the relaxation, the predicted e_p bounds)."""
    return [TunedStepInjection(
        direction=int(row['direction']), injection=StepInjection(row['tau_s'], row['g_s_a']),
        relaxed=bool(row['relaxed']), method=f'{row["method"]}; relaxation: {row["relaxation"]}',
        predicted_error_min_m=row['predicted_error_min_m'],
        predicted_error_max_m=row['predicted_error_max_m']) for row in rows]


def status_line(status) -> str:
    """One console line from a /plant/status message (None: none arrived yet)."""
    if status is None:
        return '[plant] no /plant/status yet'
    line = (f'[plant] t = {status.sim_time_s:9.3f} s simulated, real-time factor '
            f'{status.real_time_factor:.3f} (run {status.real_time_factor_run:.3f}, target '
            f'{status.target_real_time_factor:g}), missed deadlines {status.missed_deadlines}, '
            f'command timeouts {status.command_timeouts}')
    return line if status.commanding else line + ', NO COMMANDS: 0 A held'


class Progress:
    """The simulated time of a case about once a second, from the plant's 1 Hz /plant/status
    (not the 1 kHz /clock: that subscription cost this process about 20 % of a core)."""

    def __init__(self, case: str, monitor: Monitor, duration_s: float) -> None:
        self.case, self.monitor, self.duration_s = case, monitor, duration_s
        monitor.plant_status = None
        self.last_print = time.monotonic()

    def __call__(self) -> None:
        self.monitor.spin(0.1)
        status, now = self.monitor.plant_status, time.monotonic()
        if status is not None and now - self.last_print >= 1.0:
            say(f'  [{self.case}] simulated {status.sim_time_s:6.3f} s of {self.duration_s:.3f} s '
                f'({status.real_time_factor:.2f}x real time)')
            self.monitor.plant_status = None
            self.last_print = now

    def done(self, simulated_s: float, real_time_factor: float, period_s: float = 0.001) -> bool:
        """The line of what really ran (the plant's steps, its real-time factor over the
        case); False when it stopped more than two samples short of the reference's end."""
        complete = simulated_s >= self.duration_s - 2.0 * period_s
        if complete:
            say(f'  [{self.case}] done: {simulated_s:.3f} s simulated at {real_time_factor:.2f}x '
                'real time')
        else:
            say(f'  [{self.case}] stopped early: {simulated_s:.3f} s of {self.duration_s:.3f} s '
                'simulated')
        return complete


class Stack:
    """The graph of one run_stack call: its processes, its monitor node, its bags."""

    def __init__(self, out_dir: Path, scenario_path: Path, realtime: bool = False,
                 namespace: Optional[str] = None, composed: bool = False,
                 roles=None, plant: Optional[PlantChoice] = None) -> None:
        """``roles``: those this host runs (``qg_stack.roles``; None: all); the others' nodes
        are on another host, found on the network. ``plant``: which plant (``qg_stack.plants``;
        None: qg_plant_sim's)."""
        from .roles import ALL_ROLES, RolesLauncher
        self.plant = plant or PlantChoice()
        self.namespace = namespace
        self.composed = composed          # the graph's nodes in one process (qg_stack.composed)
        self.out_dir = out_dir
        self.scenario_path = scenario_path
        self.realtime = realtime
        self.scenario = load_scenario(scenario_path)
        self.steps = default_steps(self.scenario)
        domain = os.environ.get('ROS_DOMAIN_ID', '0') or '0'
        (out_dir / 'logs').mkdir(parents=True, exist_ok=True)
        self.group = ProcessGroup(out_dir / 'logs', domain_id=int(domain), force_localhost=False,
                                  namespace=namespace)
        os.environ.update({k: self.group.env[k] for k in ('ROS_DOMAIN_ID',
                                                         'ROS_AUTOMATIC_DISCOVERY_RANGE')})
        self.monitor = Monitor(namespace, watch_clock=False)
        self.monitor.watch_plant_status()
        self.launcher = (self.group if roles is None or roles == ALL_ROLES
                         else RolesLauncher(self.group, roles, self.monitor, namespace))
        self.bags: Dict[str, Path] = {}
        self.extra_bags: Dict[str, Path] = {}      # identification, offset trials
        self.friction_table: Optional[dict] = None
        self.time_offset: Optional[dict] = None
        self.recorder_reports: Dict[str, List[str]] = {}
        self.episodes: Optional[EpisodeGraph] = None     # the graph, once the first case starts
        self.real_time_factors: Dict[str, float] = {}    # each case's, the plant's own count
        self.learning: Dict[str, dict] = {}              # a learned case's rounds (JSON)
        self.left_out: Dict[str, str] = {}               # the cases not run, and why

    def _episode_graph(self, steps: int, mode: str, bag: Path) -> EpisodeGraph:
        episodes = EpisodeGraph(GraphConfig(
            steps=steps, mode=mode, scenario_file=self.scenario_path, bag=bag,
            plant_mode='realtime' if self.realtime else 'lockstep',
            plant_module=self.plant.module, plant_params=self.plant.params,
            composed=self.composed), self.launcher, self.monitor)
        episodes.send_scenario_text = self.launcher is not self.group
        return episodes

    def start_graph(self, first_case: str, mode: str) -> None:
        """The graph's processes started now, not waited for (the first episode waits): their
        start-up, imports and discovery, runs while this process prepares the first case
        (its own imports: the identification, the tuner)."""
        if self.episodes is None:
            self.episodes = self._episode_graph(self.steps, mode,
                                                self.out_dir / 'bags' / first_case)
            self.episodes.start(wait=False)

    def run_case(self, case: str, mode: str,
                 before_plant: Optional[Callable[[], object]] = None, *,
                 scenario_path: Optional[Path] = None,
                 controller_params: Optional[Dict[str, object]] = None,
                 reported: bool = True) -> Path:
        """One case recorded to ``bags/<case>``; ``before_plant()`` once the controller and the
        recorder are up. ``scenario_path``: another scenario than the cases' (the
        identification motion); ``controller_params``: extra controller parameters (the
        friction-table time offset); ``reported``: the case is one of the report's (its bag
        in ``bags``), else in ``extra_bags``. The plant's diagnostics carry the friction at
        each substep only for the cases of Fig. 6 (``FRICTION_CASES``); the others' the true
        state alone. GraphError if a node fails."""
        bag = self.out_dir / 'bags' / case
        scenario_path = scenario_path or self.scenario_path
        scenario = load_scenario(scenario_path)
        steps = default_steps(scenario)
        if self.episodes is None:
            self.episodes = self._episode_graph(steps, mode, bag)
        progress = Progress(case, self.monitor, scenario.reference.duration_s)
        result = self.episodes.run_episode(case, scenario_path, steps, mode=mode, bag=bag,
                                           controller_params=controller_params,
                                           before_plant=before_plant, idle=progress,
                                           friction_substeps=case in FRICTION_CASES)
        plant = result.statuses['plant']
        simulated_s = plant.steps * scenario.sample_period_s
        if not progress.done(simulated_s, plant.real_time_factor, scenario.sample_period_s):
            raise StackError(f'the {case} case stopped at {simulated_s:.3f} s of '
                             f'{scenario.reference.duration_s:.3f} s simulated (the plant '
                             f'ended early); logs in {self.out_dir / "logs"}')
        self.recorder_reports[case] = result.recorder_report
        self.real_time_factors[case] = plant.real_time_factor
        for line in result.recorder_report:
            say(f'    recorder: {line}')
        (self.bags if reported else self.extra_bags)[case] = bag
        return bag

    def tune(self, case: str = 'conventional', stem: str = '',
             relaxation: Optional[str] = None) -> List[dict]:
        """The tuner on the bag of ``case`` (default (b)), in this process
        (``qg_tuner.tuner.tune``, as the command runs it): its JSON rows, also in
        ``<stem>tuning.json``, the parameter file ``<stem>step_injection.yaml``; the result
        handed to the running controller (and the recorder) on /step_injection, held there by
        this process's node."""
        from qg_recording.bag import TopicFields
        from qg_tuner.tune_options import TuneOptions
        from qg_tuner.tuner import ReadOptions, TunerFiles, TunerOptions, tune
        topic = absolute_topic(TRACKING_ERROR_TOPIC, self.namespace or None)
        options = TunerOptions(scenario=str(self.scenario_path),
                               reading=ReadOptions(bag=TopicFields(topic=topic)),
                               tuning=TuneOptions(relaxation=relaxation or 'cutoff'))
        files = TunerFiles(parameters=self.out_dir / f'{stem}step_injection.yaml',
                           json=self.out_dir / f'{stem}tuning.json')

        def tuner_say(line: str) -> None:
            say(f'    tuner: {line}')

        try:
            run = tune(self._bag(case), options, files=files, say=tuner_say, warn=tuner_say)
        except (QgError, OSError) as exc:
            tuner_say(f'error: {one_line(exc)}')
            raise StackError('the tuner failed (exit 2)') from None
        self.release_step_injection()
        self.monitor.hold_step_injection(tuned_steps(run.rows), run.source)
        return run.rows

    def _bag(self, case: str) -> Path:
        return self.bags.get(case) or self.extra_bags[case]

    def apply_tuned_step_live(self, case: str = 'conventional', stem: str = '') -> List[dict]:
        """A case with a step: tune on the bag of ``case`` (the paper's relaxation 'cutoff',
        'inverse' where it finds no step, as the sweep's tuning), hand the step to the running
        controller and check it took it; it stays on /step_injection for a controller started
        later. Returns the tuning."""
        try:
            tuning = self.tune(case=case, stem=stem)
        except StackError:
            say('    tuner: no step with the relaxation cutoff; trying inverse')
            tuning = self.tune(case=case, stem=stem, relaxation='inverse')
        wanted = step_parameters(tuning)
        names = list(wanted)
        deadline = time.monotonic() + 10.0
        while True:
            got = self.monitor.controller_parameters(names)
            if all(abs(got[n] - w) <= 1e-12 * max(1.0, abs(w)) for n, w in wanted.items()):
                break
            if time.monotonic() > deadline:
                raise StackError(f'the controller did not apply the tuned step: {got}')
            self.monitor.spin(0.1)
        say('    controller: tuned step applied live (' + ', '.join(
            f'{n} = {got[n]:.6g}' for n in names) + ')')
        return tuning

    def release_step_injection(self) -> None:
        """Stop holding a step on /step_injection (before a controller that must get another)."""
        if self.monitor.injection_pub is not None:
            self.monitor.node.destroy_publisher(self.monitor.injection_pub)
            self.monitor.injection_pub = None

    # -- the friction table: identified from a recording ---------------------------------
    def identify_friction_table(self, source: str) -> None:
        """``source`` 'identified': the identification run (mode none, the identification
        motion of the scenario, recorded), identify_cli on its bag, and the cases' scenario
        then names that table; 'model' / a file: that table. Sets ``friction_table``."""
        from .friction_fidelity import table_error_fraction_of_tc
        if source == 'identified':
            from qg_tuner.friction_identification import identification_motion
            motion = identification_motion(self.scenario)
            say(f'\n(identification) mode none, {motion.describe()}')
            ident = write_run_scenario(self.out_dir / 'scenario_identification.yaml',
                                       self.scenario_path, sections={
                                           'reference': motion.as_reference()},
                                       comment='identification motion')
            bag = self.run_case('identification', 'none', scenario_path=ident, reported=False)
            table = self.out_dir / 'friction_table_identified.csv'
            from qg_tuner.identify_cli import IdentifyFiles, identify
            try:
                identify(bag, IdentifyFiles(table=table,
                                            json=self.out_dir / 'identification.json'),
                         scenario=ident,
                         encoder_topic=absolute_topic(ENCODER_TOPIC, self.namespace),
                         current_topic=absolute_topic(CURRENT_COMMAND_TOPIC, self.namespace),
                         say=lambda line: say(f'    identify: {line}'))
            except (QgError, ValueError, OSError) as exc:
                say(f'    identify: error: {one_line(exc)}')
                raise StackError('the friction identification failed (exit 2)') from None
        elif source == 'model':
            table = Path(self.scenario.controller.friction_table_file)
        else:
            table = Path(source).resolve()
        if source != 'model':
            self.scenario_path = write_run_scenario(
                self.out_dir / 'scenario_cases.yaml', self.scenario_path,
                sections={'controller': {'friction_table_file': str(table)}},
                comment=f'the cases\' scenario, friction table: {table}')
            self.scenario = load_scenario(self.scenario_path)
        # Against qg_plant_sim's true branch; a MuJoCo stage's friction is its model file's.
        fidelity = (table_error_fraction_of_tc(self.scenario, table)
                    if self.plant.name == 'qg_plant_sim' else None)
        self.friction_table = {
            'source': source if source in ('identified', 'model') else 'file',
            'path': str(table), 'max_error_fraction_of_tc': fidelity}
        say(f'    friction table ({self.friction_table["source"]}): {table}' + (
            '; largest deviation from the plant\'s branch over the pre-rolling region: '
            f'{fidelity:.2%} of Tc' if fidelity is not None else ''))

    # -- the friction-table time offset ------------------------------------------------------
    def tune_time_offset(self, max_runs: int = 3) -> float:
        """The offset from recorded conventional runs at trial offsets (the bag of (b) is the
        offset-0 run; qg_tuner.time_offset's secant); the chosen trial's bag is the case
        ``time_offset``. Sets ``time_offset``; returns the offset [s]."""
        from qg_tuner.time_offset import tune_time_offset
        trial_bags: Dict[float, Path] = {}
        trial_cases: List[str] = []

        def run(offset_s: float):
            case = f'time_offset_trial_{offset_s * 1e6:.0f}us'
            if case in trial_cases:     # a trial within half a microsecond of an earlier one
                case = f'{case}_{len(trial_cases) + 1}'
            trial_cases.append(case)
            say(f'  trial: conventional, friction_table_time_offset_s = {offset_s:.6g} s')
            trial_bags[offset_s] = self.run_case(
                case, 'conventional', controller_params={'friction_table_time_offset_s':
                                                         float(offset_s)}, reported=False)
            return bag_trace(trial_bags[offset_s], self.namespace)

        ts = self.scenario.sample_period_s
        conventional = bag_trace(self.bags['conventional'], self.namespace)
        tuning = tune_time_offset(run, ts, conventional=conventional, max_runs=max_runs)
        offset = tuning.offset_s
        if offset == 0.0:
            trial_bags[0.0] = self.bags['conventional']
        self.bags['time_offset'] = trial_bags[offset]
        self.time_offset = {'offset_s': offset, 'trials': [
            {'offset_s': t.offset_s, 'signed_lobe_measure_um': t.measure_m * 1e6,
             'glitch_um': t.glitch_m * 1e6, 'inverse_um': t.inverse_m * 1e6}
            for t in tuning.trials]}
        say(f'    time offset: {offset * 1e3:.4g} ms (trials: ' + ', '.join(
            f'{t.offset_s * 1e3:.4g} ms -> inverse {t.inverse_m * 1e6:.4g} um, glitch '
            f'{t.glitch_m * 1e6:.4g} um' for t in tuning.trials) + ')')
        return offset

    def keep_running(self, max_wall_s: Optional[float] = None) -> int:
        """After the evaluation: the graph on the proposed parameters until Ctrl-C.

        Paced lockstep (real-time factor 1: deterministic, never a missed deadline) unless the
        stack runs in real time (then the deadline-paced plant, for timing studies). Every
        few seconds one line from the plant's 1 Hz /plant/status; a node that exits is reported
        at once with the last lines of its log. Returns 1 when a node exited, else runs until
        interrupted (or ``max_wall_s``, for tests).
        """
        self.end_episodes()
        long_run = write_run_scenario(self.out_dir / 'scenario_keep_running.yaml',
                                      self.scenario_path, cycles=KEEP_RUNNING_CYCLES)
        # The proposed case's step on /step_injection (latched: the kept controller takes it
        # over its parameter file), not the last case's (the step tuned on top of an offset).
        self.release_step_injection()
        self.monitor.hold_step_injection(
            tuned_steps(json.loads((self.out_dir / 'tuning.json').read_text())),
            str(self._bag('conventional')))
        self.monitor.watch_plant_status()
        plant_params = (dict(mode='realtime') if self.realtime
                        else dict(mode='lockstep', real_time_factor=1.0))
        controller_args = ['--ros-args', '--params-file', str(self.out_dir / 'step_injection.yaml'),
                           '-p', f'scenario_file:={long_run}']
        plant_args = ros_params(scenario_file=str(long_run), **plant_params, **self.plant.params)
        if self.composed:
            module = ([PLANT_MODULE_OPTION, self.plant.module]
                      if self.plant.module != DEFAULT_PLANT_MODULE else [])
            nodes = [self.group.start('qg_stack.composed', *module, '--ros-args', '--', '--node',
                                      'controller', *controller_args, '--node', 'plant',
                                      *plant_args, name='graph_keep_running')]
        else:
            nodes = [self.group.start('qg_controller.node', *controller_args,
                                      name='controller_keep_running'),
                     self.group.start(self.plant.module, *plant_args,
                                      name='plant_keep_running')]
        how = ('in real time (deadline-paced, 1 kHz of the wall clock)' if self.realtime
               else 'paced lockstep at real-time factor 1 (never a missed deadline)')
        say(f'\nThe graph keeps running {how} on the proposed parameters (Ctrl-C ends it).')
        say(f'ROS_DOMAIN_ID={self.group.domain_id}; logs in {self.group.log_dir}')
        say('  ros2 topic echo /tracking_error --once')
        say('  ros2 topic echo /plant/status')
        say('  ros2 param set /controller mode conventional')
        started = time.monotonic()
        next_line = started + KEEP_RUNNING_STATUS_S
        seen = {node.name: 0 for node in nodes}
        while max_wall_s is None or time.monotonic() - started < max_wall_s:
            self.monitor.spin(0.5)
            for node in nodes:
                # Its errors and warnings (the alarm, a lost controller) on the console at once.
                lines = node.log().splitlines()
                for line in lines[seen[node.name]:]:
                    if '[ERROR]' in line or '[WARN]' in line:
                        say(f'  {node.name}: {line}')
                seen[node.name] = len(lines)
            for node in nodes:
                if not node.alive():
                    say(f'\n{node.name} exited with code {node.returncode}; its last lines:')
                    for line in node.log().splitlines()[-10:]:
                        say(f'    {line}')
                    return 1
            if time.monotonic() >= next_line:
                next_line += KEEP_RUNNING_STATUS_S
                say('  ' + status_line(self.monitor.plant_status))
        return 0

    def end_episodes(self) -> None:
        """The graph of the cases stopped (its last bag closed), if it runs."""
        if self.episodes is not None:
            self.episodes.stop()
            self.episodes = None

    def close(self) -> None:
        """Every node stopped, the monitor shut down; a second Ctrl-C does not interrupt it
        (it must not leave nodes behind)."""
        previous = (signal.signal(signal.SIGINT, signal.SIG_IGN),
                    signal.signal(signal.SIGTERM, signal.SIG_IGN))
        try:
            self.end_episodes()            # its nodes signalled at once, not one after another
            self.group.stop_all()
            self.monitor.close()
        finally:
            signal.signal(signal.SIGINT, previous[0])
            signal.signal(signal.SIGTERM, previous[1])


class GraphCases:
    """The case table (``qg_tuner.cases``) on run_stack's graph: a case is an episode recorded
    to ``bags/<case>``; a step is tuned on the bag of the case it is tuned from, by the tuner
    command, and handed to the controller live before the episode's plant starts; the time offset comes from
    recorded trials, the chosen one being the time_offset case. ``tuning``: the tuner's rows
    of each case with a step."""

    several_accelerations = False
    learns = True

    def __init__(self, stack: Stack, learning_options=None) -> None:
        from qg_tuner.learning import LearningOptions  # numpy and the tuner: not for --help
        self.stack = stack
        self.tuning: Dict[str, List[dict]] = {}
        self.learning_options = learning_options or LearningOptions()
        self._letters = iter('abcdefghijklmnopqrstuvwxyz')

    def _heading(self, case: Case) -> None:
        say(f'\n({next(self._letters)}) {case.name}: {case.description}')

    @staticmethod
    def _stem(case: Case) -> str:
        """The prefix of the tuner's files of ``case``: none for the paper's case."""
        return '' if case.step_from == 'conventional' else f'{case.step_from}_'

    def tune_step(self, case: Case, tuned_on: Path) -> str:
        # Tuned once, when the case's controller is up: the tuner publishes to it (run).
        say(f'\ntuning (tau_s, g_s) from the bag of {case.step_from}, for {case.name}')
        return case.step_from

    def run(self, case: Case, step: Optional[str], offset_s: Optional[float]) -> Path:
        self._heading(case)
        params = {} if offset_s is None else {'friction_table_time_offset_s': offset_s}
        before_plant = None
        if step is not None:
            say('    the tuned step applied live to the running controller')
            self.stack.release_step_injection()     # one case's step is not the next one's

            def before_plant() -> None:
                self.tuning[case.name] = self.stack.apply_tuned_step_live(step, self._stem(case))
        return self.stack.run_case(case.name, case.mode, before_plant=before_plant,
                                   controller_params=params)

    def learn(self, case: Case, step: Optional[str], start: Path, conventional: Path) -> Path:
        """The learning rounds (qg_tuner.learning) from the bag ``start`` of the paper's case:
        each round an episode with that case's step and the correction learned so far
        (``<out>/<case>_round_<n>.csv``, the controller's learned_correction_file), recorded
        to ``bags/<case>_round_<n>``; the kept round's bag is the case's. LearningError (the
        case left out) where the step leaves too little to learn."""
        from qg_controller.design import design_from_scenario
        from qg_controller.learned_correction import save_learned_correction
        from qg_tuner.errors import LearningError
        from qg_tuner.learning import learn_correction
        stack, options = self.stack, self.learning_options
        scenario, ts = stack.scenario, stack.scenario.sample_period_s
        step_params = step_parameters(self.tuning[case.learned_from])
        rounds: List[Path] = []

        def run(correction):
            name = f'{case.name}_round_{len(rounds) + 1}'
            source = rounds[-1].name if rounds else case.learned_from
            path = save_learned_correction(
                stack.out_dir / f'{name}.csv', correction,
                comments=[f'learned by run_stack (qg_tuner.learning) for round {len(rounds) + 1}'
                          f' of {case.name}, from bags/{source}'])
            say(f'  round {len(rounds) + 1}: learned_correction_file {path.name}, peak '
                f'{correction.peak_a():.4g} A')
            stack.release_step_injection()
            rounds.append(stack.run_case(name, case.mode, reported=False, controller_params={
                **step_params, 'learned_correction_file': str(path)}))
            return rounds[-1], bag_trace(rounds[-1], stack.namespace)

        unheaded = [case]      # the heading once learning starts (not for a case left out)

        def said(line: str) -> None:
            if unheaded:
                self._heading(unheaded.pop())
            say(f'    learning: {line}')

        try:
            result = learn_correction(
                run, start, bag_trace(start, stack.namespace),
                bag_trace(conventional, stack.namespace), design_from_scenario(scenario),
                scenario.nominal_model, ts, scenario.controller.current_limit_a, options,
                floor_m=2.0 * scenario.plant.encoder_resolution_m, say=said)
        except LearningError as exc:
            say(f'\n{case.name}: left out: {exc}')
            raise
        best = result.best
        say(f'    learning: kept round {best.index} of {len(result.rounds) - 1} '
            f'({result.stop_reason})')
        stack.learning[case.name] = {
            'learned_from': case.learned_from, 'runs': result.runs, 'kept_round': best.index,
            'stop_reason': result.stop_reason,
            'correction_file': (str(stack.out_dir / f'{case.name}_round_{best.index}.csv')
                                if best.index else None),
            'options': dataclasses.asdict(options),
            'rounds': [r.as_json() for r in result.rounds]}
        stack.bags[case.name] = best.result
        return best.result

    def tune_time_offset(self, conventional: Path) -> Tuple[float, Path]:
        say('\n(time offset) friction_table_time_offset_s tuned from recorded conventional runs')
        offset = self.stack.tune_time_offset()
        return offset, self.stack.bags['time_offset']
