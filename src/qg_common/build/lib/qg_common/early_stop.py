"""A stop that comes while a node is still importing (no rclpy here: it must be cheap).

On a loaded machine the imports of rclpy and numpy take seconds, before ``run_node`` owns the
signals. A SIGINT or SIGTERM then should end the process at once with exit code 0, without a
KeyboardInterrupt traceback: nothing has started yet, so there is nothing to clean up.
"""

from __future__ import annotations

import os
import signal

__all__ = ['exit_on_stop_during_imports']


def exit_on_stop_during_imports() -> None:
    """Until run_node installs its own handlers: SIGINT / SIGTERM exit 0 at once."""
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda _signum, _frame: os._exit(0))
