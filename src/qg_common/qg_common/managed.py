"""The lifecycle (managed-node) plumbing shared by the controller and the plants.

A :class:`ManagedNode` is an ``rclpy.lifecycle.LifecycleNode`` with the ROS services
``~/change_state``, ``~/get_state`` (``ros2 lifecycle``). The node declares its parameters at
construction (so that the live ones can be set while it is unconfigured) and implements
``configure`` (read and check; a QgError refuses the transition with its one line, logged, and
the node stays unconfigured), ``activate``, ``deactivate`` and ``release`` (cleanup and
shutdown). With ``autostart`` true (the default) the node configures and activates itself at
construction, as every script, test and composed graph expect: a refusal then is the node's
``error: ...`` line and exit code 2, as before. With ``autostart:=false`` it comes up
unconfigured and waits for ``ros2 lifecycle set <node> configure`` / ``activate``.
"""

from __future__ import annotations

from typing import Optional, Set

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from .errors import QgError, one_line
from .parameters import AUTOSTART

__all__ = ['AUTOSTART', 'ManagedNode']

class ManagedNode(LifecycleNode):
    """A lifecycle node whose transitions call ``configure`` / ``activate`` / ``deactivate`` /
    ``release``; ``active`` is what the 1 kHz callbacks read."""

    active = False

    def configure(self) -> None:
        """Read and check the scenario and parameters, build what the node runs; a QgError
        (one line) refuses the transition."""

    def activate(self) -> None:
        """Start answering / stepping."""

    def deactivate(self) -> None:
        """The drive's safe state (0 A, held); no stepping."""

    def release(self) -> None:
        """Undo ``configure``: every publisher, subscription, timer, service and client it made
        is destroyed (the node drops its own references to them)."""
        before = self._before_configure
        for entities, destroy in ((self.publishers, self.destroy_publisher),
                                  (self.subscriptions, self.destroy_subscription),
                                  (self.timers, self.destroy_timer),
                                  (self.services, self.destroy_service),
                                  (self.clients, self.destroy_client)):
            for entity in list(entities):
                if id(entity) not in before:
                    destroy(entity)

    def start_managed(self, autostart: bool) -> None:
        """At the end of construction: configure and activate (``autostart``), or say how."""
        if not autostart:
            self.get_logger().info('unconfigured (autostart false): ros2 lifecycle set '
                                   f'{self.get_fully_qualified_name()} configure, then activate')
            return
        self._autostarting = True
        try:
            self.trigger_configure()
        finally:
            self._autostarting = False
        if self._refusal is not None:
            raise self._refusal   # run_node: a QgError is error: ... and exit code 2, as before
        self.trigger_activate()

    _refusal: Optional[Exception] = None
    _autostarting = False
    _before_configure: Set[int] = frozenset()

    # -- rclpy's transition callbacks -----------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._refusal = None
        self._before_configure = {id(entity) for entities in (
            self.publishers, self.subscriptions, self.timers, self.services, self.clients)
            for entity in entities}
        try:
            self.configure()
        except Exception as exc:  # noqa: BLE001 - rclpy would swallow it: kept, said, raised
            self._refusal = exc
            self.release()
            if not self._autostarting:
                self.get_logger().error(f'configure refused: {one_line(exc)}')
            # A user's mistake fails the transition; a bug is the error state's (on_error).
            return (TransitionCallbackReturn.FAILURE if isinstance(exc, QgError)
                    else TransitionCallbackReturn.ERROR)
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.activate()
        self.active = True
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self.deactivate()
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.active:
            self.on_deactivate(state)
        self.release()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self.release()
        return TransitionCallbackReturn.SUCCESS

    @property
    def lifecycle_state(self) -> str:
        """The state's label: unconfigured, inactive, active, finalized."""
        return self._state_machine.current_state[1]
