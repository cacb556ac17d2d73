"""The main() of every qg node: one line and exit code 2 for a user's mistake, clean stops.

Every node of every package runs through :func:`run_node`, so that a user's mistake (a bad
scenario file, a wrong parameter, any :class:`qg_common.errors.QgError`) is one line with a
non-zero exit instead of a traceback, and Ctrl-C or SIGTERM end it without one.

Signals: rclpy's own SIGINT handler shuts the context down under a running callback (seen:
``RCLError: Failed to publish: publisher's context is invalid``, ``RuntimeError: Unable to
convert call argument '0'``). So rclpy is initialised without its handlers, and SIGINT and
SIGTERM only set a flag (:func:`stop_requested`); the node's loop sees it between two
callbacks and ends normally: its summary line, its ``close()``, then the shutdown.

Exit codes of ``run_node`` (every node): 0 done or stopped by SIGINT/SIGTERM; 2 a user's
mistake at start (``error: ...`` on stderr, one line: bad scenario file, a parameter of the
wrong type or out of its range on the command line); any other code is the node's own
``exit_code`` (also after SIGINT/SIGTERM, so that a latched fault is not reported as success).
"""

from __future__ import annotations

import os
import signal
import sys
import time
from typing import Callable, List, Optional, Sequence, TypeVar

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from .drop_reporter import DropReporter
from .errors import EXIT_USER_ERROR, QgError, one_line
from .parameters import SCENARIO_FILE, declare_parameter
from .scenario import Scenario, load_scenario

__all__ = ['DropReporter', 'declare_scenario', 'make_executor', 'report_realtime_scheduling',
           'run_node', 'spin_until_done', 'stop_requested', 'request_stop', 'stop_on_signals',
           'wait_until_delivered']

AnyNode = TypeVar('AnyNode', bound=Node)

_stop_signal: List[Optional[int]] = [None]
STOP_DELIVERY_S = 0.5    # after a signal: the longest wait for subscribers' acknowledgements [s]
DELIVERY_SLICE_S = 0.1   # how often that wait looks for a stop request [s]


def stop_requested() -> bool:
    """True once SIGINT or SIGTERM arrived (or :func:`request_stop` was called)."""
    return _stop_signal[0] is not None


def request_stop(signum: int = signal.SIGTERM, frame=None) -> None:
    """The signal handler of every node: only a flag, the loop stops between callbacks."""
    _stop_signal[0] = signum


def install_stop_handlers(reset: bool = True) -> None:
    """SIGINT and SIGTERM set the stop flag (also when the shell started us with SIGINT
    ignored). Installed again once rclpy, the node and the executor exist: one of them put
    the default handlers back (seen: a node killed by SIGTERM, -15, well after its start)."""
    if reset:
        _stop_signal[0] = None
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, request_stop)


def stop_on_signals(node: AnyNode, ask_stop: Callable[[AnyNode], None]) -> AnyNode:
    """SIGINT/SIGTERM call ``ask_stop(node)`` (a node that finishes its work before it ends,
    as the recorder its bag); a second signal ends the process the usual way. ``node``."""
    signals: List[int] = []

    def on_signal(signum, frame) -> None:
        if signals:
            raise KeyboardInterrupt
        signals.append(signum)
        ask_stop(node)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, on_signal)
    return node


def declare_scenario(node: Node) -> Scenario:
    """Declare the read-only ``scenario_file`` parameter and load the scenario it names."""
    path = declare_parameter(node, SCENARIO_FILE)
    scenario = load_scenario(path or None)
    node.get_logger().info(f'scenario "{scenario.name}" from {scenario.source_path}')
    return scenario


def spin_until_done(node: Node, executor, is_done: Callable[[], bool]) -> None:
    """Spin in short slices (the EventsExecutor needs a timeout) until the node says it is done
    or a stop was requested (SIGINT/SIGTERM).

    One ``spin_once`` per message: measured faster than one ``spin_until_future_complete`` per
    50 ms slice (a bare round trip 4000 against 3400 steps/s, ``python -m qg_bench.pingpong
    --spin once|future``); with slices, three nodes of one full test run never ended."""
    while rclpy.ok() and not is_done() and not stop_requested():
        executor.spin_once(timeout_sec=0.05)


def report_realtime_scheduling(node: Node, priority: int, cpu: int) -> None:
    """``qg_common.realtime.use_realtime_scheduling`` for ``node``'s process, with one line
    of what it got (or, where the system refused, why not: the node runs on without it)."""
    if priority <= 0:
        return
    from .realtime import use_realtime_scheduling
    refused = use_realtime_scheduling(priority, cpu)
    node.get_logger().info(f'real-time scheduling: SCHED_FIFO {priority} on CPU {cpu}' if not refused
                           else 'real-time scheduling not applied: ' + '; '.join(refused))


def make_executor(kind: str = 'events'):
    """The EventsExecutor is the fastest measured here; SingleThreaded is the fallback."""
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor()
        except ImportError:
            pass
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor()


def wait_until_delivered(node: Node, timeout_s: float = 10.0) -> None:
    """Before a node exits: wait until every reliable subscriber acknowledged what it published.

    A reliable reader that fell behind (a recorder under load) asks the writer again for what it
    missed; once this process is gone nobody could answer, and those samples would be lost.
    ``timeout_s`` [s] bounds the whole wait; a stop requested meanwhile (a signal, the parent's
    death) ends it within STOP_DELIVERY_S: a subscriber killed with the graph never answers.
    """
    from rclpy.duration import Duration
    deadline = time.monotonic() + timeout_s
    stop_seen = False
    for publisher in list(node.publishers):
        while True:
            now = time.monotonic()
            if stop_requested() and not stop_seen:
                stop_seen = True
                deadline = min(deadline, now + STOP_DELIVERY_S)
            left = deadline - now
            if left <= 0.0:
                return
            try:
                if publisher.wait_for_all_acked(Duration(seconds=min(DELIVERY_SLICE_S, left))):
                    break
            except Exception:  # noqa: BLE001 - best effort at shutdown (context already gone)
                return


def _members(node) -> List[Node]:
    """The rclpy nodes of what ``run_node``'s ``make_node`` made: itself, or a composition's."""
    return list(getattr(node, 'nodes', (node,)))


def run_node(make_node: Callable[[], Node], args: Optional[Sequence[str]] = None,
             executor_kind: str = 'events') -> int:
    """rclpy.init, build the node, run it, and turn user mistakes into one line + exit code.

    The node may define ``run(executor) -> int`` (its own loop) or ``done`` (a bool
    attribute) and ``exit_code`` (an int attribute). ``make_node`` may also make a composition
    of nodes in one process (``qg_stack.composed``): an object with ``nodes`` (the rclpy nodes
    to add to the executor and to end; ``run`` may add more) and ``run``. On SIGINT/SIGTERM the
    exit code is the
    node's ``exit_code`` (0 unless the node latched a fault). Before exiting with 0, or with
    any code when the node sets ``deliver_before_exit`` (its subscribers are still there),
    the node waits until its reliable subscribers acknowledged what it published.
    """
    install_stop_handlers()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    code = 0
    try:
        install_stop_handlers(reset=False)   # rclpy.init with NO may have put the defaults back
        node = make_node()
        executor = make_executor(executor_kind)
        for member in _members(node):
            executor.add_node(member)
        if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
            install_stop_handlers(reset=False)   # reset to the default (a node's own stays)
        if hasattr(node, 'run'):
            code = node.run(executor)
        else:
            spin_until_done(node, executor, lambda: getattr(node, 'done', False))
            code = getattr(node, 'exit_code', 0)
        if stop_requested():
            code = int(getattr(node, 'exit_code', 0) or 0)
    except (QgError, InvalidParameterTypeException, InvalidParameterValueException) as exc:
        # A bad scenario or table, a design that fails, a -p name:=value of the wrong type or
        # outside its range: the user's mistake, in one line.
        sys.stderr.write(f'error: {one_line(exc)}\n')
        code = EXIT_USER_ERROR
    except (KeyboardInterrupt, ExternalShutdownException):
        code = int(getattr(node, 'exit_code', 0) or 0) if node is not None else 0
    finally:
        stopped = stop_requested()
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            for member in _members(node):
                if code == 0 or getattr(node, 'deliver_before_exit', False):
                    # Stopped by a signal, the stop must stay within about 2 s: a bounded wait.
                    wait_until_delivered(member, timeout_s=STOP_DELIVERY_S if stopped else 10.0)
                member.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
        if stopped:
            # Everything is closed, delivered and shut down; the interpreter's own teardown of
            # the DDS library's objects took 1-1.5 s more here. A stop by a signal skips it.
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
    return code
