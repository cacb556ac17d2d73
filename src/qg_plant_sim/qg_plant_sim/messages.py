"""The plant's messages built from the simulator's state (the only place).

The simulator (``simulator``, ``plant_variants``) knows nothing of ROS; the plant node converts
its state through these functions. Every stamp is that of a control step, t = k Ts, exact in
integer nanoseconds (``qg_common.stamps``).
"""

from __future__ import annotations

from typing import Protocol, Sequence

from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock

from qg_common.topics import AXIS_FRAME_ID
from qg_msgs.msg import EncoderSample, PlantDiagnostics

__all__ = ['SimulatorState', 'encoder_sample_msg', 'clock_msg', 'plant_diagnostics_msg']


class SimulatorState(Protocol):
    """What these messages read of a simulator (BallScrewSimulator, VariantStageSimulator)."""

    @property
    def step_index(self) -> int: ...

    @property
    def encoder_counts(self) -> int: ...

    @property
    def encoder_position_m(self) -> float: ...

    @property
    def encoder_resolution_m(self) -> float: ...

    @property
    def position_m(self) -> float: ...

    @property
    def velocity_mps(self) -> float: ...

    @property
    def last_period_friction_nm(self) -> Sequence[float]: ...


def encoder_sample_msg(sim: SimulatorState, stamp: Time) -> EncoderSample:
    """/encoder: the sample of the simulator's current step, stamped ``stamp`` (its t = k Ts)."""
    msg = EncoderSample()
    msg.header.stamp = stamp
    msg.header.frame_id = AXIS_FRAME_ID
    msg.step = sim.step_index
    msg.position_counts = sim.encoder_counts
    msg.position_m = sim.encoder_position_m
    msg.resolution_m = sim.encoder_resolution_m
    return msg


def clock_msg(stamp: Time) -> Clock:
    """/clock at simulated time ``stamp``."""
    return Clock(clock=stamp)


def plant_diagnostics_msg(sim: SimulatorState, period_step: int, stamp: Time,
                          substep_period_s: float, current_a: float,
                          torque_constant_nm_per_a: float, missed_deadlines: int
                          ) -> PlantDiagnostics:
    """/plant/diagnostics of the period ``period_step`` just run with ``current_a`` [A] held:
    the true friction at each substep of ``substep_period_s`` [s] and the true state at its end."""
    msg = PlantDiagnostics()
    msg.header.stamp = stamp
    msg.header.frame_id = AXIS_FRAME_ID
    msg.step = period_step
    msg.substep_period_s = substep_period_s
    msg.current_a = current_a
    msg.friction_torque_nm = sim.last_period_friction_nm
    msg.position_m = sim.position_m
    msg.velocity_mps = sim.velocity_mps
    msg.torque_constant_nm_per_a = torque_constant_nm_per_a
    msg.missed_deadlines = missed_deadlines
    return msg
