"""When the controller node answers its first sample, when it ends, and its exit code (no rclpy).

Start (:class:`StartGate`): the first sample is answered only once /current_command has
``min_command_subscribers`` matched subscribers (the plant and a recorder: a recorder matched
late would miss the first commands), /tracking_error ``min_error_subscribers``, and, with
``wait_for_step_injection``, once a step injection from /step_injection was applied. Until
then the sample is ignored (the plant re-sends it); a gate still closed ``SUBSCRIBER_WAIT_SAY_S``
after the first sample says once what it waits for. Once answering, the gate is not consulted.

Peers (:class:`PeerWait`): a controller that has discovered no plant (no publisher of
/encoder) ``NO_PEER_SAY_S`` after its start says so once, with the likely cause (the discovery
range, the domain, a firewall: ``qg_common.graph_guard.discovery_hint``), and says when one is
found after that.

Run (:class:`RunMonitor`): every command is within +-current_limit_a (the first clip and every
1000th are logged). The first sample with |e| above the following-error limit stops the
motion (``qg_controller.law``: 0 A from then on, latched until the node restarts, like a servo
drive whose following-error alarm disabled it; /tracking_error shows the mode ``stopped``); it
is logged once as an error and the node's exit code becomes 4, at stop_after_steps or on
SIGINT/SIGTERM. Exit codes: 0 done (stop_after_steps) or stopped by a signal; 2 a bad
scenario or parameter at start (``qg_common.node_runner``); 4 the following-error alarm latched.
"""

from __future__ import annotations

import time
from typing import Callable, Optional

from qg_common.drop_reporter import Logger

from .law import Controller, ControlOutput

__all__ = ['EXIT_FOLLOWING_ERROR', 'NO_PEER_SAY_S', 'PeerWait', 'RunMonitor', 'StartGate',
           'step_injection_refused']

EXIT_FOLLOWING_ERROR = 4
CLIP_LOG_EVERY = 1000
SUBSCRIBER_WAIT_SAY_S = 5.0   # a closed gate says why after this long [s], once
NO_PEER_SAY_S = 5.0           # no plant discovered after this long [s]: said once


class PeerWait:
    """Whether a plant was discovered (publishers of its samples' ``topic``, /encoder or the
    JointStates), said once when it was not ``say_after_s`` [s] after ``started_s`` and once
    when one is found after that; ``done`` once found (the node stops asking)."""

    def __init__(self, started_s: float, hint: str, log: Logger,
                 say_after_s: float = NO_PEER_SAY_S, topic: str = '/encoder') -> None:
        self.started_s, self.hint, self.log, self.say_after_s = started_s, hint, log, say_after_s
        self.topic = topic
        self.said = False
        self.done = False

    def check(self, now_s: float, plant_publishers: int) -> None:
        if self.done:
            return
        if plant_publishers > 0:
            self.done = True
            if self.said:
                self.log.info(f'plant discovered after {now_s - self.started_s:.1f} s '
                              f'({self.topic}: {plant_publishers} publisher(s))')
        elif not self.said and now_s - self.started_s >= self.say_after_s:
            self.said = True
            self.log.warning(f'no plant discovered in {now_s - self.started_s:.1f} s (no node '
                             f'publishes {self.topic} {self.hint}); waiting for one')


class StartGate:
    """Whether the node may answer its first sample (module docstring); ``log``: the one line
    said while it waits for a step injection, and the one of each step injection applied."""

    def __init__(self, min_command_subscribers: int, min_error_subscribers: int,
                 wait_for_step_injection: bool, log: Logger,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.min_command_subscribers = min_command_subscribers
        self.min_error_subscribers = min_error_subscribers
        self.wait_for_step_injection = wait_for_step_injection
        self.step_injection_applied = False
        self._log = log
        self._waiting_said = False
        self._clock = clock
        self._first_sample_s: Optional[float] = None
        self._subscribers_said = False

    def ready(self, command_subscribers: int, error_subscribers: int) -> bool:
        """Ready with these matched subscribers of /current_command and /tracking_error (a
        sample is waiting: the plant sent it)."""
        ready = (command_subscribers >= self.min_command_subscribers
                 and self.ready_but_for_the_plant(command_subscribers, error_subscribers))
        if not ready and not self._subscribers_said:
            now = self._clock()
            if self._first_sample_s is None:
                self._first_sample_s = now
            elif now - self._first_sample_s >= SUBSCRIBER_WAIT_SAY_S:
                self._subscribers_said = True
                self._log.warning(
                    f'not answering the plant\'s samples for {now - self._first_sample_s:.1f} s: '
                    f'current_command has {command_subscribers} of '
                    f'{self.min_command_subscribers} matched subscribers, tracking_error '
                    f'{error_subscribers} of {self.min_error_subscribers}'
                    + (', no step injection applied yet' if self.wait_for_step_injection
                       and not self.step_injection_applied else ''))
        return ready

    def ready_but_for_the_plant(self, command_subscribers: int, error_subscribers: int) -> bool:
        """Ready but for the plant's own subscription to the commands: the other subscribers
        matched, the step injection applied when waited for."""
        if (command_subscribers < self.min_command_subscribers - 1
                or error_subscribers < self.min_error_subscribers):
            return False
        if self.wait_for_step_injection and not self.step_injection_applied:
            if not self._waiting_said:
                self._waiting_said = True
                self._log.info('waiting for a step injection on /step_injection before '
                               'answering the first sample')
            return False
        return True

    def applied_step_injection(self, source: str, last_step: Optional[int]) -> None:
        """A step injection from ``source`` ('' : unnamed) was applied after ``last_step``
        (None: before the first sample)."""
        self.step_injection_applied = True
        at = 'before the first sample' if last_step is None else f'after step {last_step}'
        self._log.info(f'step injection from {source or "the step-injection topic"} applied {at}')


def step_injection_refused(source: str, reason: str) -> str:
    """The error line of a /step_injection message that was not applied."""
    return (f'rejected the step injection from {source or "topic"}: {reason}; keeping the last '
            'good values')


class RunMonitor:
    """The current limit's clips, the following-error alarm, the end of the run and the exit
    code of one controller (module docstring); ``log``: their warning and error lines."""

    def __init__(self, controller: Controller, stop_after_steps: int, log: Logger) -> None:
        self.controller = controller
        self.stop_after_steps = stop_after_steps   # 0: run until stopped
        self.clip_count = 0
        self.done = False
        self.exit_code = 0
        self._log = log

    @property
    def fault(self) -> Optional[str]:
        """The latched following-error alarm (one line), or None."""
        return (self.controller.following_error_alarm.describe()
                if self.exit_code == EXIT_FOLLOWING_ERROR else None)

    def answered(self, step: int, out: ControlOutput) -> str:
        """The node published the command ``out`` of ``step``; the mode /tracking_error shows."""
        if out.stopped:
            if self.exit_code != EXIT_FOLLOWING_ERROR:
                self.exit_code = EXIT_FOLLOWING_ERROR
                self._log.error(self.controller.following_error_alarm.describe())
        elif out.limited:
            self.clip_count += 1
            if self.clip_count == 1 or self.clip_count % CLIP_LOG_EVERY == 0:
                self._log.warning(
                    f'current limit {self.controller.current_limit_a:g} A clipped the command at '
                    f'step {step} ({self.clip_count} samples so far)')
        if self.stop_after_steps and step >= self.stop_after_steps:
            self.done = True
            if self.controller.stopped:
                self._log.error(f'stopping after step {step} with the following-error alarm '
                                'latched since step '
                                f'{self.controller.following_error_alarm.step}')
        # Once the alarm latched the drive is off: the topic says so, not the last mode.
        return 'stopped' if out.stopped else self.controller.mode
