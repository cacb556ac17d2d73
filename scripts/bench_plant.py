#!/usr/bin/env python3
"""Cost of the simulated ball-screw stage per simulated second, in-process (no ROS).

Runs BallScrewSimulator (Ts = 1 ms, N = 100 substeps) for 10 simulated seconds
with and without the rolling shortcut, under two currents:
  * feedforward: the current an inverse model of eq. (1) plus the friction branch
    would apply for r = 5 (1 - cos 2 pi t) mm (the paper's run; mostly rolling);
  * sine: i(t) = 6 sin(2 pi t) A (long stretches stuck in pre-rolling).
Prints figures only; nothing is asserted.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'src' / 'qg_plant_sim'))

from qg_plant_sim.dynamics import RigidStageModel  # noqa: E402
from qg_plant_sim.friction import reversal_branch_torque_nm  # noqa: E402
from qg_plant_sim.simulator import BallScrewSimulator  # noqa: E402

R, KT, J, D = 1.91e-3, 0.715, 0.015, 0.1     # eq. (1), paper's nominal values
TC, D_PR, N_SHAPE = 3.4, 10e-6, 2.0           # rolling friction (default scenario)
TS, N_SUB = 1e-3, 100
AMPLITUDE_M, FREQUENCY_HZ = 5e-3, 1.0


def feedforward_currents(steps: int) -> list:
    """i_k [A] for r = A (1 - cos 2 pi f t): J r''/R + D r'/R + friction branch, over K_T."""
    w = 2.0 * math.pi * FREQUENCY_HZ
    currents = []
    for k in range(steps):
        t = k * TS
        r = AMPLITUDE_M * (1.0 - math.cos(w * t))
        dr = AMPLITUDE_M * w * math.sin(w * t)
        ddr = AMPLITUDE_M * w * w * math.cos(w * t)
        if (t * FREQUENCY_HZ) % 1.0 < 0.5:
            friction = reversal_branch_torque_nm(r, TC, D_PR, N_SHAPE)
        else:
            friction = -reversal_branch_torque_nm(2.0 * AMPLITUDE_M - r, TC, D_PR, N_SHAPE)
        currents.append((J * ddr / R + D * dr / R + friction) / KT)
    return currents


def sine_currents(steps: int) -> list:
    return [6.0 * math.sin(2.0 * math.pi * FREQUENCY_HZ * k * TS) for k in range(steps)]


def run(currents: list, shortcut: bool) -> tuple:
    sim = BallScrewSimulator(
        RigidStageModel(R, KT, J, D), coulomb_torque_nm=TC, pre_rolling_displacement_m=D_PR,
        shape_exponent=N_SHAPE, substeps_per_sample=N_SUB, sample_period_s=TS,
        encoder_resolution_m=1e-9, initial_position_m=0.0, initial_friction_direction=-1,
        rolling_shortcut=shortcut)
    step = sim.step
    start = time.perf_counter()
    for current in currents:
        step(current)
    wall = time.perf_counter() - start
    return wall, sim


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='simulated seconds per run')
    parser.add_argument('--repeat', type=int, default=3, help='runs per case; the best is shown')
    args = parser.parse_args()
    steps = int(round(args.seconds / TS))
    print(f'Python {platform.python_version()} ({platform.python_implementation()}), '
          f'os.cpu_count() = {os.cpu_count()}, {platform.machine()}')
    print(f'{args.seconds:g} simulated s = {steps} control steps of Ts = {TS * 1e3:g} ms, '
          f'N = {N_SUB} substeps; best of {args.repeat}')
    for name, currents in (('feedforward r = 5(1 - cos 2 pi t) mm', feedforward_currents(steps)),
                           ('i = 6 sin(2 pi t) A', sine_currents(steps))):
        print(f'\n{name}')
        for shortcut in (True, False):
            wall, sim = min((run(currents, shortcut) for _ in range(args.repeat)),
                            key=lambda result: result[0])
            print(f'  rolling_shortcut={str(shortcut):5}  {args.seconds / wall:8.1f} sim s / wall s'
                  f'  {wall / steps * 1e6:7.2f} us/step'
                  f'  (shortcut periods {sim.rolling_shortcut_steps / steps:6.1%},'
                  f' final x = {sim.position_m * 1e3:+.6f} mm)')


if __name__ == '__main__':
    main()
