"""The recorder node as its own process, fed over DDS by a test node at lockstep rates (~4 kHz).

The bag it leaves must open with rosbags' AnyReader and with the mcap reader, hold every
message in order, and say version 9 / mcap in metadata.yaml, after SIGINT and after SIGTERM.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip('rclpy')

import yaml  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from qg_common.qos import latched_qos, loop_qos  # noqa: E402
from qg_common.stamps import step_stamp  # noqa: E402
from qg_controller.messages import step_injection_set_msg  # noqa: E402
from qg_controller.step_injection import StepInjection, TunedStepInjection  # noqa: E402
from qg_msgs.msg import EncoderSample, StepInjectionSet, TrackingError  # noqa: E402
from qg_recording.bag import read_tracking_error  # noqa: E402
from qg_stack.processes import ros_params, wait_until  # noqa: E402

pytestmark = pytest.mark.integration

RATE_HZ = 4000.0          # about what the lockstep loop runs at
STEPS = 5000


class Source:
    """Publishes what the plant and the controller would.

    /tracking_error, /encoder and /clock once per step, /step_injection latched.
    """

    def __init__(self, domain_id: int) -> None:
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('recorder_test_source', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        # The controller's /tracking_error depth (1000, 250 ms at 4 kHz) for every topic: a sample
        # the recorder's DDS thread missed while starved of CPU is re-sent from the publisher's
        # history, so a shallower one (the plant's 100) can lose samples on an overloaded machine.
        self.error_pub = self.node.create_publisher(TrackingError, '/tracking_error', loop_qos(1000))
        self.encoder_pub = self.node.create_publisher(EncoderSample, '/encoder', loop_qos(1000))
        self.clock_pub = self.node.create_publisher(Clock, '/clock', loop_qos(1000))
        self.injection_pub = self.node.create_publisher(StepInjectionSet, '/step_injection', latched_qos())
        self.loop_pubs = [self.error_pub, self.encoder_pub, self.clock_pub]

    def publish_injection(self) -> None:
        # Published before step 0, stamped on the simulated time axis as the steps are.
        steps = [TunedStepInjection(-1, StepInjection(0.004, 0.3))]
        self.injection_pub.publish(step_injection_set_msg(steps, 'manual',
                                                          stamp=step_stamp(0, 1e-3)))

    def wait_for_recorder(self, recorder, timeout: float = 30.0) -> bool:
        """Both ends matched: this node's writers see the recorder, and the recorder logged that
        its readers see them (else the first messages may be lost to discovery)."""
        topics = ('/tracking_error', '/encoder', '/clock')

        def matched() -> bool:
            self.executor.spin_once(timeout_sec=0.01)
            log = log_of(recorder)
            return (all(pub.get_subscription_count() >= 1 for pub in self.loop_pubs)
                    and all(f'{topic}: matched 1 publisher' in log for topic in topics))
        return wait_until(matched, timeout, interval=0.0)

    def publish_step(self, k: int) -> None:
        stamp = step_stamp(k, 1e-3)
        error = TrackingError()
        error.header.stamp = stamp
        error.header.frame_id = 'x_axis'
        error.step = k
        error.reference_m = k * 1e-7
        error.position_m = k * 1e-7 - (k % 17) * 1e-9
        error.error_m = (k % 17) * 1e-9
        error.current_total_a = 0.001 * k
        error.reversal_direction = -1
        error.mode = 'conventional'
        self.error_pub.publish(error)
        sample = EncoderSample()
        sample.header.stamp = stamp
        sample.step = k
        sample.position_m = error.position_m
        self.encoder_pub.publish(sample)
        clock = Clock()
        clock.clock = stamp
        self.clock_pub.publish(clock)

    def publish_steps(self, first: int, count: int, rate_hz: float = RATE_HZ, on_step=None) -> None:
        start = time.perf_counter()
        for i in range(count):
            self.publish_step(first + i)
            if on_step is not None:
                on_step(first + i)
            deadline = start + (i + 1) / rate_hz
            while time.perf_counter() < deadline:
                pass

    def wait_all_acked(self, timeout_s: float = 30.0) -> bool:
        return all(pub.wait_for_all_acked(Duration(seconds=timeout_s)) for pub in self.loop_pubs)

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def log_of(process) -> str:
    """The process's output so far (also after ``stop()``, which closes its log file)."""
    return process.log_path.read_text()


def start_recorder(group, output: Path, **params):
    return group.start('qg_recording.node', *ros_params(output=str(output), **params), name='recorder')


def steps_with_anyreader(bag: Path, topic: str = '/tracking_error') -> list:
    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        return [reader.deserialize(raw, c.msgtype).step for c, _, raw in reader.messages(connections)]


def steps_with_mcap(bag: Path, topic: str = '/tracking_error') -> list:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    (mcap_file,) = sorted(bag.glob('*.mcap'))
    with open(mcap_file, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return [msg.step for _, _, _, msg in reader.iter_decoded_messages(topics=[topic])]


def read_metadata(bag: Path) -> dict:
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def topic_counts(metadata: dict) -> dict:
    return {t['topic_metadata']['name']: t['message_count'] for t in metadata['topics_with_message_count']}


def test_records_every_message_and_closes_on_sigint(ros_processes, tmp_path):
    bag = tmp_path / 'run_bag'
    source = Source(ros_processes.domain_id)
    try:
        source.publish_injection()                    # before the recorder: it is latched
        recorder = start_recorder(ros_processes, bag)
        assert source.wait_for_recorder(recorder), log_of(recorder)
        source.publish_steps(0, STEPS)                # as fast as this process can publish
        assert source.wait_all_acked(), log_of(recorder)
        assert recorder.stop(signal.SIGINT) == 0, log_of(recorder)
    finally:
        source.close()
    log = log_of(recorder)
    for topic in ('/tracking_error', '/encoder'):
        line = f'{topic}: recorded {STEPS} of {STEPS} published (steps 0..{STEPS - 1}, 0 missing)'
        assert line in log, log
    assert 'Traceback' not in log

    metadata = read_metadata(bag)
    assert metadata['version'] == 9 and metadata['storage_identifier'] == 'mcap'
    counts = topic_counts(metadata)
    assert counts['/tracking_error'] == counts['/encoder'] == counts['/clock'] == STEPS
    assert counts['/step_injection'] == 1
    assert counts['/current_command'] == counts['/plant/diagnostics'] == 0

    assert steps_with_anyreader(bag) == list(range(STEPS))
    assert steps_with_mcap(bag) == list(range(STEPS))
    assert steps_with_anyreader(bag, '/encoder') == list(range(STEPS))
    trace = read_tracking_error(bag)
    assert trace.step.tolist() == list(range(STEPS))
    assert trace.t_s[1234] == 1.234 and trace.error_m[1234] == (1234 % 17) * 1e-9
    assert trace.mode == 'conventional'
    with AnyReader([bag]) as reader:                     # the time axis is the simulated one
        assert reader.start_time == 0 and reader.end_time == (STEPS - 1) * 1_000_000 + 1


def test_sigterm_mid_stream_leaves_a_bag_that_opens(ros_processes, tmp_path):
    bag = tmp_path / 'term_bag'
    source = Source(ros_processes.domain_id)
    recorder = start_recorder(ros_processes, bag)
    signalled_at = []

    def terminate_at_2000(k: int) -> None:
        if k == 2000:
            os.killpg(recorder.proc.pid, signal.SIGTERM)
            signalled_at.append(k)

    try:
        assert source.wait_for_recorder(recorder), log_of(recorder)
        source.publish_steps(0, 8000, on_step=terminate_at_2000)   # keeps publishing after the signal
        assert recorder.wait(timeout=30) == 0, log_of(recorder)
    finally:
        source.close()
    assert signalled_at == [2000]
    log = log_of(recorder)
    assert 'Traceback' not in log and ', 0 missing)' in log, log

    metadata = read_metadata(bag)
    assert metadata['version'] == 9 and metadata['storage_identifier'] == 'mcap'
    steps = steps_with_anyreader(bag)
    assert steps == list(range(len(steps))), 'not contiguous from the first step'
    assert len(steps) >= 1500, f'only {len(steps)} steps before the signal at step 2000'
    assert steps_with_mcap(bag) == steps
    assert topic_counts(metadata)['/tracking_error'] == len(steps)
    assert f'/tracking_error: recorded {len(steps)} of {len(steps)} published' in log


def test_stops_by_itself_after_stop_after_messages(ros_processes, tmp_path):
    bag = tmp_path / 'short_bag'
    source = Source(ros_processes.domain_id)
    recorder = start_recorder(ros_processes, bag, stop_after_messages=300)
    try:
        assert source.wait_for_recorder(recorder), log_of(recorder)
        source.publish_steps(0, 400, rate_hz=1000.0)
        assert recorder.wait(timeout=30) == 0, log_of(recorder)
    finally:
        source.close()
    steps = steps_with_anyreader(bag)
    assert steps == list(range(len(steps))) and len(steps) >= 100
    assert read_metadata(bag)['message_count'] >= 300


def test_existing_output_is_one_line_error(ros_processes, tmp_path):
    existing = tmp_path / 'already_there'
    existing.mkdir()
    recorder = start_recorder(ros_processes, existing)
    assert recorder.wait(timeout=30) == 2
    log = log_of(recorder)
    lines = [line for line in log.splitlines() if line.startswith('error:')]
    assert len(lines) == 1 and 'already_there' in lines[0] and 'exists already' in lines[0], log
    assert 'Traceback' not in log
    assert list(existing.iterdir()) == []            # nothing written into it
