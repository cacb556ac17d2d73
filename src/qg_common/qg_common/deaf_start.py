"""A loop subscription that hears nothing from the peer it matched is made again (no rclpy).

Measured here (``tests/integration/test_live.py``'s start loop, 20 fresh starts each, with the
machine's other core busy): in about 1 start in 40 one fresh process's loop reader never
received anything: the controller's samples (the plant re-sent sample 0 every 0.5 s) or the
plant's commands (the controller answered every re-sent sample). Both sides' discovery said
matched (the plant's /encoder publisher counted the controller's subscription, the
controller counted the plant's publisher) and the deaf node's own /diagnostics said "peer
silent" for as long as it was watched (15 s). The reader held nothing (taking from it
directly found no message), over shared memory and over UDPv4 alone
(``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``) alike: the fault is the DDS match of that reader,
not the executor. A new reader is matched afresh, as a restarted node would be.

:class:`DeafStart` does that at the start only (until the first message): once the peer is
discovered, a subscription that heard nothing within ``after_s`` (5 s) is destroyed and made again
(the peer re-sends at the start: the plant its sample, the controller its answer to it), and
again after twice as long each time (at most ``MAX_WAIT_S``) while it hears nothing, each
time said as a warning. A peer that legitimately waits (a controller waiting for a recorder
or a step injection) only has the subscription made again, which costs nothing.
"""

from __future__ import annotations

import time
from typing import Callable, Generic, Optional, TypeVar

from .drop_reporter import Logger

__all__ = ['DeafStart', 'CHECK_PERIOD_S', 'MAX_WAIT_S', 'REMAKE_AFTER_S']

CHECK_PERIOD_S = 0.2    # how often a node checks its loop subscriptions at the start [s]
# A peer discovered this long and nothing heard: a new subscription [s]. Longer than a start
# waits on its own (a plant waits for its subscribers before its first sample: seen 2.2 s in
# the bench's recorder runs, under load).
REMAKE_AFTER_S = 5.0
MAX_WAIT_S = 30.0       # the longest wait between two remakes [s]

Sub = TypeVar('Sub')


class DeafStart(Generic[Sub]):
    """The callback (``on_message``) and the start check (``check``) of one subscription.

    ``make(on_message) -> subscription`` makes it (``create_subscription`` with that
    callback); ``destroy(subscription)`` undoes it; ``peers()`` the publishers discovered on
    its topic now; ``callback`` the node's own, given every message; ``what`` names it in the
    warning (e.g. ``'/encoder'``), with ``matched(subscription)``, the publishers its reader
    matched (what tells a match that failed from data that never came; default an rclpy
    Subscription's ``get_publisher_count``). Times [s] from
    ``clock``."""

    def __init__(self, make: Callable[[Callable[[object], None]], Sub],
                 destroy: Callable[[Sub], None], peers: Callable[[], int],
                 callback: Callable[[object], None], log: Logger, what: str,
                 after_s: float = REMAKE_AFTER_S,
                 matched: Callable[[Sub], int] = lambda sub: sub.get_publisher_count(),
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._matched = matched
        self._make, self._destroy, self._peers = make, destroy, peers
        self._callback, self._log, self._what = callback, log, what
        self._wait_s, self._clock = after_s, clock
        self.heard = False
        self.remakes = 0
        self._since: Optional[float] = None     # the peer discovered, nothing heard since
        self.subscription: Sub = make(self.on_message)

    def not_due(self) -> None:
        """Nothing is due now (a plant that serves episodes waits for the next): the wait
        starts again at the next ``check``."""
        self._since = None

    def on_message(self, message) -> None:
        self.heard = True
        self._callback(message)

    def check(self) -> bool:
        """One check at the start; True once the subscription heard something (the caller
        may stop checking)."""
        if self.heard:
            return True
        now = self._clock()
        if not self._peers():
            self._since = None
        elif self._since is None:
            self._since = now
        elif now - self._since >= self._wait_s:
            matched = self._matched(self.subscription)
            self._destroy(self.subscription)
            self.subscription = self._make(self.on_message)
            self.remakes += 1
            waited, self._wait_s = now - self._since, min(2.0 * self._wait_s, MAX_WAIT_S)
            self._log.warning(
                f'{self._what}: nothing heard {waited:.1f} s after its publisher was '
                f'discovered (its reader matched {matched} of {self._peers()}); subscription '
                f'made again ({self.remakes}; the next after '
                f'{self._wait_s:g} s more; see qg_common.deaf_start)')
            self._since = now
        return False
