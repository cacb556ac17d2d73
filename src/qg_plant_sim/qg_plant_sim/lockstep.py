"""The plant's rules of the loop: which commands it applies, and what it does without one (no rclpy).

:class:`CommandGate` judges each current command against the step the plant is at (it holds
the last one applied: the ZOH value). :class:`Watchdog` decides, from the wall-clock time it is
given (so a test needs no sleeping), when a lockstep plant re-sends its sample and when it
reports a lost controller. The node (``qg_plant_sim.node``) owns the simulator, the topics and
the clock, and does what these decide.

Commands (``k``: the command's step, ``N``: the step the plant is at, waiting for its command):

* a NaN or +-inf current: dropped, 'non-finite';
* ``k > N``: dropped, 'future' (the plant never runs ahead of its commands);
* ``k < N`` in real time: dropped at debug, 'late' (a missed deadline, counted as such);
* ``k < N`` in lockstep, equal to the last command applied (step and current): dropped at debug,
  'repeated' (the controller answered a re-sent sample twice); any other: dropped, 'old';
* ``k == N``: applied (in real time a second command for N replaces the first).

Watchdog (lockstep; ``waited``: wall time since the start or the last command applied):

* ``waited < command_timeout_s``: re-send the sample once ``waited > 0.5 s`` (a controller may
  have missed it while discovering);
* then, once: an error line ``no current command for step N in T s: controller lost; waiting
  for a new one`` (``...; exiting`` with ``on_controller_loss`` ``exit``: exit code 3), or
  before the start ``not every required subscriber matched (/encoder 0 of 1, ...) in T s: ...``;
  with ``wait`` it goes on re-sending the sample at every check. Given the publishers of
  /current_command the plant has discovered (``peers``), the line says what it can: none ever
  (``no controller discovered: ...`` with the likely cause, ``discovery_hint``: the discovery
  range, the domain, a firewall), or one that has left the graph (``...; (its publisher left
  the graph: stopped, or the link to its host is down)``);
* the next command applied after that line: ``commands resumed at step N after T s``.

Axes of one machine (lockstep): :class:`AxisBarrier` holds a plant at step N, its command in,
until the plant of the other axis has sampled step N too (its encoder sample of step N seen),
as a CNC's axes all advance on one interpolation cycle. Each plant is then at most one step
ahead of the other, and every axis' numbers stay those of its own lockstep loop (the axes do
not interact in the plants, only in time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

__all__ = ['MODES', 'ON_CONTROLLER_LOSS', 'EXIT_CONTROLLER_LOST', 'RESEND_AFTER_S',
           'WATCHDOG_PERIOD_S', 'CommandDecision', 'CommandGate', 'SubscriberCount',
           'subscribers_ready', 'start_line', 'WatchdogAction', 'Watchdog', 'AxisBarrier',
           'WARMUP_MAX_S', 'LoopWarmUp']

WARMUP_MAX_S = 5.0         # real time: deadlines from then on, even without a warm loop [s]

MODES = ('lockstep', 'realtime')
ON_CONTROLLER_LOSS = ('wait', 'exit')
EXIT_CONTROLLER_LOST = 3
RESEND_AFTER_S = 0.5       # wall time without a command before the sample is re-sent [s]
WATCHDOG_PERIOD_S = 0.2    # how often the node runs the watchdog, and so re-sends [s]


@dataclass(frozen=True)
class CommandDecision:
    """Applied, or dropped with a kind and a log line at ``level`` (for DropReporter)."""

    accepted: bool
    kind: Optional[str] = None
    text: Optional[str] = None
    level: str = 'warning'


_ACCEPTED = CommandDecision(True)


class CommandGate:
    """The command acceptance of the plant, and the command it holds (ZOH) between samples."""

    def __init__(self, realtime: bool) -> None:
        self.realtime = realtime
        self.held_current_a = 0.0       # the ZOH value: the last command applied [A]
        self.latest_command_step = -1   # its step (-1: none yet)

    def has_command_for(self, step: int) -> bool:
        """True when the command of ``step`` was applied (real time: the deadline is met)."""
        return self.latest_command_step == step

    def offer(self, step: int, current_a: float, at_step: int) -> CommandDecision:
        """Judge the command (``step``, ``current_a`` [A]) at plant step ``at_step``; hold it
        if applied (the caller then runs the period in lockstep)."""
        if not math.isfinite(current_a):
            return CommandDecision(False, 'non-finite', f'dropped a non-finite current command '
                                   f'for step {step} ({current_a} A) while at step {at_step}')
        if step == at_step:
            self.held_current_a = current_a
            self.latest_command_step = step
            return _ACCEPTED
        if step > at_step:
            return CommandDecision(False, 'future', f'dropped a command for step {step} while at '
                                   f'step {at_step} (a step the plant has not sampled yet)')
        if self.realtime:
            return CommandDecision(False, 'late', f'dropped a late command for step {step} while '
                                   f'at step {at_step}', level='debug')
        if step == self.latest_command_step and current_a == self.held_current_a:
            return CommandDecision(False, 'repeated', f'dropped a repeated command for step '
                                   f'{step} while at step {at_step}', level='debug')
        return CommandDecision(False, 'old', f'dropped a command for step {step} while at step '
                               f'{at_step} (a step already done; a second controller?)')


@dataclass(frozen=True)
class SubscriberCount:
    """Subscribers matched on one of the plant's topics, and how many it needs to start."""

    topic: str
    matched: int
    required: int


def subscribers_ready(counts: Sequence[SubscriberCount]) -> bool:
    """True when every topic has at least its required subscribers."""
    return all(c.matched >= c.required for c in counts)


def start_line(counts: Sequence[SubscriberCount], step: int) -> str:
    """The log line of the start: ``subscribers matched: /encoder 1, ...; starting at step N``."""
    return ('subscribers matched: ' + ', '.join(f'{c.topic} {c.matched}' for c in counts)
            + f'; starting at step {step}')


@dataclass(frozen=True)
class WatchdogAction:
    """What the node does after one watchdog check."""

    resend: bool = False                # publish the current sample again
    error: Optional[str] = None         # log this line at error level
    exit_code: Optional[int] = None     # stop the node with this exit code


_NOTHING = WatchdogAction()
_RESEND = WatchdogAction(resend=True)


class Watchdog:
    """Lockstep without commands: re-send, then report a lost controller once, wait or exit.

    ``command_timeout_s`` [s] of wall time; ``on_controller_loss`` 'wait' or 'exit'; every time
    is a wall-clock reading [s] (e.g. ``time.monotonic()``) given by the caller.
    """

    def __init__(self, command_timeout_s: float, on_controller_loss: str, now_s: float,
                 resend_after_s: float = RESEND_AFTER_S) -> None:
        if on_controller_loss not in ON_CONTROLLER_LOSS:
            raise ValueError(f'on_controller_loss must be one of {", ".join(ON_CONTROLLER_LOSS)}')
        self.command_timeout_s = command_timeout_s
        self.exit_on_loss = on_controller_loss == 'exit'
        self.resend_after_s = resend_after_s
        self.last_progress_s = now_s
        self.timeout_reported = False
        self.peer_seen = False        # a publisher of /current_command was ever discovered
        self.hint = ''                # the likely causes when none is (qg_common.graph_guard)
        self.command_topic = '/current_command'   # or the joint interface's command topic

    def restart(self, now_s: float) -> None:
        """The plant started: time runs from now (a late start is no lost controller: the start
        line says it)."""
        self.last_progress_s = now_s
        self.timeout_reported = False

    def progress(self, now_s: float, step: int) -> Optional[str]:
        """A command of ``step`` was applied; the 'commands resumed' line after a report."""
        line = None
        self.peer_seen = True
        if self.timeout_reported:
            line = f'commands resumed at step {step} after {now_s - self.last_progress_s:.1f} s'
            self.timeout_reported = False
        self.last_progress_s = now_s
        return line

    def check(self, now_s: float, step: int, started: bool,
              subscribers: Sequence[SubscriberCount] = (),
              peers: Optional[int] = None) -> WatchdogAction:
        """One periodic check at plant step ``step``; ``subscribers`` name what is missing
        before the start; ``peers``: the publishers of /current_command discovered now (None:
        not known)."""
        if peers:
            self.peer_seen = True
        waited = now_s - self.last_progress_s
        if waited < self.command_timeout_s:
            return _RESEND if started and waited > self.resend_after_s else _NOTHING
        if self.timeout_reported:
            return _RESEND if started else _NOTHING
        self.timeout_reported = True
        what = (f'no current command for step {step}' if started else
                'not every required subscriber matched (' + ', '.join(
                    f'{c.topic} {c.matched} of {c.required}' for c in subscribers) + ')')
        action = 'exiting' if self.exit_on_loss else 'waiting for a new one'
        error = f'{what} in {waited:.1f} s: {self.loss(peers)}; {action}{self.loss_suffix(peers)}'
        if self.exit_on_loss:
            return WatchdogAction(error=error, exit_code=EXIT_CONTROLLER_LOST)
        return WatchdogAction(resend=started, error=error)

    def loss(self, peers: Optional[int]) -> str:
        """What the silence is, as far as discovery tells: 'controller lost', or that no
        controller was ever discovered, with the likely cause."""
        if peers == 0 and not self.peer_seen:
            return (f'no controller discovered (no node publishes {self.command_topic}'
                    + (f' {self.hint}' if self.hint else '') + ')')
        return 'controller lost'

    def loss_suffix(self, peers: Optional[int]) -> str:
        if peers == 0 and self.peer_seen:
            return (f' (its {self.command_topic} publisher left the graph: stopped, or the link to '
                    'its host is down)')
        return ''


class AxisBarrier:
    """The step the other axis' plant has sampled; a period k runs only once it reached k.

    ``enabled`` False: no other axis, every step is allowed. ``offer`` takes the step of one
    of its encoder samples; a re-sent or reordered sample never moves it back.
    """

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.sampled = -1               # the highest step the other axis sampled (-1: none)

    def offer(self, step: int) -> None:
        if step > self.sampled:
            self.sampled = step

    def allows(self, step: int) -> bool:
        """True when the other axis has sampled ``step`` (or there is none): its period may run."""
        return not self.enabled or self.sampled >= step


class LoopWarmUp:
    """Real time: whether the loop answers fast enough for deadlines yet.

    A real-time plant first runs paced lockstep, as a drive checks its loop before it takes
    deadlines: a process's first round trips are slow (its first callbacks, DDS's first
    writes), and under deadlines they would be held commands at the start of motion, where the
    reference accelerates most. The loop is warm once ``steps_needed`` commands in a row came
    within ``period_s`` of their sample; ``steps_needed`` 0: warm from the start.
    """

    def __init__(self, steps_needed: int, period_s: float) -> None:
        self.steps_needed = steps_needed
        self.period_s = period_s
        self.in_a_row = 0

    def answered(self, round_trip_s: float) -> None:
        """One command, ``round_trip_s`` [s] after its sample went out."""
        self.in_a_row = self.in_a_row + 1 if round_trip_s <= self.period_s else 0

    @property
    def warm(self) -> bool:
        return self.in_a_row >= self.steps_needed

    def line(self, step: int) -> str:
        """The log line of the end of the warm-up at ``step``, warm or not."""
        if self.warm:
            return (f'deadlines from step {step}: the last {self.steps_needed} commands each '
                    f'came within {self.period_s * 1e3:g} ms of their sample')
        return (f'deadlines from step {step} without a warm loop: {self.in_a_row} commands in a '
                f'row came within a period, {self.steps_needed} asked (a busy machine: expect '
                'missed deadlines)')
