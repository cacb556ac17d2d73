"""The graph's nodes in one process on one executor (ROS 2 composition): plant, controller, recorder.

    python -m qg_stack.composed [--plant-module MODULE] [--plant-on-signal] \\
        [--ros-args EVERY NODE'S ... --] \\
        [--node recorder --ros-args ...] --node controller --ros-args ... \\
        --node plant --ros-args ... [--node controller ... --node plant ...]

Each ``--node ROLE`` section holds that node's own arguments (rclpy ``cli_args``: its
parameters, as ``ros2 component load -p`` gives a component its own); the ``--ros-args``
before the first section apply to every node (a namespace's remaps). The node classes are those
of the separate processes, with the same topics, QoS and parameters, so the bag is the same and
so are the numbers (bit-identical, tested). Only the transport changes: Fast DDS delivers
within the process instead of through shared memory.

``--plant-module``: the plants' node module (``qg_stack.plants``: ``qg_plant_sim.node``, the
default, or ``qg_mujoco.node``, a MuJoCo stage).

Several controllers and plants (the axes of an XY stage, each pair under its own namespace in
its own sections): the plants' loops run in turn on the one executor (``PlantNode.steps``),
which they share with every other node; each of them in lockstep at full speed (a wait of one
loop, its paced sleep or real-time deadline, would hold every other node of the process).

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

from qg_common.errors import NodeConfigError
from qg_common.node_runner import run_node, stop_requested

from .graph import EXIT_CODES_LINE, PLANT_MODULE_OPTION, PLANT_ON_SIGNAL, START_SIGNAL

__all__ = ['ROLES', 'ComposedGraph', 'Section', 'split_sections', 'run_plants', 'main']

ROLES = ('recorder', 'controller', 'plant')     # the order of creation
WAIT_SLICE_S = 0.02       # executor slice while the controller and recorder come up [s]
SETTLE_SPINS = 3          # executor slices after the plant's end: the last messages taken

Section = Tuple[str, List[str]]       # (role, that node's own arguments)


def split_sections(argv: Sequence[str]) -> Tuple[List[str], List[Section], bool]:
    """(every node's arguments, each node's section in order, plant on signal) from ``argv``;
    SystemExit (one line) unless there is at most one recorder and as many plants as
    controllers, at least one."""
    common: List[str] = []
    sections: List[Section] = []
    on_signal = False
    args = list(argv)
    while args:
        arg = args.pop(0)
        if arg == '--node':
            if not args or args[0] not in ROLES:
                raise SystemExit(f'error: --node needs one of {", ".join(ROLES)}')
            sections.append((args.pop(0), []))
        elif arg == PLANT_ON_SIGNAL and not sections:
            on_signal = True
        elif not sections:
            common.append(arg)
        else:
            sections[-1][1].append(arg)
    roles = [role for role, _ in sections]
    for needed in ('controller', 'plant'):
        if needed not in roles:
            raise SystemExit(f'error: a composed graph needs --node {needed}')
    if roles.count('controller') != roles.count('plant') or roles.count('recorder') > 1:
        raise SystemExit('error: a composed graph has one plant per controller and at most one '
                         f'recorder, got {", ".join(roles)}')
    return common, sections, on_signal


def run_plants(executor, plants: Sequence) -> Dict[object, int]:
    """Each plant's loop (``PlantNode.steps``) to its end on the one ``executor``: a spin,
    then each loop in turn, as each would between two of its own spins; exit codes."""
    from qg_plant_sim.plant_loop import drive
    if len(plants) == 1:
        return {plants[0]: drive(plants[0].steps(), lambda t: executor.spin_once(timeout_sec=t))}
    waits, codes = {}, {}
    for plant in plants:
        steps = plant.steps()
        try:
            waits[plant] = (steps, next(steps))
        except StopIteration as end:
            codes[plant] = end.value
    while waits:
        executor.spin_once(timeout_sec=min(wait for _, wait in waits.values()))
        for plant, (steps, _) in list(waits.items()):
            try:
                waits[plant] = (steps, next(steps))
            except StopIteration as end:
                codes[plant] = end.value
                del waits[plant]
    return codes


class ComposedGraph:
    """The nodes of one process; ``run(executor)`` is ``qg_common.node_runner.run_node``'s
    loop, ``nodes`` what it adds to the executor and ends (the plant joins later)."""

    def __init__(self, sections: Sequence[Section], plant_on_signal: bool,
                 plant_module: str = 'qg_plant_sim.node') -> None:
        from qg_controller.node import ControllerNode
        from qg_recording.node import RecorderNode

        from .plants import plant_node_class
        self.plant_class = plant_node_class(plant_module)
        self.plant_args = [args for role, args in sections if role == 'plant']
        self.start_signal_seen = not plant_on_signal
        if plant_on_signal:
            signal.signal(START_SIGNAL, self._on_start_signal)
        recorder = [args for role, args in sections if role == 'recorder']
        self.recorder = RecorderNode(cli_args=recorder[0]) if recorder else None
        self.controllers: List = []
        try:
            for role, args in sections:
                if role == 'controller':
                    self.controllers.append(ControllerNode(cli_args=args))
        except BaseException:
            for controller in self.controllers:
                controller.destroy_node()
            if self.recorder is not None:     # its bag closed, as the recorder's own process
                self.recorder.close()
                self.recorder.destroy_node()
            raise
        self.plants: List = []
        self.refused = False     # refused at start: every node has the process's code, 2
        self.nodes = [n for n in (self.recorder, *self.controllers) if n is not None]
        # Delivered to the caller's observers before the end, whatever the exit code.
        self.deliver_before_exit = True

    @property
    def controller(self):
        return self.controllers[0]

    @property
    def plant(self):
        return self.plants[0] if self.plants else None

    def _on_start_signal(self, signum, frame) -> None:
        self.start_signal_seen = True

    def _plant_may_start(self) -> bool:
        return self.start_signal_seen and all(c.ready_but_for_the_plant()
                                              for c in self.controllers)

    @property
    def exit_codes(self) -> Dict[str, int]:
        """Each node's exit code by its role, or, where the process holds several of a role,
        by its name in the graph (``x.plant``: the plant of namespace /x)."""
        members = [('recorder', self.recorder)] + [('controller', c) for c in self.controllers] \
            + [('plant', p) for p in self.plants]
        several = len(self.controllers) > 1
        codes = {}
        for role, node in members:
            if node is None:
                continue
            namespace = node.get_namespace().strip('/').replace('/', '.')
            key = f'{namespace}.{role}' if several and role != 'recorder' and namespace else role
            codes[key] = int(getattr(node, 'exit_code', 0) or 0)
        return codes

    @property
    def exit_code(self) -> int:
        return next((code for code in self.exit_codes.values() if code), 0)

    def run(self, executor) -> int:
        while not self._plant_may_start():
            if stop_requested():
                return self.exit_code
            executor.spin_once(timeout_sec=WAIT_SLICE_S)
        for args in self.plant_args:
            plant = self.plant_class(cli_args=args)
            self.plants.append(plant)
            self.nodes.append(plant)
            executor.add_node(plant)
        if len(self.plants) > 1:
            for plant in self.plants:
                if plant.settings.mode != 'lockstep' or plant.settings.real_time_factor > 0.0:
                    self.refused = True
                    self.deliver_before_exit = False     # nothing ran: nothing to deliver
                    raise NodeConfigError(
                        'the plants of several axes in one process run in lockstep at full '
                        f'speed (real_time_factor 0); {plant.get_fully_qualified_name()} has mode '
                        f'{plant.settings.mode}, real_time_factor '
                        f'{plant.settings.real_time_factor:g}')
        run_plants(executor, self.plants)
        for _ in range(SETTLE_SPINS):
            executor.spin_once(timeout_sec=0.0)
        return self.exit_code

    def close(self) -> None:
        """The recorder's bag closed (what DDS holds taken first); the exit codes line."""
        if self.recorder is not None:
            self.recorder.close(wait_for_lagging=False)   # its publishers: this process's, stopped
        if self.refused:
            return
        print(f'{EXIT_CODES_LINE} ' + ' '.join(f'{role}={code}' for role, code in
                                               self.exit_codes.items()), flush=True)


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    plant_module = 'qg_plant_sim.node'
    if argv[:1] == [PLANT_MODULE_OPTION]:
        if len(argv) < 2:
            raise SystemExit(f'error: {PLANT_MODULE_OPTION} needs a module')
        plant_module, argv = argv[1], argv[2:]
    common, sections, on_signal = split_sections(argv)
    return run_node(lambda: ComposedGraph(sections, on_signal, plant_module),
                    ['qg_stack.composed', *common])


if __name__ == '__main__':
    sys.exit(main())
