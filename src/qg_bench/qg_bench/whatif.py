"""Run a qg node with one proposed change applied at run time, to measure its gain (bench only).

    python -m qg_bench.whatif [--loop future|as-is] [--nice N]
                              [--fifo PRIORITY] [--pin 1] [--gc-off 1] [--mlockall 1]
                              MODULE [node arguments ...]

--loop future: ``qg_common.node_runner.spin_until_done`` replaced by one
``spin_until_future_complete`` whose future a 50 ms wall timer completes once the node is
done (the nodes spin once per message: measured faster; kept to compare).
--fifo, --pin, --gc-off, --mlockall: what a real-time Linux user tries, before anything else
runs (DDS's threads inherit it): SCHED_FIFO at PRIORITY, the plant pinned to CPU 0 and the
controller to CPU 1, the garbage collector frozen and disabled after the imports, the memory
locked (mlockall). Each one refused (not permitted) is said on stderr and skipped.
--nice N: the process lowers its own priority first (os.nice), e.g. for the recorder, which
has a 10 s backlog and takes what is waiting in bursts when it runs behind.
Nothing on disk is changed: the function is replaced in the imported module before the
node's ``main`` runs. The bench uses this to show what a proposed fix would gain, before
anyone makes it; it is not a way to run the project.
"""

from __future__ import annotations

import importlib
import os
import sys


def spin_until_done_future(node, executor, is_done) -> None:
    import rclpy
    from rclpy.task import Future

    done = Future()

    def check() -> None:
        if is_done() and not done.done():
            done.set_result(True)

    timer = node.create_timer(0.05, check)
    try:
        while rclpy.ok() and not is_done():
            executor.spin_until_future_complete(done, timeout_sec=1.0)
    finally:
        node.destroy_timer(timer)


PINNED_CPU = {'qg_plant_sim.node': 0, 'qg_controller.node': 1}
MCL_CURRENT_AND_FUTURE = 3          # sys/mman.h: MCL_CURRENT | MCL_FUTURE


def realtime_tricks(module_name: str, fifo: int, pin: bool, lock: bool) -> None:
    """SCHED_FIFO, CPU affinity, mlockall for this process; each refused one said, skipped."""
    def attempt(what: str, action) -> None:
        try:
            action()
        except (OSError, AttributeError) as exc:
            print(f'whatif: {what} not applied: {exc}', file=sys.stderr)
    if fifo:
        attempt(f'SCHED_FIFO {fifo}', lambda: os.sched_setscheduler(
            0, os.SCHED_FIFO, os.sched_param(fifo)))
    if pin and module_name in PINNED_CPU and PINNED_CPU[module_name] < (os.cpu_count() or 1):
        attempt(f'CPU {PINNED_CPU[module_name]}',
                lambda: os.sched_setaffinity(0, {PINNED_CPU[module_name]}))
    if lock:
        def mlockall() -> None:
            import ctypes
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.mlockall(MCL_CURRENT_AND_FUTURE) != 0:
                raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()))
        attempt('mlockall', mlockall)


def main() -> int:
    argv = sys.argv[1:]
    loop, nice = 'future', 0
    fifo, pin, gc_off, lock = 0, False, False, False
    while argv and argv[0].startswith('--'):
        flag, value = argv[0], argv[1]
        argv = argv[2:]
        if flag == '--loop':
            loop = value
        elif flag == '--nice':
            nice = int(value)
        elif flag == '--fifo':
            fifo = int(value)
        elif flag == '--pin':
            pin = value == '1'
        elif flag == '--gc-off':
            gc_off = value == '1'
        elif flag == '--mlockall':
            lock = value == '1'
        else:
            print(f'unknown option {flag}', file=sys.stderr)
            return 2
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    module_name = argv[0]
    sys.argv = [module_name] + argv[1:]
    if nice:
        os.nice(nice)
    realtime_tricks(module_name, fifo, pin, lock)
    module = importlib.import_module(module_name)
    if gc_off:
        import gc
        gc.collect()
        gc.freeze()         # what the imports made is never scanned again
        gc.disable()        # no collection pause on the 1 ms path (reference counting frees the rest)
    if loop == 'future':
        import qg_common.node_runner as node_support
        node_support.spin_until_done = spin_until_done_future
        if hasattr(module, 'spin_until_done'):      # imported by name (the plant node)
            module.spin_until_done = spin_until_done_future
    module.main()
    return 0


if __name__ == '__main__':
    sys.exit(main())
