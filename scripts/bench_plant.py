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

_SRC = Path(__file__).resolve().parent.parent / 'src'
sys.path[:0] = [str(_SRC / 'qg_plant_sim'), str(_SRC / 'qg_controller')]

from qg_stack.closed_loop import simulate  # noqa: E402
from qg_plant_sim.factory import simulator_from_scenario  # noqa: E402
from qg_common.scenario import load_scenario  # noqa: E402

SCENARIO = load_scenario()
TS = SCENARIO.sample_period_s
N_SUB = SCENARIO.plant.substeps_per_sample


def feedforward_currents(steps: int) -> list:
    """The currents the controller commands (conventional mode) for the scenario's reference."""
    cycles = max(1, int(round(steps * TS * SCENARIO.reference.frequency_hz)))
    return list(simulate(SCENARIO.with_reference(cycles=cycles), 'conventional')['current_total_a'][:steps])


def sine_currents(steps: int) -> list:
    f = SCENARIO.reference.frequency_hz
    return [6.0 * math.sin(2.0 * math.pi * f * k * TS) for k in range(steps)]


def run(currents: list, shortcut: bool) -> tuple:
    sim = simulator_from_scenario(SCENARIO, rolling_shortcut=shortcut)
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
    for name, currents in (('closed-loop currents, conventional mode, r = 5(1 - cos 2 pi t) mm', feedforward_currents(steps)),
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
