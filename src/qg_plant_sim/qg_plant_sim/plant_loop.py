"""The plant's loop without ROS: handshake, lockstep, paced lockstep, real time, watchdog, status.

:class:`PlantLoop` owns the simulator and every decision of the plant node: when sample 0 goes
out and the clock starts (the handshake), when a period runs (lockstep on the command; paced
lockstep no earlier than its wall-clock deadline; real time at its deadline, the last command
held when the one of the step is late), what happens without commands (``lockstep.Watchdog``;
real time: 0 A after ``command_timeout_s``), and the status values. It does the messages,
the waiting and the logging through :class:`PlantIo`, callables the node (``qg_plant_sim.node``)
gives it, so a test drives it with plain functions and a fake clock.

Modes: ``lockstep`` at full speed (the command's callback runs the period, or, with another
axis, the callback of the last of them to sample the step), ``lockstep`` with a real-time
factor > 0 (paced), ``realtime`` (paced lockstep until ``lockstep.LoopWarmUp`` says the loop is
warm, at most ``WARMUP_MAX_S``, then deadlines).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Generator, List, Optional, Protocol, Tuple

from qg_common.drop_reporter import DropReporter, Logger

from .lockstep import (
    EXIT_CONTROLLER_LOST,
    WARMUP_MAX_S,
    WATCHDOG_PERIOD_S,
    AxisBarrier,
    CommandGate,
    LoopWarmUp,
    SubscriberCount,
    Watchdog,
    start_line,
    subscribers_ready,
)

__all__ = ['STATUS_PERIOD_S', 'MAX_LAG_S', 'SteppedPlant', 'LoopSettings', 'PlantIo', 'PlantStatusValues',
           'PlantLoop', 'LoopSteps', 'drive', 'held_while']

STATUS_PERIOD_S = 1.0        # wall time between two status reports [s]
MAX_LAG_S = 0.1              # paced lockstep behind its deadlines by more: no catching up [s]


# A loop as a generator: it yields where it would take in messages (the longest wait [s]) and
# returns its exit code, so that one executor can drive several loops in turn (two plants of
# one XY stage in one process, qg_stack.composed); ``drive`` runs one on its own.
LoopSteps = Generator[float, None, int]


def drive(steps: LoopSteps, spin_once: Callable[[float], None]) -> int:
    """Run ``steps`` to its end, ``spin_once(timeout_s)`` at each of its waits; its exit code."""
    try:
        timeout_s = next(steps)
        while True:
            spin_once(timeout_s)
            timeout_s = next(steps)
    except StopIteration as end:
        return end.value


def held_while(steps: LoopSteps, held: Callable[[], bool], abandoned: Callable[[], bool],
               wait_s: float = 0.05) -> LoopSteps:
    """``steps``, not advanced while ``held()`` (an inactive plant: its waits of ``wait_s``),
    closed once ``abandoned()`` (its loop released: exit code 0); its exit code."""
    while True:
        while held() and not abandoned():
            yield wait_s
        if abandoned():
            steps.close()
            return 0
        try:
            timeout_s = next(steps)
        except StopIteration as end:
            return end.value
        yield timeout_s


class SteppedPlant(Protocol):
    """What the loop uses of a simulator (``stepping.StageStepper``)."""

    @property
    def step_index(self) -> int: ...

    def step(self, current_a: float) -> None: ...


@dataclass(frozen=True)
class LoopSettings:
    """The plant's parameters that shape its loop (node.PARAMETERS says each)."""

    mode: str
    stop_after_steps: int
    real_time_factor: float
    realtime_warmup_steps: int
    command_timeout_s: float
    on_controller_loss: str
    publish_diagnostics: bool
    other_axis: bool


@dataclass(frozen=True)
class PlantIo:
    """What the loop does outside itself. ``publish_sample``: the encoder sample (and clock)
    of the simulator's current step; ``publish_diagnostics(period_step, current_a,
    missed_deadlines)``; ``publish_status(values)``; ``subscriber_counts()``: the matched
    subscribers of the topics the start waits for; ``spin_once(timeout_s)``: take in messages
    for at most that long; ``stop_requested()``: a signal asked to stop; ``before_realtime()``:
    called once as the real-time loop starts (scheduling)."""

    publish_sample: Callable[[], None]
    publish_diagnostics: Callable[[int, float, int], None]
    publish_status: Callable[['PlantStatusValues'], None]
    subscriber_counts: Callable[[], List[SubscriberCount]]
    spin_once: Callable[[float], None]
    stop_requested: Callable[[], bool]
    before_realtime: Callable[[], None] = lambda: None
    # The publishers of /current_command discovered now (None: not known), and the likely
    # causes when there is none (qg_common.graph_guard.discovery_hint): the watchdog's words.
    command_publishers: Callable[[], Optional[int]] = lambda: None
    discovery_hint: str = ''
    command_topic: str = '/current_command'
    # The loop subscriptions' start check (qg_common.deaf_start), every watchdog period.
    check_deaf_start: Callable[[], object] = lambda: None
    clock: Callable[[], float] = time.monotonic
    sleep: Callable[[float], None] = time.sleep


@dataclass(frozen=True)
class PlantStatusValues:
    """One status report: real-time factors of the last report's interval and of the run."""

    step: int
    sim_time_s: float
    mode: str
    target_real_time_factor: float
    real_time_factor: float
    real_time_factor_run: float
    missed_deadlines: int
    command_timeouts: int
    dropped_commands: int
    commanding: bool


class PlantLoop:
    """The simulated stage's loop (module docstring); ``sim`` steps once per period."""

    def __init__(self, sim: 'SteppedPlant', settings: LoopSettings, sample_period_s: float, io: PlantIo,
                 logger: Logger) -> None:
        self.sim = sim
        self.settings = settings
        self.mode = settings.mode
        self.sample_period_s = sample_period_s
        self.io = io
        self.log = logger
        self.barrier = AxisBarrier(settings.other_axis)
        self.target_rtf = 1.0 if self.mode == 'realtime' else settings.real_time_factor
        # Real time only, and only until the deadlines start (then None: nothing on the 1 ms path).
        self.warm_up = (LoopWarmUp(settings.realtime_warmup_steps, sample_period_s)
                        if self.mode == 'realtime' else None)
        self.done = False
        self.exit_code = 0
        self.missed_deadlines = 0
        self.command_timeouts = 0
        self.commanding = True         # real time: false while 0 A is held after a timeout
        self.drops = DropReporter(logger)
        self.commands = CommandGate(realtime=self.mode == 'realtime')
        now = io.clock()
        self.watchdog = Watchdog(settings.command_timeout_s, settings.on_controller_loss, now)
        self.watchdog.hint = io.discovery_hint
        self.watchdog.command_topic = io.command_topic
        self.started = False
        self.loop_closed = False       # the command of the first step arrived
        self.advance_on_command = False   # lockstep at full speed: step inside the callback
        self._sample_sent_s = 0.0      # wall time of the last sample published
        self._next_watchdog_s = now
        self._next_status_s = now + STATUS_PERIOD_S
        self._status_mark: Tuple[float, int] = (now, 0)   # (wall time, step) of the last status
        self._run_mark: Optional[Tuple[float, int]] = None   # (wall time, step) at loop closing
        self._last_command_s = now

    @property
    def dropped_commands(self) -> int:
        return self.drops.total

    def try_start(self, now_s: float) -> bool:
        """Publish sample 0 once every required subscriber is matched."""
        if not self.started:
            counts = self.io.subscriber_counts()
            if subscribers_ready(counts):
                self.started = True
                self.watchdog.restart(now_s)
                self.log.info(start_line(counts, self.sim.step_index))
                self._publish_sample()
        return self.started

    # -- messages in ---------------------------------------------------------------
    def on_command(self, step: int, current_a: float) -> None:
        """A current command (``step``, ``current_a`` [A]) arrived."""
        if self.done:
            return
        at_step = self.sim.step_index
        decision = self.commands.offer(step, current_a, at_step)
        if not decision.accepted:
            self.drops.drop(decision.kind, decision.text, level=decision.level)
            return
        now = self.io.clock()
        self._last_command_s = now
        if self.warm_up is not None:
            self.warm_up.answered(now - self._sample_sent_s)
        if self.mode == 'lockstep' or not self.commanding:
            resumed = self.watchdog.progress(now, at_step)
            if resumed is not None:
                self.log.info(resumed)
            self.commanding = True
        if self.advance_on_command and self.barrier.allows(at_step):
            self._advance(current_a)

    def on_other_axis_sample(self, step: int) -> None:
        """The other axis' plant sampled ``step``."""
        self.barrier.offer(step)
        # The other axis sampled this step last: it releases the period waiting here.
        if self.advance_on_command and not self.done and self._may_advance():
            self._advance(self.commands.held_current_a)

    # -- one period ----------------------------------------------------------------
    def _publish_sample(self) -> None:
        self.io.publish_sample()
        self._sample_sent_s = self.io.clock()

    def _advance(self, current_a: float) -> None:
        """One control period with ``current_a`` held, then the next sample."""
        step = self.sim.step_index
        self.sim.step(current_a)
        # The sample first: the controller computes while this process publishes the rest.
        self._publish_sample()
        if self.settings.publish_diagnostics:
            self.io.publish_diagnostics(step, current_a, self.missed_deadlines)
        stop_after = self.settings.stop_after_steps
        if stop_after and self.sim.step_index >= stop_after:
            self.log.info(f'stopping after {self.sim.step_index} steps '
                          f'(missed deadlines: {self.missed_deadlines}, '
                          f'dropped commands: {self.dropped_commands})')
            self.done = True

    def _may_advance(self) -> bool:
        """Lockstep: the command of this step is in and every other axis sampled it."""
        step = self.sim.step_index
        return self.commands.has_command_for(step) and self.barrier.allows(step)

    # -- wall-clock housekeeping (use_sim_time changes nothing) --------------------
    def housekeeping(self, now: float) -> None:
        """The status once a second, and every WATCHDOG_PERIOD_S the watchdog."""
        if now >= self._next_status_s:
            self._publish_status(now)
        if now < self._next_watchdog_s:
            return
        self._next_watchdog_s = now + WATCHDOG_PERIOD_S
        if self.started:      # sample 0 is out: from now on its answer is due
            self.io.check_deaf_start()
        if self.mode == 'realtime' and self.loop_closed:
            self._realtime_timeout(now)
            return
        started = self.try_start(now)
        action = self.watchdog.check(now, self.sim.step_index, started,
                                     () if started else self.io.subscriber_counts(),
                                     self.io.command_publishers())
        if action.error is not None:
            self.log.error(action.error)
            if started:
                self.command_timeouts += 1
        if action.exit_code is not None:
            self.exit_code = action.exit_code
            self.done = True
        elif action.resend:
            self._publish_sample()   # a controller may have missed it while discovering

    def _realtime_timeout(self, now: float) -> None:
        """Real time: no command for command_timeout_s: 0 A from now on (a drive's safe state)."""
        waited = now - self._last_command_s
        if self.commanding and waited >= self.settings.command_timeout_s:
            self.commanding = False
            self.command_timeouts += 1
            self.watchdog.timeout_reported = True
            self.watchdog.last_progress_s = self._last_command_s
            peers = self.io.command_publishers()
            self.log.error(f'no current command for {waited:.1f} s at step {self.sim.step_index}: '
                           f'{self.watchdog.loss(peers)}; current taken to 0 A until commands '
                           f'resume{self.watchdog.loss_suffix(peers)}')
            if self.watchdog.exit_on_loss:
                self.exit_code = EXIT_CONTROLLER_LOST
                self.done = True

    def real_time_factor(self, mark: Optional[Tuple[float, int]], now: float) -> float:
        """Simulated time per wall time since ``mark`` (wall time [s], step)."""
        if mark is None or now <= mark[0]:
            return 0.0
        return (self.sim.step_index - mark[1]) * self.sample_period_s / (now - mark[0])

    def real_time_factor_of_run(self) -> float:
        """Simulated time per wall time since the loop closed."""
        return self.real_time_factor(self._run_mark, self.io.clock())

    def _publish_status(self, now: float) -> None:
        step = self.sim.step_index
        self.io.publish_status(PlantStatusValues(
            step=step, sim_time_s=step * self.sample_period_s, mode=self.mode,
            target_real_time_factor=float(self.target_rtf),
            real_time_factor=(self.real_time_factor(self._status_mark, now)
                              if self.loop_closed else 0.0),
            real_time_factor_run=self.real_time_factor(self._run_mark, now),
            missed_deadlines=self.missed_deadlines, command_timeouts=self.command_timeouts,
            dropped_commands=self.dropped_commands, commanding=self.commanding))
        self._status_mark = (now, step)
        self._next_status_s = now + STATUS_PERIOD_S

    # -- loops ---------------------------------------------------------------------
    def _stopping(self) -> bool:
        return self.done or self.io.stop_requested()

    def run(self) -> int:
        """The handshake, then the mode's loop; the summary line however it ended."""
        return drive(self.steps(), self.io.spin_once)

    def steps(self) -> LoopSteps:
        """``run`` as a generator (``LoopSteps``): it yields where ``run`` takes in messages."""
        yield from self._close_the_loop()
        if not self._stopping():
            if self.mode == 'realtime':
                self.io.before_realtime()
                yield from self._run_realtime()
            elif self.target_rtf > 0.0:
                yield from self._run_paced()
            else:
                yield from self._run_lockstep()
        self.log.info(self.summary())
        return self.exit_code

    def summary(self) -> str:
        """The last line: ``real time: N steps, M missed deadlines, ...`` (or ``lockstep: ...``)."""
        what = 'real time' if self.mode == 'realtime' else 'lockstep'
        why = 'stopped by a signal' if self.io.stop_requested() and not self.done else 'done'
        rtf = self.real_time_factor_of_run()
        return (f'{what}: {self.sim.step_index} steps, {self.missed_deadlines} missed deadlines, '
                f'{self.dropped_commands} dropped commands, {self.command_timeouts} command '
                f'timeouts, real-time factor {rtf:.3f} (target {self.target_rtf:g}); {why}')

    def _close_the_loop(self) -> Generator[float, None, None]:
        """Sample 0 out (re-sent), until the command of the first step arrived."""
        first = self.sim.step_index
        while not self._stopping():
            self.housekeeping(self.io.clock())
            if self.started and self.commands.has_command_for(first):
                break
            yield 0.02
        self.loop_closed = True
        now = self.io.clock()
        self._run_mark = self._status_mark = (now, first)
        self._last_command_s = now
        if not self._stopping():
            self.log.info(f'loop closed: the command of step {first} arrived; the clock runs')

    def _run_lockstep(self) -> Generator[float, None, None]:
        """As fast as possible: the command's callback runs the period."""
        if self._may_advance():
            self._advance(self.commands.held_current_a)   # the first step, its command is in
        self.advance_on_command = True
        while not self._stopping():
            yield 0.05
            self.housekeeping(self.io.clock())
        self.advance_on_command = False

    def _run_paced(self, until: Callable[[], bool] = lambda: False
                   ) -> Generator[float, None, None]:
        """Lockstep, each step no earlier than its wall-clock deadline (never a missed one)."""
        clock = self.io.clock
        period = self.sample_period_s / self.target_rtf
        deadline = clock() + period
        while not self._stopping() and not until():
            if self._may_advance():
                now = clock()
                if deadline > now:
                    self.io.sleep(deadline - now)
                elif now - deadline > MAX_LAG_S:
                    deadline = now               # fell behind (a stall): no burst to catch up
                self._advance(self.commands.held_current_a)
                deadline += period
            else:
                yield 0.05
            self.housekeeping(clock())

    def _warm_up(self) -> Generator[float, None, None]:
        """Real time, first: paced lockstep until the loop is warm, at most WARMUP_MAX_S or
        until the controller is lost."""
        warm_up = self.warm_up
        clock = self.io.clock
        if not warm_up.warm:
            give_up_s = clock() + WARMUP_MAX_S
            yield from self._run_paced(until=lambda: (
                warm_up.warm or not self.commanding or clock() > give_up_s))
            if not self._stopping():
                (self.log.info if warm_up.warm else self.log.warning)(
                    warm_up.line(self.sim.step_index))
        self.warm_up = None

    def _run_realtime(self) -> Generator[float, None, None]:
        """Sleep to absolute deadlines (no drift); between them, take in commands."""
        yield from self._warm_up()
        clock = self.io.clock
        period = self.sample_period_s
        next_deadline = clock() + period
        while not self._stopping():
            while True:
                remaining = next_deadline - clock()
                if remaining <= 0.0:
                    break
                if self.commands.has_command_for(self.sim.step_index):
                    self.io.sleep(remaining)  # the command is in: sleeping costs less than waiting
                    break
                yield remaining
            if not self.commands.has_command_for(self.sim.step_index):
                self.missed_deadlines += 1  # hold the last good command (ZOH)
            self._advance(self.commands.held_current_a if self.commanding else 0.0)
            next_deadline += period
            self.housekeeping(clock())
