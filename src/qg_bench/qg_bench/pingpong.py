"""The bare two-process round trip of scripts/bench.py: the ceiling of a lockstep loop.

    python -m qg_bench.pingpong pong --count N [--depth D] [--spin once|future]
    python -m qg_bench.pingpong ping --count N [--depth D] [--spin once|future] [--warmup W]

``ping`` publishes an EncoderSample on /bench_ping; ``pong`` answers each with a
CurrentCommand on /bench_pong, from its callback; ``ping`` sends the next sample from the
callback of the answer. The messages, the QoS (``loop_qos``) and the executor
(``make_executor``) are those of the plant and the controller, so this is the loop of the
graph with nothing else in it: one take and one publish per process per step.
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


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument('role', choices=('ping', 'pong'))
    p.add_argument('--count', type=int, default=5000)
    p.add_argument('--warmup', type=int, default=300)
    p.add_argument('--depth', type=int, default=None, help='QoS depth (default: loop_qos)')
    p.add_argument('--spin', choices=('once', 'future'), default='once')
    args = p.parse_args(argv)

    import rclpy
    from rclpy.task import Future

    from qg_common.node_runner import make_executor
    from qg_common.qos import loop_qos
    from qg_msgs.msg import CurrentCommand, EncoderSample

    rclpy.init()
    node = rclpy.create_node(f'bench_{args.role}')
    qos = loop_qos() if args.depth is None else loop_qos(args.depth)
    executor = make_executor('events')
    executor.add_node(node)
    done = Future()
    total = args.warmup + args.count
    state = {'n': 0, 't_send': 0, 'rtt_ns': [], 'cpu0': None, 'wall0': None}

    def spin_until(predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not predicate() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        return predicate()

    if args.role == 'pong':
        pub = node.create_publisher(CurrentCommand, '/bench_pong', qos)

        state['callback_ns'] = state['publish_ns'] = state['publish_cpu_ns'] = 0

        def on_ping(msg: EncoderSample) -> None:
            t0 = time.perf_counter_ns()
            out = CurrentCommand()
            out.header.stamp = msg.header.stamp
            out.step = msg.step
            out.current_a = 1.0
            t1 = time.perf_counter_ns()
            c1 = time.thread_time_ns()
            pub.publish(out)
            c2 = time.thread_time_ns()
            t2 = time.perf_counter_ns()
            if state['n'] >= args.warmup:
                state['callback_ns'] += t2 - t0
                state['publish_ns'] += t2 - t1
                state['publish_cpu_ns'] += c2 - c1
            state['n'] += 1
            if state['n'] == args.warmup:
                state['cpu0'], state['wall0'] = time.process_time(), time.perf_counter()
                state['thread0'] = time.thread_time()
            if state['n'] >= total:
                done.set_result(True)

        node.create_subscription(EncoderSample, '/bench_ping', on_ping, qos)
    else:
        pub = node.create_publisher(EncoderSample, '/bench_ping', qos)

        def send(k: int) -> None:
            msg = EncoderSample()
            msg.header.frame_id = 'x_axis'
            msg.step = k
            msg.position_m = k * 1e-9
            state['t_send'] = time.perf_counter_ns()
            pub.publish(msg)

        def on_pong(msg: CurrentCommand) -> None:
            now = time.perf_counter_ns()
            k = msg.step
            if k != state['n']:
                return
            if k >= args.warmup:
                state['rtt_ns'].append(now - state['t_send'])
            elif k == args.warmup - 1:
                state['cpu0'], state['wall0'] = time.process_time(), time.perf_counter()
            state['n'] += 1
            if state['n'] >= total:
                done.set_result(True)
                return
            send(state['n'])

        sub = node.create_subscription(CurrentCommand, '/bench_pong', on_pong, qos)
        if not spin_until(lambda: pub.get_subscription_count() >= 1
                          and sub.get_publisher_count() >= 1, 60.0):
            print(json.dumps({'error': 'pong not matched'}))
            return 1
        spin_until(lambda: False, 0.5)          # both directions matched, not just this one
        send(0)

    if args.spin == 'future':
        executor.spin_until_future_complete(done, timeout_sec=300.0)
    else:
        while rclpy.ok() and not done.done():
            executor.spin_once(timeout_sec=0.05)

    if args.role == 'ping':
        rtt = sorted(x * 1e-6 for x in state['rtt_ns'])
        wall = time.perf_counter() - state['wall0']
        cpu = time.process_time() - state['cpu0']
        print(json.dumps({
            'spin': args.spin, 'depth': qos.depth, 'round_trips': len(rtt),
            'median_ms': statistics.median(rtt), 'p99_ms': rtt[int(0.99 * (len(rtt) - 1))],
            'max_ms': rtt[-1], 'steps_per_s': len(rtt) / wall,
            'ping_cpu_us_per_round_trip': cpu / len(rtt) * 1e6}), flush=True)
    else:
        cpu = time.process_time() - state['cpu0']
        print(json.dumps({'pong_cpu_us_per_message': cpu / args.count * 1e6,
                          'pong_callback_us': state['callback_ns'] / args.count * 1e-3,
                          'pong_publish_us': state['publish_ns'] / args.count * 1e-3,
                          'pong_publish_cpu_us': state['publish_cpu_ns'] / args.count * 1e-3,
                          'pong_main_thread_cpu_us': (time.thread_time() - state['thread0'])
                          / args.count * 1e6}), flush=True)
        # Let the last answer be acknowledged before this process goes.
        from rclpy.duration import Duration
        pub.wait_for_all_acked(Duration(seconds=5.0))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
