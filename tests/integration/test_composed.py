"""The composed graph: plant, controller and recorder in one process, one executor.

1. Bit-identity: on the default and on the experiment scenario the composed graph gives the
   numbers of the in-process cores, and its bag holds the same messages, byte for byte, as the
   bag of the same run in separate processes (the experiment run in mode proposed, its step
   injection applied before the plant starts: the start signal of ``qg_stack.composed``).
2. SIGINT ends the composed process within 2 s with exit code 0, the plant's summary line and
   the recorder's per-topic summary, and a bag that opens.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path
from typing import Dict, List

import numpy as np
import pytest

pytest.importorskip('rclpy')

from graph_probe import GraphProbe  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from stop_time import STOP_S, assert_stopped_in_time  # noqa: E402

from qg_common.scenario import default_scenario_path, load_scenario  # noqa: E402
from qg_controller.step_injection import StepInjection, StepInjectionSet  # noqa: E402
from qg_stack.closed_loop import simulate  # noqa: E402
from qg_stack.processes import ros_params, wait_until  # noqa: E402
from qg_stack.run_scenario import write_run_scenario  # noqa: E402

pytestmark = pytest.mark.integration

STEPS = 700                    # through the reversal at 0.5 s and 200 ms past it
EXPERIMENT = default_scenario_path().parent / 'experiment.yaml'
INJECTION = (0.008, 2.1)       # (tau_s [s], g_s [A]) at the reversal to negative velocity
INJECTION_NAMES = ['step_injection.to_negative.tau_s', 'step_injection.to_negative.g_s_a']


def raw_messages(bag: Path) -> Dict[str, List[bytes]]:
    """Every message's CDR bytes per topic, in the order of the bag, without a re-sent copy of
    the message just before (a plant re-sends its first sample when a controller did not answer
    it yet: how often depends on discovery, not on the graph). Each is padded with zeros to a
    multiple of 4 bytes: a message from another process arrives so padded, one delivered
    within the process does not (the same message to every CDR reader)."""
    out: Dict[str, List[bytes]] = {}
    with AnyReader([bag]) as reader:
        for connection, _stamp, raw in reader.messages():
            messages = out.setdefault(connection.topic, [])
            padded = bytes(raw) + b'\0' * (-len(raw) % 4)
            if not messages or messages[-1] != padded:
                messages.append(padded)
    return out


def run(ros_processes, tmp_path: Path, scenario: Path, mode: str, composed: bool) -> tuple:
    """One recorded graph run of STEPS samples: (tracking errors by step, the bag's messages)."""
    how = 'composed' if composed else 'separate'
    probe = GraphProbe(ros_processes.domain_id)
    bag = tmp_path / f'{scenario.stem}_{how}'

    def apply_injection() -> None:      # before the plant starts, checked like run_stack's (c)
        probe.publish_injection('test', to_negative=INJECTION)
        assert probe.spin_until(lambda: list(probe.controller_parameters(
            INJECTION_NAMES).values()) == list(INJECTION), 20.0)

    try:
        graph = probe.graph(ros_processes, steps=STEPS, mode=mode, scenario_file=scenario,
                            bag=bag, composed=composed, name_suffix=f'_{scenario.stem}_{how}')
        graph.run(timeout_s=180.0, check=('plant', 'controller', 'recorder'),
                  before_plant=apply_injection if mode == 'proposed' else None)
        assert probe.spin_until(lambda: len(probe.errors) >= STEPS, 30.0)
        errors = {k: probe.errors[k] for k in range(STEPS)}
    finally:
        probe.close()
    return errors, raw_messages(bag)


@pytest.mark.parametrize('scenario_path, mode', [(None, 'conventional'),
                                                 (EXPERIMENT, 'proposed')],
                         ids=['default', 'experiment'])
def test_composed_equals_separate_processes_and_the_core(ros_processes, tmp_path, scenario_path,
                                                         mode):
    scenario_path = Path(scenario_path or default_scenario_path())
    composed, composed_bag = run(ros_processes, tmp_path, scenario_path, mode, composed=True)
    separate, separate_bag = run(ros_processes, tmp_path, scenario_path, mode, composed=False)

    injections = (StepInjectionSet(None, StepInjection(*INJECTION)) if mode == 'proposed'
                  else None)
    core = simulate(load_scenario(scenario_path), mode, steps=STEPS, step_injections=injections)
    for graph in (composed, separate):
        np.testing.assert_array_equal([graph[k].error_m for k in range(STEPS)], core.error_m)
        np.testing.assert_array_equal([graph[k].current_total_a for k in range(STEPS)],
                                      core.current_total_a)
    # The same bag: the same topics, every message the same bytes in the same order (but the
    # step injection, stamped with the wall clock when this test published it, and latched:
    # a recorder re-matched during discovery may get it twice).
    assert set(composed_bag) == set(separate_bag)
    for topic, messages in separate_bag.items():
        if topic == '/step_injection':
            assert composed_bag[topic] and messages
        else:
            assert composed_bag[topic] == messages, topic
    assert len(composed_bag['/tracking_error']) == STEPS


def test_sigint_ends_the_composed_graph_within_2_s(ros_processes, tmp_path):
    long_run = write_run_scenario(tmp_path / 'long.yaml', cycles=1000)
    bag = tmp_path / 'bag'
    probe = GraphProbe(ros_processes.domain_id)
    try:
        process = ros_processes.start(
            'qg_stack.composed', '--ros-args', '-p', f'scenario_file:={long_run}', '--',
            '--node', 'recorder', *ros_params(output=str(bag)),
            '--node', 'controller', *ros_params(min_error_subscribers=2),
            '--node', 'plant', name='composed')
        assert probe.spin_until(lambda: len(probe.errors) >= 500, 60.0), process.log()[-3000:]
        started = time.monotonic()
        process.proc.send_signal(signal.SIGINT)
        code = process.proc.wait(timeout=STOP_S + 5)
        took = time.monotonic() - started
    finally:
        probe.close()
    log = process.log()
    assert code == 0, log[-3000:]
    assert_stopped_in_time(took, 'the composed graph')
    assert 'Traceback' not in log and 'RCLError' not in log, log[-3000:]
    assert 'stopped by a signal' in log, log[-3000:]           # the plant's summary line
    assert '/tracking_error: recorded' in log, log[-3000:]     # the recorder's summary
    assert 'composed graph: exit codes recorder=0 controller=0 plant=0' in log, log[-3000:]
    assert wait_until(lambda: (bag / 'metadata.yaml').is_file(), 5.0)
    assert len(raw_messages(bag)['/tracking_error']) >= 500
