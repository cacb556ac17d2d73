"""The graph across two hosts: two network namespaces on this machine (tests/netns.py), the plant
on host A, the coordinator (controller, recorder, tuner) on host B, DDS discovery over the link.

1. The default case across the two hosts (``run_stack --roles plant`` / ``--roles
   controller,recorder``) gives the one-host run's numbers bit for bit: the JSON's numbers, and
   every topic's message bytes in every bag (a sample the plant re-sent is recorded again and
   reported as repeated; its bytes are the first's).
2. Meanwhile a second graph on the domain is refused, naming the nodes it saw: a second
   coordinator, and a whole graph on one host.
Skips with the reason where ``ip netns`` is refused; the namespaces and every process are
removed after the module, also when a test fails (the fixture's finalizer).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from netns import assert_cleaned, host_pair_or_skip  # noqa: E402

from qg_stack.processes import fresh_domain_id, release_domain_id, ros_env  # noqa: E402

pytestmark = pytest.mark.integration

REPO = Path(__file__).resolve().parents[2]
RUN_STACK = [sys.executable, str(REPO / 'scripts' / 'run_stack.py')]
RUN_TIMEOUT_S = 900          # the default run: 45-60 s measured on a loaded 2-core machine
LOOP_TOPICS = ('/encoder', '/clock', '/current_command', '/tracking_error', '/plant/diagnostics')


@pytest.fixture(scope='module')
def hosts():
    pair = host_pair_or_skip()
    try:
        yield pair
    finally:
        pair.close()
        assert_cleaned(pair)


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


def test_the_default_case_across_two_hosts_is_the_one_host_run_and_a_second_graph_is_refused(
        hosts, domain, one_host, tmp_path):
    env = host_env(domain)
    plant_side = hosts.start('a', RUN_STACK + ['--roles', 'plant', '--out', str(tmp_path / 'a')],
                             env, tmp_path / 'plant_side.txt')
    coordinator = hosts.start('b', RUN_STACK + ['--roles', 'controller,recorder', '--out',
                                                str(tmp_path / 'b'), '--json',
                                                str(tmp_path / 'two.json')],
                              env, tmp_path / 'coordinator.txt')
    coordinator_log = tmp_path / 'coordinator.txt'
    deadline = time.monotonic() + 120
    while 'found /plant on the network' not in coordinator_log.read_text():
        assert coordinator.poll() is None and time.monotonic() < deadline, \
            coordinator_log.read_text()[-3000:]
        time.sleep(0.2)

    # A second coordinator (host A) and a whole graph on one host (host B): refused, naming
    # the nodes they saw, while the first graph runs on.
    second = hosts.run('a', RUN_STACK + ['--roles', 'controller,recorder', '--out',
                                         str(tmp_path / 'second')], env, timeout=120)
    assert second.returncode == 2, second.stdout
    seen = re.search(r'error: a qg graph is already running on ROS_DOMAIN_ID=\d+ in namespace / '
                     r'\(seen: ([^)]*)\)', second.stdout)
    assert seen and {'/controller', '/recorder', '/run_stack'} <= set(seen.group(1).split(', ')), \
        second.stdout
    whole = hosts.run('b', RUN_STACK + ['--out', str(tmp_path / 'whole')], env, timeout=120)
    assert whole.returncode == 2, whole.stdout
    # (a whole graph refuses at the first node it sees: which one is discovery's order)
    seen = re.search(r'error: a qg graph is already running on ROS_DOMAIN_ID=\d+ in namespace / '
                     r'\(seen: ([^)]*)\)', whole.stdout)
    assert seen and set(seen.group(1).split(', ')) <= {
        '/plant', '/controller', '/recorder', '/run_stack', '/run_stack_plant'}, whole.stdout

    assert coordinator.wait(timeout=RUN_TIMEOUT_S) == 0, coordinator_log.read_text()[-4000:]
    assert plant_side.wait(timeout=60) == 0, (tmp_path / 'plant_side.txt').read_text()[-3000:]
    side = (tmp_path / 'plant_side.txt').read_text()
    assert {'found /controller on the network', 'found /recorder on the network',
            '/run_stack has left the graph: the run is over'} <= {
        line.split(';')[0] for line in side.splitlines()}, side
    text = coordinator_log.read_text()
    assert 'roles controller,recorder on this host; expected on the network: plant' in text, text

    one_dir, one = one_host
    two = json.loads((tmp_path / 'two.json').read_text())
    assert numbers(two, tmp_path / 'b') == numbers(one, one_dir)
    for case, bag in one['bags'].items():
        assert topic_bytes(Path(two['bags'][case])) == topic_bytes(Path(bag)), case
    print(f'two hosts: wall {two["wall_time_s"]:.1f} s (one host {one["wall_time_s"]:.1f} s); '
          f'real-time factors {two["real_time_factors"]}')
