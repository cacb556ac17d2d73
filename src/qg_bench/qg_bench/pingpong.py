"""The bare round trip of scripts/bench.py: the ceiling of a lockstep loop.

    python -m qg_bench.pingpong pong --count N [--depth D] [--spin once|future]
    python -m qg_bench.pingpong ping --count N [--depth D] [--spin once|future] [--warmup W]
    python -m qg_bench.pingpong both --count N ...      (both nodes in one process, one executor:
                                                        the ceiling of the composed graph)

``ping`` publishes an EncoderSample on /bench_ping; ``pong`` answers each with a
CurrentCommand on /bench_pong, from its callback; ``ping`` sends the next sample from the
callback of the answer. The messages (as CDR bytes through raw subscriptions and publishers,
``--messages cdr``, the default, as the nodes send them: ``qg_common.cdr``; ``objects``: rclpy
message objects), the QoS (``loop_qos``) and the executor (``make_executor``) are those of
the plant and the controller, so this is the loop of the graph with nothing else in it: one
take and one publish per process per step.
``--spin once``: the nodes' loop (spin_once with a 50 ms timeout, rclpy.ok() per event);
``--spin future``: one spin_until_future_complete for the whole run (the loop stays in C++).
``ping`` prints one JSON line: round trip p50 / p99 [ms], steps/s, CPU [us] per round trip.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from typing import Optional, Sequence

__all__ = ['Ping', 'Pong', 'main']


class _Role:
    """One side of the loop: a node on an EventsExecutor, done once ``total`` messages went."""

    def __init__(self, args: argparse.Namespace, executor=None, name: str = '') -> None:
        import rclpy
        from rclpy.task import Future

        from qg_common.node_runner import make_executor
        from qg_common.qos import loop_qos
        self.args = args
        self.node = rclpy.create_node(f'bench_{name or args.role}')
        self.qos = loop_qos() if args.depth is None else loop_qos(args.depth)
        self.executor = make_executor('events') if executor is None else executor
        self.executor.add_node(self.node)
        self.done = Future()
        self.total = args.warmup + args.count
        self.n = 0
        self.cpu0: Optional[float] = None
        self.wall0: Optional[float] = None

    def spin_until(self, predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not predicate() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return predicate()

    def run(self) -> None:
        """Until done: the nodes' loop (--spin once) or one spin_until_future_complete."""
        import rclpy
        if self.args.spin == 'future':
            self.executor.spin_until_future_complete(self.done, timeout_sec=300.0)
        else:
            while rclpy.ok() and not self.done.done():
                self.executor.spin_once(timeout_sec=0.05)


class Pong(_Role):
    """Answers each EncoderSample with a CurrentCommand, from its callback."""

    def __init__(self, args: argparse.Namespace, executor=None) -> None:
        from qg_controller.messages import ControllerCdr, sample_from_cdr
        from qg_msgs.msg import CurrentCommand, EncoderSample
        super().__init__(args, executor, 'pong')
        self.command_type = CurrentCommand
        self.cdr, self.read_sample = ControllerCdr(), sample_from_cdr
        self.pub = self.node.create_publisher(CurrentCommand, '/bench_pong', self.qos)
        self.callback_ns = self.publish_ns = self.publish_cpu_ns = 0
        self.thread0 = 0.0
        self.node.create_subscription(EncoderSample, '/bench_ping', self.on_ping, self.qos,
                                      raw=args.messages == 'cdr')

    def on_ping(self, msg) -> None:
        t0 = time.perf_counter_ns()
        if self.args.messages == 'cdr':
            sec, nanosec, step, _position = self.read_sample(msg)
            out = self.cdr.command(step, sec, nanosec, 1.0)
        else:
            out = self.command_type()
            out.header.stamp = msg.header.stamp
            out.step = msg.step
            out.current_a = 1.0
        t1 = time.perf_counter_ns()
        c1 = time.thread_time_ns()
        self.pub.publish(out)
        c2 = time.thread_time_ns()
        t2 = time.perf_counter_ns()
        if self.n >= self.args.warmup:
            self.callback_ns += t2 - t0
            self.publish_ns += t2 - t1
            self.publish_cpu_ns += c2 - c1
        self.n += 1
        if self.n == self.args.warmup:
            self.cpu0, self.wall0 = time.process_time(), time.perf_counter()
            self.thread0 = time.thread_time()
        if self.n >= self.total:
            self.done.set_result(True)

    def report(self) -> dict:
        """CPU per message [us] after the warm-up: the process, the callback, the publish."""
        count = self.args.count
        cpu = time.process_time() - self.cpu0
        return {'pong_cpu_us_per_message': cpu / count * 1e6,
                'pong_callback_us': self.callback_ns / count * 1e-3,
                'pong_publish_us': self.publish_ns / count * 1e-3,
                'pong_publish_cpu_us': self.publish_cpu_ns / count * 1e-3,
                'pong_main_thread_cpu_us': (time.thread_time() - self.thread0) / count * 1e6}

    def finish(self) -> None:
        # Let the last answer be acknowledged before this process goes.
        from rclpy.duration import Duration
        self.pub.wait_for_all_acked(Duration(seconds=5.0))


class Ping(_Role):
    """Sends sample k + 1 from the callback of the answer to sample k; times each round trip."""

    def __init__(self, args: argparse.Namespace, executor=None) -> None:
        from qg_common.cdr import ENCAPSULATION, stamped_layout, string_items
        from qg_msgs.msg import CurrentCommand, EncoderSample
        from qg_plant_sim.messages import command_from_cdr
        super().__init__(args, executor, 'ping')
        self.sample_type = EncoderSample
        layout, frame = stamped_layout('x_axis').add('Qqdd').struct(), string_items('x_axis')
        self.sample_cdr = lambda k: ENCAPSULATION + layout.pack(0, 0, *frame, k, k, k * 1e-9, 1e-9)
        self.read_command = command_from_cdr
        self.pub = self.node.create_publisher(EncoderSample, '/bench_ping', self.qos)
        self.sub = self.node.create_subscription(CurrentCommand, '/bench_pong', self.on_pong,
                                                 self.qos, raw=args.messages == 'cdr')
        self.t_send = 0
        self.rtt_ns = []

    def start(self) -> bool:
        """Once both directions are matched, the first sample; False if pong never came."""
        if not self.spin_until(lambda: self.pub.get_subscription_count() >= 1
                               and self.sub.get_publisher_count() >= 1, 60.0):
            return False
        self.spin_until(lambda: False, 0.5)          # both directions matched, not just this one
        self.send(0)
        return True

    def send(self, k: int) -> None:
        if self.args.messages == 'cdr':
            msg = self.sample_cdr(k)
        else:
            msg = self.sample_type()
            msg.header.frame_id = 'x_axis'
            msg.step = k
            msg.position_m = k * 1e-9
        self.t_send = time.perf_counter_ns()
        self.pub.publish(msg)

    def on_pong(self, msg) -> None:
        now = time.perf_counter_ns()
        k = self.read_command(msg)[0] if self.args.messages == 'cdr' else msg.step
        if k != self.n:
            return
        if k >= self.args.warmup:
            self.rtt_ns.append(now - self.t_send)
        elif k == self.args.warmup - 1:
            self.cpu0, self.wall0 = time.process_time(), time.perf_counter()
        self.n += 1
        if self.n >= self.total:
            self.done.set_result(True)
            return
        self.send(self.n)

    def report(self) -> dict:
        """Round trip p50 / p99 / max [ms], steps/s, CPU per round trip [us]."""
        rtt = sorted(x * 1e-6 for x in self.rtt_ns)
        wall = time.perf_counter() - self.wall0
        cpu = time.process_time() - self.cpu0
        return {'spin': self.args.spin, 'messages': self.args.messages, 'depth': self.qos.depth,
                'round_trips': len(rtt),
                'median_ms': statistics.median(rtt), 'p99_ms': rtt[int(0.99 * (len(rtt) - 1))],
                'max_ms': rtt[-1], 'steps_per_s': len(rtt) / wall,
                'ping_cpu_us_per_round_trip': cpu / len(rtt) * 1e6}

    def finish(self) -> None:
        pass


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument('role', choices=('ping', 'pong', 'both'))
    p.add_argument('--count', type=int, default=5000)
    p.add_argument('--warmup', type=int, default=300)
    p.add_argument('--depth', type=int, default=None, help='QoS depth (default: loop_qos)')
    p.add_argument('--spin', choices=('once', 'future'), default='once')
    p.add_argument('--messages', choices=('cdr', 'objects'), default='cdr',
                   help='CDR bytes as the nodes send them (default), or message objects')
    args = p.parse_args(argv)

    import rclpy
    rclpy.init()
    if args.role == 'both':        # one executor runs both callbacks: the composed graph's loop
        pong = Pong(args)
        roles = [Ping(args, pong.executor), pong]
    else:
        roles = [Ping(args) if args.role == 'ping' else Pong(args)]
    if isinstance(roles[0], Ping) and not roles[0].start():
        print(json.dumps({'error': 'pong not matched'}))
        return 1
    roles[0].run()
    report = {}
    for role in roles:
        report.update(role.report())
    print(json.dumps(report), flush=True)
    for role in roles:
        role.finish()
        role.node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
