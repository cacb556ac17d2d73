#!/usr/bin/env python3
"""Benchmark of the qg node graph: lockstep and real-time loops, the cores, the tuner, the recorder.

    python scripts/bench.py [--seconds S] [--rt-seconds S] [--recorder-seconds S]
                            [--skip-realtime] [--json PATH] [--out DIR] [--keep-bags]
                            [--what-if] [--profile]

Prints, with the machine's core count and load, each figure next to its target: the lockstep
graph and its two-process ceiling, the closed loop through the cores, real time at 1 kHz, the
tuner on 1 / 10 / 60 s bags, the recorder's counts and memory, every process's peak memory.
Logs in runs/bench-<timestamp> by default. The code is the package ``qg_bench``
(``qg_bench.cli`` says what each section measures and how).
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import qg_env  # noqa: E402

if __name__ == '__main__':
    qg_env.ensure()

    from pathlib import Path

    from qg_bench.cli import main

    sys.exit(main(runs_dir=Path(qg_env.REPO) / 'runs', repo=Path(qg_env.REPO)))
