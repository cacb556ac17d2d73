"""Issue 16: run_stack under a careless or unlucky user, as a user runs it.

Each bad option or environment: one ``error:`` line, exit 2, no node started. Two graphs on
one domain: the second is refused; with ``--namespace`` both run and give a lone run's
numbers. SIGKILL of run_stack at each phase: no process left within 5 s. A disk that fills
during the run (a small tmpfs mounted here, root only): one line naming the path and the
cause, the bag readable up to the failure; already full at the start: nothing left behind.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from qg_bench.soak import child_pids  # noqa: E402
from qg_recording.recording_session import DRAIN_LIMIT_S  # noqa: E402
from qg_stack.processes import fresh_domain_id, ros_env  # noqa: E402

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]
RUN_STACK = [sys.executable, str(REPO / 'scripts' / 'run_stack.py')]


def processes_mentioning(text: str) -> list:
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / 'cmdline').read_bytes().replace(b'\0', b' ').decode(errors='replace')
            state = (entry / 'stat').read_text().split(') ')[-1][0]
        except OSError:
            continue
        if text in cmdline and state != 'Z':
            found.append(int(entry.name))
    return found


def run_stack(args, env, timeout=300):
    return subprocess.run(RUN_STACK + [str(a) for a in args], env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True, timeout=timeout)


def one_error_line(result, words: str) -> str:
    output = result.stdout + result.stderr
    assert 'Traceback' not in output, output
    errors = [line for line in result.stderr.splitlines() if line.startswith('error: ')]
    assert len(errors) == 1 and words in errors[0], output
    return errors[0]


@pytest.fixture
def mounted(tmp_path):
    """mount(size, ro=False) -> a tmpfs folder, unmounted after the test."""
    if os.geteuid() != 0:
        pytest.skip('mounting a tmpfs needs root')
    points = []

    def mount(size: str, ro: bool = False) -> Path:
        point = tmp_path / f'mnt{len(points)}'
        point.mkdir()
        opts = f'size={size}' + (',ro' if ro else '')
        subprocess.run(['mount', '-t', 'tmpfs', '-o', opts, 'tmpfs', str(point)], check=True)
        points.append(point)
        return point
    try:
        yield mount
    finally:
        for point in reversed(points):
            subprocess.run(['umount', '-l', str(point)], check=False)


BAD_ENV = {
    'domain not a number': ({'ROS_DOMAIN_ID': 'abc'}, 'ROS_DOMAIN_ID'),
    'domain too high': ({'ROS_DOMAIN_ID': '500'}, 'ROS_DOMAIN_ID=500 is out of range'),
    'rmw not installed': ({'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}, 'not installed'),
    'discovery off': ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}, 'ROS_AUTOMATIC_DISCOVERY_RANGE=OFF'),
}


@pytest.mark.parametrize('case', sorted(BAD_ENV))
def test_bad_environment_one_line_exit_2_no_node(tmp_path, case):
    change, words = BAD_ENV[case]
    env = {**ros_env(fresh_domain_id(), force_localhost=False), **change}
    out = tmp_path / 'out'
    result = run_stack(['--cycles', '1', '--out', out], env, timeout=120)
    assert result.returncode == 2, result.stdout + result.stderr
    one_error_line(result, words)
    assert not out.exists()


def test_bad_options_one_line_exit_2_no_node(tmp_path, mounted):
    env = ros_env(fresh_domain_id())
    (tmp_path / 'file').write_text('x')
    read_only = mounted('1M', ro=True)
    cases = [
        (['--out', tmp_path / 'file'], 'is a file'),
        (['--out', read_only / 'run'], 'read-only'),
        (['--json', tmp_path / 'missing' / 's.json', '--out', tmp_path / 'o1'], 'does not exist'),
        (['--cycles', '1000000000', '--out', tmp_path / 'o2'], 'cycles'),
        (['--cycles', '5000', '--out', tmp_path / 'o3'], '--yes'),
        (['--namespace', '1 bad', '--out', tmp_path / 'o4'], '--namespace'),
    ]
    for args, words in cases:
        result = run_stack(args, env, timeout=120)
        assert result.returncode == 2, (args, result.stdout + result.stderr)
        one_error_line(result, words)
    for name in ('o1', 'o2', 'o3', 'o4'):
        assert not (tmp_path / name).exists(), name


def test_disk_full_at_start_leaves_nothing(mounted):
    disk = mounted('512k')
    filler = disk / 'filler'
    fd = os.open(filler, os.O_CREAT | os.O_WRONLY)
    try:
        while True:
            os.write(fd, b'\0' * 4096)
    except OSError:
        pass
    finally:
        os.close(fd)
    out = disk / 'run'
    result = run_stack(['--cycles', '1', '--out', out], ros_env(fresh_domain_id()), timeout=120)
    assert result.returncode == 2, result.stdout + result.stderr
    line = one_error_line(result, 'No space left on device')
    assert str(out) in line
    assert not out.exists()


def test_disk_full_during_the_run(mounted):
    out = mounted('3M') / 'run'
    result = run_stack(['--cycles', '2', '--out', out], ros_env(fresh_domain_id()), timeout=300)
    assert result.returncode == 1, result.stdout + result.stderr
    line = one_error_line(result, 'full')
    assert str(out / 'bags') in line, line
    assert not processes_mentioning(str(out))
    from rosbags.highlevel import AnyReader
    bags = [b for b in (out / 'bags').iterdir() if b.is_dir()]
    assert bags
    for bag in bags:
        assert (bag / 'metadata.yaml').is_file(), bag
        with AnyReader([bag]) as reader:
            assert reader.message_count > 0


def _start(args, env, log: Path):
    return subprocess.Popen(RUN_STACK + [str(a) for a in args], env=env,
                            stdout=open(log, 'w'), stderr=subprocess.STDOUT, text=True)


def _wait_for(path: Path, text: str, proc, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text():
            return
        if proc.poll() is not None:
            raise AssertionError(f'exited {proc.returncode} before "{text}":\n{path.read_text()}')
        time.sleep(0.1)
    raise AssertionError(f'no "{text}" in {timeout} s:\n{path.read_text()}')


def _cases(summary_path: Path) -> dict:
    return json.loads(summary_path.read_text())['cases']


def test_two_graphs_on_one_domain_and_namespaces(tmp_path):
    """One graph in /, a second run there refused (the first runs on undisturbed); one in
    /gc beside it runs, a second run in /gc refused; both give a lone run's numbers."""
    domain = fresh_domain_id()
    env = ros_env(domain)
    first = _start(['--cycles', '1', '--out', tmp_path / 'a', '--json', tmp_path / 'a.json'],
                   env, tmp_path / 'a.log')
    second = None
    try:
        # From its first episode on (the graph's nodes starting, its name held since its
        # checks), with its cases still ahead: it runs on while the lines below run.
        _wait_for(tmp_path / 'a.log', '(identification)', first)
        # The second, in /gc, starts while the first runs.
        second = _start(['--cycles', '1', '--out', tmp_path / 'c', '--json', tmp_path / 'c.json',
                         '--namespace', 'gc'], env, tmp_path / 'c.log')
        refused = run_stack(['--cycles', '1', '--out', tmp_path / 'b'], env, timeout=120)
        assert refused.returncode == 2, refused.stdout + refused.stderr
        line = one_error_line(refused, 'already running on ROS_DOMAIN_ID=')
        assert 'in namespace / (seen: /' in line, line
        assert any(f'/{n}' in line for n in ('run_stack', 'controller', 'recorder', 'plant'))
        assert not (tmp_path / 'b').exists()
        # The first runs on undisturbed (that it then ends as a lone run would, numbers and
        # all, is checked below).
        log = (tmp_path / 'a.log').read_text()
        assert first.poll() is None and 'Traceback' not in log, log
        assert not [line for line in log.splitlines() if line.startswith('error:')], log
        _wait_for(tmp_path / 'c.log', '(identification)', second)
        refused = run_stack(['--cycles', '1', '--out', tmp_path / 'd', '--namespace', 'gc'], env,
                            timeout=120)
        assert refused.returncode == 2, refused.stdout + refused.stderr
        line = one_error_line(refused, 'already running')
        assert '(seen: /gc/' in line and '--namespace' in line
        assert not (tmp_path / 'd').exists()
        assert second.wait(timeout=300) == 0, (tmp_path / 'c.log').read_text()
        assert first.wait(timeout=300) == 0, (tmp_path / 'a.log').read_text()
    finally:
        for stack in (first, second):
            if stack is not None:
                _stop_with_every_node(stack)
    for attempt in range(3):       # another user's graph on a fresh domain is refused too
        lone = run_stack(['--cycles', '1', '--out', tmp_path / f'lone{attempt}', '--json',
                          tmp_path / 'lone.json'], ros_env(fresh_domain_id()), timeout=300)
        if 'already running' not in lone.stderr:
            break
    assert lone.returncode == 0, lone.stdout + lone.stderr
    assert _cases(tmp_path / 'a.json') == _cases(tmp_path / 'lone.json')
    assert _cases(tmp_path / 'c.json') == _cases(tmp_path / 'lone.json')
    # No cross-talk: no foreign publisher seen (a plant's own re-sent sample, while a loaded
    # controller starts, is counted as repeated and is no cross-talk; the numbers above match).
    assert 'another graph' not in ((tmp_path / 'a.log').read_text()
                                   + (tmp_path / 'c.log').read_text())


def _stop_with_every_node(stack) -> None:
    """Ctrl-C to a run_stack mid-run, then until its nodes are gone too (the next test may get
    this domain id: a node left there would be a second graph to it)."""
    if stack.poll() is not None:
        return
    children = child_pids(stack.pid)
    stack.send_signal(signal.SIGINT)
    stack.wait(timeout=60)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(os.path.exists(f'/proc/{p}') for p in children):
        time.sleep(0.1)


NODE_NAMES = {'qg_plant_sim.node': '/plant', 'qg_controller.node': '/controller',
              'qg_recording.node': '/recorder'}


@pytest.mark.parametrize('module', sorted(NODE_NAMES))
def test_a_node_started_alone_beside_one_of_its_name_is_refused(ros_processes, tmp_path, module):
    """By hand (no run_stack to look first): a second plant, controller or recorder on the
    domain looks for one of its name before it makes a topic, and refuses in one line."""
    from qg_common.graph_guard import CLAIMED_DOMAIN_ENV
    from qg_stack.processes import ros_params, wait_until
    args = ros_params(output=str(tmp_path / 'bag')) if 'recording' in module else ()
    first = ros_processes.start(module, *args, name='first')
    assert wait_until(lambda: '[INFO]' in first.log() or not first.alive(), 60.0), first.log()
    env = dict(ros_processes.env)
    del env[CLAIMED_DOMAIN_ENV]                 # what a user's shell has: nobody claimed it
    args = ros_params(output=str(tmp_path / 'bag2')) if 'recording' in module else ()
    try:
        second = subprocess.run([sys.executable, '-m', module, *args], env=env,
                                capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired as exc:
        raise AssertionError(f'the second {module} did not refuse; first alive: '
                             f'{first.alive()}\nfirst:\n{first.log()[-1500:]}\nsecond:\n'
                             f'{(exc.stdout or b"")[-1500:]!r}') from None
    assert second.returncode == 2, second.stdout + second.stderr
    line = one_error_line(second, f'already running on ROS_DOMAIN_ID={ros_processes.domain_id}')
    assert f'(seen: {NODE_NAMES[module]})' in line, line
    assert first.alive(), first.log()
    assert not (tmp_path / 'bag2').exists()


PHASES = {
    'checks': 'qg:',                       # printed once the checks passed, before any node
    'case a': '(a) none',                  # then 1 s: in the case's episode
    'tuner': 'tuning (tau_s',
    'case c': '(c) proposed',
}


def _command_line(pid: int) -> str:
    try:
        return Path(f'/proc/{pid}/cmdline').read_bytes().replace(b'\0', b' ').decode()[:200]
    except OSError:
        return '(gone)'


@pytest.mark.parametrize('phase', list(PHASES))
def test_sigkill_of_run_stack_leaves_no_process(tmp_path, phase):
    out = tmp_path / 'run'
    log = tmp_path / 'run.log'
    proc = _start(['--cycles', '3', '--out', out], ros_env(fresh_domain_id()), log)
    try:
        _wait_for(log, PHASES[phase], proc, timeout=240)
        if phase == 'tuner':
            time.sleep(0.3)
        elif phase != 'checks':
            time.sleep(1.0)
        assert processes_mentioning(str(out)), 'nothing started yet'
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        # Each node gets SIGTERM as its parent dies; a recorder may then wait for a lagging
        # topic at most DRAIN_LIMIT_S while its publisher is still seen (a loaded machine).
        deadline = time.monotonic() + DRAIN_LIMIT_S + 5.0
        while processes_mentioning(str(out)) and time.monotonic() < deadline:
            time.sleep(0.1)
        left = {pid: _command_line(pid) for pid in processes_mentioning(str(out))}
        for pid in left:
            os.kill(pid, signal.SIGKILL)
        assert not left, f'left running after SIGKILL: {left}'
    finally:
        if proc.poll() is None:
            proc.kill()
