#!/usr/bin/env python3
"""Robustness of the proposed compensation to a plant that differs from the design model.

    python scripts/sweep.py [--out DIR] [--retune-above PCT] [--retune-relaxation R] [--quick]

Each mismatch of the stage (J, D, Tc, pre-rolling shape, direction-dependent friction,
two-inertia anti-resonance, current-loop lag, encoder noise) run in process: conventional,
tuned, proposed, re-tuned where needed. Prints a table, saves sweep.png and sweep.json in
--out (default runs/sweep). The code is ``qg_stack.sweep`` (what each case does) and
``qg_stack.sweep_report`` (what each column means).
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import qg_env  # noqa: E402

if __name__ == '__main__':
    qg_env.ensure()

    from pathlib import Path

    from qg_stack.sweep_cli import main

    sys.exit(main(runs_dir=Path(qg_env.REPO) / 'runs'))
