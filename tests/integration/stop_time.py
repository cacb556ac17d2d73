"""How long a node may take to stop on a signal, on this shared machine.

STOP_S on a machine nobody else loads; where a stop took longer, only by what a bare rclpy
process with a node takes to start and end on the machine at that moment (the suite's second
worker, other work): the load stretches both alike, a hung stop fails still.
"""

from __future__ import annotations

import subprocess
import sys
import time

STOP_S = 2.0


def bare_rclpy_process_s() -> float:
    """Wall time of a process that starts rclpy and a node with a publisher, and ends them [s]."""
    script = ('import rclpy; from std_msgs.msg import String; rclpy.init(); '
              'node = rclpy.create_node("bare_stop_margin"); node.create_publisher(String, '
              '"bare_stop_margin", 10); node.destroy_node(); rclpy.shutdown()')
    started = time.monotonic()
    subprocess.run([sys.executable, '-c', script], check=True, timeout=60)
    return time.monotonic() - started


def assert_stopped_in_time(took_s: float, what: str) -> None:
    """A stop of ``took_s`` [s] within STOP_S, or within STOP_S and the bare process's time."""
    if took_s > STOP_S:
        margin = bare_rclpy_process_s()
        assert took_s <= STOP_S + margin, (f'{what}: took {took_s:.2f} s (a bare rclpy process: '
                                           f'{margin:.2f} s)')
