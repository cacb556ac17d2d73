"""The names this project's nodes claim on this host (``qg_common.graph_guard.claim_names``),
and run_stack's preflight refusing a graph by them at once."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from qg_common.graph_guard import PROJECT_NODES, claim_names, claims_cover_discovery
from qg_stack.processes import fresh_domain_id, release_domain_id


@pytest.fixture
def domain():
    domain_id = fresh_domain_id()
    yield domain_id
    release_domain_id(domain_id)


def test_a_name_is_held_once_per_domain_and_namespace(domain):
    held, taken = claim_names(domain, 'ga', ['plant', 'controller'])
    try:
        assert sorted(held) == ['controller', 'plant'] and taken == []
        again, taken = claim_names(domain, '/ga/', ['plant', 'recorder'])
        assert list(again) == ['recorder'] and taken == ['/ga/plant']
        again['recorder'].close()
        # Another namespace, another domain: other names.
        for other in (claim_names(domain, 'gb', ['plant']), claim_names(domain + 1000, 'ga',
                                                                        ['plant'])):
            assert list(other[0]) == ['plant'] and other[1] == []
            other[0]['plant'].close()
    finally:
        for sock in held.values():
            sock.close()
    held, taken = claim_names(domain, 'ga', ['plant'])      # closed: free again
    assert list(held) == ['plant'] and taken == []
    held['plant'].close()


def test_a_name_is_freed_when_its_process_is_killed(domain):
    code = ('import sys, time; from qg_common.graph_guard import claim_names; '
            f'h, t = claim_names({domain}, None, ["plant"]); print(len(h), flush=True); '
            'time.sleep(60)')
    child = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == '1'
        assert claim_names(domain, None, ['plant'])[1] == ['/plant']
    finally:
        child.kill()
        child.wait(timeout=10)
    held, taken = claim_names(domain, None, ['plant'])
    assert taken == [] and list(held) == ['plant']
    held['plant'].close()


def test_a_long_namespace_still_has_a_name(domain):
    namespace = '/'.join(['axis'] * 40)
    held, _ = claim_names(domain, namespace, ['plant'])
    try:
        assert claim_names(domain, namespace, ['plant'])[1] == [f'/{namespace}/plant']
    finally:
        held['plant'].close()


@pytest.mark.parametrize('env, covers', [
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}, True),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': '10.0.0.2'}, False),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}, False),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT'}, False),
    ({}, False),                                   # Jazzy's default range is SUBNET
    ({'ROS_LOCALHOST_ONLY': '1'}, True),
])
def test_claims_cover_discovery_on_the_loopback_only(env, covers):
    assert claims_cover_discovery(env) is covers


def test_preflight_refuses_a_held_name_at_once_and_holds_its_own(domain):
    pytest.importorskip('rclpy')
    from qg_stack.preflight import PreflightError, check_domain_free
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    held, _ = claim_names(domain, 'ga', ['recorder'])
    try:
        started = time.monotonic()
        with pytest.raises(PreflightError, match=r'already running on ROS_DOMAIN_ID=\d+ in '
                           r'namespace /ga \(seen: /ga/recorder\)'):
            check_domain_free(domain, 'ga', env=env)
        assert time.monotonic() - started < 1.0      # no wait for DDS
    finally:
        held['recorder'].close()
    check_domain_free(domain, 'ga', env=env)       # free now: passes, and holds run_stack
    check_domain_free(domain, 'ga', env=env)       # the same process again: its own claim
    names = [n for n in PROJECT_NODES if n != 'run_stack']
    free, taken = claim_names(domain, 'ga', names + ['run_stack'])
    try:
        assert taken == ['/ga/run_stack'] and sorted(free) == sorted(names)  # nodes: their own
    finally:
        for sock in free.values():
            sock.close()
    child = subprocess.run(
        [sys.executable, '-c', 'from qg_stack.preflight import check_domain_free; '
         f'check_domain_free({domain}, "ga")'], capture_output=True, text=True, timeout=60,
        env={**os.environ, **env})
    assert child.returncode != 0 and '(seen: /ga/run_stack)' in child.stderr, child.stderr
