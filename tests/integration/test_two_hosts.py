"""The graph across two hosts: two network namespaces on this machine (tests/netns.py), the plant
on host A, the coordinator (controller, recorder, tuner) on host B, DDS discovery over the link.

1. The two-host guide's blocks as printed (``run_stack --roles plant`` on A, ``--roles
   controller,recorder`` on B): the default case gives the one-host run's numbers bit for bit,
   the JSON's numbers and every loop topic's message bytes in every bag (a sample the plant
   re-sent is recorded again and reported as repeated; its bytes are the first's). Meanwhile a
   second graph on the domain is refused, naming the nodes it saw: a second coordinator, and a
   whole graph on one host.
2. The link cut for 2 s in the middle of a lockstep case and brought back: the run resumes and
   its numbers and messages are the one-host run's.
3. The paced graph (kept running for a person) 30 s across the link with a 2 s cut: the plant
   reports the lost controller, holds, says when commands resume, goes on by itself; its
   real-time factor and losses printed, not asserted.
Skips with the reason where ``ip netns`` is refused; the namespaces and every process are
removed after the module, also when a test fails (the fixture's finalizer).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from netns import assert_cleaned, host_pair_or_skip  # noqa: E402
from readme import shell_blocks  # noqa: E402

from qg_stack.processes import fresh_domain_id, release_domain_id, ros_env  # noqa: E402

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]
RUN_STACK = [sys.executable, str(REPO / 'scripts' / 'run_stack.py')]
RUN_TIMEOUT_S = 900          # the default run: 45-60 s measured on a loaded 2-core machine
GUIDE, GUIDE_SECTION = 'docs/guides/two-hosts.md', '## Two hosts, step by step'
LOOP_TOPICS = ('/encoder', '/clock', '/current_command', '/tracking_error', '/plant/diagnostics')


@pytest.fixture(scope='module')
def hosts():
    pair = host_pair_or_skip()
    try:
        yield pair
    finally:
        pair.close()
        assert_cleaned(pair)


@pytest.fixture(autouse=True)
def each_test_ends_its_processes(hosts):
    """The namespaces serve every test of the module; the processes of one end with it."""
    yield
    hosts.end_processes()


@pytest.fixture(scope='module')
def domain():
    domain_id = fresh_domain_id()
    yield domain_id
    release_domain_id(domain_id)


def host_env(domain_id: int) -> dict:
    """A host's environment: the test's domain, discovery over the link (SUBNET)."""
    env = ros_env(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    return env


def numbers(summary: dict, run_dir: Path) -> dict:
    """The JSON without what may differ between two runs of the same numbers: wall times,
    real-time factors, the folder of the run, the recorder's count of re-sent samples."""
    def strip(value):
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items()
                    if k not in ('wall_time_s', 'real_time_factors', 'recorder')}
        if isinstance(value, list):
            return [strip(v) for v in value]
        if isinstance(value, str):
            return value.replace(str(run_dir), '<run>')
        return value
    return strip(summary)


def topic_bytes(bag: Path) -> dict:
    """Each loop topic's messages (CDR bytes) in the order recorded, a re-sent one once."""
    from mcap.reader import make_reader
    found: dict = {}
    with open(next(bag.glob('*.mcap')), 'rb') as f:
        for _, channel, message in make_reader(f).iter_messages():
            if channel.topic in LOOP_TOPICS:
                found.setdefault(channel.topic, {}).setdefault(bytes(message.data), None)
    return {topic: list(messages) for topic, messages in found.items()}


def run_one_host(tmp: Path) -> tuple:
    out = tmp / 'one_host'
    result = subprocess.run(RUN_STACK + ['--out', str(out), '--json', str(tmp / 'one.json')],
                            env=ros_env(fresh_domain_id()), capture_output=True, text=True,
                            timeout=RUN_TIMEOUT_S)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    return out, json.loads((tmp / 'one.json').read_text())


@pytest.fixture(scope='module')
def one_host(tmp_path_factory):
    """The default case on one host: the reference of every run across the two."""
    return run_one_host(tmp_path_factory.mktemp('one_host'))


def wait_for_line(path: Path, text: str, proc, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in path.read_text():
        assert proc.poll() is None and time.monotonic() < deadline, path.read_text()[-3000:]
        time.sleep(0.05)


def guide_env(domain_id: int) -> dict:
    """A user's shell on a host: no discovery range or domain of the test's until the guide's
    block exports them (``<id>``: the test's domain)."""
    env = ros_env(domain_id)
    for name in ('QG_ENV_READY', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID',
                 'ROS_STATIC_PEERS'):
        env.pop(name, None)
    return env


def results_folder(text: str) -> Path:
    found = re.search(r'results in (\S+)', text)
    assert found, text[-3000:]
    return Path(found.group(1))


def test_the_guides_two_hosts_blocks_give_the_one_host_run_and_a_second_graph_is_refused(
        hosts, domain, one_host, tmp_path):
    """The guide's two blocks as printed (docs/guides/two-hosts.md), one on each host, in the
    repository's folder (their results in runs/, removed afterwards)."""
    plant_block, coordinator_block = shell_blocks(GUIDE, GUIDE_SECTION)[:2]
    assert '--roles plant' in plant_block and '--roles controller,recorder' in coordinator_block
    user_env = guide_env(domain)
    env = host_env(domain)
    coordinator_log = tmp_path / 'coordinator.txt'
    side_log = tmp_path / 'plant_side.txt'
    made = []
    json_path = REPO / 'two_hosts.json'
    try:
        plant_side = hosts.start('a', ['bash', '-c', plant_block.replace('<id>', str(domain))],
                                 user_env, side_log, cwd=REPO)
        coordinator = hosts.start('b', ['bash', '-c', coordinator_block.replace('<id>',
                                                                                str(domain))],
                                  user_env, coordinator_log, cwd=REPO)
        wait_for_line(coordinator_log, 'found /plant on the network', coordinator, 180)
        made.append(results_folder(coordinator_log.read_text()))
        made.append(results_folder(side_log.read_text()))

        # A second coordinator (host A) and a whole graph on one host (host B): refused, naming
        # the nodes they saw, while the first graph runs on.
        second = hosts.run('a', RUN_STACK + ['--roles', 'controller,recorder', '--out',
                                             str(tmp_path / 'second')], env, timeout=120)
        assert second.returncode == 2, second.stdout
        seen = re.search(r'error: a qg graph is already running on ROS_DOMAIN_ID=\d+ in '
                         r'namespace / \(seen: ([^)]*)\)', second.stdout)
        assert seen and {'/controller', '/recorder', '/run_stack'} <= set(
            seen.group(1).split(', ')), second.stdout
        whole = hosts.run('b', RUN_STACK + ['--out', str(tmp_path / 'whole')], env, timeout=120)
        assert whole.returncode == 2, whole.stdout
        # (a whole graph refuses at the first node it sees: which one is discovery's order)
        seen = re.search(r'error: a qg graph is already running on ROS_DOMAIN_ID=\d+ in '
                         r'namespace / \(seen: ([^)]*)\)', whole.stdout)
        assert seen and set(seen.group(1).split(', ')) <= {
            '/plant', '/controller', '/recorder', '/run_stack', '/run_stack_plant'}, whole.stdout

        assert coordinator.wait(timeout=RUN_TIMEOUT_S) == 0, coordinator_log.read_text()[-4000:]
        assert plant_side.wait(timeout=60) == 0, side_log.read_text()[-3000:]
        side = side_log.read_text()
        assert {'found /controller on the network', 'found /recorder on the network',
                '/run_stack has left the graph: the run is over'} <= {
            line.split(';')[0] for line in side.splitlines()}, side
        text = coordinator_log.read_text()
        assert 'roles controller,recorder on this host; expected on the network: plant' in text
        # The plant read each episode's scenario from the request, not from the coordinator's
        # folder (which another host would not have).
        plant_log = (made[1] / 'logs' / 'plant.log').read_text()
        assert re.search(r'episode 1 \(identification\): 8000 steps, scenario \S+ \(sent as '
                         r'text\)', plant_log), plant_log[-3000:]

        one_dir, one = one_host
        two = json.loads(json_path.read_text())
        assert numbers(two, made[0]) == numbers(one, one_dir)
        for case, bag in one['bags'].items():
            assert topic_bytes(Path(two['bags'][case])) == topic_bytes(Path(bag)), case
        print(f'two hosts: wall {two["wall_time_s"]:.1f} s (one host {one["wall_time_s"]:.1f} s); '
              f'real-time factors {two["real_time_factors"]}')
    finally:
        hosts.end_processes()
        for log in (coordinator_log, side_log):      # what the guide's commands made in runs/
            found = re.search(r'results in (\S+)', log.read_text()) if log.exists() else None
            if found and Path(found.group(1)).parent == REPO / 'runs':
                shutil.rmtree(found.group(1), ignore_errors=True)
        json_path.unlink(missing_ok=True)
        for folder in (REPO / 'runs',):
            if folder.is_dir() and not any(folder.iterdir()):
                folder.rmdir()


# -- a cut link --------------------------------------------------------------------------------

def test_a_link_cut_for_2_s_mid_case_and_back_resumes_with_the_uncut_numbers(
        hosts, domain, one_host, tmp_path):
    """Reliable QoS across the link: the plant's watchdog re-sends its sample while the link is
    down (its command timeout, 5 s, is not reached), DDS delivers what waited, the run goes on
    and every number and message is the one-host run's."""
    env = host_env(domain)
    plant_side = hosts.start('a', RUN_STACK + ['--roles', 'plant', '--out', str(tmp_path / 'a')],
                             env, tmp_path / 'plant_side.txt')
    coordinator_log = tmp_path / 'coordinator.txt'
    coordinator = hosts.start('b', RUN_STACK + ['--roles', 'controller,recorder', '--out',
                                                str(tmp_path / 'b'), '--json',
                                                str(tmp_path / 'cut.json')],
                              env, coordinator_log)
    # The identification case (8 s simulated, the longest lockstep case), once it runs: cut.
    deadline = time.monotonic() + 180
    while not re.search(r'\[identification\] simulated +(0\.[3-9]|[1-9])',
                        coordinator_log.read_text()):
        assert coordinator.poll() is None and time.monotonic() < deadline, \
            coordinator_log.read_text()[-3000:]
        time.sleep(0.02)
    cut_at = time.monotonic()
    hosts.cut(2.0)
    print(f'link down {time.monotonic() - cut_at:.2f} s')
    assert coordinator.wait(timeout=RUN_TIMEOUT_S) == 0, coordinator_log.read_text()[-4000:]
    assert plant_side.wait(timeout=60) == 0, (tmp_path / 'plant_side.txt').read_text()[-3000:]
    one_dir, one = one_host
    cut = json.loads((tmp_path / 'cut.json').read_text())
    assert numbers(cut, tmp_path / 'b') == numbers(one, one_dir)
    for case, bag in one['bags'].items():
        assert topic_bytes(Path(cut['bags'][case])) == topic_bytes(Path(bag)), case
    ident = next(line for line in coordinator_log.read_text().splitlines()
                 if '[identification] done' in line)
    print(f'cut run: {ident.strip()}; wall {cut["wall_time_s"]:.1f} s; recorder: '
          f'{cut["recorder"]["identification"][-1]}')


def test_a_link_cut_in_the_paced_graph_is_reported_and_the_graph_recovers_by_itself(
        hosts, domain, tmp_path):
    """The graph left running for a person (paced lockstep at real-time factor 1), 30 s across
    the link, cut for 2 s after 12 s: the plant reports the lost controller once its command
    timeout (1 s here) passed and holds the stage (no period runs without its command), and
    says when commands resume; the graph goes on by itself. Its real-time factor and losses
    are reported, not asserted."""
    from qg_common.graph_guard import CLAIMED_DOMAIN_ENV
    from qg_stack.processes import ros_params
    from qg_stack.run_scenario import write_run_scenario
    long_run = write_run_scenario(tmp_path / 'long.yaml', cycles=1000)
    env = {**host_env(domain), CLAIMED_DOMAIN_ENV: str(domain)}
    controller = hosts.start('b', [sys.executable, '-m', 'qg_controller.node', *ros_params(
        scenario_file=str(long_run), mode='conventional')], env, tmp_path / 'controller.log')
    plant = hosts.start('a', [sys.executable, '-m', 'qg_plant_sim.node', *ros_params(
        scenario_file=str(long_run), mode='lockstep', real_time_factor=1.0,
        command_timeout_s=1.0)], env, tmp_path / 'plant.log')
    watcher = hosts.start('b', [sys.executable, '-c', DIAGNOSTICS_WATCHER], env,
                          tmp_path / 'diagnostics.log')
    plant_log = tmp_path / 'plant.log'
    wait_for_line(plant_log, 'starting at step', plant, 120)
    started = time.monotonic()
    time.sleep(12.0)
    cut_at = time.monotonic()
    hosts.cut(2.0)
    back_at = time.monotonic()
    time.sleep(max(0.0, 30.0 - (time.monotonic() - started)))
    log = _interrupted_plant_log(controller, plant, plant_log, tmp_path / 'controller.log')
    # The controller's /diagnostics, on its host: ERROR within 1 s of the cut, OK once back.
    assert watcher.poll() is None, (tmp_path / 'diagnostics.log').read_text()[-3000:]
    statuses = [(float(t), int(level)) for t, level, name in (
        line.split(' ', 2) for line in (tmp_path / 'diagnostics.log').read_text().splitlines()
        if line.count(' ') >= 2 and line[0].isdigit()) if name == 'qg: controller']
    before = [level for t, level in statuses if started < t < cut_at]
    assert before and max(before) == 0, statuses
    errors = [t for t, level in statuses if cut_at <= t and level == 2]
    assert errors and errors[0] - cut_at <= 1.0, (cut_at, statuses)
    recovered = [t for t, level in statuses if t > back_at and level == 0]
    assert recovered, (back_at, statuses)
    print(f'controller /diagnostics: ERROR {errors[0] - cut_at:.2f} s after the cut, OK '
          f'{recovered[0] - back_at:.2f} s after the link came back')
    lost = re.search(r'no current command for step (\d+) in [\d.]+ s: controller lost; waiting '
                     r'for a new one', log)
    resumed = re.search(r'commands resumed at step (\d+) after ([\d.]+) s', log)
    assert lost and resumed and resumed.group(1) == lost.group(1), log[-3000:]
    summary = re.search(r'lockstep: (\d+) steps, (\d+) missed deadlines, (\d+) dropped commands, '
                        r'(\d+) command timeouts, real-time factor ([\d.]+)', log)
    assert summary, log[-3000:]
    steps, timeouts = int(summary.group(1)), int(summary.group(4))
    assert timeouts >= 1
    assert steps > int(resumed.group(1)) + 1000, log[-3000:]     # it went on after the cut
    print(f'paced graph across the link, 30 s with a 2 s cut: {steps} steps, real-time factor '
          f'{summary.group(5)}, {summary.group(3)} dropped commands, {timeouts} command '
          f'timeout(s); held at step {lost.group(1)} for {resumed.group(2)} s')


def _interrupted_plant_log(controller, plant, plant_log: Path, controller_log: Path) -> str:
    """The controller still running, the plant interrupted (SIGINT, exit 0): its log."""
    import os
    import signal
    assert controller.poll() is None, controller_log.read_text()[-3000:]
    os.killpg(plant.pid, signal.SIGINT)
    assert plant.wait(timeout=30) == 0, plant_log.read_text()[-3000:]
    return plant_log.read_text()


def test_a_link_cut_in_the_real_time_graph_takes_the_drive_to_0_a_until_commands_resume(
        hosts, domain, tmp_path):
    """run_stack --realtime --keep-running's plant (deadline-paced at 1 kHz of the wall clock)
    across the link, cut for 2 s: after its command timeout (0.5 s here) the plant takes the
    current to 0 A and says so (/plant/status: commanding false, a command timeout counted),
    and takes commands again once the link is back. Missed deadlines printed, not asserted."""
    from qg_common.graph_guard import CLAIMED_DOMAIN_ENV
    from qg_stack.processes import ros_params
    from qg_stack.run_scenario import write_run_scenario
    long_run = write_run_scenario(tmp_path / 'long.yaml', cycles=1000)
    env = {**host_env(domain), CLAIMED_DOMAIN_ENV: str(domain)}
    controller = hosts.start('b', [sys.executable, '-m', 'qg_controller.node', *ros_params(
        scenario_file=str(long_run), mode='conventional')], env, tmp_path / 'controller.log')
    plant = hosts.start('a', [sys.executable, '-m', 'qg_plant_sim.node', *ros_params(
        scenario_file=str(long_run), mode='realtime', command_timeout_s=0.5)], env,
        tmp_path / 'plant.log')
    plant_log = tmp_path / 'plant.log'
    wait_for_line(plant_log, 'deadlines from step', plant, 120)
    time.sleep(3.0)
    hosts.cut(2.0)
    time.sleep(5.0)
    log = _interrupted_plant_log(controller, plant, plant_log, tmp_path / 'controller.log')
    held = re.search(r'no current command for ([\d.]+) s at step (\d+): controller lost; current '
                     r'taken to 0 A until commands resume', log)
    resumed = re.search(r'commands resumed at step (\d+) after ([\d.]+) s', log)
    assert held and resumed and int(resumed.group(1)) > int(held.group(2)), log[-3000:]
    summary = re.search(r'real time: (\d+) steps, (\d+) missed deadlines, (\d+) dropped '
                        r'commands, (\d+) command timeouts', log)
    assert summary and int(summary.group(4)) >= 1, log[-3000:]
    print(f'real-time graph across the link with a 2 s cut: {summary.group(1)} steps, '
          f'{summary.group(2)} missed deadlines, {summary.group(3)} dropped commands; 0 A from '
          f'step {held.group(2)}, commands again after {resumed.group(2)} s')


def test_a_coordinator_that_finds_no_plant_says_so_with_the_likely_cause(tmp_path):
    """The default LOCALHOST range and no plant side: one line naming what is missing, the
    discovery settings and the likely causes; exit 1, nothing left running."""
    env = ros_env(fresh_domain_id())
    result = subprocess.run(RUN_STACK + ['--roles', 'controller,recorder', '--peer-timeout', '2',
                                         '--discovery-wait', '1', '--out', str(tmp_path / 'b')],
                            env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 1, result.stdout + result.stderr
    assert re.search(r'error: no /plant discovered in 2 s on ROS_DOMAIN_ID=\d+ with '
                     r'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: LOCALHOST finds nodes of this host '
                     r'only', result.stderr), result.stderr


# -- the sweep's Dask cluster across the two hosts ---------------------------------------------

# /diagnostics as it arrives, one line per status: monotonic time [s], level, name.
DIAGNOSTICS_WATCHER = '''
import time
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
rclpy.init()
node = rclpy.create_node('diagnostics_watcher')
def show(msg):
    for status in msg.status:
        print(f'{time.monotonic():.3f} {status.level[0]} {status.name}', flush=True)
node.create_subscription(DiagnosticArray, '/diagnostics', show, 100)
try:
    rclpy.spin(node)
except KeyboardInterrupt:
    pass
'''

SWEEP_CLIENT = '''
import json, sys
import yaml
from dask.distributed import Client
from qg_common.scenario import default_scenario_path
from qg_stack.sweep import mismatches, run_sweep
from qg_stack.sweep_report import summary
address, picked = sys.argv[1], json.loads(sys.argv[2])
with Client(address) as client:
    client.wait_for_workers(2, timeout=120)
    hosts = sorted({w['host'] for w in client.scheduler_info()['workers'].values()})
base = yaml.safe_load(default_scenario_path().read_text())
by_name = {(c.parameter, c.label): c for c in mismatches(base, quick=False)}
rows = run_sweep(base, selected=[by_name[tuple(p)] for p in picked], time_offset=False,
                 scheduler=address)
print(json.dumps({'hosts': hosts, 'summary': json.dumps(summary(rows))}))
'''
SWEEP_PICKED = (('nominal', 'P_n'), ('J/J_n', '1.2'), ('f_ar [Hz]', '300'), ('noise [nm]', '3'))


def test_the_sweeps_dask_cluster_across_the_two_hosts_gives_the_serial_rows(hosts, tmp_path):
    """A scheduler on host A, a worker on each host, the client on host B: the rows of the
    serial run, in its order (tests/integration/test_sweep_cluster.py: the same on one host)."""
    pytest.importorskip('distributed')
    import os

    import yaml

    from qg_common.scenario import default_scenario_path
    from qg_stack.sweep import mismatches, run_sweep
    from qg_stack.sweep_report import summary
    env = dict(os.environ)
    address = 'tcp://10.200.0.1:8786'          # a port of host A's own (its namespace)
    dask = str(Path(sys.executable).parent / 'dask')
    hosts.start('a', [dask, 'scheduler', '--host', '10.200.0.1', '--port', '8786',
                      '--no-dashboard'], env, tmp_path / 'scheduler.log')
    for host in 'ab':
        hosts.start(host, [dask, 'worker', address, '--host', f'10.200.0.{1 if host == "a" else 2}',
                           '--nthreads', '1', '--nworkers', '1', '--no-dashboard'],
                    env, tmp_path / f'worker_{host}.log')
    client = hosts.run('b', [sys.executable, '-c', SWEEP_CLIENT, address,
                             json.dumps(SWEEP_PICKED)], env, timeout=600)
    assert client.returncode == 0, client.stdout[-3000:] + (tmp_path / 'scheduler.log').read_text()[-2000:]
    result = json.loads(client.stdout.strip().splitlines()[-1])
    assert result['hosts'] == ['10.200.0.1', '10.200.0.2'], result['hosts']
    base = yaml.safe_load(default_scenario_path().read_text())
    by_name = {(c.parameter, c.label): c for c in mismatches(base, quick=False)}
    serial = run_sweep(base, selected=[by_name[p] for p in SWEEP_PICKED], time_offset=False)
    assert result['summary'] == json.dumps(summary(serial))
