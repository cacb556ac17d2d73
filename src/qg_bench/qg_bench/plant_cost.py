"""Cost of the simulated ball-screw stage per simulated second, in-process (no ROS).

    python -m qg_bench.plant_cost [--seconds S] [--repeat N]     (in a sourced workspace)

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
import time
from typing import List, Optional, Sequence, Tuple

from qg_common.scenario import Scenario, load_scenario
from qg_plant_sim.factory import simulator_from_scenario
from qg_stack.closed_loop import simulate

__all__ = ['feedforward_currents', 'sine_currents', 'run', 'main']


def feedforward_currents(scenario: Scenario, steps: int) -> List[float]:
    """The currents [A] the controller commands (conventional mode) for the reference."""
    cycles = max(1, int(round(steps * scenario.sample_period_s * scenario.reference.frequency_hz)))
    run_ = simulate(scenario.with_reference(cycles=cycles), 'conventional')
    return list(run_.current_total_a[:steps])


def sine_currents(scenario: Scenario, steps: int) -> List[float]:
    """i = 6 sin(2 pi f t) [A] at the reference's frequency f."""
    f, ts = scenario.reference.frequency_hz, scenario.sample_period_s
    return [6.0 * math.sin(2.0 * math.pi * f * k * ts) for k in range(steps)]


def run(scenario: Scenario, currents: List[float], shortcut: bool) -> Tuple[float, object]:
    """(wall time [s], the simulator) of one run through ``currents``."""
    sim = simulator_from_scenario(scenario, rolling_shortcut=shortcut)
    step = sim.step
    start = time.perf_counter()
    for current in currents:
        step(current)
    return time.perf_counter() - start, sim


def main(argv: Optional[Sequence[str]] = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='simulated seconds per run')
    parser.add_argument('--repeat', type=int, default=3, help='runs per case; the best is shown')
    args = parser.parse_args(argv)
    scenario = load_scenario()
    ts = scenario.sample_period_s
    steps = int(round(args.seconds / ts))
    print(f'Python {platform.python_version()} ({platform.python_implementation()}), '
          f'os.cpu_count() = {os.cpu_count()}, {platform.machine()}')
    print(f'{args.seconds:g} simulated s = {steps} control steps of Ts = {ts * 1e3:g} ms, '
          f'N = {scenario.plant.substeps_per_sample} substeps; best of {args.repeat}')
    for name, currents in (
            ('closed-loop currents, conventional mode, r = 5(1 - cos 2 pi t) mm',
             feedforward_currents(scenario, steps)),
            ('i = 6 sin(2 pi t) A', sine_currents(scenario, steps))):
        print(f'\n{name}')
        for shortcut in (True, False):
            wall, sim = min((run(scenario, currents, shortcut) for _ in range(args.repeat)),
                            key=lambda result: result[0])
            print(f'  rolling_shortcut={str(shortcut):5}  {args.seconds / wall:8.1f} sim s / wall s'
                  f'  {wall / steps * 1e6:7.2f} us/step'
                  f'  (shortcut periods {sim.rolling_shortcut_steps / steps:6.1%},'
                  f' final x = {sim.position_m * 1e3:+.6f} mm)')


if __name__ == '__main__':
    main()
