"""The graph's nodes in one process on one executor (ROS 2 composition): plant, controller, recorder.

    python -m qg_stack.composed [--plant-on-signal] [--ros-args EVERY NODE'S ... --] \\
        [--node recorder --ros-args ...] --node controller --ros-args ... \\
        --node plant --ros-args ...

Each ``--node ROLE`` section holds that node's own arguments (rclpy ``cli_args``: its
parameters, as ``ros2 component load -p`` gives a component its own); the ``--ros-args``
before the first section apply to every node (a namespace's remaps). The node classes are those
of the separate processes, with the same topics, QoS and parameters, so the bag is the same and
so are the numbers (bit-identical, tested). Only the transport changes: Fast DDS delivers
within the process instead of through shared memory.

Order, as ``qg_stack.graph`` keeps it between processes: the recorder and the controller
first; the plant once the controller is ready to answer but for the plant itself (the recorder
and the caller's observers matched, ``ControllerNode.ready_but_for_the_plant``) and, with
``--plant-on-signal``, once SIGUSR1 came (the caller had something to do before the plant
starts: run_stack's tuned step applied live). Then the plant's own loop runs the executor. In
lockstep the plant's command callback steps the plant and publishes the next sample, the
controller's sample callback publishes the next command: every wait is the executor's, never a
callback's, so one thread cannot deadlock.

The end: the plant's loop ends (stop_after_steps, or SIGINT/SIGTERM between two steps, with the
plant's summary line); the recorder takes what is left and closes its bag; the last line,
``composed graph: exit codes plant=0 controller=0 recorder=0``, is each node's exit code as
its own process would have ended (``qg_stack.graph.RoleView`` reads it); the process exits with
the first non-zero of them (2 for a user's mistake at start, as every node).
"""

from __future__ import annotations

if __name__ == '__main__':
    # A stop during the imports: exit 0 at once (as every node, qg_plant_sim.node).
    import os as _os
    import signal as _signal
    for _signum in (_signal.SIGINT, _signal.SIGTERM):
        _signal.signal(_signum, lambda signum, frame: _os._exit(0))

import signal
import sys
from typing import Dict, List, Optional, Sequence, Tuple

from qg_common.node_runner import run_node, stop_requested

from .graph import EXIT_CODES_LINE, PLANT_ON_SIGNAL, START_SIGNAL

__all__ = ['ROLES', 'ComposedGraph', 'split_sections', 'main']

ROLES = ('recorder', 'controller', 'plant')     # the order of creation
WAIT_SLICE_S = 0.02       # executor slice while the controller and recorder come up [s]
SETTLE_SPINS = 3          # executor slices after the plant's end: the last messages taken


def split_sections(argv: Sequence[str]) -> Tuple[List[str], Dict[str, List[str]], bool]:
    """(every node's arguments, each role's own arguments, plant on signal) from ``argv``."""
    common: List[str] = []
    own: Dict[str, List[str]] = {}
    role: Optional[str] = None
    on_signal = False
    args = list(argv)
    while args:
        arg = args.pop(0)
        if arg == '--node':
            if not args or args[0] not in ROLES:
                raise SystemExit(f'error: --node needs one of {", ".join(ROLES)}')
            role = args.pop(0)
            own[role] = []
        elif arg == PLANT_ON_SIGNAL and role is None:
            on_signal = True
        elif role is None:
            common.append(arg)
        else:
            own[role].append(arg)
    for needed in ('controller', 'plant'):
        if needed not in own:
            raise SystemExit(f'error: a composed graph needs --node {needed}')
    return common, own, on_signal


class ComposedGraph:
    """The nodes of one process; ``run(executor)`` is ``qg_common.node_runner.run_node``'s
    loop, ``nodes`` what it adds to the executor and ends (the plant joins later)."""

    def __init__(self, own_args: Dict[str, List[str]], plant_on_signal: bool) -> None:
        from qg_controller.node import ControllerNode
        from qg_recording.node import RecorderNode
        self.own_args = own_args
        self.start_signal_seen = not plant_on_signal
        if plant_on_signal:
            signal.signal(START_SIGNAL, self._on_start_signal)
        self.recorder = (RecorderNode(cli_args=own_args['recorder'])
                         if 'recorder' in own_args else None)
        try:
            self.controller = ControllerNode(cli_args=own_args['controller'])
        except BaseException:
            if self.recorder is not None:     # its bag closed, as the recorder's own process
                self.recorder.close()
                self.recorder.destroy_node()
            raise
        self.plant = None
        self.nodes = [n for n in (self.recorder, self.controller) if n is not None]
        # Delivered to the caller's observers before the end, whatever the exit code.
        self.deliver_before_exit = True

    def _on_start_signal(self, signum, frame) -> None:
        self.start_signal_seen = True

    def _plant_may_start(self) -> bool:
        return self.start_signal_seen and self.controller.ready_but_for_the_plant()

    @property
    def exit_codes(self) -> Dict[str, int]:
        members = {'recorder': self.recorder, 'controller': self.controller, 'plant': self.plant}
        return {role: int(getattr(node, 'exit_code', 0) or 0)
                for role, node in members.items() if node is not None}

    @property
    def exit_code(self) -> int:
        return next((code for code in self.exit_codes.values() if code), 0)

    def run(self, executor) -> int:
        from qg_plant_sim.node import PlantNode
        while not self._plant_may_start():
            if stop_requested():
                return self.exit_code
            executor.spin_once(timeout_sec=WAIT_SLICE_S)
        self.plant = PlantNode(cli_args=self.own_args['plant'])
        self.nodes.append(self.plant)
        executor.add_node(self.plant)
        self.plant.run(executor)
        for _ in range(SETTLE_SPINS):
            executor.spin_once(timeout_sec=0.0)
        return self.exit_code

    def close(self) -> None:
        """The recorder's bag closed (what DDS holds taken first); the exit codes line."""
        if self.recorder is not None:
            self.recorder.close(wait_for_lagging=False)   # its publishers: this process's, stopped
        print(f'{EXIT_CODES_LINE} ' + ' '.join(f'{role}={code}' for role, code in
                                               self.exit_codes.items()), flush=True)


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    common, own, on_signal = split_sections(argv)
    return run_node(lambda: ComposedGraph(own, on_signal), ['qg_stack.composed', *common])


if __name__ == '__main__':
    sys.exit(main())
