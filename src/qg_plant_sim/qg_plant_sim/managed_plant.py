"""The plant's transitions and its loop's run around them (a mixin of ``node.PlantNode``).

Active, the loop runs as before; inactive (deactivated, or before the first activation) the
commands are ignored and, in lockstep and paced lockstep, the loop holds its step
(``plant_loop.held_while``); in real time the stage's time does not stop: it goes on at 0 A
(as after a command timeout) until commands resume. Cleaned up, the loop is dropped; a
configure after it makes a new stage at its initial state.
"""

from __future__ import annotations

from qg_common.diagnostics import LoopView
from qg_common.node_runner import stop_requested

from .plant_loop import LoopSteps, PlantLoop, drive, held_while

__all__ = ['ManagedPlant']


class ManagedPlant:
    """``activate`` / ``deactivate`` / ``release`` and ``run`` / ``steps`` of a PlantNode."""

    def activate(self) -> None:
        self.loop.watchdog.restart(self.io.clock())     # the time inactive is no silence

    def deactivate(self) -> None:
        # Real time does not stop: the stage goes on at 0 A until commands resume (as after a
        # command timeout); the other modes hold their step (steps: held_while).
        self.loop.commanding = False

    def release(self) -> None:
        super().release()     # qg_common.managed.ManagedNode's: the topics and services
        self.loop = self.episodes = None
        self.inputs = []

    def _health_view(self) -> LoopView:
        loop = self.loop
        self.counts.missed_deadlines = loop.missed_deadlines
        self.counts.late_commands = loop.dropped_commands
        return LoopView(self.lifecycle_state, self.io.command_publishers(),
                        self.active and loop.loop_closed and not loop.done, fault=None,
                        real_time_factor=loop.real_time_factor_of_run())

    def run(self, executor) -> int:
        """The loop on ``executor`` until it ends (with episodes: each episode's, until
        stopped); its exit code."""
        self._executor = executor
        return drive(self.steps(), self._spin_once)

    def steps(self) -> LoopSteps:
        """``run`` as a generator (``plant_loop.LoopSteps``) for an executor that drives
        several plants (qg_stack.composed); it spins nothing itself. Unconfigured or inactive
        it waits; cleaned up, its loop is dropped and a configure after makes a new stage."""
        code = 0
        while not stop_requested():
            loop = self.loop
            if loop is None or not self.active or (self.episodes is not None
                                                   and not self.episodes.running):
                yield 0.05
                continue
            loop.try_start(self.io.clock())
            code = yield from held_while(loop.steps(), lambda held=loop: self._held(held),
                                         lambda held=loop: self.loop is not held)
            if stop_requested() or self.loop is not loop:
                continue
            if self.episodes is None:
                return code
            self.episodes.finished(self.sim.step_index, code, loop.summary(),
                                   loop.real_time_factor_of_run())
            if code != 0:
                return code      # on_controller_loss exit: as a plant without episodes
        return code if self.loop is None else self.loop.exit_code

    def _held(self, loop: PlantLoop) -> bool:
        """Inactive, not in real time (its time does not stop): the loop holds its step."""
        return not self.active and loop.mode != 'realtime' and not stop_requested()

